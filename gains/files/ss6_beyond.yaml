# Invariant-ellipsoid heave gains WITH INTEGRAL ACTION for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Schema 2").
# u_eq = K e + K_integral z, z_dot = e1; ellipsoids {x : x^T P^-1 x <= 1} of x = (e1, e2, z - z*).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/2.1
design:
  objective: integral-noise-optimal
  alpha: 0.3751940977199372
  tau: [1.4006908446791306, 0.04649760451564733]
  tau_noise: [0.3751940977199372, 0.3751940977199372, 0.3751940977199372]
  tau_noise_tight: [0.40120675606924056, 0.013318537124806547, 0.7014943291667212]
  delta_ship_m_s2: 2.53041059165645
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 6
  wind_kt: 37.5
  wind_m_s: 19.29165
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 7.326634310821946
  noise_command_m_s2: 1.3903879114002746
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.9855137524502259
  notes: 'sea model: sea state 6 (Hs 5 m, T1 9.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
  command_noise_bound: [0.019755, 0.067787]
  command_noise_from:
    profile: profile_beyond.yaml
    estimator_deck: [0.047, 0.047, 1.0]
    control_rate_hz: 50.0
K: [-26.548484222900314, -18.995943492696046]
K_integral: -13.97406689062853
closed_loop_eigenvalues:
- [-17.52668803659407, 0.0]
- [-0.7346277280509943, 0.5075670388389214]
- [-0.7346277280509943, -0.5075670388389214]
P_nominal:
- [1.1474452027319277, -0.8302847217388023, -1.0631092754174154]
- [-0.8302847217388023, 1.0365075364847895, 0.3910742608839817]
- [-1.0631092754174154, 0.3910742608839817, 1.4692064133167098]
P_noise:
- [0.5666845111233912, -0.3189250257642067, -0.4924446185396265]
- [-0.3189250257642067, 2.4638553575407673, -0.012397568133350014]
- [-0.4924446185396265, -0.012397568133350014, 0.8279276151604955]
P_noise_tight:
- [0.36642310638537245, -0.20446768840623136, -0.3224972580190278]
- [-0.20446768840623136, 1.5655131005291532, -0.006509838278593959]
- [-0.3224972580190278, -0.006509838278593959, 0.5525472635741827]
bounds:
  e1_max_m: 0.605328924127513
  e2_max_m_s: 1.2512046597296356
  impulse_bound_n_s: 1.5640058246620445
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.7527845051031479, e2_max_m_s: 1.5696672760622765, impulse_bound_n_s: 1.9620840950778455}
  nominal: {e1_max_m: 1.0711886868016893, e2_max_m_s: 1.0180901416302928}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: lyapunov
  solver_version: not installed
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T21:23:12+00:00'
  inputs_sha256: 3b5d1280b07618acdccd08dd68fc792bfc9d363cd5500c61b71954fd6e327795
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.5304105916564534
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 6
    wind_kt: 37.5
    objective: integral-noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 6 (Hs 5 m, T1 9.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 5.0
    t1_s: 9.6
    estimator_profile: companion/data/profile_beyond.yaml
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 6 --objective integral-noise-optimal --estimator-profile companion/data/profile_beyond.yaml
    -o gains/files/ss6_beyond.yaml -q
