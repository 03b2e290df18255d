# Invariant-ellipsoid heave gains WITH INTEGRAL ACTION for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Schema 2").
# u_eq = K e + K_integral z, z_dot = e1; ellipsoids {x : x^T P^-1 x <= 1} of x = (e1, e2, z - z*).
# The companion re-checks every certificate below when it loads this file.
schema: shipdeck-gains/2.1
design:
  objective: integral-noise-optimal
  alpha: 0.39385602309385725
  tau: [1.4827583742958075, 0.04621951446129891]
  tau_noise: [0.39385602309385725, 0.39385602309385725, 0.39385602309385725]
  tau_noise_tight: [0.43529922414239275, 0.013568844681687073, 0.7227071171240501]
  delta_ship_m_s2: 2.69478606369046
  delta_wind_m_s2: 0.084
  u_max_m_s2: 9.80665
  control_bound: nominal
  noise_bound: [0.141, 0.141]
  sea_state: 5
  wind_kt: 24.5
  wind_m_s: 12.603878
  integral_limit_m_s2: 1.0896277777777783
  u_feedback_m_s2: 7.346274196419259
  noise_command_m_s2: 1.3707480258029623
  control_rate_hz: 50.0
  command_delay_s: 0.02
  phase_budget_rad: 0.35
  bandwidth_rad_s: 11.666666666666666
  discrete_spectral_radius: 0.984678296817909
  notes: 'sea model: sea state 5 (Hs 3.25 m, T1 7.5 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
    u_max = (T/W - 1) g with T/W = 2'
  command_noise_bound: [0.019755, 0.067787]
  command_noise_from:
    profile: profile_beyond.yaml
    estimator_deck: [0.047, 0.047, 1.0]
    control_rate_hz: 50.0
K: [-27.37099585881157, -18.581653942395224]
K_integral: -15.111986344935284
closed_loop_eigenvalues:
- [-17.026202997036023, 0.0]
- [-0.777725472679611, 0.5317098836199569]
- [-0.777725472679611, -0.5317098836199569]
P_nominal:
- [1.104119919644714, -0.8440874718365196, -0.9737139469459459]
- [-0.8440874718365196, 1.1121596599441, 0.3846671752100479]
- [-0.9737139469459459, 0.3846671752100479, 1.2736795660759619]
P_noise:
- [0.5522055219276397, -0.32623420619533205, -0.4553596871236774]
- [-0.32623420619533205, 2.5565224775014506, -0.01416705558425576]
- [-0.4553596871236774, -0.01416705558425576, 0.728050765719896]
P_noise_tight:
- [0.3608869901329141, -0.2114031212856147, -0.30140085931557986]
- [-0.2114031212856147, 1.6425256511568709, -0.007773222335337373]
- [-0.30140085931557986, -0.007773222335337373, 0.49104202313642753]
bounds:
  e1_max_m: 0.6007387037081214
  e2_max_m_s: 1.2816105692279816
  impulse_bound_n_s: 1.602013211534977
  mass_kg: 1.25
  from: {e1_max_m: P_noise_tight, e2_max_m_s: P_noise_tight}
  paper_form: {e1_max_m: 0.743105323576436, e2_max_m_s: 1.5989129049142892, impulse_bound_n_s: 1.9986411311428616}
  nominal: {e1_max_m: 1.0507711071611714, e2_max_m_s: 1.0545898064859625}
provenance:
  tool: synth-gains 0.1.0 (tools.synth_gains)
  gains_version: 0.1.0
  cvxpy_version: 1.9.4
  solver: lyapunov
  solver_version: not installed
  numpy_version: 2.4.6
  python_version: 3.11.7
  date_utc: '2026-12-17T21:14:50+00:00'
  inputs_sha256: 6dd7d38665dc518f019685c762f3dbb0573a3473b1264aab0d8f5a0ffebe2843
  inputs:
    alpha: 2.0
    delta_ship_m_s2: 2.694786063690456
    delta_wind_m_s2: 0.08399999999999999
    u_max_m_s2: 9.80665
    noise_bound: [0.141, 0.141]
    mass_kg: 1.25
    sea_state: 5
    wind_kt: 24.5
    objective: integral-noise-optimal
    control_bound: nominal
    solver: CLARABEL
    k_sigma: 3.0
    source: 'sea model: sea state 5 (Hs 3.25 m, T1 7.5 s), 3-sigma heave acceleration; vehicle vehicle_table1.yaml:
      u_max = (T/W - 1) g with T/W = 2'
    hs_m: 3.25
    t1_s: 7.5
    estimator_profile: companion/data/profile_beyond.yaml
    control_rate_hz: 50.0
    command_delay_s: 0.02
    hover_error: 0.1
  command: synth-gains --sea-state 5 --objective integral-noise-optimal --estimator-profile companion/data/profile_beyond.yaml
    -o gains/files/ss5_beyond.yaml -q
