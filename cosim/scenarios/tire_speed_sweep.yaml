name: tire_speed_sweep
description: >
  Paper Fig. 6. Seven LuGre tire instances, one per vehicle speed (0.5 to 30 km/h), steered alike:
  the road wheel turns at 0.03 rad/s for 5 s (0.15 rad), then holds [assumption: the paper's steering input
  is not given]. M_st saturates at L Fn mu_sz exp(-|v|/v_k); M_sa grows with speed.
components:
  tire_0p5: {block: LuGreTire}
  tire_5: {block: LuGreTire}
  tire_10: {block: LuGreTire}
  tire_15: {block: LuGreTire}
  tire_20: {block: LuGreTire}
  tire_25: {block: LuGreTire}
  tire_30: {block: LuGreTire}
inputs:
  - {to: tire_0p5.delta, type: ramp, height: 0.15, duration: 5.0}
  - {to: tire_0p5.delta_dot, type: table, file: tire_steer_rate.csv, interpolation: hold}
  - {to: tire_0p5.v, type: constant, value: 0.5, unit: km/h}
  - {to: tire_5.delta, type: ramp, height: 0.15, duration: 5.0}
  - {to: tire_5.delta_dot, type: table, file: tire_steer_rate.csv, interpolation: hold}
  - {to: tire_5.v, type: constant, value: 5, unit: km/h}
  - {to: tire_10.delta, type: ramp, height: 0.15, duration: 5.0}
  - {to: tire_10.delta_dot, type: table, file: tire_steer_rate.csv, interpolation: hold}
  - {to: tire_10.v, type: constant, value: 10, unit: km/h}
  - {to: tire_15.delta, type: ramp, height: 0.15, duration: 5.0}
  - {to: tire_15.delta_dot, type: table, file: tire_steer_rate.csv, interpolation: hold}
  - {to: tire_15.v, type: constant, value: 15, unit: km/h}
  - {to: tire_20.delta, type: ramp, height: 0.15, duration: 5.0}
  - {to: tire_20.delta_dot, type: table, file: tire_steer_rate.csv, interpolation: hold}
  - {to: tire_20.v, type: constant, value: 20, unit: km/h}
  - {to: tire_25.delta, type: ramp, height: 0.15, duration: 5.0}
  - {to: tire_25.delta_dot, type: table, file: tire_steer_rate.csv, interpolation: hold}
  - {to: tire_25.v, type: constant, value: 25, unit: km/h}
  - {to: tire_30.delta, type: ramp, height: 0.15, duration: 5.0}
  - {to: tire_30.delta_dot, type: table, file: tire_steer_rate.csv, interpolation: hold}
  - {to: tire_30.v, type: constant, value: 30, unit: km/h}
run:
  stop: 30.0
  step: 0.001
  algorithm: jacobi
  output_interval: 0.01
  abort_above: 1000000.0        # a diverging run stops as failed
  outputs:
    - tire_0p5.M_st
    - tire_0p5.M_sa
    - tire_0p5.tau_load
    - tire_5.M_st
    - tire_5.M_sa
    - tire_5.tau_load
    - tire_10.M_st
    - tire_10.M_sa
    - tire_10.tau_load
    - tire_15.M_st
    - tire_15.M_sa
    - tire_15.tau_load
    - tire_20.M_st
    - tire_20.M_sa
    - tire_20.tau_load
    - tire_25.M_st
    - tire_25.M_sa
    - tire_25.tau_load
    - tire_30.M_st
    - tire_30.M_sa
    - tire_30.tau_load
metrics:
  - {name: M_st_0p5, type: final, of: tire_0p5.M_st}
  - {name: M_sa_0p5, type: final, of: tire_0p5.M_sa}
  - {name: M_st_5, type: final, of: tire_5.M_st}
  - {name: M_sa_5, type: final, of: tire_5.M_sa}
  - {name: M_st_10, type: final, of: tire_10.M_st}
  - {name: M_sa_10, type: final, of: tire_10.M_sa}
  - {name: M_st_15, type: final, of: tire_15.M_st}
  - {name: M_sa_15, type: final, of: tire_15.M_sa}
  - {name: M_st_20, type: final, of: tire_20.M_st}
  - {name: M_sa_20, type: final, of: tire_20.M_sa}
  - {name: M_st_25, type: final, of: tire_25.M_st}
  - {name: M_sa_25, type: final, of: tire_25.M_sa}
  - {name: M_st_30, type: final, of: tire_30.M_st}
  - {name: M_sa_30, type: final, of: tire_30.M_sa}
