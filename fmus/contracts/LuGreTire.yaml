# Port contract of the modified-LuGre tire/road torque block (spec section 4).
block: LuGreTire
description: Lumped LuGre self-aligning torque plus speed-weighted sticking torque, paper eqs. (9)-(23).
inputs:
  - {name: delta, unit: rad, required: true, description: "Road-wheel steering angle"}
  - {name: delta_dot, unit: rad/s, required: true, description: "Road-wheel steering speed (phi_dot)"}
  - {name: v, unit: m/s, required: true, min: 0.0, description: "Vehicle speed"}
outputs:
  - {name: tau_load, unit: N.m, description: "Total tire/road torque tau_a = M_sa + M_st about the steering axis"}
  - {name: M_sa, unit: N.m, description: "Self-aligning torque, eq. (18)"}
  - {name: M_st, unit: N.m, description: "Sticking torque weighted by exp(-|v|/v_k), eq. (23)"}
  - {name: beta, unit: rad, description: "Slip angle from the assumed law beta = -k_beta (|v|/v_ref) delta"}
