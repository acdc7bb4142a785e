# Written by `python -m fmus.make_cases` from models/: regenerate, do not edit.
kind: equivalence
description: sticking at standstill, the wheel steered back and forth
reference: standstill_ref.csv
tolerance: {relative: 1.0e-06, absolute: 1.0e-09, window: 0.05}
scenario:
  components:
    dut: {}
  inputs:
  - {to: dut.delta, type: table, file: standstill_in.csv, column: delta, interpolation: linear}
  - {to: dut.delta_dot, type: table, file: standstill_in.csv, column: delta_dot, interpolation: linear}
  - {to: dut.v, type: table, file: standstill_in.csv, column: v, interpolation: linear}
  run:
    start: 0.0
    stop: 1.0
    step: 0.001
    output_interval: 0.005
    algorithm: gauss_seidel
    input_derivatives: 0
    abort_above: 1000.0
    outputs: [dut.tau_load, dut.M_sa, dut.M_st, dut.beta]
