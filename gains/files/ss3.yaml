# Invariant-ellipsoid heave gains for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Gain file format").
# u_eq = K e with e = (e1 [m], e2 [m/s]); ellipsoids {e : e^T P^-1 e <= 1} (P is the SDP variable).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/1
design:
  objective: noise-optimal
  alpha: 0.5705645335090633
  tau: [2.255217542361837, 0.15526643575636292]
  tau_noise: [0.5705645335090633, 0.5705645335090633, 0.5705645335090633]
  tau_noise_tight: [0.5293202135165729, 0.036442454611471366, 1.145930932456611]
  delta_ship_m_s2: 1.2200851564317
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 3
  wind_kt: 13.5
  wind_m_s: 6.944994
  notes: 'sea model: sea state 3 (Hs 0.88 m, T1 5.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-14.00528330514597, -12.441191486920617]
closed_loop_eigenvalues:
- [-11.189552183036987, 0.0]
- [-1.2516393038836302, 0.0]
P_nominal:
- [0.07591632551055341, -0.09149754316039747]
- [-0.09149754316039747, 0.14544455304500847]
P_noise:
- [0.16919018299463687, -0.1448008767519721]
- [-0.1448008767519721, 0.8159157442311801]
P_noise_tight:
- [0.1036182664035898, -0.08868136175335034]
- [-0.08868136175335034, 0.4996966930803962]
bounds:
  e1_max_m: 0.32189791301527537
  e2_max_m_s: 0.706892278271871
  impulse_bound_n_s: 0.8836153478398387
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.41132734287260414, e2_max_m_s: 0.9032805456950681, impulse_bound_n_s: 1.1291006821188352}
  nominal: {e1_max_m: 0.27552917361062407, e2_max_m_s: 0.38137193531381997}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.3
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-13T13:07:45+00:00'
  inputs_sha256: 11f88dcd9171a42a3857db4615cf726c064fa71f9c3566a97bb54c71f6d2c418
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 1.2200851564316983
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 3
    wind_kt: 13.5
    objective: noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 3 (Hs 0.88 m, T1 5.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 0.88
    t1_s: 5.8
  command: synth-gains --sea-state 3 --objective noise-optimal --output gains/files/ss3.yaml -q
