# Written by `python -m fmus.make_cases` from models/: regenerate, do not edit.
kind: acceptance
profile: torque_observer
description: 'the paper''s driver profile with the tire at 10 km/h: the estimates against the true torques and speed
  while steering (0.5-3.9 s)'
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
  - {type: driver_profile, amplitude: 1.0, t_release: 4.0, to: column.tau_driver}
  - {type: driver_profile, amplitude: 1.0, t_release: 4.0, to: dut.tau_driver_known}
  - {to: tire.v, type: constant, value: 2.7777777777777777}
  run:
    start: 0.0
    stop: 5.0
    step: 0.001
    output_interval: 0.005
    algorithm: gauss_seidel
    input_derivatives: 0
    abort_above: 1000.0
    outputs: [column.tau_driver, column.omega_sw, tire.tau_load, dut.tau_motor, dut.tau_driver_hat, dut.tau_load_hat,
      dut.omega_sw_hat]
  metrics:
  - name: tau_driver_hat_error
    type: relative_rms_error
    of: dut.tau_driver_hat
    ref: column.tau_driver
    window: [0.5, 3.9]
  - name: tau_load_hat_error
    type: relative_rms_error
    of: dut.tau_load_hat
    ref: tire.tau_load
    window: [0.5, 3.9]
  - name: omega_sw_hat_error
    type: relative_rms_error
    of: dut.omega_sw_hat
    ref: column.omega_sw
    window: [0.5, 3.9]
