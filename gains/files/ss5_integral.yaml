# Invariant-ellipsoid heave gains WITH INTEGRAL ACTION for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Schema 2").
# u_eq = K e + K_integral z, z_dot = e1; ellipsoids {x : x^T P^-1 x <= 1} of x = (e1, e2, z - z*).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/2
design:
  objective: integral
  alpha: 1.0389869411052404
  tau: [1.0389869411052404, 1.0389869411052404]
  tau_noise: [1.0389869411052404, 1.0389869411052404, 1.0389869411052404]
  tau_noise_tight: [0.7560967183557634, 0.023568523412322857, 0.56354700011171]
  delta_ship_m_s2: 2.69478606369046
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 5
  wind_kt: 24.5
  wind_m_s: 12.603878
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 6.609060671657986
  noise_command_m_s2: 2.1070373639614455
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.9681465555559452
  notes: 'sea model: sea state 5 (Hs 3.25 m, T1 7.5 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-13.523307794157555, -6.358392688253458]
K_integral: -9.618586363345743
closed_loop_eigenvalues:
- [-2.137789274757818, 0.2189277430401987]
- [-2.137789274757818, -0.2189277430401987]
- [-2.082814138737826, 0.0]
P_nominal:
- [1.2594870794066095, -1.308590628614299, -0.8819585872279226]
- [-1.308590628614299, 2.9479206638456352, 0.5731998316162257]
- [-0.8819585872279226, 0.5731998316162257, 0.8488639767128928]
P_noise:
- [64.8453486749, -101.06020569695563, -39.58451141344804]
- [-101.06020569695563, 168.59679644576985, 58.53802261091157]
- [-39.58451141344804, 58.53802261091157, 25.393289273764363]
P_noise_tight:
- [0.5109511695195259, -0.3431579329507129, -0.26475411009862837]
- [-0.3431579329507129, 2.6421907048104982, -0.1553302077470569]
- [-0.26475411009862837, -0.1553302077470569, 0.3679462333174892]
bounds:
  e1_max_m: 0.7148084845044341
  e2_max_m_s: 1.6254816839357182
  impulse_bound_n_s: 2.031852104919648
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 8.05266096858051, e2_max_m_s: 12.984482910219022, impulse_bound_n_s: 16.230603637773775}
  nominal: {e1_max_m: 1.1222687197844416, e2_max_m_s: 1.716950978870869}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T17:45:33+00:00'
  inputs_sha256: 26b6d89818e8800feca99683a9b84938e8a4c52fc3d26c184a2744907259d505
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.694786063690456
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 5
    wind_kt: 24.5
    objective: integral
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 5 (Hs 3.25 m, T1 7.5 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 3.25
    t1_s: 7.5
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 5 --output /tmp/regen/ss5_integral.yaml -q
