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
  tau_noise_tight: [0.7595415900750218, 0.024542685567084162, 0.6407125818065513]
  delta_ship_m_s2: 2.59961325944254
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 7
  wind_kt: 51.5
  wind_m_s: 26.493866
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 6.412736135525173
  noise_command_m_s2: 2.3041676592338343
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.9665749548669792
  notes: 'sea model: sea state 7 (Hs 7.5 m, T1 11.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-14.91965425406642, -6.667254668975173]
K_integral: -11.186509093137566
closed_loop_eigenvalues:
- [-2.293851371501332, 0.34283241463916725]
- [-2.293851371501332, -0.34283241463916725]
- [-2.079551925972513, 0.0]
P_nominal:
- [0.7649685958998902, -0.7947923839528285, -0.504479302746987]
- [-0.7947923839528285, 2.122179250538959, 0.28332622421854536]
- [-0.504479302746987, 0.28332622421854536, 0.4855492229374563]
P_noise:
- [26.38112298711755, -41.11446341295961, -15.741480782303473]
- [-41.11446341295961, 71.53658946848859, 22.684455912299676]
- [-15.741480782303473, 22.684455912299676, 10.094392699388349]
P_noise_tight:
- [0.4353642360145878, -0.31015279765955994, -0.21241110467812763]
- [-0.31015279765955994, 2.49338216510099, -0.13272156158199394]
- [-0.21241110467812763, -0.13272156158199394, 0.27638515156734095]
bounds:
  e1_max_m: 0.6598213667460215
  e2_max_m_s: 1.5790447001592418
  impulse_bound_n_s: 1.9738058751990524
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 5.13625573614842, e2_max_m_s: 8.45793056654455, impulse_bound_n_s: 10.572413208180686}
  nominal: {e1_max_m: 0.8746248315134267, e2_max_m_s: 1.456770143344158}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T17:45:35+00:00'
  inputs_sha256: f2c4d232ac3d382f53f64b8e653e744d7708797a94e64b0b003e195f47801009
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.599613259442539
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 7
    wind_kt: 51.5
    objective: integral
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 7 (Hs 7.5 m, T1 11.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 7.5
    t1_s: 11.6
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 7 --output /tmp/regen/ss7_integral.yaml -q
