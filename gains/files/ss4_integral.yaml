# Invariant-ellipsoid heave gains WITH INTEGRAL ACTION for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Schema 2").
# u_eq = K e + K_integral z, z_dot = e1; ellipsoids {x : x^T P^-1 x <= 1} of x = (e1, e2, z - z*).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/2
design:
  objective: integral
  alpha: 0.4790739506674438
  tau: [0.4790739506674438, 0.4790739506674438]
  tau_noise: [0.4790739506674438, 0.4790739506674438, 0.4790739506674438]
  tau_noise_tight: [0.49716006294449405, 0.022022774603102997, 0.5716632616675137]
  delta_ship_m_s2: 1.89628444393975
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 4
  wind_kt: 19.0
  wind_m_s: 9.774436
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 6.406351597764757
  noise_command_m_s2: 2.309878627464338
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.979838812608414
  notes: 'sea model: sea state 4 (Hs 1.88 m, T1 6.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-14.095057897157474, -8.348840074736493]
K_integral: -6.720161279404795
closed_loop_eigenvalues:
- [-6.272535287023794, 0.0]
- [-1.1181370377358073, 0.0]
- [-0.9581677499768878, 0.0]
P_nominal:
- [0.15788667764372066, -0.07563939449093557, -0.15558832053290797]
- [-0.07563939449093557, 0.6208157751817462, -0.008810054273064033]
- [-0.15558832053290797, -0.008810054273064033, 0.324768900619618]
P_noise:
- [1.9717540510710256, -1.4169240044866995, -2.2774643395868344]
- [-1.4169240044866995, 2.693822069044508, 1.3014674649392306]
- [-2.2774643395868344, 1.3014674649392306, 3.1403849450903616]
P_noise_tight:
- [0.4166711727516966, -0.2272620617257867, -0.4103640725045643]
- [-0.2272620617257867, 1.465824878637305, 0.030972874997934115]
- [-0.4103640725045643, 0.030972874997934115, 0.7204963917050738]
bounds:
  e1_max_m: 0.6455007147569215
  e2_max_m_s: 1.2107125499627502
  impulse_bound_n_s: 1.5133906874534377
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 1.4041916005556456, e2_max_m_s: 1.6412867114080063, impulse_bound_n_s: 2.051608389260008}
  nominal: {e1_max_m: 0.3973495660545267, e2_max_m_s: 0.7879186348740245}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T17:45:09+00:00'
  inputs_sha256: 8f028e48f0bd20859f88c0afbe8aba4d61da054d8bf284fca62736f7b5a318da
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 1.8962844439397508
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 4
    wind_kt: 19.0
    objective: integral
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 4 (Hs 1.88 m, T1 6.8 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 1.88
    t1_s: 6.8
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 4 --output /tmp/regen/ss4_integral.yaml -q
