# Written by `python -m fmus.make_cases` from models/: regenerate, do not edit.
kind: equivalence
design: extended_observer
profile: torque_observer
description: the paper's column and tire at 10 km/h in closed loop with the ECU design extended_observer (u = -K
  x_hat, the paper's extended torque observer); the driver steers and lets go at 1 s
reference: extended_observer_ref.csv
tolerance: {relative: 1.0e-06, absolute: 1.0e-09, window: 0.05}
scenario:
  components:
    column: {block: SteeringColumn}
    tire: {block: LuGreTire}
    dut: {}
  connections:
  - {from: column.omega_s, to: dut.omega_s_meas}
  - {from: column.tau_torsion, to: dut.tau_torsion_meas}
  - {from: column.omega_sw, to: dut.omega_sw_meas}
  - {from: column.torsion, to: dut.torsion_meas}
  - {from: dut.tau_motor, to: column.tau_motor}
  - {from: column.delta, to: tire.delta}
  - {from: column.delta_dot, to: tire.delta_dot}
  - {from: tire.tau_load, to: column.tau_load}
  - {from: tire.tau_load, to: dut.tau_load_known}
  inputs:
  - {type: driver_profile, amplitude: 1.0, t_release: 1.0, to: column.tau_driver}
  - {type: driver_profile, amplitude: 1.0, t_release: 1.0, to: dut.tau_driver_known}
  - {to: tire.v, type: constant, value: 2.7777777777777777}
  run:
    start: 0.0
    stop: 1.5
    step: 0.001
    output_interval: 0.005
    algorithm: gauss_seidel
    input_derivatives: 0
    abort_above: 1000.0
    outputs: [dut.tau_motor, dut.omega_sw_hat, dut.omega_s_hat, dut.torsion_hat, dut.tau_driver_hat, dut.tau_load_hat]
