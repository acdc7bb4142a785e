"""Real-time pacing (run.real_time): an absolute schedule that does not drift, overruns counted."""
import json

import pytest

import cosim
from cosim.pacing import Pacer


class FakeClock:
    """A wall clock that only moves when the pacer sleeps or a step 'computes'."""

    def __init__(self):
        self.t = 100.0

    def now(self):
        return self.t

    def sleep(self, seconds):
        assert seconds >= 0.0
        self.t += seconds


def test_a_late_step_does_not_shift_the_later_deadlines():
    clock = FakeClock()
    pacer = Pacer(factor=2.0, step=0.01, now=clock.now, sleep=clock.sleep)   # 5 ms of wall per step
    pacer.start()
    compute = [0.001] * 5 + [0.012] + [0.001] * 14       # step 6 takes 12 ms: ends 7 ms late
    for n, cost in enumerate(compute, start=1):
        clock.t += cost
        pacer(n)
    # back on the absolute schedule: 20 steps end at wall0 + 20 x 5 ms, not later
    assert clock.t == pytest.approx(100.0 + 20 * 0.005, abs=1e-12)
    assert pacer.overruns == 2         # step 6 (7 ms late), step 7 (3 ms late); step 8 is on time
    assert pacer.worst_lateness == pytest.approx(0.007, abs=1e-12)


def test_a_2_s_run_at_factor_1_takes_2_s_or_reports_overruns(tmp_path):
    scenario = {
        "components": {"column": {"block": "SteeringColumn"}},
        "inputs": [{"to": "column.tau_driver", "type": "constant", "value": 0.5},
                   {"to": "column.tau_motor", "type": "constant", "value": 0.0},
                   {"to": "column.tau_load", "type": "constant", "value": 0.0}],
        "run": {"stop": 2.0, "step": 0.002, "real_time": 1.0, "outputs": ["column.omega_sw"]},
    }
    result = cosim.run(scenario)
    assert result.ok, result.error
    cosim.write_results(result, tmp_path, plots=False)
    paced = json.loads((tmp_path / "metrics.json").read_text())["real_time"]
    assert paced["factor"] == 1.0 and paced["steps"] == 1000
    if paced["overruns"] == 0:
        assert result.loop_time == pytest.approx(2.0, rel=0.05)
    else:   # a loaded machine: the late steps are counted and the worst lateness is positive
        assert paced["worst_lateness_s"] > 0.0
        assert result.loop_time >= 2.0 * 0.95


def test_real_time_factor_must_be_positive():
    with pytest.raises(cosim.ScenarioError, match="run.real_time"):
        cosim.validate(cosim.from_dict({"components": {"column": {"block": "SteeringColumn"}},
                                        "run": {"stop": 1.0, "step": 0.001, "real_time": 0}}))
