# Written by `python -m fmus.make_cases` from models/: regenerate, do not edit.
kind: acceptance
profile: assist_controller
description: 'the paper''s driver profile, let go at 2 s: how omega_sw comes to rest'
scenario:
  components:
    column: {block: SteeringColumn}
    dut: {}
  connections:
  - {from: column.omega_s, to: dut.omega_s_meas}
  - {from: column.tau_torsion, to: dut.tau_torsion_meas}
  - {from: column.omega_sw, to: dut.omega_sw_meas}
  - {from: column.torsion, to: dut.torsion_meas}
  - {from: dut.tau_motor, to: column.tau_motor}
  inputs:
  - {type: driver_profile, amplitude: 1.0, t_release: 2.0, to: column.tau_driver}
  - {type: driver_profile, amplitude: 1.0, t_release: 2.0, to: dut.tau_driver_known}
  run:
    start: 0.0
    stop: 4.0
    step: 0.001
    output_interval: 0.005
    algorithm: gauss_seidel
    input_derivatives: 0
    abort_above: 1000.0
    outputs: [column.tau_driver, column.omega_sw, dut.tau_motor]
  metrics:
  - name: omega_sw_sign_changes
    type: sign_changes
    of: column.omega_sw
    window: [2.0, 4.0]
  - name: omega_sw_settle_time
    type: settle_time
    of: column.omega_sw
    window: [2.0, 4.0]
    fraction: 0.01
