name: closed_loop_lqr_step_control
description: >
  closed_loop_lqr under step control: macro steps of 0.25 ms to 10 ms sized by the input mismatch, recorded
  every 10 ms. At this tolerance omega_sw is as close to models.reference as the fixed 1 ms run (0.170 % vs
  0.173 % RMS) with 13332 macro steps instead of 20000. Paper Fig. 4c, state feedback. Column + ECU in mode state_feedback (u = -K x from measured
  omega_sw, omega_s and torsion; K from q1 = 3, q2 = 12, r = 1), no tire, release at 16 s.
components:
  column: {block: SteeringColumn}
  ecu:
    block: EpsEcu
    parameters: {mode: state_feedback}
    design: {args: {q1: 3.0, q2: 12.0, r: 1.0}}   # args of EpsEcu's design hook
connections:
  - {from: column.omega_sw, to: ecu.omega_sw_meas}
  - {from: column.omega_s, to: ecu.omega_s_meas}
  - {from: column.torsion, to: ecu.torsion_meas}
  - {from: column.tau_torsion, to: ecu.tau_torsion_meas}
  - {from: ecu.tau_motor, to: column.tau_motor}
inputs:
  - {to: column.tau_driver, type: driver_profile, amplitude: 1.0, t_release: 16.0}
run:
  stop: 20.0
  step: 0.00025                 # the grid: every macro step is a whole number of these
  algorithm: gauss_seidel
  output_interval: 0.01
  step_control: {tolerance: 8.0e-7, min_step: 0.00025, max_step: 0.01}
  abort_above: 1000000.0        # a diverging run stops as failed
  outputs: [column.tau_driver, column.omega_sw, column.alpha_sw, column.theta_sw, column.tau_torsion,
            ecu.tau_motor]
metrics:
  - {name: omega_sw_max_after_release, type: max_abs, of: column.omega_sw, window: [16.0, 20.0]}
  - {name: omega_sw_max_after_17s, type: max_abs, of: column.omega_sw, window: [17.0, 20.0]}
  - {name: theta_sw_release_overshoot, type: overshoot, of: column.theta_sw, window: [16.0, 20.0]}
