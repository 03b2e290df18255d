# The landing profile of the ship campaign (issue 13; python -m tools.campaign --profile
# tools/campaign/ship_profile.yaml): the paper's profile (companion/data/profile_paper.yaml) with the
# ship-underway settings of tests/integration/test_ship_underway.py: the deck's attitude and the
# pad's acceleration (from ODOMETRY's velocity, 0.1 s) fed to the lateral law, the heading turned
# toward the ship's course before the descent (10 deg/s), the deck limits (roll 5 deg, pitch 3 deg
# over the 10 s window, the style of ship-helicopter operating limits) and a 20 s tracking phase
# (t0 = 20 s instead of 50 s: the campaign's budget; the descent is the paper's 30 s).
# The landing profile of the paper's Section IV.B, with the numbers the paper leaves out.
# Loaded by companion.profile.load_profile() (the default of `companion --profile`).
# Heights are above the deck's heave surface d_s, as the paper's H (e1 = h - d_s - H);
# the ship reports the pad, d_s = pad height - pad_above_deck_m.

# --- eq. 33 (paper: H0 = 10, Hf = 1, t0 = 50, dt = 30) ---
hover_height_m: 10.0
final_height_m: 1.0
track_duration_s: 20.0          # t0 (paper 50 s; the campaign: 20 s)
descent_duration_s: 30.0        # Delta t
pad_above_deck_m: 1.0           # "the landing pad ... is at 1 m above the sea level"

# --- control and telemetry ---
control_rate_hz: 50.0           # one tick per LOCAL_POSITION_NED
status_rate_hz: 5.0             # EXTENDED_SYS_STATE (landed state)
max_tick_dt_s: 0.1              # longest step integrated by the controller's states

# --- lateral law: the paper's planar gains (Section IV.B) ---
lateral_k1: [1.0, 1.0]
lateral_k2: [1.0, 1.0]
lateral_k3: [3.0, 3.0, 3.0]
lateral_k4: [3.0, 3.0, 3.0]
lateral_adaptation_1_s2: 1.0    # chosen: wind-estimate gain; closed-loop poles -0.43, -0.78 +- 1.30i (docs/control.md)
lateral_force_filter_s: 0.15     # chosen: tau = alpha2 / LPF(u + g) decouples the lean from the heave (docs/control.md)
lateral_transfer_speed_m_s: 0.5 # chosen: the (1, 1) m offset is removed along a smooth path, ~4 s
transfer_settle_s: 2.0          # chosen: tracking lasts at least the transfer's remaining time + 2 s (no descent beside the pad)
max_tilt_deg: 35.0              # as the vehicle file: margin over the 15 deg wind lean

# --- thrust ---
hover_thrust_fallback: 0.0      # 0: 1 / thrust_to_weight of the vehicle file, if MPC_THR_HOVER / MOT_THST_HOVER cannot be read

# --- phases ---
stream_before_engage_s: 1.0     # PX4 refuses OFFBOARD without a prior setpoint stream (>= 2 Hz)
engage_timeout_s: 3.0
max_engage_attempts: 3
setup_timeout_s: 30.0
climb_speed_m_s: 1.0
climb_min_duration_s: 2.0
climb_tolerance_m: 0.5
climb_timeout_s: 10.0
safe_height_m: 10.0             # wave-off back to H0
deck_mean_time_constant_s: 20.0 # mean deck height for flight on the vehicle's own state
retry_track_duration_s: 20.0
max_retries: 2
descent_timeout_s: 15.0

# --- wave-off ---
deck_timeout_s: 0.5
attitude_timeout_s: 0.2
invalid_input_timeout_s: 0.2
wave_off_v_margin: 1.0          # V > 2 (the measured e carries the noise n = E w_n as well)
wave_off_persist_s: 0.3
attraction_sigma: 1.05          # eq. 28, "sigma = 1.05"

# --- touchdown ---
touchdown_height_m: 0.25        # contact zone: landing gear 0.15 m (0.20 m at the lowest foot of a 15 deg lean) + noise
touchdown_force_m_s2: 2.5       # contact: the pad pushes with > 0.25 g (hover-thrust error and ground effect stay below)
touchdown_confirm_s: 0.1
touchdown_filter_s: 0.1         # low-pass of the contact observer and of the height above the pad (deck noise sigma 0.047 m)
final_sink_height_m: 0.25       # below pad + 0.25 m eq. 33 (0.07 m/s there, stopping at Hf) gives way to a steady sink
final_sink_rate_m_s: 0.15
final_sink_accel_m_s2: 0.5
touchdown_idle_s: 0.5
disarm_timeout_s: 5.0

# --- link ---
heartbeat_timeout_s: 3.0
command_timeout_s: 0.5
command_retries: 3
vehicle_system_id: 1
ship_system_id: 2

# --- faults and health (docs/safety.md) ---
autopilot_setpoint_timeout_s: 0.5  # set at setup: PX4 COM_OF_LOSS_T (default 1 s), ArduPilot GUID_TIMEOUT (default 3 s); 25 missed setpoints
offboard_loss_action: return    # set at setup: PX4 COM_OBL_RC_ACT=3, COM_FAIL_ACT_T=0, RTL_CONE_ANG=0, RTL_LAND_DELAY=-1 (climb clear, never land blind); leave: the autopilot's own
on_link_loss: resume            # after an autopilot-link outage: resume (re-engage, climb, track, land) or hold
link_gap_s: 0.5                 # a telemetry gap this long is an outage (10 % loss never makes one: 25 frames in a row)
link_settle_s: 1.5              # link back: wait this long without commanding (> PX4 COM_OF_LOSS_T = 1 s) before resuming
link_recovery_timeout_s: 60.0   # LINK_LOST this long (wall) without a usable link: FAILED
health_period_s: 5.0            # NAMED_VALUE_INT rx_bad and run.json counters
rx_budget_ms: 5.0               # input read per loop iteration at most (a flood cannot stall the ticks)

# --- beyond the paper (docs/control.md): off here, so that this profile reproduces the paper ---
relative_estimator: false       # true: the laws fly on steady-state Kalman estimates (companion/control/estimator.py)
estimator_vertical: [0.02, 0.02, 3.4e-3, 0.05, 8.0e-4, 0.01]  # sigmas (m, m/s); intensities of p, v, velocity bias, disturbance
estimator_lateral: [0.047, 0.047, 8.0e-3, 0.2, 5.0e-5, 0.01]
estimator_deck: [0.047, 0.047, 1.0]   # pad height / rate sigma (E / 3), heave jerk intensity; [0.047, 0.3, 100] keeps the worst case inside P_noise
estimator_reset_m: 0.5
touchdown_rule: sink            # predicted: hold above the pad, commit a slow sink at the predicted calmest moment
touchdown_sink_rate_m_s: 0.03
touchdown_max_wait_s: 8.0
touchdown_window_s: 2.0
touchdown_tolerance_m_s: 0.005
touchdown_max_closing_m_s: 0.12
touchdown_contact_spread_s: 0.0
touchdown_press_after_s: 1.0
touchdown_press_margin_m: 0.0    # as the paper's profile (predicted rule only)
touchdown_touch_force_m_s2: 0.6
deck_predictor: [0.2, 8, 40.0]  # sample (s), AR order, history (s)

# --- the ship underway (issue 13) ---
deck_source: odometry
odometry_accel_filter_s: 0.1
align_heading_rate_deg_s: 10.0
deck_max_roll_deg: 5.0
deck_max_pitch_deg: 3.0
deck_limit_window_s: 10.0
pad_accel_lead_s: 0.3           # the pad's acceleration fed forward 0.3 s ahead (docs/control.md section 11: beam seas)
deck_limits_commit_height_m: 0.5 # below 0.5 m above the pad the descent is committed: no deck-limits wave-off (docs/world.md, the deck strikes in HOLD)
