# Port contract of the steering column block (spec section 1). Names and units are public.
block: SteeringColumn
description: Two-inertia EPS steering column with a torsion bar (Jv, JT, k), paper eqs. (1)-(2).
inputs:
  - {name: tau_driver, unit: N.m, required: true, description: "Driver torque tau_v at the steering wheel"}
  - {name: tau_load, unit: N.m, required: false, description: "Tire/road torque tau_a about the steering axis at the road wheels; enters the column as tau_a/N1"}
  - {name: tau_motor, unit: N.m, required: false, description: "Assist motor torque u on the motor side of the N2 gear"}
outputs:
  - {name: theta_sw, unit: rad, description: "Steering-wheel angle theta_v"}
  - {name: omega_sw, unit: rad/s, description: "Steering-wheel speed d(theta_v)/dt"}
  - {name: alpha_sw, unit: rad/s2, description: "Steering-wheel acceleration d2(theta_v)/dt2, with the direct term tau_v/Jv"}
  - {name: theta_s, unit: rad, description: "Column (motor-shaft) angle theta_s"}
  - {name: omega_s, unit: rad/s, description: "Column (motor-shaft) speed d(theta_s)/dt"}
  - {name: torsion, unit: rad, description: "Torsion-bar twist theta_v - theta_s"}
  - {name: tau_torsion, unit: N.m, description: "Torsion-bar torque k (theta_v - theta_s), the torque sensor"}
  - {name: delta, unit: rad, description: "Road-wheel angle theta_s/N1"}
  - {name: delta_dot, unit: rad/s, description: "Road-wheel speed d(theta_s)/dt / N1"}
