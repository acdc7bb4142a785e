# Written by `python -m fmus.make_cases` from models/: regenerate, do not edit.
kind: acceptance
profile: assist_controller
description: 'a 0.1 N.m step of driver torque: the steady wheel speed per driver torque over the last 0.5 s of 4
  s'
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
  - {type: step, height: 0.1, to: column.tau_driver}
  - {type: step, height: 0.1, to: dut.tau_driver_known}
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
  - name: assist_gain
    type: ratio
    of: column.omega_sw
    ref: column.tau_driver
    window: [3.5, 4.0]
