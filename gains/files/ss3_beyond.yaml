# Invariant-ellipsoid heave gains WITH INTEGRAL ACTION for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Schema 2").
# u_eq = K e + K_integral z, z_dot = e1; ellipsoids {x : x^T P^-1 x <= 1} of x = (e1, e2, z - z*).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/2.1
design:
  objective: integral-noise-optimal
  alpha: 0.317963311364676
  tau: [1.2299059623662318, 0.08467613944334303]
  tau_noise: [0.317963311364676, 0.317963311364676, 0.317963311364676]
  tau_noise_tight: [0.29730263298224896, 0.020468586944435086, 0.6248330952659308]
  delta_ship_m_s2: 1.2200851564317
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 3
  wind_kt: 13.5
  wind_m_s: 6.944994
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 7.864632111143307
  noise_command_m_s2: 0.8523901110789136
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.9866567119804563
  notes: 'sea model: sea state 3 (Hs 0.88 m, T1 5.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
  command_noise_bound: [0.019755, 0.067787]
  command_noise_from:
    profile: profile_beyond.yaml
    estimator_deck: [0.047, 0.047, 1.0]
    control_rate_hz: 50.0
K: [-14.79627938815178, -11.812080688563437]
K_integral: -6.7748203956557775
closed_loop_eigenvalues:
- [-10.459364502213525, 0.0]
- [-0.6763580931749555, 0.43619658053519633]
- [-0.6763580931749555, -0.43619658053519633]
P_nominal:
- [0.574818967649, -0.37782336332601524, -0.6075075081381303]
- [-0.37782336332601524, 0.423227563737922, 0.2237995292643189]
- [-0.6075075081381303, 0.2237995292643189, 0.9242595153271477]
P_noise:
- [0.49428135546430485, -0.23574500479387617, -0.47616740803525603]
- [-0.23574500479387617, 1.5278121326352032, -0.04007005799583055]
- [-0.47616740803525603, -0.04007005799583055, 0.9328211804281918]
P_noise_tight:
- [0.31049211741405386, -0.14633560485388947, -0.3039945707067292]
- [-0.14633560485388947, 0.9440280997423148, -0.023945523270764307]
- [-0.3039945707067292, -0.023945523270764307, 0.6112544099165371]
bounds:
  e1_max_m: 0.5572181955159521
  e2_max_m_s: 0.9716110846127245
  impulse_bound_n_s: 1.2145138557659056
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.7030514600399496, e2_max_m_s: 1.236046978328576, impulse_bound_n_s: 1.5450587229107198}
  nominal: {e1_max_m: 0.7581681658108576, e2_max_m_s: 0.6505594236792839}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: lyapunov
  solver_version: not installed
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T21:06:50+00:00'
  inputs_sha256: eef2f7b915e45353fe441cb31241eb4411c372b310aa1afb10157ca98ddf67e9
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 1.2200851564316983
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 3
    wind_kt: 13.5
    objective: integral-noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 3 (Hs 0.88 m, T1 5.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 0.88
    t1_s: 5.8
    estimator_profile: companion/data/profile_beyond.yaml
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 3 --objective integral-noise-optimal --estimator-profile companion/data/profile_beyond.yaml
    -o gains/files/ss3_beyond.yaml -q
