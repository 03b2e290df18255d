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
  tau_noise_tight: [0.7576766533146164, 0.02515197896776702, 0.6938752139922296]
  delta_ship_m_s2: 2.53041059165645
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 6
  wind_kt: 37.5
  wind_m_s: 19.29165
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 6.276532663302951
  noise_command_m_s2: 2.438110335958918
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.9656791013934551
  notes: 'sea model: sea state 6 (Hs 5 m, T1 9.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
K: [-15.86432805902888, -6.8790431515359245]
K_integral: -12.234748371383498
closed_loop_eigenvalues:
- [-2.4005602091497007, 0.353951238288043]
- [-2.4005602091497007, -0.353951238288043]
- [-2.0779227332365227, 0.0]
P_nominal:
- [0.5723951861145722, -0.5947111263905489, -0.36573769519253363]
- [-0.5947111263905489, 1.7507070399923754, 0.18759819789724005]
- [-0.36573769519253363, 0.18759819789724005, 0.35201375491091846]
P_noise:
- [17.167196931633153, -26.75474014102321, -10.128628557743195]
- [-26.75474014102321, 47.77128714551832, 14.4033414767692]
- [-10.128628557743195, 14.4033414767692, 6.4929023100484455]
P_noise_tight:
- [0.3940641700247594, -0.2909580377772875, -0.1866434884506115]
- [-0.2909580377772875, 2.3961731095653183, -0.11844701274762998]
- [-0.1866434884506115, -0.11844701274762998, 0.23338115618546473]
bounds:
  e1_max_m: 0.6277453066529127
  e2_max_m_s: 1.547957722150485
  impulse_bound_n_s: 1.9349471526881064
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 4.143331622213355, e2_max_m_s: 6.9116775927062974, impulse_bound_n_s: 8.639596990882872}
  nominal: {e1_max_m: 0.7565680313855273, e2_max_m_s: 1.3231428645434988}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: CLARABEL
  solver_version: 0.11.1
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T17:44:16+00:00'
  inputs_sha256: 73abfcfbd2bc26d37b574da3cf5981c2089f9fc91e8f53e35667bcf900162aac
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.5304105916564534
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 6
    wind_kt: 37.5
    objective: integral
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 6 (Hs 5 m, T1 9.6 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 5.0
    t1_s: 9.6
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 6 --output /tmp/regen/ss6_integral.yaml -q
