# Invariant-ellipsoid heave gains for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Gain file format").
# u_eq = K e with e = (e1 [m], e2 [m/s]); ellipsoids {e : e^T P^-1 e <= 1} (P is the SDP variable).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/1
design:
  objective: noise-optimal
  alpha: 0.6781959784972288
  tau: [2.5843617403638093, 0.0857909727798172]
  tau_noise: [0.6781959784972288, 0.6781959784972288, 0.6781959784972288]
  tau_noise_tight: [0.7198185020864428, 0.023895234383950255, 1.2908741990365888]
  delta_ship_m_s2: 2.53041059165645
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 6
  wind_kt: 37.5
  wind_m_s: 19.29165
  notes: 'sea model: sea state 6 (Hs 5 m, T1 9.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-25.27689633833883, -19.921192891577682]
closed_loop_eigenvalues:
- [-18.559235013464683, 0.0]
- [-1.361957878112996, 0.0]
P_nominal:
- [0.16024125644173717, -0.21393431282272418]
- [-0.21393431282272418, 0.35981220215246695]
P_noise:
- [0.18408310624313962, -0.18726663354506307]
- [-0.18726663354506307, 1.3034852984705871]
P_noise_tight:
- [0.11624681923189577, -0.11825718797513811]
- [-0.11825718797513811, 0.8231391948591525]
bounds:
  e1_max_m: 0.3409498778880787
  e2_max_m_s: 0.9072701884549897
  impulse_bound_n_s: 1.134087735568737
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.4290490720688481, e2_max_m_s: 1.1417028065440618, impulse_bound_n_s: 1.4271285081800773}
  nominal: {e1_max_m: 0.40030145695680047, e2_max_m_s: 0.5998434813786567}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.3
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-13T13:07:49+00:00'
  inputs_sha256: 43533dee6ca6ba713d1377aa4ec83ce5ddc6879dce89bea237944943da6d2d56
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.5304105916564534
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 6
    wind_kt: 37.5
    objective: noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 6 (Hs 5 m, T1 9.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 5.0
    t1_s: 9.6
  command: synth-gains --sea-state 6 --objective noise-optimal --output gains/files/ss6.yaml -q
