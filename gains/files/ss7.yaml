# Invariant-ellipsoid heave gains for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Gain file format").
# u_eq = K e with e = (e1 [m], e2 [m/s]); ellipsoids {e : e^T P^-1 e <= 1} (P is the SDP variable).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/1
design:
  objective: noise-optimal
  alpha: 0.6824804431641236
  tau: [2.5968554243302036, 0.0839108874565881]
  tau_noise: [0.6824804431641236, 0.6824804431641236, 0.6824804431641236]
  tau_noise_tight: [0.7273018311440532, 0.023500939454817724, 1.2966385892323364]
  delta_ship_m_s2: 2.59961325944254
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 7
  wind_kt: 51.5
  wind_m_s: 26.493866
  notes: 'sea model: sea state 7 (Hs 7.5 m, T1 11.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-25.86088414069032, -20.288485764118466]
closed_loop_eigenvalues:
- [-18.921758447953668, 0.0]
- [-1.3667273161647984, 0.0]
P_nominal:
- [0.16470644399536033, -0.22076974319847992]
- [-0.22076974319847992, 0.3722025635869686]
P_noise:
- [0.18478134128776497, -0.1891644775358024]
- [-0.1891644775358024, 1.3280512182208473]
P_noise_tight:
- [0.11679169409167578, -0.11956207248402556]
- [-0.11956207248402556, 0.8393993962500544]
bounds:
  e1_max_m: 0.34174799793367594
  e2_max_m_s: 0.9161874241933549
  impulse_bound_n_s: 1.1452342802416935
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.4298620026098666, e2_max_m_s: 1.152411045686758, impulse_bound_n_s: 1.4405138071084476}
  nominal: {e1_max_m: 0.4058404169071389, e2_max_m_s: 0.6100840627216618}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.3
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-13T13:07:51+00:00'
  inputs_sha256: a1fd8e677c66483c672cd6b885fd02cb4be3fd1866fbf862e772c05188f65156
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.599613259442539
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 7
    wind_kt: 51.5
    objective: noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 7 (Hs 7.5 m, T1 11.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 7.5
    t1_s: 11.6
  command: synth-gains --sea-state 7 --objective noise-optimal --output gains/files/ss7.yaml -q
