"""The driver's arm at the steering wheel: a rigid inertia J_arm moving with the wheel.

The torque the hand puts on the wheel is the commanded muscle torque less what accelerating the arm takes:
tau_driver = tau_cmd - J_arm alpha_sw. Coupled to the column, whose wheel acceleration alpha_sw depends directly
on tau_driver, this closes an algebraic loop; solved, it is the column with Jv + J_arm driven by tau_cmd.
"""


def arm_torque(tau_cmd, j_arm, alpha_sw):
    """The torque on the wheel [N.m] for muscle torque tau_cmd [N.m], arm inertia j_arm [kg.m2] and the wheel's
    angular acceleration alpha_sw [rad/s2]."""
    return tau_cmd - j_arm * alpha_sw
