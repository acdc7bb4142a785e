name: torque_estimation_ecu_2ms
description: >
  Multi-rate: torque_estimation with the ECU task at 2 ms while the column and the tire step at 1 ms. Under
  Gauss-Seidel the ECU steps late, in the second tick of its interval, after the column has reached its end: it
  samples the column at 2 ms (sampling end_of_step, chosen by the master) and its command is held over two
  column steps. Release at 16 s.
components:
  column: {block: SteeringColumn}
  tire: {block: LuGreTire}
  ecu:
    block: EpsEcu
    step: 0.002                 # its own communication step: a whole multiple of run.step
    parameters: {mode: extended_observer}
    design: {args: {q1: 3.0, q2: 12.0, r: 1.0, extended_poles: [-200.0, -220.0, -240.0, -260.0, -280.0]}}
connections:
  - {from: column.delta, to: tire.delta}
  - {from: column.delta_dot, to: tire.delta_dot}
  - {from: tire.tau_load, to: column.tau_load}
  - {from: column.omega_s, to: ecu.omega_s_meas}
  - {from: column.tau_torsion, to: ecu.tau_torsion_meas}
  - {from: ecu.tau_motor, to: column.tau_motor}
inputs:
  - {to: column.tau_driver, type: driver_profile, amplitude: 1.0, t_release: 16.0}
  - {to: tire.v, type: constant, value: 2.7777777777777777}
run:
  stop: 20.0
  step: 0.001                   # the column's and the tire's step, and the tick
  algorithm: gauss_seidel
  output_interval: 0.001        # the ECU's outputs are held between its steps
  abort_above: 1000000.0        # a diverging run stops as failed
  outputs: [column.tau_driver, column.omega_sw, column.tau_torsion, tire.tau_load, tire.M_sa, tire.M_st,
            ecu.tau_driver_hat, ecu.tau_load_hat, ecu.omega_sw_hat, ecu.tau_motor]
metrics:
  - {name: tau_driver_rms_error, type: rms_error, of: ecu.tau_driver_hat, ref: column.tau_driver}
  - {name: tau_load_rms_error, type: rms_error, of: ecu.tau_load_hat, ref: tire.tau_load}
  - {name: tau_driver_lag, type: lag, of: ecu.tau_driver_hat, ref: column.tau_driver, window: [0.5, 16.0]}
  - {name: tau_load_lag, type: lag, of: ecu.tau_load_hat, ref: tire.tau_load, window: [0.5, 16.0]}
