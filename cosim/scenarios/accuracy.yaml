# Spec of `python -m cosim bench --accuracy`: every accuracy option of the master on torque_estimation, its
# error against the monolithic reference and its stepping-loop time against the held-input kernel at 1 ms.
title: "Accuracy against cost: every option of the master on torque_estimation"
intro: |
  torque_estimation (column, LuGre tire and ECU in extended_observer mode, 20 s, release at 16 s), native FMUs.
  *error*: RMS error of column.omega_sw relative to its RMS against `models.reference` (LSODA, rtol 1e-11), at
  the recorded times (every 1 ms, or every step when the step is longer; 10 ms with step control).
  *cost*: the stepping loop's wall time relative to the held-input kernel's at 1 ms (the default run), the
  median of pairs run back to back on this shared 2-core machine. *loop*: the stepping loop the option runs
  in (`cosim validate` names it). A row is on the front when no other row is at least as accurate and at least
  as cheap; every other row names the cheapest row that beats it.
scenario: torque_estimation.yaml
signal: column.omega_sw
reference:
  function: "models.reference:simulate"
  args: {t_end: 20.0, controller: extended_observer, tire: true, speed: 2.7777777777777777, rtol: 1.0e-11,
         atol: 1.0e-13}
  signal: omega_sw
baseline: {label: "held inputs (the default), 1 ms"}
options:
  - label: held inputs
    steps: [0.004, 0.002, 0.0005, 0.00025, 0.000125]
  - label: order-1 input derivatives
    set: {run.input_derivatives: 1}
    steps: [0.002, 0.001, 0.0005, 0.00025, 0.000125]
    note: diverges from 2 ms (the ECU's command extrapolated through its fast inner loop; docs/cosim.md,
      "Input derivatives").
  - label: order 3 (iterated cubic coupling)
    set: {run.input_derivatives: 3}
    steps: [0.004, 0.002, 0.001]
    note: it iterates every step from saved FMU states in the Python loop; Model Exchange in C is both more
      accurate and cheaper at every setting, so it stays in Python (docs/cosim.md, "Order 3").
  - label: Model Exchange, CVode, 1 ms exchange
    scenario: torque_estimation_me.yaml
    vary: {components.column.solver.rtol: [1.0e-6, 1.0e-7, 1.0e-8, 1.0e-9]}
    note: column, tire and ECU through their Model Exchange interface, one ODE under CVode, in C
      (cosim/me_kernel.c) and stepped by the compiled kernel.
  - label: Model Exchange, CVode, 4 ms exchange
    scenario: torque_estimation_me.yaml
    set: {run.step: 0.004, run.output_interval: 0.004}
    vary: {components.column.solver.rtol: [1.0e-6, 1.0e-8]}
  - label: Model Exchange, Python partition (run.kernel false)
    scenario: torque_estimation_me.yaml
    set: {run.kernel: false}
    vary: {components.column.solver.rtol: [1.0e-8]}
    note: the same partition in Python (fmpy's CVodeSolver, Python right-hand side), the path before the C one;
      the same results.
  - label: step control
    set: {run.step: 0.00025, run.output_interval: 0.01,
          run.step_control: {tolerance: 8.0e-7, min_step: 0.00025, max_step: 0.01}}
    vary: {run.step_control.tolerance: [3.0e-6, 8.0e-7, 2.0e-7]}
    note: it sizes the steps by the mismatch of the held inputs and rolls steps back in Python; the held
      kernel at a fixed smaller step is more accurate and cheaper (docs/cosim.md, "Step control").
fmpy:   # one Model Exchange component timed against fmpy.simulate_fmu
  - {scenario: column_me.yaml, label: driven by the driver profile}
  - scenario: column_me.yaml
    label: "free response from omega_sw_0 = 1 rad/s, no input"
    set: {"inputs[0]": {to: column.tau_driver, type: constant, value: 0.0}, components.column.parameters.omega_sw_0: 1.0}
