"""Real-time pacing: hold the stepping loop to FACTOR x wall-clock time (run.real_time: FACTOR).

Each macro step has a deadline on an absolute schedule, wall0 + (n h) / FACTOR, so sleeping never
accumulates drift: a late step does not push the later deadlines back. A step that finishes after its
deadline is an overrun; the largest lateness is kept.
"""
import time as clock


class Pacer:
    """Called once after every macro step with the number of steps done; sleeps until that step's deadline."""

    def __init__(self, factor, step, now=clock.perf_counter, sleep=clock.sleep):
        self.factor = factor
        self.period = step / factor     # wall seconds per macro step
        self.now, self.sleep = now, sleep
        self.wall0 = None
        self.overruns = 0
        self.worst_lateness = 0.0
        self.steps = 0

    def start(self):
        self.wall0 = self.now()

    def __call__(self, steps_done):
        deadline = self.wall0 + steps_done * self.period
        late = self.now() - deadline
        self.steps += 1
        if late > 0.0:
            self.overruns += 1
            if late > self.worst_lateness:
                self.worst_lateness = late
        else:
            self.sleep(-late)

    def summary(self):
        """The pacing figures written to metrics.json."""
        return {"factor": self.factor, "steps": self.steps, "overruns": self.overruns,
                "worst_lateness_s": self.worst_lateness}


def make_pacer(plan):
    """A started Pacer for the plan's run.real_time factor, or None when the run goes flat out."""
    if not plan.real_time:
        return None
    pacer = Pacer(plan.real_time, plan.step)
    pacer.start()
    return pacer
