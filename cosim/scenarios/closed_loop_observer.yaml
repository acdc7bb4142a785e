name: closed_loop_observer
description: >
  Paper Fig. 4c-d, output feedback. Column + ECU in mode observer_known_inputs: the observer uses
  y = omega_s and the known driver torque (no tire, so tau_a = 0), and u = -K x_hat. The paper's
  driver profile is released at 16 s.
components:
  column: {block: SteeringColumn}
  ecu:
    block: EpsEcu
    parameters: {mode: observer_known_inputs}
    design: {args: {q1: 3.0, q2: 12.0, r: 1.0, observer_poles: [-300.0, -330.0, -360.0]}}
connections:
  - {from: column.omega_s, to: ecu.omega_s_meas}
  - {from: column.tau_torsion, to: ecu.tau_torsion_meas}
  - {from: ecu.tau_motor, to: column.tau_motor}
inputs:
  - {to: column.tau_driver, type: driver_profile, amplitude: 1.0, t_release: 16.0}
  - {to: ecu.tau_driver_known, type: driver_profile, amplitude: 1.0, t_release: 16.0}
run:
  stop: 20.0
  step: 0.001
  algorithm: gauss_seidel
  output_interval: 0.001
  abort_above: 1000000.0        # a diverging run stops as failed
  outputs: [column.tau_driver, column.omega_sw, column.omega_s, column.torsion, ecu.omega_sw_hat,
            ecu.omega_s_hat, ecu.torsion_hat, ecu.tau_motor]
metrics:
  - {name: omega_sw_max_after_17s, type: max_abs, of: column.omega_sw, window: [17.0, 20.0]}
  - {name: omega_sw_estimation_rms_error, type: rms_error, of: ecu.omega_sw_hat, ref: column.omega_sw}
