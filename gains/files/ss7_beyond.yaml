# Invariant-ellipsoid heave gains WITH INTEGRAL ACTION for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Schema 2").
# u_eq = K e + K_integral z, z_dot = e1; ellipsoids {x : x^T P^-1 x <= 1} of x = (e1, e2, z - z*).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/2.1
design:
  objective: integral-noise-optimal
  alpha: 0.37954946695441505
  tau: [1.418295617333183, 0.04582867525515509]
  tau_noise: [0.37954946695441505, 0.37954946695441505, 0.37954946695441505]
  tau_noise_tight: [0.40948691663849573, 0.013231544862933766, 0.7063247767138976]
  delta_ship_m_s2: 2.59961325944254
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 7
  wind_kt: 51.5
  wind_m_s: 26.493866
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 7.315618723645001
  noise_command_m_s2: 1.4014034985772197
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.9853447183930866
  notes: 'sea model: sea state 7 (Hs 7.5 m, T1 11.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
  command_noise_bound: [0.019755, 0.067787]
  command_noise_from:
    profile: profile_beyond.yaml
    estimator_deck: [0.047, 0.047, 1.0]
    control_rate_hz: 50.0
K: [-27.021771154323527, -19.115051392977428]
K_integral: -14.358514402710753
closed_loop_eigenvalues:
- [-17.628401520888833, 0.0]
- [-0.7433249360443056, 0.5118381849981347]
- [-0.7433249360443056, -0.5118381849981347]
P_nominal:
- [1.1628427616806374, -0.8512731679185668, -1.0671980730694437]
- [-0.8512731679185668, 1.0729314624350814, 0.39966786210380045]
- [-1.0671980730694437, 0.39966786210380045, 1.4577970988826474]
P_noise:
- [0.5666700117311217, -0.3226189513373992, -0.4879750308357357]
- [-0.3226189513373992, 2.5063025864637014, -0.011038023208818262]
- [-0.4879750308357357, -0.011038023208818262, 0.8111103804069646]
P_noise_tight:
- [0.3674025158242161, -0.2074066630973153, -0.32040904736822795]
- [-0.2074066630973153, 1.5968508489088569, -0.00564684743010402]
- [-0.32040904736822795, -0.00564684743010402, 0.5426461677268112]
bounds:
  e1_max_m: 0.6061373737233302
  e2_max_m_s: 1.263665639680393
  impulse_bound_n_s: 1.579582049600491
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.752774874534958, e2_max_m_s: 1.5831306283638447, impulse_bound_n_s: 1.978913285454806}
  nominal: {e1_max_m: 1.0783518728507115, e2_max_m_s: 1.035824049940472}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: lyapunov
  solver_version: not installed
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T21:19:02+00:00'
  inputs_sha256: 486b8508756dfbfea77132cf1896fa8b1147d91def9e581186fa962e47686e98
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.599613259442539
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 7
    wind_kt: 51.5
    objective: integral-noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 7 (Hs 7.5 m, T1 11.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 7.5
    t1_s: 11.6
    estimator_profile: companion/data/profile_beyond.yaml
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 7 --objective integral-noise-optimal --estimator-profile companion/data/profile_beyond.yaml
    -o gains/files/ss7_beyond.yaml -q
