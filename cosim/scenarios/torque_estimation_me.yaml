name: torque_estimation_me
description: >
  torque_estimation with column, tire and ECU all through their Model Exchange interface: one ODE of all
  their states under CVode (rtol 1e-8), the connections resolved at every derivative evaluation. There is
  no held input, so it matches the monolithic reference to solver tolerance; the CS run at 1 ms carries the
  coupling error of held inputs.
components:
  column:
    block: SteeringColumn
    interface: model_exchange
    solver: {method: cvode, rtol: 1.0e-8, atol: 1.0e-12}   # the one solver of all ME components
  tire: {block: LuGreTire, interface: model_exchange}
  ecu:
    block: EpsEcu
    interface: model_exchange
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
  step: 0.001
  algorithm: gauss_seidel
  output_interval: 0.001
  abort_above: 1000000.0
  outputs: [column.tau_driver, column.omega_sw, column.tau_torsion, tire.tau_load, tire.M_sa, tire.M_st,
            ecu.tau_driver_hat, ecu.tau_load_hat, ecu.omega_sw_hat, ecu.tau_motor]
metrics:
  - {name: tau_driver_rms_error, type: rms_error, of: ecu.tau_driver_hat, ref: column.tau_driver}
  - {name: tau_load_rms_error, type: rms_error, of: ecu.tau_load_hat, ref: tire.tau_load}
