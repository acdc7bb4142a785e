# Written by `python -m fmus.make_cases` from models/: regenerate, do not edit.
kind: acceptance
profile: assist_controller
description: a 4 s chirp of driver torque from 1 to 40 Hz; |alpha_sw / tau_driver| from the records' spectra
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
  - {type: chirp, amplitude: 0.1, f0: 1.0, f1: 40.0, duration: 4.0, to: column.tau_driver}
  - {type: chirp, amplitude: 0.1, f0: 1.0, f1: 40.0, duration: 4.0, to: dut.tau_driver_known}
  run:
    start: 0.0
    stop: 4.0
    step: 0.001
    output_interval: 0.005
    algorithm: gauss_seidel
    input_derivatives: 0
    abort_above: 1000.0
    outputs: [column.tau_driver, column.alpha_sw, dut.tau_motor]
  metrics:
  - name: resonance_peak_db
    type: transfer_peak_db
    of: column.alpha_sw
    ref: column.tau_driver
    band: [2.0, 25.0]
    at: 25.0
