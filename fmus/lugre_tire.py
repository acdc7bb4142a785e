"""LuGreTire FMU: exact exponential stepping of ``models.tire`` with the inputs held."""
import numpy as np

from fmus.contracts_io import contract_vars
from fmus.runtime import BlockSlave, Var, params_vars
from models.params import describe
from models.tire import KAPPA_NU_MODES, TireModel, TireParams

REAL_PARAMS = {k: v for k, v in describe(TireParams).items()}


class LuGreTire(BlockSlave):
    DESCRIPTION = ("Modified LuGre tire/road torque about the steering axis (self-aligning + sticking), "
                   "paper eqs. (9)-(23); exact exponential step for inputs held over the step")
    VARIABLES = (contract_vars("LuGreTire")
                 + params_vars(REAL_PARAMS)
                 + [Var("kappa_nu_mode", "parameter", "1",
                        "kappa/nu of the lumped model: consistent (steady state of the distributed model) "
                        "or paper (printed constants; unstable near straight-ahead without the guard)",
                        "consistent", enum=KAPPA_NU_MODES)])
    INTERNAL = ("z",)

    def setup(self, keep_state=False):
        values = {name: getattr(self, name) for name in REAL_PARAMS}
        self.model = TireModel(TireParams(kappa_nu_mode=self.enum_value("kappa_nu_mode"), **values))
        if not keep_state:
            self.z = np.zeros(TireModel.N_STATES)

    def advance(self, t, h):
        self.z = self.model.step(self.z, self.delta, self.delta_dot, self.v, h)

    def compute_outputs(self):
        return self.model.outputs(self.z, self.delta, self.delta_dot, self.v)
