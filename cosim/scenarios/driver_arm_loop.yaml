name: driver_arm_loop
description: >
  Iterated coupling of an algebraic loop. The driver's arm (DriverArm: tau_driver = tau_cmd - J_arm alpha_sw)
  holds the steering wheel of the column, whose wheel acceleration alpha_sw depends directly on tau_driver.
  Gauss-Seidel alone refuses this loop; run.iterate_loops solves it at every step. J_arm = 0.05 kg.m2 is
  twice the wheel's Jv, so plain substitution (and Jacobi's one-step delay) would diverge. The solved loop is
  the column with Jv + J_arm driven by tau_cmd. No ECU, no tire.
components:
  column: {block: SteeringColumn}
  driver:
    fmu: ../../build/fmus/python/DriverArm.fmu      # python build.py builds it
    parameters: {J_arm: 0.05}
connections:
  - {from: driver.tau_driver, to: column.tau_driver}
  - {from: column.alpha_sw, to: driver.alpha_sw}
inputs:
  - {to: driver.tau_cmd, type: driver_profile, amplitude: 1.0, t_release: 4.0}
run:
  stop: 6.0
  step: 0.001
  algorithm: gauss_seidel
  output_interval: 0.01
  iterate_loops: {tolerance: 1.0e-10, max_iterations: 20}
  abort_above: 1000000.0
  outputs: [driver.tau_cmd, driver.tau_driver, column.theta_sw, column.omega_sw, column.alpha_sw]
metrics:
  - {name: omega_sw_max_after_release, type: max_abs, of: column.omega_sw, window: [4.0, 6.0]}
