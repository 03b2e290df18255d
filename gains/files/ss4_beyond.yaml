# Invariant-ellipsoid heave gains WITH INTEGRAL ACTION for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Schema 2").
# u_eq = K e + K_integral z, z_dot = e1; ellipsoids {x : x^T P^-1 x <= 1} of x = (e1, e2, z - z*).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/2.1
design:
  objective: integral-noise-optimal
  alpha: 0.35159935356837796
  tau: [1.332105076146546, 0.05900846086351434]
  tau_noise: [0.35159935356837796, 0.35159935356837796, 0.35159935356837796]
  tau_noise_tight: [0.35874202936566685, 0.015891249872449373, 0.6698710788743013]
  delta_ship_m_s2: 1.89628444393975
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 4
  wind_kt: 19.0
  wind_m_s: 9.774436
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 7.578003651117891
  noise_command_m_s2: 1.1390185711043306
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.9860105405731382
  notes: 'sea model: sea state 4 (Hs 1.88 m, T1 6.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
  command_noise_bound: [0.019755, 0.067787]
  command_noise_from:
    profile: profile_beyond.yaml
    estimator_deck: [0.047, 0.047, 1.0]
    control_rate_hz: 50.0
K: [-20.92903288794079, -15.656826544819971]
K_integral: -10.42274539034875
closed_loop_eigenvalues:
- [-14.238330717587225, 0.0]
- [-0.7092479136163701, 0.47852646250171277]
- [-0.7092479136163701, -0.47852646250171277]
P_nominal:
- [0.8714873623304346, -0.6061689335355287, -0.8507493206597688]
- [-0.6061689335355287, 0.7248120673214478, 0.3120015342414812]
- [-0.8507493206597688, 0.3120015342414812, 1.2231198935613783]
P_noise:
- [0.5351980916213551, -0.28226295456764716, -0.4852606353362058]
- [-0.28226295456764716, 2.02181870843115, -0.023346114532183992]
- [-0.4852606353362058, -0.023346114532183992, 0.866494575749699]
P_noise_tight:
- [0.3426991935957271, -0.17897540061617417, -0.31514175868660355]
- [-0.17897540061617417, 1.272474163479974, -0.013532253224357643]
- [-0.31514175868660355, -0.013532253224357643, 0.5750140414339755]
bounds:
  e1_max_m: 0.5854051533730524
  e2_max_m_s: 1.1280399653735562
  impulse_bound_n_s: 1.4100499567169453
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.7315723420286986, e2_max_m_s: 1.4219067157978929, impulse_bound_n_s: 1.777383394747366}
  nominal: {e1_max_m: 0.9335348747263996, e2_max_m_s: 0.8513589532749671}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: lyapunov
  solver_version: not installed
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T21:10:53+00:00'
  inputs_sha256: a4987adee4611f927487447c74bc0e4c4937856287662664cf75753cf72ea7d8
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 1.8962844439397508
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 4
    wind_kt: 19.0
    objective: integral-noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 4 (Hs 1.88 m, T1 6.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 1.88
    t1_s: 6.8
    estimator_profile: companion/data/profile_beyond.yaml
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 4 --objective integral-noise-optimal --estimator-profile companion/data/profile_beyond.yaml
    -o gains/files/ss4_beyond.yaml -q
