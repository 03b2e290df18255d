"""The landing profile: every number of the landing procedure, with its unit, in one frozen dataclass.

The paper's Section IV.B profile ships as ``companion/data/profile_paper.yaml`` and is the
default (:func:`load_profile`). The heights follow the paper's convention: ``H`` is the height
of the vehicle above the deck's heave surface ``d_s`` (``e_1 = h - d_s - H``, Section II.C). The
ship reports the landing pad, which sits ``pad_above_deck_m`` above that surface (paper: the pad
is 1 m above the sea level that heaves as ``d_s``), so ``d_s = h_pad - pad_above_deck_m`` and
``H = H_f = pad_above_deck_m`` puts the vehicle's reference point on the pad.

Times of the landing (``track_duration_s``, ``descent_duration_s``, ...) run on the telemetry
clock (LOCAL_POSITION_NED ``time_boot_ms``), so a lockstep simulation faster than real time
flies the same profile. Link timeouts (``heartbeat_timeout_s``, ``command_timeout_s``) run on
the wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from companion.params import DATA_DIR, load_params, param

PAPER_PROFILE_PATH: Path = DATA_DIR / "profile_paper.yaml"
BEYOND_PROFILE_PATH: Path = DATA_DIR / "profile_beyond.yaml"
"""The paper's profile with issue 14's relative-state estimator and predicted touchdown rule on."""


@dataclass(frozen=True)
class LandingProfile:
    """The landing procedure (see ``companion/data/profile_paper.yaml`` for the paper's values)."""

    # --- the paper's reference, eq. 33 ---
    hover_height_m: float = param("m", gt=0.0, doc="H0: tracking height above the deck surface d_s")
    final_height_m: float = param("m", ge=0.0, doc="Hf: final height above d_s (pad level = pad_above_deck_m)")
    track_duration_s: float = param("s", ge=0.0, doc="t0 of eq. 33, counted from the start of tracking")
    descent_duration_s: float = param("s", gt=0.0, doc="Delta t of eq. 33")
    pad_above_deck_m: float = param("m", ge=0.0, doc="pad surface above the heave surface d_s")

    # --- control and telemetry ---
    control_rate_hz: float = param("Hz", ge=2.0, le=1000.0, doc="requested LOCAL_POSITION_NED / ATTITUDE_QUATERNION rate")
    status_rate_hz: float = param("Hz", gt=0.0, le=50.0, doc="requested EXTENDED_SYS_STATE rate")
    max_tick_dt_s: float = param("s", gt=0.0, doc="longest step the controller integrates over between ticks")

    # --- lateral law (paper Section IV.B planar gains, Remark 1) ---
    lateral_k1: tuple[float, float] = param("1/s", gt=0.0, length=2, doc="K1 (planar, diag)")
    lateral_k2: tuple[float, float] = param("1/s", gt=0.0, length=2, doc="K2 (planar, diag)")
    lateral_k3: tuple[float, float, float] = param("1/s", gt=0.0, length=3, doc="K3 (diag: north, east thrust-vector, yaw)")
    lateral_k4: tuple[float, float, float] = param("1/s", gt=0.0, length=3, doc="K4 (diag, rate step; closed by the autopilot)")
    lateral_adaptation_1_s2: float = param("1/s^2", ge=0.0, doc="gamma of the wind estimate d_hat_dot = gamma z2")
    lateral_force_filter_s: float = param("s", ge=0.0, doc="low-pass of u + g that converts the lateral accelerations to tilt (0: use g)")
    lateral_transfer_speed_m_s: float = param("m/s", ge=0.0, doc="mean speed of the smooth move over the pad (0: step)")
    max_tilt_deg: float = param("deg", gt=0.0, lt=90.0, doc="tilt limit of the attitude setpoint and of the 1/cos division")

    # --- thrust ---
    hover_thrust_fallback: float = param("-", ge=0.0, lt=1.0, doc="hover thrust if the autopilot's parameter cannot be read (0: 1 / thrust_to_weight of the vehicle)")

    # --- phases ---
    stream_before_engage_s: float = param("s", ge=0.0, doc="setpoints streamed before asking for offboard / guided")
    engage_timeout_s: float = param("s", gt=0.0, doc="time for the mode switch and arming to show in HEARTBEAT")
    max_engage_attempts: int = param("-", ge=1, doc="mode-switch attempts before FAILED")
    setup_timeout_s: float = param("s", gt=0.0, doc="time after the first HEARTBEAT for setup, telemetry and deck")
    climb_speed_m_s: float = param("m/s", gt=0.0, doc="mean speed of the smooth climb to H0")
    climb_min_duration_s: float = param("s", gt=0.0, doc="shortest climb (also the re-acquisition of the deck)")
    climb_tolerance_m: float = param("m", gt=0.0, doc="|e1| that ends the climb once its reference is done")
    climb_timeout_s: float = param("s", gt=0.0, doc="extra time after the climb reference for |e1| to settle")
    safe_height_m: float = param("m", gt=0.0, doc="wave-off / hold height above the (mean) deck surface")
    deck_mean_time_constant_s: float = param("s", gt=0.0, doc="low-pass of d_s used when flying on the vehicle's own state")
    retry_track_duration_s: float = param("s", ge=0.0, doc="t0 of eq. 33 for a retry after a wave-off")
    max_retries: int = param("-", ge=0, doc="landing attempts after the first, before HOLD")
    descent_timeout_s: float = param("s", gt=0.0, doc="time after t0 + Delta t without contact before a wave-off")

    # --- wave-off rules ---
    deck_timeout_s: float = param("s", gt=0.0, doc="deck ODOMETRY age (telemetry clock) that makes the deck stale")
    attitude_timeout_s: float = param("s", gt=0.0, doc="ATTITUDE_QUATERNION age (telemetry clock) that makes a tick invalid")
    invalid_input_timeout_s: float = param("s", ge=0.0, doc="invalid ticks in a row (duration) that cause a wave-off")
    wave_off_v_margin: float = param("-", ge=0.0, doc="wave-off when V (P_noise) > 1 + margin during the descent")
    wave_off_persist_s: float = param("s", ge=0.0, doc="how long V must stay above 1 + margin")
    attraction_sigma: float = param("-", gt=1.0, doc="sigma of eq. 28")

    # --- touchdown ---
    touchdown_height_m: float = param("m", gt=0.0, doc="contact zone: height of the vehicle's position above the pad")
    touchdown_force_m_s2: float = param("m/s^2", gt=0.0, doc="contact: the pad's push on the vehicle (observed acceleration minus the thrust's) above this")
    touchdown_confirm_s: float = param("s", ge=0.0, doc="contact must hold this long (or EXTENDED_SYS_STATE says on ground)")
    touchdown_filter_s: float = param("s", ge=0.0, doc="low-pass of the contact observer and of the height above the pad")
    final_sink_height_m: float = param("m", ge=0.0, doc="height above the pad below which eq. 33 gives way to a steady sink (0: pure eq. 33)")
    final_sink_rate_m_s: float = param("m/s", gt=0.0, doc="the reference's sink rate through the pad")
    final_sink_accel_m_s2: float = param("m/s^2", gt=0.0, doc="acceleration from the sigmoid's rate to the sink rate")
    touchdown_idle_s: float = param("s", ge=0.0, doc="idle thrust before the disarm command")
    disarm_timeout_s: float = param("s", gt=0.0, doc="time for the disarm to show in HEARTBEAT")

    # --- link ---
    heartbeat_timeout_s: float = param("s", gt=0.0, doc="wall time without any autopilot message: link lost")
    command_timeout_s: float = param("s", gt=0.0, doc="COMMAND_ACK / PARAM_VALUE wait per attempt (wall)")
    command_retries: int = param("-", ge=0, doc="resends of a COMMAND_LONG / PARAM_* without an answer")
    vehicle_system_id: int = param("-", ge=1, le=255, doc="the vehicle's MAVLink system id (also the companion's)")
    ship_system_id: int = param("-", ge=1, le=255, doc="the ship deck reference's system id")

    # --- faults and health (docs/safety.md; defaults so that older profile files still load) ---
    transfer_settle_s: float = param("s", default=2.0, ge=0.0, doc="time over the pad after the lateral transfer before the descent may start: tracking lasts at least the transfer's remaining time plus this (a long transfer, e.g. after a drift in an autopilot failsafe, delays the descent instead of landing beside the pad)")
    autopilot_setpoint_timeout_s: float = param("s", default=0.5, ge=0.0, le=5.0, doc="set at setup: how long the autopilot flies the last setpoint once the stream stops (PX4 COM_OF_LOSS_T, ArduPilot GUID_TIMEOUT; 0: leave the autopilot's value)")
    offboard_loss_action: str = param("-", default="return", choices=("return", "leave"),
                                      doc="set at setup: what the autopilot does when the companion's setpoints stop (a killed companion, a lost link): return (PX4: Return at once, climb to RTL_RETURN_ALT, loiter, never land by itself) or leave (the autopilot's own settings; PX4's default holds 5 s low over the deck, then lands blind)")
    on_link_loss: str = param("-", default="resume", choices=("resume", "hold"),
                              doc="after an autopilot-link outage: resume (re-engage, climb, track, land) or hold (no resume: the vehicle is left to the autopilot, in the Return set up at start, else in its hold mode)")
    link_gap_s: float = param("s", default=0.5, gt=0.0, doc="telemetry-clock gap between two LOCAL_POSITION_NED that counts as an autopilot-link outage")
    link_settle_s: float = param("s", default=1.5, ge=0.0, doc="once the link is back, time without commanding before resuming (above the autopilot's offboard-loss timeout, PX4 COM_OF_LOSS_T = 1 s)")
    link_recovery_timeout_s: float = param("s", default=60.0, gt=0.0, doc="wall time in LINK_LOST without a usable link before giving up (FAILED)")
    health_period_s: float = param("s", default=5.0, gt=0.0, doc="period of the NAMED_VALUE_INT rx_bad health message and of the run.json counters (wall)")
    rx_budget_ms: float = param("ms", default=5.0, gt=0.0, le=1000.0, doc="longest time one loop iteration spends reading input before it ticks (a flood cannot stall the loop)")

    # --- relative-state estimation (companion/control/estimator.py, docs/control.md; off: the paper's raw e) ---
    relative_estimator: bool = param("-", default=False, doc="the laws fly on steady-state Kalman estimates of the vehicle and the deck (true) or on the raw telemetry and deck data (false, the paper's)")
    estimator_vertical: tuple[float, float, float, float, float, float] = param(
        "m, m/s, m^2/s, m^2/s^3, m^2/s^3, m^2/s^5", default=(0.02, 0.02, 3.4e-3, 0.05, 8e-4, 0.01), ge=0.0, length=6,
        doc="vertical channel: reported position and velocity sigmas, then the intensities driving position, velocity, velocity bias and acceleration disturbance")
    estimator_lateral: tuple[float, float, float, float, float, float] = param(
        "m, m/s, m^2/s, m^2/s^3, m^2/s^3, m^2/s^5", default=(0.047, 0.047, 8e-3, 0.2, 5e-5, 0.01), ge=0.0, length=6,
        doc="north and east channels: as estimator_vertical")
    estimator_deck: tuple[float, float, float] = param(
        "m, m/s, m^2/s^5", default=(0.047, 0.047, 1.0), ge=0.0, length=3,
        doc="deck filter: the pad height and rate sigmas (E / 3) and the intensity of the heave's jerk")
    estimator_reset_m: float = param("m", default=0.5, gt=0.0, doc="a pad height this far from the deck filter's prediction restarts it (the frozen / live pad switch)")

    # --- the pad sensor (companion/pad_sensor.py, companion/control/estimator.py PadBias, docs/control.md "The pad sensor") ---
    pad_sensor: bool = param("-", default=False, doc="fuse a downward camera's LANDING_TARGET (companion --pad-sensor URL) into the relative state: the autopilot's own position error removed (needs relative_estimator; false: the paper's)")
    pad_sensor_noise: tuple[float, float, float] = param("rad, m, -", default=(0.002, 0.005, 0.005), ge=0.0, length=3, doc="the camera's noise: sigma of each angle, and of the range a + b * distance")
    pad_sensor_extra_sigma_m: tuple[float, float] = param("m", default=(0.02, 0.05), ge=0.0, length=2, doc="horizontal and vertical sigma of the rest of the fix's pseudo-measurement (the filtered position, the deck data)")
    pad_sensor_bias_psd_m2_s: tuple[float, float] = param("m^2/s", default=(8.3e-3, 3.4e-3), gt=0.0, length=2, doc="intensity of the autopilot's position error as a random walk, horizontal and vertical (2 sigma^2 / tau of its EKF's wander)")
    pad_sensor_gate_sigma: float = param("-", default=5.0, gt=0.0, doc="a fix whose innovation exceeds this many sigmas on an axis is refused (counted)")
    pad_sensor_max_age_s: float = param("s", default=0.5, gt=0.0, le=5.0, doc="a fix captured longer ago than this (telemetry clock) is refused as stale")

    # --- the touchdown moment (companion/control/touchdown.py, predictor.py, docs/control.md; sink: the paper's eq. 33 + steady sink) ---
    touchdown_rule: str = param("-", default="sink", choices=("sink", "predicted"), doc="sink: eq. 33 then the steady sink at final_sink_rate_m_s; predicted: hold at the top of the contact zone and commit a slow sink when the predicted closing speed at contact is smallest")
    touchdown_sink_rate_m_s: float = param("m/s", default=0.03, gt=0.0, doc="predicted: the sink rate after the commit")
    touchdown_max_wait_s: float = param("s", default=8.0, ge=0.0, doc="predicted: longest wait in the hold; then commit if the predicted closing speed is at most touchdown_max_closing_m_s, else wave off")
    touchdown_window_s: float = param("s", default=2.0, ge=0.0, doc="predicted: how far ahead the commit times are compared")
    touchdown_tolerance_m_s: float = param("m/s", default=0.005, ge=0.0, doc="predicted: commit when the closing speed now is within this of the smallest in the window")
    touchdown_max_closing_m_s: float = param("m/s", default=0.12, gt=0.0, doc="predicted: at the end of the wait, the largest predicted closing speed still committed")
    touchdown_press_after_s: float = param("s", default=1.0, ge=0.0, doc="predicted: this long after the predicted contact the sink speeds up to final_sink_rate_m_s (the pad holds the vehicle; the contact detector's push builds)")
    touchdown_press_margin_m: float = param("m", default=0.02, ge=0.0, doc="predicted: the sink speeds up as soon as the estimated height above the deck is within this of pad_above_deck_m + the gear's height")
    touchdown_touch_force_m_s2: float = param("m/s^2", default=0.0, ge=0.0, doc="predicted: the sink also speeds up as soon as the contact detector's low-passed push reaches this (the pad touched; 0: off)")
    touchdown_touch_sigma: float = param("-", default=0.0, ge=0.0, doc="predicted: the touch trigger's threshold is at least this many times the push's rms over the descent before the commit (its noise in this sea and wind; 0: touchdown_touch_force_m_s2 alone)")
    touchdown_speed_gain_1_s: float = param("1/s", default=0.0, ge=0.0, doc="predicted: after the commit the reference follows the heave error's slow part (its rate low-passed at this), so the closing speed at contact loses it (0: off; docs/control.md section 10)")
    touchdown_contact_spread_s: float = param("s", default=0.0, ge=0.0, doc="predicted: the closing speed of a commit is the worst over the contact time +- this (a quiescent deck wins over a lucky instant)")
    deck_predictor: tuple[float, float, float] = param("s, -, s", default=(0.2, 8.0, 40.0), gt=0.0, length=3, doc="deck heave predictor: sample (bin) time, autoregression order, history kept")

    # --- the ship underway (issue 13: companion/deck_source.py, docs/mavlink.md "Deck sources", docs/safety.md) ---
    deck_source: str = param("-", default="odometry", choices=("odometry", "beacon", "auto"), doc="where the deck comes from: odometry (the ship's ODOMETRY, our contract), beacon (its GLOBAL_POSITION_INT + ATTITUDE, FOLLOW_TARGET's acceleration, in the local frame of the autopilot's GPS_GLOBAL_ORIGIN), auto (the first that gives a valid sample)")
    odometry_accel_filter_s: float = param("s", default=0.0, ge=0.0, le=2.0, doc="ODOMETRY carries no acceleration: > 0 estimates the pad's horizontal acceleration from its velocity, low-passed with this time constant, and feeds it forward in the lateral law as the beacon's FOLLOW_TARGET acceleration is (0: none, the paper's)")
    deck_max_roll_deg: float = param("deg", default=0.0, ge=0.0, lt=90.0, doc="deck limit: no descent (and a wave-off during one) while the deck's roll exceeds this (0: no limit)")
    deck_max_pitch_deg: float = param("deg", default=0.0, ge=0.0, lt=90.0, doc="deck limit: as deck_max_roll_deg for the deck's pitch (0: no limit)")
    deck_limit_window_s: float = param("s", default=10.0, gt=0.0, le=60.0, doc="deck limits: the roll and pitch compared are the largest over this window (the deck's motion, not one instant)")
    align_heading_rate_deg_s: float = param("deg/s", default=0.0, ge=0.0, le=90.0, doc="before the descent (CLIMB, TRACK) the held heading turns toward the ship's (the deck's yaw) at most this fast, and stays from the descent on (0: the heading held at the start, the paper's)")
    home_on_pad_period_s: float = param("s", default=0.0, ge=0.0, doc="PX4: move the autopilot's home onto the pad (MAV_CMD_DO_SET_HOME) this often while the companion flies, so its own Return goes to the ship (0: never)")
    quiet_unused_streams: bool = param("-", default=False, doc="after the set-up, ask the autopilot to stop the streams the companion does not read on its link (ATTITUDE, GLOBAL_POSITION_INT, ...: companion/daemon_streams.py; false: the paper's, the link as the autopilot configures it)")
    pad_accel_lead_s: float = param("s", default=0.0, ge=0.0, le=1.0, doc="the pad's horizontal acceleration fed forward in the lateral law (ODOMETRY's estimate, odometry_accel_filter_s, or the beacon's FOLLOW_TARGET) is led by this times its rate of change, to make up for the lag from the feed-forward to the vehicle's acceleration (the estimate's low-pass, the autopilot's attitude loop); 0: none, the paper's (companion/approach.py, docs/control.md)")
    approach_distance_m: float = param("m", default=0.0, ge=0.0, le=500.0, doc="the approach from the stern sector (companion/approach.py): on the first attempt the vehicle first keeps station at this horizontal distance from the pad, moving with the ship, then closes in over the pad (0: no approach, the plain lateral transfer, the paper's)")
    approach_bearing_deg: float = param("deg", default=0.0, ge=-90.0, le=90.0, doc="the approach point's direction seen from the pad, from dead astern (0), positive to starboard (90: the starboard beam)")
    approach_speed_m_s: float = param("m/s", default=0.0, ge=0.0, doc="mean speed of each approach leg relative to the deck (0: lateral_transfer_speed_m_s)")
    approach_hold_s: float = param("s", default=3.0, ge=0.0, doc="station-keeping at the approach point (longer if the heading needs longer to turn to the ship's at align_heading_rate_deg_s)")
    touchdown_height_bias_m: float = param("m", default=0.0, ge=0.0, doc="contact zone widened by the autopilot's vertical position error, which the deck's data cannot remove (PX4: ~0.2 m); 0: the paper's zone")
    deck_limits_commit_height_m: float = param("m", default=0.0, ge=0.0, doc="deck limits: once the descent's reference (eq. 33) is below this height above the pad, at the latest when the final sink begins, the descent is committed and the deck limits no longer wave it off: a climb from there cannot clear a rising deck before it meets the gear (docs/world.md, the deck strikes in HOLD); 0: never committed, the paper's")

    def validate(self) -> str | None:
        if self.final_height_m >= self.hover_height_m:
            return (f"key final_height_m: expected a number below hover_height_m = {self.hover_height_m:g} (m), "
                    f"got {self.final_height_m!r}")
        if self.touchdown_height_m + self.pad_above_deck_m <= self.final_height_m:
            return (f"key touchdown_height_m: expected pad_above_deck_m + touchdown_height_m above "
                    f"final_height_m = {self.final_height_m:g} (m) so that the descent reaches contact, "
                    f"got {self.touchdown_height_m!r}")
        if self.pad_sensor and not self.relative_estimator:
            return "key pad_sensor: expected relative_estimator: true (the pad sensor is fused by the relative-state estimator)"
        if self.vehicle_system_id == self.ship_system_id:
            return (f"key ship_system_id: expected a system id other than vehicle_system_id = "
                    f"{self.vehicle_system_id}, got {self.ship_system_id!r}")
        if self.approach_distance_m > 0.0 and self.align_heading_rate_deg_s <= 0.0:
            return (f"key align_heading_rate_deg_s: expected a rate above 0 (deg/s) with approach_distance_m = "
                    f"{self.approach_distance_m:g} (the heading turns to the ship's during the approach), "
                    f"got {self.align_heading_rate_deg_s!r}")
        if self.approach_distance_m > 0.0 and self.approach_speed_m_s <= 0.0 and self.lateral_transfer_speed_m_s <= 0.0:
            return ("key approach_speed_m_s: expected a speed above 0 (m/s) with approach_distance_m > 0 and "
                    f"lateral_transfer_speed_m_s = 0, got {self.approach_speed_m_s!r}")
        return None

    # Derived values -----------------------------------------------------------------------

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def max_tilt_rad(self) -> float:
        return math.radians(self.max_tilt_deg)


def load_profile(path: str | Path | None = None) -> LandingProfile:
    """Load a landing profile (default: the paper's, ``companion/data/profile_paper.yaml``)."""
    return load_params(path or PAPER_PROFILE_PATH, LandingProfile)
