name: tire_speed
description: >
  One LuGre tire of the Fig. 6 study, for `cosim sweep` over the speed (inputs[2].value, km/h): the road
  wheel turns at 0.03 rad/s for 5 s (0.15 rad), then holds [assumption: the paper's steering input is not
  given]. Same input as tire_speed_sweep.yaml, which holds the seven speeds in one run.
components:
  tire: {block: LuGreTire}
inputs:
  - {to: tire.delta, type: ramp, height: 0.15, duration: 5.0}
  - {to: tire.delta_dot, type: table, file: tire_steer_rate.csv, interpolation: hold}
  - {to: tire.v, type: constant, value: 10, unit: km/h}
run:
  stop: 30.0
  step: 0.001
  algorithm: jacobi
  output_interval: 0.01
  abort_above: 1000000.0        # a diverging run stops as failed
  outputs: [tire.M_st, tire.M_sa, tire.tau_load]
metrics:
  - {name: M_st, type: final, of: tire.M_st}
  - {name: M_sa, type: final, of: tire.M_sa}
