"""SteeringColumn FMU: exact matrix-exponential stepping of ``models.column``."""
import numpy as np

from fmus.declarations import DECLARATIONS
from fmus.runtime import BlockSlave
from models.column import ColumnParams, ColumnStepper
from models.params import describe


class SteeringColumn(BlockSlave):
    DESCRIPTION = DECLARATIONS["SteeringColumn"].description
    VARIABLES = DECLARATIONS["SteeringColumn"].variables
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
