name: dc_gain
description: >
  Steady wheel speed per driver torque (the DC gain of omega_sw/tau_driver), beyond the paper's figures.
  Three steering columns take the same 0.1 N.m step of driver torque: one without assist, one with the
  paper's LQR (ECU in mode state_feedback) and one with the assist-preserving design (ECU in mode
  assist_preserving: the LQR on the extended observer's estimate plus the feedforward -k_ff tau_v_hat).
  No tire, so the wheel settles at a constant speed; its final value over the torque is the DC gain.
components:
  column_open: {block: SteeringColumn}
  column_lqr: {block: SteeringColumn}
  column_assist: {block: SteeringColumn}
  ecu_lqr:
    block: EpsEcu
    parameters: {mode: state_feedback}
    design: {args: {q1: 3.0, q2: 12.0, r: 1.0}}
  ecu_assist:
    block: EpsEcu
    parameters: {mode: assist_preserving}
    design: {args: {q1: 3.0, q2: 12.0, r: 1.0}}
connections:
  - {from: column_lqr.omega_sw, to: ecu_lqr.omega_sw_meas}
  - {from: column_lqr.omega_s, to: ecu_lqr.omega_s_meas}
  - {from: column_lqr.torsion, to: ecu_lqr.torsion_meas}
  - {from: column_lqr.tau_torsion, to: ecu_lqr.tau_torsion_meas}
  - {from: ecu_lqr.tau_motor, to: column_lqr.tau_motor}
  - {from: column_assist.omega_s, to: ecu_assist.omega_s_meas}
  - {from: column_assist.tau_torsion, to: ecu_assist.tau_torsion_meas}
  - {from: ecu_assist.tau_motor, to: column_assist.tau_motor}
inputs:
  - {to: column_open.tau_driver, type: step, height: 0.1}
  - {to: column_lqr.tau_driver, type: step, height: 0.1}
  - {to: column_assist.tau_driver, type: step, height: 0.1}
run:
  stop: 8.0
  step: 0.001
  algorithm: gauss_seidel
  output_interval: 0.001
  abort_above: 1000000.0        # a diverging run stops as failed
  outputs: [column_open.tau_driver, column_open.omega_sw, column_lqr.omega_sw, column_assist.omega_sw,
            ecu_assist.tau_driver_hat, ecu_assist.tau_motor]
metrics:
  - {name: omega_sw_open, type: final, of: column_open.omega_sw}
  - {name: omega_sw_lqr, type: final, of: column_lqr.omega_sw}
  - {name: omega_sw_assist, type: final, of: column_assist.omega_sw}
