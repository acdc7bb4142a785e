# Port contract of the EPS controller/observer block (spec sections 2-3): what any ECU FMU must be and do,
# whoever wrote it. It names no parameter: modes and gains belong to an implementation, not to the block.
# depends_on: the inputs an output may depend on directly (direct feedthrough); source: the block port
# that drives an input in the EPS system (used to name the loop a forbidden feedthrough would close).
# profiles: the sets of ports an ECU may implement; each profile's requirements are the acceptance
# thresholds `cosim certify` checks in closed loop with the reference column and tire (cases/EpsEcu/).
# Equivalence cases (cases/EpsEcu/<design>.yaml, written by `python -m fmus.make_cases`) check an FMU that
# implements one of the paper's designs against models/ in closed loop.
block: EpsEcu
description: LQR oscillation damping driven by measured states, a known-input observer or the extended torque observer.
step: 0.001    # communication step the reference cases (cases/<block>/) certify, s
input_derivative_order: 3   # an FMU of this block that interpolates inputs takes their derivatives up to order 3
inputs:
  - {name: omega_s_meas, unit: rad/s, required: true, source: SteeringColumn.omega_s, description: "Measured motor-shaft speed d(theta_s)/dt"}
  - {name: tau_torsion_meas, unit: N.m, required: true, source: SteeringColumn.tau_torsion, description: "Measured torsion-bar torque k (theta_v - theta_s)"}
  - {name: omega_sw_meas, unit: rad/s, required: false, source: SteeringColumn.omega_sw, description: "Measured steering-wheel speed (state feedback)"}
  - {name: torsion_meas, unit: rad, required: false, source: SteeringColumn.torsion, description: "Measured torsion theta_v - theta_s (state feedback)"}
  - {name: tau_driver_known, unit: N.m, required: false, description: "Driver torque, known (a known-input observer)"}
  - {name: tau_load_known, unit: N.m, required: false, source: LuGreTire.tau_load, description: "Load torque, known (a known-input observer)"}
outputs:
  - {name: tau_motor, unit: N.m, depends_on: [], description: "Assist motor torque command u"}
  - {name: omega_sw_hat, unit: rad/s, depends_on: [], description: "Estimated steering-wheel speed"}
  - {name: omega_s_hat, unit: rad/s, depends_on: [], description: "Estimated motor-shaft speed"}
  - {name: torsion_hat, unit: rad, depends_on: [], description: "Estimated torsion theta_v - theta_s"}
  - {name: tau_driver_hat, unit: N.m, depends_on: [tau_driver_known], description: "Estimated driver torque"}
  - {name: tau_load_hat, unit: N.m, depends_on: [tau_load_known], description: "Estimated load torque"}
profiles:
  assist_controller:
    description: "Assist and oscillation-damping controller: reads the column sensors (the two required ones and any optional ones) and commands the motor torque"
    outputs: [tau_motor]
    requirements:   # closed loop with the reference column (cases/EpsEcu/<case>.yaml measures each metric)
      - {case: frequency_response, metric: resonance_peak_db, max: 3.0, unit: dB, description: "the torsional resonance (11.3 Hz, 25.8 dB open loop) is removed: the peak of |alpha_sw / tau_driver| over 2-25 Hz stands at most 3 dB above its 25 Hz value"}
      - {case: release, metric: omega_sw_sign_changes, max: 1, description: "after the driver lets go, omega_sw returns to rest without ringing: at most one sign change (open loop: 42 over 2 s)"}
      - {case: release, metric: omega_sw_settle_time, max: 1.0, unit: s, description: "and within 1 s of the release |omega_sw| stays below 1 % of its peak after the release"}
      - {case: dc_gain, metric: assist_gain, min: 0.5, max: 5.0, unit: rad/(s.N.m), description: "steady wheel speed per driver torque between 0.5 and 5 rad/(s.N.m) (unassisted column: 1.14; the paper's LQR: 3.08)"}
  torque_observer:
    description: "An assist controller that also estimates the column state and the driver and load torques"
    extends: assist_controller
    outputs: [omega_sw_hat, omega_s_hat, torsion_hat, tau_driver_hat, tau_load_hat]
    requirements:   # closed loop with the reference column and tire at 10 km/h
      - {case: torque_estimation, metric: tau_driver_hat_error, max: 0.2, description: "driver-torque estimate: RMS error at most 20 % of the driver torque's RMS while steering (the paper's extended observer: 9-12 %)"}
      - {case: torque_estimation, metric: tau_load_hat_error, max: 0.05, description: "load-torque estimate: RMS error at most 5 % of the load torque's RMS while steering"}
      - {case: torque_estimation, metric: omega_sw_hat_error, max: 0.05, description: "steering-wheel speed estimate: RMS error at most 5 % of omega_sw's RMS while steering"}
