# Port contract of the EPS controller/observer block (spec sections 2-3).
# depends_on: the inputs an output may depend on directly (direct feedthrough); source: the block port
# that drives an input in the EPS system (used to name the loop a forbidden feedthrough would close).
# Reference cases for `python -m cosim certify`: cases/<block>/, written by `python -m fmus.make_cases`.
block: EpsEcu
description: LQR oscillation damping driven by measured states, a known-input observer or the extended torque observer.
step: 0.001    # communication step the reference cases (cases/<block>/) certify, s
input_derivative_order: 3   # an FMU of this block that interpolates inputs takes their derivatives up to order 3
inputs:
  - {name: omega_s_meas, unit: rad/s, required: true, source: SteeringColumn.omega_s, description: "Measured motor-shaft speed d(theta_s)/dt"}
  - {name: tau_torsion_meas, unit: N.m, required: true, source: SteeringColumn.tau_torsion, description: "Measured torsion-bar torque k (theta_v - theta_s)"}
  - {name: omega_sw_meas, unit: rad/s, required: false, source: SteeringColumn.omega_sw, description: "Measured steering-wheel speed (mode state_feedback)"}
  - {name: torsion_meas, unit: rad, required: false, source: SteeringColumn.torsion, description: "Measured torsion theta_v - theta_s (mode state_feedback)"}
  - {name: tau_driver_known, unit: N.m, required: false, description: "Driver torque, known (mode observer_known_inputs)"}
  - {name: tau_load_known, unit: N.m, required: false, source: LuGreTire.tau_load, description: "Load torque, known (mode observer_known_inputs)"}
outputs:
  - {name: tau_motor, unit: N.m, depends_on: [], description: "Assist motor torque command u = -K x_hat"}
  - {name: omega_sw_hat, unit: rad/s, depends_on: [], description: "Estimated steering-wheel speed"}
  - {name: omega_s_hat, unit: rad/s, depends_on: [], description: "Estimated motor-shaft speed"}
  - {name: torsion_hat, unit: rad, depends_on: [], description: "Estimated torsion theta_v - theta_s"}
  - {name: tau_driver_hat, unit: N.m, depends_on: [tau_driver_known], description: "Estimated driver torque"}
  - {name: tau_load_hat, unit: N.m, depends_on: [tau_load_known], description: "Estimated load torque"}
parameters:
  - {name: mode, description: "Control mode (an enumeration); the reference cases run each mode by its item name"}
