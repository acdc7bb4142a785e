# Written by `python -m fmus.make_cases` from models/: regenerate, do not edit.
kind: equivalence
description: 'driven at the torsional resonance for 0.6 s, then released: the column rings down'
reference: resonance_ref.csv
tolerance: {relative: 1.0e-06, absolute: 1.0e-09, window: 0.05}
scenario:
  components:
    dut: {}
  inputs:
  - {to: dut.tau_driver, type: table, file: resonance_in.csv, column: tau_driver, interpolation: linear}
  - {to: dut.tau_load, type: table, file: resonance_in.csv, column: tau_load, interpolation: linear}
  - {to: dut.tau_motor, type: table, file: resonance_in.csv, column: tau_motor, interpolation: linear}
  run:
    start: 0.0
    stop: 1.0
    step: 0.001
    output_interval: 0.005
    algorithm: gauss_seidel
    input_derivatives: 0
    abort_above: 1000.0
    outputs: [dut.theta_sw, dut.omega_sw, dut.alpha_sw, dut.theta_s, dut.omega_s, dut.torsion, dut.tau_torsion,
      dut.delta, dut.delta_dot]
