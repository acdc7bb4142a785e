"""LuGreTire FMU: exact exponential stepping of ``models.tire`` with the inputs held."""
import numpy as np

from fmus.declarations import DECLARATIONS
from fmus.runtime import BlockSlave
from models.params import describe
from models.tire import TireModel, TireParams


class LuGreTire(BlockSlave):
    DESCRIPTION = DECLARATIONS["LuGreTire"].description
    VARIABLES = DECLARATIONS["LuGreTire"].variables
    INTERNAL = ("z",)

    def setup(self, keep_state=False):
        values = {name: getattr(self, name) for name in describe(TireParams)}
        self.model = TireModel(TireParams(kappa_nu_mode=self.enum_value("kappa_nu_mode"), **values))
        if not keep_state:
            self.z = np.zeros(TireModel.N_STATES)

    def advance(self, t, h):
        self.z = self.model.step(self.z, self.delta, self.delta_dot, self.v, h)

    def compute_outputs(self):
        return self.model.outputs(self.z, self.delta, self.delta_dot, self.v)
