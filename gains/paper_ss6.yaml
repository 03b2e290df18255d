# Invariant-ellipsoid heave gains for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Gain file format").
# u_eq = K e with e = (e1 [m], e2 [m/s]); ellipsoids {e : e^T P^-1 e <= 1} (P is the SDP variable).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/1
design:
  objective: nominal
  alpha: 2.0
  tau: [2.0, 2.0]
  tau_noise: [2.0, 2.0, 2.0]
  tau_noise_tight: [1.3631279391695006, 0.03823385431088488, 1.5561549759627242]
  delta_ship_m_s2: 2.9948
  delta_wind_m_s2: 0.084
  u_max_m_s2: 6.1184
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 6
  wind_kt: 30.0
  wind_m_s: 15.43332
  notes: paper Section IV.B (recovered bounds, docs/reproduction.md)
K: [-22.305321241548864, -9.508333440992157]
closed_loop_eigenvalues:
- [-5.298941871107389, 0.0]
- [-4.209391569884768, 0.0]
P_nominal:
- [0.0558919623075175, -0.11178390856247133]
- [-0.11178390856247133, 0.6309451948444493]
P_noise:
- [0.5296292155999067, -1.5888876467997202]
- [-1.5888876467997202, 6.239202127618671]
P_noise_tight:
- [0.10445196101040653, -0.15445921314474753]
- [-0.15445921314474753, 1.3180005561038945]
bounds:
  e1_max_m: 0.3231902860706159
  e2_max_m_s: 1.1480420532819757
  impulse_bound_n_s: 1.4350525666024696
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.7277562886021025, e2_max_m_s: 2.49783949196474, impulse_bound_n_s: 3.122299364955925}
  nominal: {e1_max_m: 0.2364148098311895, e2_max_m_s: 0.7943205869448742}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.3
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-13T13:05:27+00:00'
  inputs_sha256: df88f4defe27af49e6b2258ad3eb7374fe2c5bb18b0158683b4ad3bc0888d5a9
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.9948
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 6.1184
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 6
    wind_kt: 30.0
    objective: nominal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: paper Section IV.B (recovered bounds, docs/reproduction.md)
  command: synth-gains --output gains/paper_ss6.yaml
