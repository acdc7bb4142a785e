"""DriverArm FMU: the driver's arm (models.driver), no state; its output follows its inputs directly."""
from fmus.variables import Var
from fmus.runtime import BlockSlave
from models.driver import arm_torque

DRIVER_ARM_VARIABLES = [
    Var("tau_cmd", "input", "N.m", "Muscle torque the driver commands"),
    Var("alpha_sw", "input", "rad/s2", "Steering-wheel angular acceleration"),
    Var("J_arm", "parameter", "kg.m2", "Arm inertia moving with the wheel", 0.05, min=0.0),
    Var("tau_driver", "output", "N.m", "Torque on the steering wheel, tau_cmd - J_arm alpha_sw",
        depends_on=("tau_cmd", "alpha_sw")),
]


class DriverArm(BlockSlave):
    DESCRIPTION = "Driver arm at the steering wheel: tau_driver = tau_cmd - J_arm alpha_sw (direct feedthrough)"
    VARIABLES = DRIVER_ARM_VARIABLES
    INTERNAL = ()

    def setup(self, keep_state=False):
        pass  # no models to build; J_arm >= 0 is its declared min, which every set checks

    def advance(self, t, h):
        pass

    def compute_outputs(self):
        return {"tau_driver": arm_torque(self.tau_cmd, self.J_arm, self.alpha_sw)}
