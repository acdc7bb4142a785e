name: frequency_response
description: >
  Paper Fig. 3. Two steering columns driven by the same 60 s linear chirp of driver torque (0.05 to
  100 Hz): one without assist, one with the LQR (ECU in mode state_feedback). |alpha_sw / tau_driver|
  is measured through the co-simulation as the ratio of the records' spectra and set against the
  analytic curves of models.control.frequency_response.
components:
  column_open: {block: SteeringColumn}
  column_lqr: {block: SteeringColumn}
  ecu:
    block: EpsEcu
    parameters: {mode: state_feedback}
    design: {args: {q1: 3.0, q2: 12.0, r: 1.0}}   # args of EpsEcu's design hook
connections:
  - {from: column_lqr.omega_sw, to: ecu.omega_sw_meas}
  - {from: column_lqr.omega_s, to: ecu.omega_s_meas}
  - {from: column_lqr.torsion, to: ecu.torsion_meas}
  - {from: column_lqr.tau_torsion, to: ecu.tau_torsion_meas}
  - {from: ecu.tau_motor, to: column_lqr.tau_motor}
inputs:
  - {to: column_open.tau_driver, type: chirp, amplitude: 0.1, f0: 0.05, f1: 100.0, duration: 60.0}
  - {to: column_lqr.tau_driver, type: chirp, amplitude: 0.1, f0: 0.05, f1: 100.0, duration: 60.0}
run:
  stop: 60.0
  step: 0.001
  algorithm: gauss_seidel
  output_interval: 0.001
  abort_above: 1000000.0        # a diverging run stops as failed
  outputs: [column_open.tau_driver, column_open.alpha_sw, column_open.omega_sw,
            column_lqr.tau_driver, column_lqr.alpha_sw, column_lqr.omega_sw]
