name: column_me
description: >
  The steering column alone through its Model Exchange interface, driven by the driver profile (load and
  motor torque 0), under CVode with fmpy.simulate_fmu's settings for a 20 s run (rtol 1e-8, absolute
  tolerance rtol x each state's nominal, largest step 20 s / 50): the scenario `bench --accuracy` times
  against fmpy.simulate_fmu.
components:
  column:
    block: SteeringColumn
    interface: model_exchange
    solver: {method: cvode, rtol: 1.0e-8, max_step: 0.4}
inputs:
  - {to: column.tau_driver, type: driver_profile, amplitude: 1.0, t_release: 16.0}
run:
  stop: 20.0
  step: 0.001
  output_interval: 0.001
  outputs: [column.omega_sw, column.theta_sw, column.tau_torsion]
