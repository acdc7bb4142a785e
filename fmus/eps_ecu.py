"""EpsEcu FMU: the pythonfmu adapter of ``models.ecu.EcuStepper`` (see there for the algorithm).

The outputs depend on the internal state only, except the known torques that mode
observer_known_inputs passes through as its torque estimates (declared as direct feedthrough).
"""
import numpy as np

from fmus.declarations import DECLARATIONS
from fmus.runtime import BlockSlave
from fmus.variables import attribute_name
from models import ecu
from models.column import ColumnParams
from models.params import describe


class EpsEcu(BlockSlave):
    DESCRIPTION = DECLARATIONS["EpsEcu"].description
    VARIABLES = DECLARATIONS["EpsEcu"].variables
    INTERNAL = ("z",)

    def setup(self, keep_state=False):
        p = ColumnParams(**{name: getattr(self, name) for name in describe(ColumnParams)})
        design = ecu.design_from_gains({name: getattr(self, attribute_name(name)) for name in ecu.gain_names()})
        self.stepper = ecu.EcuStepper(p, design, (self.noise_omega_s, self.noise_tau_torsion), self.noise_seed,
                                      ecu.SAMPLING[int(self.sampling) - 1])
        if not keep_state:
            self.z = self.stepper.initial(self._mode(), self._sensors(), self._measured(), self._known())

    def _sensors(self):
        return np.array([self.omega_s_meas, self.tau_torsion_meas])

    def _measured(self):
        return np.array([self.omega_sw_meas, self.omega_s_meas, self.torsion_meas])

    def _known(self):
        return self.tau_driver_known, self.tau_load_known

    def _mode(self):
        return ecu.MODES[int(self.mode) - 1]

    def advance(self, t, h):
        self.z = self.stepper.step(self._mode(), self.z, self._sensors(), self._measured(), self._known(), h)

    def compute_outputs(self):
        return self.stepper.outputs(self._mode(), self.z, self._known())
