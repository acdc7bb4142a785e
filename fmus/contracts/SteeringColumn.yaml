# Port contract of the steering column block (spec section 1). Names and units are public.
# depends_on: the inputs an output may depend on directly (direct feedthrough); source: the block port
# that drives an input in the EPS system (used to name the loop a forbidden feedthrough would close).
# Reference cases for `python -m cosim certify`: cases/<block>/, written by `python -m fmus.make_cases`.
block: SteeringColumn
description: Two-inertia EPS steering column with a torsion bar (Jv, JT, k), paper eqs. (1)-(2).
step: 0.001    # communication step the reference cases (cases/<block>/) certify, s
input_derivative_order: 3   # an FMU of this block that interpolates inputs takes their derivatives up to order 3
inputs:
  - {name: tau_driver, unit: N.m, required: true, description: "Driver torque tau_v at the steering wheel"}
  - {name: tau_load, unit: N.m, required: false, source: LuGreTire.tau_load, description: "Tire/road torque tau_a about the steering axis at the road wheels; enters the column as tau_a/N1"}
  - {name: tau_motor, unit: N.m, required: false, source: EpsEcu.tau_motor, description: "Assist motor torque u on the motor side of the N2 gear"}
outputs:
  - {name: theta_sw, unit: rad, depends_on: [], description: "Steering-wheel angle theta_v"}
  - {name: omega_sw, unit: rad/s, depends_on: [], description: "Steering-wheel speed d(theta_v)/dt"}
  - {name: alpha_sw, unit: rad/s2, depends_on: [tau_driver], description: "Steering-wheel acceleration d2(theta_v)/dt2, with the direct term tau_v/Jv"}
  - {name: theta_s, unit: rad, depends_on: [], description: "Column (motor-shaft) angle theta_s"}
  - {name: omega_s, unit: rad/s, depends_on: [], description: "Column (motor-shaft) speed d(theta_s)/dt"}
  - {name: torsion, unit: rad, depends_on: [], description: "Torsion-bar twist theta_v - theta_s"}
  - {name: tau_torsion, unit: N.m, depends_on: [], description: "Torsion-bar torque k (theta_v - theta_s), the torque sensor"}
  - {name: delta, unit: rad, depends_on: [], description: "Road-wheel angle theta_s/N1"}
  - {name: delta_dot, unit: rad/s, depends_on: [], description: "Road-wheel speed d(theta_s)/dt / N1"}
