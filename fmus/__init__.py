"""FMI adapters of the EPS blocks: thin pythonfmu slaves over ``models/`` plus the shared glue.

``BLOCKS`` maps each block name to the module and class of its slave.
"""
BLOCKS = {
    "SteeringColumn": ("fmus.steering_column", "SteeringColumn"),
    "LuGreTire": ("fmus.lugre_tire", "LuGreTire"),
    "EpsEcu": ("fmus.eps_ecu", "EpsEcu"),
}
