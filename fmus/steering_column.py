"""SteeringColumn FMU: exact matrix-exponential stepping of ``models.column``."""
import numpy as np

from fmus.contracts_io import contract_vars
from fmus.runtime import BlockSlave, Var, params_vars
from models.column import ColumnParams, ColumnStepper
from models.params import describe

INITIAL = [
    Var("theta_sw_0", "parameter", "rad", "Initial steering-wheel angle", 0.0),
    Var("theta_s_0", "parameter", "rad", "Initial column angle", 0.0),
    Var("omega_sw_0", "parameter", "rad/s", "Initial steering-wheel speed", 0.0),
    Var("omega_s_0", "parameter", "rad/s", "Initial column speed", 0.0),
]


class SteeringColumn(BlockSlave):
    DESCRIPTION = "EPS steering column, paper eqs. (1)-(2); exact step for inputs held over the step"
    VARIABLES = (contract_vars("SteeringColumn")
                 + params_vars(describe(ColumnParams)) + INITIAL)
    INTERNAL = ("s",)

    def setup(self, keep_state=False):
        p = ColumnParams(**{name: getattr(self, name) for name in describe(ColumnParams)})
        self.stepper = ColumnStepper(p)
        if not keep_state:
            self.s = np.array([self.theta_sw_0, self.theta_s_0, self.omega_sw_0, self.omega_s_0], dtype=float)

    def advance(self, t, h):
        self.s = self.stepper.step(self.s, self.tau_driver, self.tau_load, self.tau_motor, h)

    def compute_outputs(self):
        return self.stepper.outputs(self.s, self.tau_driver)
