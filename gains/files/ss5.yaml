# Invariant-ellipsoid heave gains for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Gain file format").
# u_eq = K e with e = (e1 [m], e2 [m/s]); ellipsoids {e : e^T P^-1 e <= 1} (P is the SDP variable).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/1
design:
  objective: noise-optimal
  alpha: 0.6882230220762318
  tau: [2.6135530050118336, 0.08146785950063154]
  tau_noise: [0.6882230220762318, 0.6882230220762318, 0.6882230220762318]
  tau_noise_tight: [0.7373200913261525, 0.022983229914206326, 1.30436574504293]
  delta_ship_m_s2: 2.69478606369046
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 5
  wind_kt: 24.5
  wind_m_s: 12.603878
  notes: 'sea model: sea state 5 (Hs 3.25 m, T1 7.5 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-26.6626869613196, -20.790255723619538]
closed_loop_eigenvalues:
- [-19.41710083350804, 0.0]
- [-1.373154890111497, 0.0]
P_nominal:
- [0.17084884306824588, -0.23022059837336922]
- [-0.23022059837336922, 0.389393423461977]
P_noise:
- [0.1857286121223764, -0.19173406008132932]
- [-0.19173406008132932, 1.3616910875529595]
P_noise_tight:
- [0.11752704886352622, -0.12132723112004365]
- [-0.12132723112004365, 0.8616633331028732]
bounds:
  e1_max_m: 0.34282218257214075
  e2_max_m_s: 0.928258225443154
  impulse_bound_n_s: 1.1603227818039423
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.43096242541824503, e2_max_m_s: 1.1669152015262119, impulse_bound_n_s: 1.4586440019077649}
  nominal: {e1_max_m: 0.41333865421497407, e2_max_m_s: 0.6240139609511769}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.3
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-13T13:07:48+00:00'
  inputs_sha256: 2737973b508ad18f246718af5d63a3900177782c90b65ee43b660ff3da00cd54
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.694786063690456
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 5
    wind_kt: 24.5
    objective: noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 5 (Hs 3.25 m, T1 7.5 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 3.25
    t1_s: 7.5
  command: synth-gains --sea-state 5 --objective noise-optimal --output gains/files/ss5.yaml -q
