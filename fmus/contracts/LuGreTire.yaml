# Port contract of the modified-LuGre tire/road torque block (spec section 4).
# depends_on: the inputs an output may depend on directly (direct feedthrough); source: the block port
# that drives an input in the EPS system (used to name the loop a forbidden feedthrough would close).
# Reference cases for `python -m cosim certify`: cases/<block>/, written by `python -m fmus.make_cases`.
block: LuGreTire
description: Lumped LuGre self-aligning torque plus speed-weighted sticking torque, paper eqs. (9)-(23).
step: 0.001    # communication step the reference cases (cases/<block>/) certify, s
input_derivative_order: 3   # an FMU of this block that interpolates inputs takes their derivatives up to order 3
inputs:
  - {name: delta, unit: rad, required: true, source: SteeringColumn.delta, description: "Road-wheel steering angle"}
  - {name: delta_dot, unit: rad/s, required: true, source: SteeringColumn.delta_dot, description: "Road-wheel steering speed (phi_dot)"}
  - {name: v, unit: m/s, required: true, min: 0.0, description: "Vehicle speed"}
outputs:
  - {name: tau_load, unit: N.m, depends_on: [delta, delta_dot, v], description: "Total tire/road torque tau_a = M_sa + M_st about the steering axis"}
  - {name: M_sa, unit: N.m, depends_on: [delta, v], description: "Self-aligning torque, eq. (18)"}
  - {name: M_st, unit: N.m, depends_on: [delta_dot, v], description: "Sticking torque weighted by exp(-|v|/v_k), eq. (23)"}
  - {name: beta, unit: rad, depends_on: [delta, v], description: "Slip angle from the assumed law beta = -k_beta (|v|/v_ref) delta"}
