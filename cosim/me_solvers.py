"""The solvers of the Model Exchange partition run from Python (cosim.model_exchange): fmpy's CVode with the
right-hand side in Python, and scipy's BDF, LSODA and Radau."""
from ctypes import c_double, c_int, c_void_p

import numpy as np

from . import me_kernel
from .errors import Failure, Status
from .me_kernel import PARTITION


def make_solver(partition, t):
    """The compiled CVODE (cosim.me_kernel) when the partition allows it, else CVode or a scipy solver in Python."""
    name = partition.settings["solver"]
    if name == "cvode":
        rtol = partition.settings["rtol"]
        # fmpy's CVodeSolver sets abstol = (atol / rtol) * rtol (its dummy state's: rtol): the same numbers in C
        abstol = partition.absolute_tolerances(t) / rtol * rtol if partition.nx else np.array([rtol])
        solver = me_kernel.compiled(partition, t, abstol)
        return solver if solver is not None else CVode(partition, t)
    return ScipySolver(partition, t, name)


class CVode:
    """fmpy's CVodeSolver (SUNDIALS CVODE, BDF with a dense Jacobian) over the partition's ODE."""

    def __init__(self, partition, t):
        from fmpy.sundials import CVodeSolver
        from fmpy.sundials.libraries import sundials_cvode
        CVodeSetStopTime = sundials_cvode.CVodeSetStopTime   # not bound by fmpy 0.3
        CVodeSetStopTime.argtypes, CVodeSetStopTime.restype = [c_void_p, c_double], c_int
        self.p = partition
        self.t = t
        self.set_stop = CVodeSetStopTime
        settings = partition.settings
        self.failure = None
        rtol = settings["rtol"]

        def get_x(px, n):
            np.ctypeslib.as_array(px, (n,))[:] = partition.states(self.t) if partition.nx else 1.0

        def set_x(px, n):
            self.x = np.ctypeslib.as_array(px, (n,))[:partition.nx].copy()

        def get_dx(px, n):
            out = np.ctypeslib.as_array(px, (n,))
            try:
                out[:partition.nx] = partition.derivatives(self.t, self.x)
            except Failure as f:
                self.failure = self.failure or f
                out[:] = np.nan

        def get_z(pz, n):
            out = np.ctypeslib.as_array(pz, (n,))
            try:
                out[:] = partition.indicators(self.t, self.x)
            except Failure as f:
                self.failure = self.failure or f
                out[:] = np.nan

        def nominals(pa, n):   # fmpy sets abstol = nominal * rtol: this makes it the partition's atol per state
            np.ctypeslib.as_array(pa, (n,))[:partition.nx] = partition.absolute_tolerances(self.t) / rtol

        def set_time(time):
            self.t = time

        class NoInput:
            @staticmethod
            def apply(time):
                pass

        self.x = partition.states(t).copy()
        self.solver = CVodeSolver(nx=partition.nx, nz=partition.nz, get_x=get_x, set_x=set_x, get_dx=get_dx,
                                  get_z=get_z, get_nominals=nominals, set_time=set_time, input=NoInput(),
                                  startTime=t, maxStep=settings.get("max_step") or float("inf"),
                                  relativeTolerance=rtol, maxNumSteps=1_000_000)

    def advance(self, t, t_out, t_stop):
        """Integrate from t to t_out, never past t_stop; (root found, stop time reached, time reached, states
        there)."""
        self.set_stop(self.solver.cvode_mem, t_stop)
        try:
            returned, roots, t_reached = self.solver.step(t, t_out)
        except RuntimeError as e:
            if self.failure:
                raise self.failure from None
            raise Failure(None, PARTITION, Status.ERROR, t, message=f"CVode failed: {e}") from None
        if self.failure:
            raise self.failure
        root = bool(np.any(roots))   # fmpy's flag > 0 is a root (CV_ROOT_RETURN) or the stop time (CV_TSTOP_RETURN)
        return root, returned and not root, t_reached, self.x[:self.p.nx].copy()

    def reset(self, t, x):
        self.t = t
        self.x = np.array(x, dtype=float)
        self.solver.reset(t)


class ScipySolver:
    """scipy.integrate.solve_ivp over one segment up to the next stop, with dense output between.

    State events are left to CVode: solve_ivp re-detects an indicator that is zero at a restart, so plan.py
    refuses event indicators with these solvers.
    """

    METHODS = {"bdf": "BDF", "lsoda": "LSODA", "radau": "Radau"}

    def __init__(self, partition, t, name):
        self.p, self.method = partition, self.METHODS[name]
        self.x = partition.states(t).copy()
        self.atol = partition.absolute_tolerances(t)
        self.segment = None

    def advance(self, t, t_out, t_stop):
        """Integrate from t to t_out, never past t_stop; (False, False, time reached, states there)."""
        from scipy.integrate import solve_ivp
        p, s = self.p, self.p.settings
        if self.segment is None or t_out > self.segment.t[-1]:
            self.segment = solve_ivp(lambda time, x: p.derivatives(time, x).copy(), (t, t_stop), self.x,
                                     method=self.method, rtol=s["rtol"], atol=self.atol, dense_output=True,
                                     max_step=s.get("max_step") or np.inf)
            if self.segment.status < 0:
                raise Failure(None, PARTITION, Status.ERROR, t,
                              message=f"solve_ivp({self.method}) failed: {self.segment.message}")
        if t_out >= self.segment.t[-1]:
            self.x = self.segment.y[:, -1].copy()
            t_out = float(self.segment.t[-1])
            self.segment = None
        else:
            self.x = self.segment.sol(t_out)
        return False, False, t_out, self.x

    def reset(self, t, x):
        self.x = np.array(x, dtype=float)
        self.segment = None
