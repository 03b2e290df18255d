# Invariant-ellipsoid heave gains WITH INTEGRAL ACTION for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Schema 2").
# u_eq = K e + K_integral z, z_dot = e1; ellipsoids {x : x^T P^-1 x <= 1} of x = (e1, e2, z - z*).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/2
design:
  objective: integral
  alpha: 0.325311031728315
  tau: [0.325311031728315, 0.325311031728315]
  tau_noise: [0.325311031728315, 0.325311031728315, 0.325311031728315]
  tau_noise_tight: [0.2636270334260354, 0.018150102309613468, 0.5604420504504801]
  delta_ship_m_s2: 1.2200851564317
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 3
  wind_kt: 13.5
  wind_m_s: 6.944994
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 5.988164374457464
  noise_command_m_s2: 2.728622232570567
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.988123103470577
  notes: 'sea model: sea state 3 (Hs 0.88 m, T1 5.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-15.456767448073888, -11.644121389620558]
K_integral: -5.256240912306156
closed_loop_eigenvalues:
- [-10.175927947256096, 0.0]
- [-0.8836334394533174, 0.0]
- [-0.5845600029111461, 0.0]
P_nominal:
- [0.0478762795485983, -0.01557468236186369, -0.06503566902514335]
- [-0.01557468236186369, 0.22694911583108965, -0.005562636913730135]
- [-0.06503566902514335, -0.005562636913730135, 0.19991841929443863]
P_noise:
- [1.2416944638559624, -0.60590536069248, -2.099969461255456]
- [-0.60590536069248, 1.6907246960626527, 0.8077352322609364]
- [-2.099969461255456, 0.8077352322609364, 4.240890202853199]
P_noise_tight:
- [0.3718412947053562, -0.15658593630857073, -0.5770486190567756]
- [-0.15658593630857073, 1.0229318895370114, 0.11416012362647113]
- [-0.5770486190567756, 0.11416012362647113, 1.328185670539322]
bounds:
  e1_max_m: 0.6097879096090346
  e2_max_m_s: 1.011400953893663
  impulse_bound_n_s: 1.2642511923670787
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 1.1143134495535636, e2_max_m_s: 1.3002786993805031, impulse_bound_n_s: 1.625348374225629}
  nominal: {e1_max_m: 0.21880648881739842, e2_max_m_s: 0.47639176717391923}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T17:45:24+00:00'
  inputs_sha256: eb83d9b0a8722162f5191cf31bf6fee7d60eedb7c11f0b2257b84a9e244c8749
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 1.2200851564316983
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 3
    wind_kt: 13.5
    objective: integral
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 3 (Hs 0.88 m, T1 5.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 0.88
    t1_s: 5.8
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 3 --output /tmp/regen/ss3_integral.yaml -q
