name: open_loop_release
description: >
  Paper Fig. 4b. Steering column alone (no tire, as in the paper's section II), no assist, driven by
  the spec's zero-mean driver profile and released at 16 s: the wheel rings at about 11 Hz.
components:
  column: {block: SteeringColumn}
inputs:
  - {to: column.tau_driver, type: driver_profile, amplitude: 1.0, t_release: 16.0}
run:
  stop: 20.0
  step: 0.001
  algorithm: gauss_seidel
  output_interval: 0.001
  abort_above: 1000000.0        # a diverging run stops as failed
  outputs: [column.tau_driver, column.omega_sw, column.alpha_sw, column.theta_sw, column.tau_torsion]
metrics:
  - {name: omega_sw_max_after_release, type: max_abs, of: column.omega_sw, window: [16.0, 20.0]}
  - {name: omega_sw_max_after_17s, type: max_abs, of: column.omega_sw, window: [17.0, 20.0]}
