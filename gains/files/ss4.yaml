# Invariant-ellipsoid heave gains for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Gain file format").
# u_eq = K e with e = (e1 [m], e2 [m/s]); ellipsoids {e : e^T P^-1 e <= 1} (P is the SDP variable).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/1
design:
  objective: noise-optimal
  alpha: 0.6337207406801223
  tau: [2.4525050559935146, 0.10863898892480743]
  tau_noise: [0.6337207406801223, 0.6337207406801223, 0.6337207406801223]
  tau_noise_tight: [0.6416878957162058, 0.028424946169032572, 1.2310493801525046]
  delta_ship_m_s2: 1.89628444393975
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 4
  wind_kt: 19.0
  wind_m_s: 9.774436
  notes: 'sea model: sea state 4 (Hs 1.88 m, T1 6.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-19.880999939666538, -16.444931726364345]
closed_loop_eigenvalues:
- [-15.131007310660765, 0.0]
- [-1.3139244157035783, 0.0]
P_nominal:
- [0.11936933168282131, -0.1528610264926689]
- [-0.1528610264926689, 0.25089163939209475]
P_noise:
- [0.17728300212260098, -0.16852187312269556]
- [-0.16852187312269556, 1.0736200753699205]
P_noise_tight:
- [0.11078093380300802, -0.10530626313417146]
- [-0.10530626313417146, 0.6708857198684499]
bounds:
  e1_max_m: 0.33283769889092796
  e2_max_m_s: 0.8190761380167596
  impulse_bound_n_s: 1.0238451725209494
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.4210498808010768, e2_max_m_s: 1.036156395227053, impulse_bound_n_s: 1.2951954940338162}
  nominal: {e1_max_m: 0.3454986710290234, e2_max_m_s: 0.5008908457858805}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.3
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-13T13:07:47+00:00'
  inputs_sha256: a3725310bd7a9722fdc8a62d06a25926a51bd60dd3821962fdec4069b6a6ed34
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 1.8962844439397508
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 4
    wind_kt: 19.0
    objective: noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 4 (Hs 1.88 m, T1 6.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 1.88
    t1_s: 6.8
  command: synth-gains --sea-state 4 --objective noise-optimal --output gains/files/ss4.yaml -q
