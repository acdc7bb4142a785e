"""FMI adapters of the EPS blocks: thin pythonfmu slaves over ``models/`` plus the shared glue.

``BLOCKS`` maps each block name to the module and class of its slave. ``AUXILIARY`` does the same for FMUs
that are not blocks (no contract, Python backend only): the driver arm of the iterated-coupling scenario.
"""
BLOCKS = {
    "SteeringColumn": ("fmus.steering_column", "SteeringColumn"),
    "LuGreTire": ("fmus.lugre_tire", "LuGreTire"),
    "EpsEcu": ("fmus.eps_ecu", "EpsEcu"),
}
AUXILIARY = {
    "DriverArm": ("fmus.driver_arm", "DriverArm"),
}
