# Report spec of `python -m cosim report`: the paper reproduced through the co-simulation.
title: "Reproducing 'Oscillation annealing and driver/tire load torque estimation in EPS' through FMI co-simulation"
intro: |
  Every number below is measured on records of the co-simulation (cosim master; FMUs of the column,
  the LuGre tire and the ECU, native backend by default, the pythonfmu ones give the same records to
  1e-9) at a 1 ms communication step with inputs held over each step (the default; the convergence table
  also shows order-1 input derivatives, and for torque estimation order 3, the iterated cubic coupling),
  except the analytic curves (wide pale lines in Fig. 3) and the reference errors.
  The paper's figures are simulations with undisclosed inputs; the driver profile, the slip-angle law,
  v_k, the observer poles and the vehicle speed of Fig. 7 are assumptions, listed in `docs/model.md`.
  The verdict says whether the measurement bears out the paper's claim; it is never tuned. Rows marked
  "beyond the paper" measure the two ECU designs this project adds (modes assist_preserving and
  decoupled_observer); the paper's design is unchanged.
runs:
  open_loop: {scenario: open_loop_release.yaml}
  lqr: {scenario: closed_loop_lqr.yaml}
  observer: {scenario: closed_loop_observer.yaml}
  torque: {scenario: torque_estimation.yaml}
  torque_me: {scenario: torque_estimation_me.yaml}
  sweep: {scenario: tire_speed_sweep.yaml}
  sweep_paper:
    scenario: tire_speed_sweep.yaml
    set:
      components.tire_0p5.parameters.kappa_nu_mode: paper
      components.tire_5.parameters.kappa_nu_mode: paper
      components.tire_10.parameters.kappa_nu_mode: paper
      components.tire_15.parameters.kappa_nu_mode: paper
      components.tire_20.parameters.kappa_nu_mode: paper
      components.tire_25.parameters.kappa_nu_mode: paper
      components.tire_30.parameters.kappa_nu_mode: paper
  frequency: {scenario: frequency_response.yaml}
  frequency_assist:
    scenario: frequency_response.yaml
    set: {components.ecu.parameters.mode: assist_preserving}
  dc: {scenario: dc_gain.yaml}
  assist_release:
    scenario: closed_loop_observer.yaml
    set: {components.ecu.parameters.mode: assist_preserving}
  torque_decoupled:
    scenario: torque_estimation.yaml
    set: {components.ecu.parameters.mode: decoupled_observer}
  torque_noise_omega_s:
    scenario: torque_estimation.yaml
    set: {components.ecu.parameters.mode: extended_observer, components.ecu.parameters.noise_omega_s: 0.01}
  torque_noise_tau_torsion:
    scenario: torque_estimation.yaml
    set: {components.ecu.parameters.mode: extended_observer, components.ecu.parameters.noise_tau_torsion: 0.01}
  torque_decoupled_noise_omega_s:
    scenario: torque_estimation.yaml
    set: {components.ecu.parameters.mode: decoupled_observer, components.ecu.parameters.noise_omega_s: 0.01}
  torque_decoupled_noise_tau_torsion:
    scenario: torque_estimation.yaml
    set: {components.ecu.parameters.mode: decoupled_observer, components.ecu.parameters.noise_tau_torsion: 0.01}
  sweep_kbeta:
    scenario: tire_speed_sweep.yaml
    set:
      components.tire_0p5.parameters.k_beta: 0.02
      components.tire_5.parameters.k_beta: 0.02
      components.tire_10.parameters.k_beta: 0.02
      components.tire_15.parameters.k_beta: 0.02
      components.tire_20.parameters.k_beta: 0.02
      components.tire_25.parameters.k_beta: 0.02
      components.tire_30.parameters.k_beta: 0.02
  sweep_paper_kbeta:
    scenario: tire_speed_sweep.yaml
    set:
      components.tire_0p5.parameters.kappa_nu_mode: paper
      components.tire_0p5.parameters.k_beta: 0.02
      components.tire_5.parameters.kappa_nu_mode: paper
      components.tire_5.parameters.k_beta: 0.02
      components.tire_10.parameters.kappa_nu_mode: paper
      components.tire_10.parameters.k_beta: 0.02
      components.tire_15.parameters.kappa_nu_mode: paper
      components.tire_15.parameters.k_beta: 0.02
      components.tire_20.parameters.kappa_nu_mode: paper
      components.tire_20.parameters.k_beta: 0.02
      components.tire_25.parameters.kappa_nu_mode: paper
      components.tire_25.parameters.k_beta: 0.02
      components.tire_30.parameters.kappa_nu_mode: paper
      components.tire_30.parameters.k_beta: 0.02
references:
  - run: open_loop
    function: "models.reference:simulate"
    args: {t_end: 20.0}
    compare: {column.omega_sw: omega_sw, column.theta_sw: theta_sw, column.tau_torsion: tau_torsion}
    convergence: {signal: column.omega_sw, steps: [0.002, 0.001, 0.0005, 0.00025]}
  - run: lqr
    function: "models.reference:simulate"
    args: {t_end: 20.0, controller: state_feedback}
    compare: {column.omega_sw: omega_sw, column.tau_torsion: tau_torsion, ecu.tau_motor: tau_motor}
    convergence:
      signal: column.omega_sw
      steps: [0.002, 0.001, 0.0005, 0.00025]
      algorithms: [gauss_seidel, jacobi]

  - run: observer
    function: "models.reference:simulate"
    args: {t_end: 20.0, controller: observer_known_inputs}
    compare: {column.omega_sw: omega_sw, ecu.omega_sw_hat: omega_sw_hat, ecu.tau_motor: tau_motor}
    convergence:
      signal: column.omega_sw
      steps: [0.002, 0.001, 0.0005, 0.00025]
      algorithms: [gauss_seidel, jacobi]

  - run: torque
    function: "models.reference:simulate"
    args: {t_end: 20.0, controller: extended_observer, tire: true, speed: 2.7777777777777777}
    compare: {column.omega_sw: omega_sw, tire.tau_load: tau_load, ecu.tau_driver_hat: tau_driver_hat,
              ecu.tau_load_hat: tau_load_hat}
    convergence:
      signal: column.omega_sw
      steps: [0.002, 0.001, 0.0005, 0.00025]
      input_derivatives: [0, 1, 3]
      steps_by_order: {3: [0.004, 0.002, 0.001]}   # order 3 steps in the Python loop (175-222 us per step)
  - run: torque_decoupled
    function: "models.reference:simulate"
    args: {t_end: 20.0, controller: decoupled_observer, tire: true, speed: 2.7777777777777777}
    compare: {column.omega_sw: omega_sw, ecu.tau_driver_hat: tau_driver_hat, ecu.tau_load_hat: tau_load_hat}
  - run: assist_release
    function: "models.reference:simulate"
    args: {t_end: 20.0, controller: assist_preserving}
    compare: {column.omega_sw: omega_sw, ecu.tau_motor: tau_motor}

  - run: torque_me
    function: "models.reference:simulate"
    args: {t_end: 20.0, controller: extended_observer, tire: true, speed: 2.7777777777777777, rtol: 1.0e-11,
           atol: 1.0e-13}
    compare: {column.omega_sw: omega_sw, tire.tau_load: tau_load, ecu.tau_driver_hat: tau_driver_hat,
              ecu.tau_load_hat: tau_load_hat}

accuracy_notes: |
  Target: omega_sw RMS error <= 0.5 % of its RMS at 1 ms in the closed loop. With held inputs
  (input derivatives 0; Gauss-Seidel, column before the ECU, the ECU holding its command over the step
  and interpolating its sensors between communication points) every controller reaches it, first order
  in the step. With order-1 input derivatives (run.input_derivatives: 1) the LQR loop converges second order; the
  observer loops gain a factor of about 9 at 1 ms but diverge at 2 ms: the ramp of the command
  u = -K x_hat extrapolates the ECU's inner loop x_hat -> u -> x_hat (eigenvalues near -660 +- 3100j 1/s),
  stable only up to about 1.2 ms (docs/cosim.md). Under Jacobi the ECU reads its inputs as the samples
  at the step's start (sampling start_of_step, chosen by the master): a sampled controller with one
  sample of computational delay, first order like Gauss-Seidel and about twice its error.
  Run torque_me is torque_estimation with column, tire and ECU all through Model Exchange, one ODE under
  CVode (rtol 1e-8, compared with a reference at rtol 1e-11): no input is held, so its error is the
  solvers' tolerance, not a coupling error; its step column is the recording interval only.
figures:
  - file: fig3_frequency_response.png
    caption: "Fig. 3: |theta_v''/tau_v| = |alpha_sw/tau_driver| (with the 1/Jv direct term) open loop, with the paper's LQR and with the assist-preserving design, measured through the co-simulation (chirp, thin lines) against the analytic curves (wide pale lines)"
    panels:
      - kind: transfer
        run: frequency
        band: [0.3, 100.0]
        title: "|theta_v''/tau_v| = |alpha_sw/tau_driver|, with the 1/Jv term"
        ylabel: "dB re 1 rad/(s2.N.m)"
        curves:
          - {input: column_open.tau_driver, output: column_open.alpha_sw, label: open loop (co-simulation)}
          - {input: column_lqr.tau_driver, output: column_lqr.alpha_sw, label: "paper's LQR q1=3 q2=12 (co-simulation)"}
          - {run: frequency_assist, input: column_lqr.tau_driver, output: column_lqr.alpha_sw, label: assist-preserving (co-simulation)}
        analytic:
          - {function: "models.control:alpha_over_tau", args: {closed_loop: false}, label: "open loop (analytic)"}
          - {function: "models.control:alpha_over_tau", args: {closed_loop: true}, label: "paper's LQR (analytic)"}
          - {function: "models.control:alpha_over_tau", args: {closed_loop: true, feedforward: true}, label: "assist-preserving (analytic, torque known)"}
  - file: fig4_release.png
    caption: "Fig. 4: (a) driver torque, (b) open loop, (c) paper's LQR, (d) observer estimate of the wheel speed; speeds positive in the direction of positive driver torque"
    panels:
      - {run: open_loop, y: [column.tau_driver], labels: {column.tau_driver: driver torque}, title: "(a) driver torque, released at 16 s", ylabel: "tau_driver [N.m]"}
      - {run: open_loop, y: [column.omega_sw], labels: {column.omega_sw: open loop}, title: "(b) open loop: steering-wheel speed", ylabel: "omega_sw [rad/s]"}
      - {run: lqr, y: [column.omega_sw], labels: {column.omega_sw: LQR state feedback}, title: "(c) LQR state feedback: steering-wheel speed", ylabel: "omega_sw [rad/s]"}
      - {run: observer, y: [column.omega_sw, ecu.omega_sw_hat], window: [14.0, 20.0], overlay: true,
         labels: {column.omega_sw: "true", ecu.omega_sw_hat: estimated (known-input observer)},
         title: "(d) observer on y = omega_s: true and estimated steering-wheel speed", ylabel: "omega_sw [rad/s]"}
  - file: fig6_tire_speed.png
    caption: "Fig. 6: (a) sticking torque and (b-d) self-aligning torque at 0.5 to 30 km/h; the road wheel is steered to +0.15 rad, so both torques come out negative (torques about the steering axis, positive in the direction of positive delta: they oppose the steering)"
    panels:
      - {run: sweep, y: [tire_0p5.M_st, tire_5.M_st, tire_10.M_st, tire_15.M_st, tire_20.M_st, tire_25.M_st, tire_30.M_st], labels: {tire_0p5.M_st: 0.5 km/h, tire_5.M_st: 5 km/h, tire_10.M_st: 10 km/h, tire_15.M_st: 15 km/h, tire_20.M_st: 20 km/h, tire_25.M_st: 25 km/h, tire_30.M_st: 30 km/h},
         title: "(a) sticking torque M_st", ylabel: "M_st [N.m]", legend: outside}
      - {run: sweep, y: [tire_0p5.M_sa, tire_5.M_sa, tire_10.M_sa, tire_15.M_sa, tire_20.M_sa, tire_25.M_sa, tire_30.M_sa], labels: {tire_0p5.M_sa: 0.5 km/h, tire_5.M_sa: 5 km/h, tire_10.M_sa: 10 km/h, tire_15.M_sa: 15 km/h, tire_20.M_sa: 20 km/h, tire_25.M_sa: 25 km/h, tire_30.M_sa: 30 km/h},
         title: "(b) self-aligning torque M_sa, consistent kappa/nu, k_beta = 0.05 (assumed)", ylabel: "M_sa [N.m]", legend: outside}
      - {run: sweep_kbeta, y: [tire_0p5.M_sa, tire_5.M_sa, tire_10.M_sa, tire_15.M_sa, tire_20.M_sa, tire_25.M_sa, tire_30.M_sa], labels: {tire_0p5.M_sa: 0.5 km/h, tire_5.M_sa: 5 km/h, tire_10.M_sa: 10 km/h, tire_15.M_sa: 15 km/h, tire_20.M_sa: 20 km/h, tire_25.M_sa: 25 km/h, tire_30.M_sa: 30 km/h},
         title: "(c) M_sa, consistent kappa/nu, k_beta = 0.02", ylabel: "M_sa [N.m]", legend: outside}
      - {run: sweep_paper, y: [tire_0p5.M_sa, tire_5.M_sa, tire_10.M_sa, tire_15.M_sa, tire_20.M_sa, tire_25.M_sa, tire_30.M_sa], labels: {tire_0p5.M_sa: 0.5 km/h, tire_5.M_sa: 5 km/h, tire_10.M_sa: 10 km/h, tire_15.M_sa: 15 km/h, tire_20.M_sa: 20 km/h, tire_25.M_sa: 25 km/h, tire_30.M_sa: 30 km/h},
         title: "(d) M_sa, paper kappa/nu (printed constants), k_beta = 0.05", ylabel: "M_sa [N.m]", legend: outside}
  - file: fig7_torque_estimation.png
    caption: "Fig. 7: (a) driver torque, true and estimated by the paper's extended observer and by the decoupled observer; (b, c) load torque, true and estimated, in the run of each observer (tire at 10 km/h; the LQR acts on each observer's own estimate, so the two runs steer, and load the tire, differently)"
    panels:
      - {run: torque, overlay: true, title: "(a) driver torque (the same profile in both runs)", ylabel: "tau_driver [N.m]",
         y: [{of: column.tau_driver, label: "true"}, {of: ecu.tau_driver_hat, label: "paper's extended observer"},
             {run: torque_decoupled, of: ecu.tau_driver_hat, label: "decoupled observer"}]}
      - {run: torque, overlay: true, title: "(b) load torque, paper's extended observer", ylabel: "tau_load [N.m]",
         y: [{of: tire.tau_load, label: "true"}, {of: ecu.tau_load_hat, label: "estimated"}]}
      - {run: torque_decoupled, overlay: true, title: "(c) load torque, decoupled observer", ylabel: "tau_load [N.m]",
         y: [{of: tire.tau_load, label: "true"}, {of: ecu.tau_load_hat, label: "estimated"}]}
claims:
  - paper: "Open loop: resonance of theta_v''/tau_v at about 12 Hz"
    measure: {kind: transfer_peak, run: frequency, input: column_open.tau_driver, output: column_open.alpha_sw, band: [2.0, 25.0], value: frequency}
    expect: {between: [11.0, 13.0]}
    format: "{:.2f} Hz"
    note: "analytic 11.30 Hz; 'about 12 Hz' holds loosely"
  - paper: "The resonance peak is large (Fig. 3, ~60 dB)"
    measure: {kind: transfer_peak, run: frequency, input: column_open.tau_driver, output: column_open.alpha_sw, band: [2.0, 25.0], value: db}
    expect: {between: [57.0, 63.0]}
    format: "{:.1f} dB"
    note: "analytic 60.3 dB"
  - paper: "The LQR removes the resonance peak"
    measure: {kind: transfer_peak, run: frequency, input: column_lqr.tau_driver, output: column_lqr.alpha_sw, band: [2.0, 25.0], value: prominence_db}
    expect: {below: 1.0}
    format: "peak {:.2f} dB above the 25 Hz gain"
    note: "open loop: the peak stands ~26 dB above it"
  - paper: "Fig. 3: the low-frequency gain of theta_v''/tau_v is kept (the quantity as printed, eq. (7) without the 1/Jv term)"
    measure: {kind: transfer_ratio_db, run: frequency, input: column_open.tau_driver, output: column_open.alpha_sw,
              input2: column_lqr.tau_driver, output2: column_lqr.alpha_sw, frequency: 0.1, minus: 40.0}
    expect: {between: [-1.0, 1.0]}
    format: "{:+.2f} dB at 0.1 Hz (LQR vs open loop, alpha_sw/tau_driver - 1/Jv)"
    note: "holds, trivially: eq. (7) lacks the direct term 1/Jv = 40 (subtracted here), and for any stabilising K the wheel does not accelerate at steady state, so both loops tend to -1/Jv (32.04 dB)"
  - paper: "Intent of the introduction: the gain between driver torque and wheel motion is kept (paper's LQR)"
    measure: {kind: finals, run: dc, of: [column_open.omega_sw, column_lqr.omega_sw], value: ratio_db}
    expect: {between: [-0.1, 0.1]}
    format: "{:+.2f} dB (DC gain of omega_sw/tau_driver, LQR vs open loop)"
    note: "not met: the LQR's torsion feedback acts as assist (DC 1.140 -> 3.078 rad/(s.N.m), +8.6 dB analytic)"
  - paper: "Beyond the paper: assist-preserving design (LQR + feedforward -k_ff tau_v_hat) keeps the DC gain"
    measure: {kind: finals, run: dc, of: [column_open.omega_sw, column_assist.omega_sw], value: ratio_db}
    expect: {between: [-0.1, 0.1]}
    format: "{:+.3f} dB (DC gain, assist-preserving vs open loop)"
    note: "k_ff = 0.09999 solves DC(omega_v/tau_v) = open loop for the paper's K; the LQR poles are kept"
  - paper: "Beyond the paper: assist-preserving design has no resonance peak"
    measure: {kind: transfer_peak, run: frequency_assist, input: column_lqr.tau_driver, output: column_lqr.alpha_sw, band: [2.0, 25.0], value: prominence_db}
    expect: {below: 1.0}
    format: "peak {:.2f} dB above the 25 Hz gain"
  - paper: "Beyond the paper: assist-preserving design decays after the release"
    measure: {kind: sign_changes, run: assist_release, of: column.omega_sw, window: [16.0, 20.0], deadband: 0.01}
    expect: {below: 2}
    format: "{:d} sign changes after the release"
  - paper: "Same high-frequency gain with and without the LQR"
    measure: {kind: transfer_ratio_db, run: frequency, input: column_open.tau_driver, output: column_open.alpha_sw,
              input2: column_lqr.tau_driver, output2: column_lqr.alpha_sw, frequency: 90.0}
    expect: {between: [-0.5, 0.5]}
    format: "{:+.2f} dB at 90 Hz"
    note: "both tend to 1/Jv (analytic -0.02 dB at 100 Hz, -1.3 dB at 25 Hz)"
  - paper: "Open loop: the wheel oscillates after the release at 16 s (Fig. 4b)"
    measure: {kind: oscillation_frequency, run: open_loop, of: column.omega_sw, window: [16.2, 20.0]}
    expect: {between: [10.0, 13.0]}
    format: "{:.2f} Hz"
    note: "damped eigenvalue 70.96 rad/s = 11.29 Hz"
  - paper: "Open-loop ringing visible for 3-4 s"
    measure: {kind: settle_time, run: open_loop, of: column.omega_sw, window: [16.0, 20.0], fraction: 0.01}
    expect: {between: [3.0, 4.0]}
    format: "{:.2f} s to fall below 1 % of its peak"
    note: "5 % is reached after about 2 s"
  - paper: "Open-loop decay (spec: time constant 0.91 s)"
    measure: {kind: decay_time_constant, run: open_loop, of: column.omega_sw, window: [16.3, 20.0]}
    expect: {between: [0.8, 1.0]}
    format: "{:.3f} s"
  - paper: "LQR: the release oscillations are compensated, monotone decay (Fig. 4c)"
    measure: {kind: sign_changes, run: lqr, of: column.omega_sw, window: [16.0, 20.0], deadband: 0.01}
    expect: {below: 2}
    format: "{:d} sign changes after the release"
  - paper: "The observer estimate of theta_v' is satisfactory (Fig. 4d)"
    measure: {kind: relative_rms_error, run: observer, of: ecu.omega_sw_hat, ref: column.omega_sw}
    expect: {below: 0.01}
    format: "RMS error {:.2e} of the RMS"
    note: "known inputs: the estimate follows the true speed closely"
  - paper: "Sticking torque about 30 N.m at 0.5 km/h (Fig. 6a)"
    measure: {kind: finals, run: sweep, of: [tire_0p5.M_st], value: list}
    expect: {}
    format: "{:.1f} N.m"
    note: "saturation L Fn mu_sz exp(-v/v_k) = 32.4 N.m; the plateau is 31.2 after 0.15 rad of travel"
  - paper: "Sticking torque decreases exponentially with speed (Fig. 6a)"
    measure: {kind: finals, run: sweep, of: [tire_0p5.M_st, tire_5.M_st, tire_10.M_st, tire_15.M_st, tire_20.M_st, tire_25.M_st, tire_30.M_st],
              x: [0.5, 5, 10, 15, 20, 25, 30], value: exponential_r2}
    expect: {above: 0.999}
    format: "log-linear fit r2 = {:.5f}"
    note: "by construction of eq. (23) with v_k = 10 km/h [assumption]"
  - paper: "Self-aligning torque rises with speed (Fig. 6b): consistent kappa/nu, assumed slip law k_beta = 0.05"
    measure: {kind: finals, run: sweep, of: [tire_0p5.M_sa, tire_5.M_sa, tire_10.M_sa, tire_15.M_sa, tire_20.M_sa, tire_25.M_sa, tire_30.M_sa],
              x: [0.5, 5, 10, 15, 20, 25, 30], value: argmax_x}
    expect: {above: 29.0}
    format: "largest |M_sa| at {:g} km/h"
    note: "the verdict rests on k_beta, our assumption: the steady M_sa depends on the slip angle beta = k_beta (v/v_ref) delta alone and peaks near 0.17 deg; at k_beta = 0.05 the 0.15 rad steer passes the peak above ~10 km/h"
  - paper: "Self-aligning torque rises with speed (Fig. 6b): consistent kappa/nu, k_beta = 0.02"
    measure: {kind: finals, run: sweep_kbeta, of: [tire_0p5.M_sa, tire_5.M_sa, tire_10.M_sa, tire_15.M_sa, tire_20.M_sa, tire_25.M_sa, tire_30.M_sa],
              x: [0.5, 5, 10, 15, 20, 25, 30], value: smallest_rise}
    expect: {above: 0.0}
    format: "|M_sa| rises at every speed step (smallest rise {:+.3f} N.m)"
    note: "a smaller slip gain keeps beta below the peak up to 30 km/h"
  - paper: "|M_sa| at 0.5 ... 30 km/h, consistent kappa/nu, k_beta = 0.02"
    measure: {kind: finals, run: sweep_kbeta, of: [tire_0p5.M_sa, tire_5.M_sa, tire_10.M_sa, tire_15.M_sa, tire_20.M_sa, tire_25.M_sa, tire_30.M_sa], value: list}
    expect: {}
    format: "{:.2f} N.m"
  - paper: "Self-aligning torque rises with speed (Fig. 6b): paper kappa/nu, k_beta = 0.05"
    measure: {kind: finals, run: sweep_paper, of: [tire_0p5.M_sa, tire_5.M_sa, tire_10.M_sa, tire_15.M_sa, tire_20.M_sa, tire_25.M_sa, tire_30.M_sa],
              x: [0.5, 5, 10, 15, 20, 25, 30], value: argmax_x}
    expect: {above: 29.0}
    format: "largest |M_sa| at {:g} km/h"
    note: "magnitudes of Fig. 6b (13-43 N.m) but the largest at low speed"
  - paper: "Self-aligning torque rises with speed (Fig. 6b): paper kappa/nu, k_beta = 0.02"
    measure: {kind: finals, run: sweep_paper_kbeta, of: [tire_0p5.M_sa, tire_5.M_sa, tire_10.M_sa, tire_15.M_sa, tire_20.M_sa, tire_25.M_sa, tire_30.M_sa],
              x: [0.5, 5, 10, 15, 20, 25, 30], value: argmax_x}
    expect: {above: 29.0}
    format: "largest |M_sa| at {:g} km/h"
    note: "paper mode falls with speed at both slip gains: a smaller k_beta does not make it rise"
  - paper: "Driver torque estimated with very good precision (Fig. 7a), while steering"
    measure: {kind: relative_rms_error, run: torque, of: ecu.tau_driver_hat, ref: column.tau_driver, window: [0.5, 15.9]}
    expect: {below: 0.1}
    format: "RMS error {:.1%} of the RMS (0.5-15.9 s)"
    note: "not lag: the extended observer's gain (not unique with two outputs) leaks the load-torque rate into the driver-torque estimate, see the next row"
  - paper: "Why: the driver-torque error against the load-torque rate (paper's observer)"
    measure: {kind: error_regression, run: torque, of: ecu.tau_driver_hat, ref: column.tau_driver, against: tire.tau_load,
              window: [0.5, 15.9], value: coefficient}
    expect: {}
    format: "error = {:.5f} s x d(tau_load)/dt"
    note: "analytic steady leak for a load-torque ramp: +4.724 ms (estimate minus truth, from row 4 of (Ae - Le Ce)^-1 e5); the fit over the run also absorbs the lag"
  - paper: "Share of the driver-torque error explained by that leak"
    measure: {kind: error_regression, run: torque, of: ecu.tau_driver_hat, ref: column.tau_driver, against: tire.tau_load,
              window: [0.5, 15.9], value: explained}
    expect: {}
    format: "{:.1%}"
  - paper: "Beyond the paper: decoupled ramp-model observer, driver torque while steering (target <= 1 %)"
    measure: {kind: relative_rms_error, run: torque_decoupled, of: ecu.tau_driver_hat, ref: column.tau_driver, window: [0.5, 15.9]}
    expect: {below: 0.01}
    format: "RMS error {:.2%} of the RMS (0.5-15.9 s)"
    note: "wheel side on the torsion sensor, motor side on omega_s, ramp model of both torques; poles -120..-156 (wheel) and -150..-180 (motor), slower than the LQR's -291.6 for a lower noise gain; -300..-390 gives 0.11 % but 9 times the torsion-noise gain"
  - paper: "Beyond the paper: decoupled observer, load torque"
    measure: {kind: relative_rms_error, run: torque_decoupled, of: ecu.tau_load_hat, ref: tire.tau_load}
    expect: {below: 0.1}
    format: "RMS error {:.2%} of the RMS (0-20 s)"
  - paper: "Beyond the paper: noise gain, driver-torque estimate per omega_s noise, paper's extended observer"
    measure: {kind: rms_difference, run: torque_noise_omega_s, run2: torque, of: ecu.tau_driver_hat, per: 0.01}
    expect: {}
    format: "{:.2f} N.m per rad/s RMS"
    note: "seeded Gaussian noise of 0.01 RMS on one sensor at every 1 ms sample (ECU parameters noise_*); RMS change of the estimate against the noise-free run, per unit of noise RMS"
  - paper: "Beyond the paper: noise gain, driver-torque estimate per omega_s noise, decoupled observer"
    measure: {kind: rms_difference, run: torque_decoupled_noise_omega_s, run2: torque_decoupled, of: ecu.tau_driver_hat, per: 0.01}
    expect: {}
    format: "{:.2f} N.m per rad/s RMS"
  - paper: "Beyond the paper: noise gain, driver-torque estimate per tau_torsion noise, paper's extended observer"
    measure: {kind: rms_difference, run: torque_noise_tau_torsion, run2: torque, of: ecu.tau_driver_hat, per: 0.01}
    expect: {}
    format: "{:.2f} N.m per N.m RMS"
  - paper: "Beyond the paper: noise gain, driver-torque estimate per tau_torsion noise, decoupled observer"
    measure: {kind: rms_difference, run: torque_decoupled_noise_tau_torsion, run2: torque_decoupled, of: ecu.tau_driver_hat, per: 0.01}
    expect: {}
    format: "{:.2f} N.m per N.m RMS"
  - paper: "Beyond the paper: noise gain, load-torque estimate per omega_s noise, paper's extended observer"
    measure: {kind: rms_difference, run: torque_noise_omega_s, run2: torque, of: ecu.tau_load_hat, per: 0.01}
    expect: {}
    format: "{:.2f} N.m per rad/s RMS"
  - paper: "Beyond the paper: noise gain, load-torque estimate per omega_s noise, decoupled observer"
    measure: {kind: rms_difference, run: torque_decoupled_noise_omega_s, run2: torque_decoupled, of: ecu.tau_load_hat, per: 0.01}
    expect: {}
    format: "{:.2f} N.m per rad/s RMS"
  - paper: "Beyond the paper: noise gain, load-torque estimate per tau_torsion noise, paper's extended observer"
    measure: {kind: rms_difference, run: torque_noise_tau_torsion, run2: torque, of: ecu.tau_load_hat, per: 0.01}
    expect: {}
    format: "{:.2f} N.m per N.m RMS"
  - paper: "Beyond the paper: noise gain, load-torque estimate per tau_torsion noise, decoupled observer"
    measure: {kind: rms_difference, run: torque_decoupled_noise_tau_torsion, run2: torque_decoupled, of: ecu.tau_load_hat, per: 0.01}
    expect: {}
    format: "{:.2f} N.m per N.m RMS"
  - paper: "Driver torque estimated with very good precision (Fig. 7a), whole run"
    measure: {kind: relative_rms_error, run: torque, of: ecu.tau_driver_hat, ref: column.tau_driver}
    expect: {below: 0.1}
    format: "RMS error {:.1%} of the RMS (0-20 s)"
  - paper: "Load torque estimated with very good precision (Fig. 7b)"
    measure: {kind: relative_rms_error, run: torque, of: ecu.tau_load_hat, ref: tire.tau_load}
    expect: {below: 0.1}
    format: "RMS error {:.1%} of the RMS (0-20 s)"
  - paper: "... with very little phase lag (driver torque)"
    measure: {kind: metric, run: torque, name: tau_driver_lag}
    expect: {below: 0.11}
    format: "lag {:.4f} s"
    note: "'little' taken as < 10 deg at the profile's 0.25 Hz, i.e. < 0.11 s"
  - paper: "... with very little phase lag (load torque)"
    measure: {kind: metric, run: torque, name: tau_load_lag}
    expect: {below: 0.11}
    format: "lag {:.4f} s"
    note: "'little' taken as < 10 deg at 0.25 Hz"
  - paper: "Closed-loop co-simulation accuracy target: omega_sw RMS error <= 0.5 % at 1 ms"
    measure: {kind: accuracy, run: observer, signal: column.omega_sw}
    expect: {below: 0.005}
    format: "{:.3%}"
