"""The PX4 persona: :class:`Px4Mode` (the packed custom modes), :class:`Px4Persona` (its
parameter table, OFFBOARD entry and keep-alive, offboard-loss failsafe, land detector,
auto-disarm, thrust mapping). Its Return (AUTO.RTL) is :mod:`sitl_bridge.personas.px4_rtl`."""

from __future__ import annotations

import enum
import math

import numpy as np

from companion.frames import quat_normalize
from companion.params import VehicleParams
from sitl_bridge.personas.base import (
    AttitudeSetpoint,
    AutopilotType,
    Behaviour,
    Demand,
    DemandKind,
    SetpointVerdict,
    VehicleView,
    _finite,
)
from sitl_bridge.personas.constants import (
    ATT_IGNORE_ATTITUDE,
    ATT_IGNORE_PITCH_RATE,
    ATT_IGNORE_ROLL_RATE,
    ATT_IGNORE_THROTTLE,
    ATT_IGNORE_YAW_RATE,
    MAV_AUTOPILOT_PX4,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
)
from sitl_bridge.personas.params import ParamSpec, ParamStore
from sitl_bridge.personas.px4_rtl import Px4Return, RtlPhase


class Px4Mode(enum.Enum):
    """PX4 modes modelled, as (main mode, sub mode) of px4_custom_mode.h."""

    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_LOITER = (4, 3)
    AUTO_RTL = (4, 5)
    AUTO_LAND = (4, 6)
    OFFBOARD = (6, 0)
    STABILIZED = (7, 0)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode packing: ``main << 16 | sub << 24``."""
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @property
    def label(self) -> str:
        return {"AUTO_LOITER": "AUTO.LOITER", "AUTO_LAND": "AUTO.LAND",
                "AUTO_RTL": "AUTO.RTL"}.get(self.name, self.name)


class Px4Persona(Px4Return):
    """PX4 multicopter (current main / v1.16-like): autopilot id 12, packed custom modes, OFFBOARD.

    Each rule names the PX4 source it follows (``docs/world.md``, "What the personas follow").

    * OFFBOARD is accepted while the newest setpoint that keeps offboard alive is younger than
      COM_OF_LOSS_T (``offboardCheck.cpp``: ``now < offboard_control_mode.timestamp +
      COM_OF_LOSS_T``); no minimum stream duration or rate, so one setpoint followed by the
      mode request (MAVSDK's ``offboard.start()``) is accepted. Otherwise TEMPORARILY_REJECTED
      (what PX4's commander answers to a refused mode change). An unknown mode: DENIED.
    * SET_ATTITUDE_TARGET (``mavlink_receiver.cpp``, ``handle_message_set_attitude_target``):
      target system/component must match or be 0. Attitude used (no ATTITUDE_IGNORE): the
      attitude setpoint alone, ``body_yaw_rate`` as its yaw feed-forward (``yaw_sp_move_rate``,
      none with YAW_RATE_IGNORE), the roll and pitch rates unused whatever their bits (the
      receiver's ``if (attitude) ... else if (body_rates)``: no rate setpoint is published
      with an attitude). ATTITUDE_IGNORE with roll and pitch rates: a rate setpoint (yaw rate
      0 if ignored); ATTITUDE_IGNORE with roll or pitch ignored: nothing is published, no
      keep-alive (BAD_TYPE_MASK). THROTTLE_IGNORE: neither published nor a keep-alive (PX4
      PR 27627). Obeyed only in OFFBOARD and armed.
    * ``legacy_rate_competition`` (PX4 <= v1.11's receiver, off by default): type_mask & 7 == 0
      with an attitude publishes the attitude setpoint (yaw feed-forward 0) AND the three raw
      body rates as a rate setpoint of their own; the rate controller follows the setpoint
      published last, so from the message's arrival until the attitude controller's next
      output the rate loop tracks the raw rates. The persona's attitude controller runs at
      ``ATTITUDE_LOOP_HZ`` (100 Hz, the server's default autopilot rate, so that its output
      instants are update instants; PX4 runs it on every vehicle_attitude, ~200-250 Hz).
    * Offboard loss (OFFBOARD, armed, keep-alive older than COM_OF_LOSS_T): failsafe. It holds
      (AUTO.LOITER) for COM_FAIL_ACT_T (0: no hold, the action at once) then runs
      COM_OBL_RC_ACT (``failsafe.cpp`` ``fromOffboardLossActParam``): 0 Position mode (POSCTL;
      no RC in the sim, which PX4 does not fail-safe when there was none at arming: it holds
      position), 1 Altitude mode, 2 Stabilized (both flown as a hold here: simplification),
      3 Return (AUTO.RTL), 4 land, 5 hold, 6-7 disarm.
    * Return, AUTO.RTL (main 4, sub 5), entered by COM_OBL_RC_ACT 3, DO_SET_MODE / SET_MODE or
      MAV_CMD_NAV_RETURN_TO_LAUNCH: :class:`sitl_bridge.personas.px4_rtl.Px4Return` (return
      height, phases, simplifications). A landed vehicle in AUTO.RTL idles (PX4: "don't go into
      RTL if landed").
    * Land detector (MulticopterLandDetector, simplified): landed after LNDMC_TRIG_TIME of
      low thrust (below ``MPC_THR_MIN + LNDMC_LOW_T_THR (MPC_THR_HOVER - MPC_THR_MIN)``),
      ``|vz| < LNDMC_Z_VEL_MAX`` and ``|v_xy| < LNDMC_XY_VEL_MAX``; airborne again after 0.3 s
      of thrust above that threshold while rising, or of thrust above MPC_THR_HOVER. Disarm COM_DISARM_LAND after landing, COM_DISARM_PRFLT after an
      arming without takeoff.
    """

    autopilot_type = AutopilotType.PX4
    mav_autopilot = MAV_AUTOPILOT_PX4
    ATTITUDE_LOOP_HZ = 100.0
    """The persona's attitude controller rate (Hz): its outputs at the multiples of
    ``1 / ATTITUDE_LOOP_HZ``; used by ``legacy_rate_competition`` only."""

    def __init__(self, vehicle: VehicleParams, sysid: int = 1, compid: int = 1,
                 legacy_rate_competition: bool = False) -> None:
        super().__init__(vehicle, sysid, compid)
        self.mode = Px4Mode.AUTO_LOITER
        self.legacy_rate_competition = bool(legacy_rate_competition)
        self._last_keepalive_s = -math.inf
        self._raw_rates_until_s = -math.inf
        """Legacy competition: the raw body rates drive the rate loop until this time."""
        self._failsafe_since_s: float | None = None
        self._failsafe_action_done = False

    def _make_params(self) -> ParamStore:
        hover = self.vehicle.hover_thrust_norm
        r, i = MAV_PARAM_TYPE_REAL32, MAV_PARAM_TYPE_INT32
        return ParamStore([
            ParamSpec("MPC_THR_HOVER", hover, r, 0.1, 0.8, "hover thrust (normalized), the sim's true 1/(T/W)"),
            ParamSpec("MPC_THR_MIN", 0.12, r, 0.05, 1.0, "minimum collective thrust in auto modes"),
            ParamSpec("MPC_LAND_SPEED", 0.7, r, 0.6, 2.0, "landing descent speed, m/s"),
            ParamSpec("COM_OF_LOSS_T", 1.0, r, 0.0, 60.0, "offboard loss timeout, s"),
            ParamSpec("COM_OBL_RC_ACT", 0, i, 0, 7, "offboard loss action: 0 position (POSCTL), 1 altitude, 2 stabilized, 3 return, 4 land, 5 hold, 6-7 disarm"),
            ParamSpec("COM_FAIL_ACT_T", 5.0, r, 0.0, 25.0, "hold before the failsafe action, s"),
            ParamSpec("COM_DISARM_LAND", 2.0, r, -1.0, 20.0, "disarm after landing, s (-1 off)"),
            ParamSpec("COM_DISARM_PRFLT", 10.0, r, -1.0, 20.0, "disarm if no takeoff after arming, s (-1 off)"),
            ParamSpec("LNDMC_Z_VEL_MAX", 0.5, r, 0.1, 10.0, "land detector vertical speed limit, m/s"),
            ParamSpec("LNDMC_XY_VEL_MAX", 1.5, r, 0.1, 10.0, "land detector horizontal speed limit, m/s"),
            ParamSpec("LNDMC_TRIG_TIME", 1.0, r, 0.1, 10.0, "land detector trigger time, s"),
            ParamSpec("LNDMC_LOW_T_THR", 0.3, r, 0.1, 0.9, "low-thrust share between MPC_THR_MIN and hover"),
            ParamSpec("RTL_RETURN_ALT", 60.0, r, 0.0, 150.0, "return height above home, m"),
            ParamSpec("RTL_DESCEND_ALT", 30.0, r, 0.0, 100.0, "loiter height above home before landing, m"),
            ParamSpec("RTL_LAND_DELAY", 0.0, r, -1.0, 300.0, "loiter before landing in return, s (-1: never land)"),
            ParamSpec("RTL_CONE_ANG", 45, i, 0, 90, "return altitude cone half-angle, deg (0: always RTL_RETURN_ALT)"),
            ParamSpec("RTL_MIN_DIST", 10.0, r, 0.5, 100.0, "radius around home where the cone applies, m"),
            ParamSpec("NAV_ACC_RAD", 10.0, r, 0.05, 200.0, "horizontal acceptance radius of a waypoint, m"),
            ParamSpec("NAV_MC_ALT_RAD", 0.8, r, 0.05, 5.0, "vertical acceptance radius of a waypoint, m"),
            ParamSpec("MPC_Z_V_AUTO_UP", 3.0, r, 0.5, 8.0, "climb speed in auto modes, m/s"),
            ParamSpec("MPC_Z_V_AUTO_DN", 1.5, r, 0.5, 4.0, "descent speed in auto modes, m/s"),
            ParamSpec("MPC_XY_CRUISE", 5.0, r, 1.0, 20.0, "horizontal speed in auto modes, m/s"),
            ParamSpec("MAV_SYS_ID", self.sysid, i, self.sysid, self.sysid, "system id (read-only here)"),
        ], bytewise=True)

    # -- modes ---------------------------------------------------------------------------------
    @property
    def behaviour(self) -> Behaviour:
        if self.mode is Px4Mode.AUTO_RTL:
            return Behaviour.LAND if self.rtl_phase is RtlPhase.LAND else Behaviour.HOLD
        if self.mode is Px4Mode.AUTO_LAND:
            return Behaviour.LAND
        return Behaviour.EXTERNAL if self.mode is Px4Mode.OFFBOARD else Behaviour.HOLD

    @property
    def custom_mode(self) -> int:
        return self.mode.custom_mode

    @property
    def mode_name(self) -> str:
        return self.mode.label

    @property
    def hover_thrust_norm(self) -> float:
        return self.params["MPC_THR_HOVER"]

    def _set_mode(self, mode: Px4Mode, announce: bool = True) -> None:
        if mode is not self.mode and announce:
            self._say(MAV_SEVERITY_INFO, f"Mode: {mode.label}")
        self.mode = mode
        if mode is not Px4Mode.AUTO_RTL:
            self.rtl_phase = None

    def _set_mode_hold(self, announce: bool) -> None:
        self._set_mode(Px4Mode.AUTO_LOITER, announce)

    def _set_mode_land(self) -> None:
        self._set_mode(Px4Mode.AUTO_LAND)

    def _set_mode_return(self) -> None:
        self._set_mode(Px4Mode.AUTO_RTL)

    def offboard_signal_ok(self, now_s: float) -> bool:
        """PX4's offboard availability (``offboardCheck.cpp``): the newest keep-alive setpoint
        is younger than COM_OF_LOSS_T, ``now < t_keepalive + COM_OF_LOSS_T``."""
        return now_s < self._last_keepalive_s + self.params["COM_OF_LOSS_T"]

    def _request_mode(self, mode: Px4Mode | None, now_s: float, view: VehicleView) -> int:
        if mode is None:
            return MAV_RESULT_DENIED
        if mode is Px4Mode.OFFBOARD:
            if not self.offboard_signal_ok(now_s):
                self._say(MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
                self._count("offboard_refused")
                return MAV_RESULT_TEMPORARILY_REJECTED
            self._clear_failsafe()
            self._set_mode(Px4Mode.OFFBOARD)
            self._count("offboard_entered")
            return MAV_RESULT_ACCEPTED
        self._clear_failsafe()
        if mode is Px4Mode.AUTO_LOITER:
            if self.mode is not Px4Mode.AUTO_LOITER:
                self._enter_hold(view, now_s)
        elif mode is Px4Mode.AUTO_LAND:
            if self.mode is not Px4Mode.AUTO_LAND:
                self._enter_land(view, now_s)
        elif mode is Px4Mode.AUTO_RTL:
            if self.mode is not Px4Mode.AUTO_RTL:
                self._enter_rtl(view, now_s)
        elif self.mode is not mode:  # POSCTL, ALTCTL, STABILIZED: held (no sticks in the sim)
            self._enter_manual_fallback(mode, view, now_s)
        return MAV_RESULT_ACCEPTED

    def _enter_manual_fallback(self, mode: Px4Mode, view: VehicleView, now_s: float) -> None:
        """POSCTL / ALTCTL / STABILIZED with no stick input: hold where it is."""
        self._enter_hold(view, now_s, announce=False)
        self._set_mode(mode)

    @staticmethod
    def _mode_from(main: int, sub: int) -> Px4Mode | None:
        if main == 6:
            return Px4Mode.OFFBOARD
        if main in (2, 3, 7):
            return {2: Px4Mode.ALTCTL, 3: Px4Mode.POSCTL, 7: Px4Mode.STABILIZED}[main]
        if main == 4 and sub == 3:
            return Px4Mode.AUTO_LOITER
        if main == 4 and sub == 5:
            return Px4Mode.AUTO_RTL
        if main == 4 and sub == 6:
            return Px4Mode.AUTO_LAND
        return None

    def command_return(self, now_s: float, view: VehicleView) -> int:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: AUTO.RTL (armed only, as MAV_CMD_NAV_LAND)."""
        if not self.armed:
            return MAV_RESULT_TEMPORARILY_REJECTED
        return self._request_mode(Px4Mode.AUTO_RTL, now_s, view)

    def command_set_mode(self, base_mode: float, custom_main: float, custom_sub: float,
                         now_s: float, view: VehicleView) -> int:
        if not _finite(base_mode, custom_main, custom_sub):
            return MAV_RESULT_DENIED
        if not int(base_mode) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MAV_RESULT_DENIED
        return self._request_mode(self._mode_from(int(custom_main), int(custom_sub)), now_s, view)

    def set_mode_message(self, base_mode: int, custom_mode: int, now_s: float,
                         view: VehicleView) -> int:
        if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MAV_RESULT_DENIED
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return self._request_mode(self._mode_from(main, sub), now_s, view)

    # -- setpoints -----------------------------------------------------------------------------
    def on_setpoint(self, sp: AttitudeSetpoint, now_s: float) -> SetpointVerdict:
        if not self._target_ok(sp):
            return SetpointVerdict.WRONG_TARGET
        m = sp.type_mask
        used = [] if m & ATT_IGNORE_ATTITUDE else list(sp.q)
        used += [] if m & ATT_IGNORE_ROLL_RATE else [sp.body_roll_rate]
        used += [] if m & ATT_IGNORE_PITCH_RATE else [sp.body_pitch_rate]
        used += [] if m & ATT_IGNORE_YAW_RATE else [sp.body_yaw_rate]
        used += [] if m & ATT_IGNORE_THROTTLE else [sp.thrust]
        if not _finite(*used):
            return SetpointVerdict.NOT_FINITE
        if not m & ATT_IGNORE_ATTITUDE and math.sqrt(sum(v * v for v in sp.q)) < 1e-6:
            return SetpointVerdict.BAD_QUATERNION
        if m & ATT_IGNORE_ATTITUDE and m & (ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE):
            return SetpointVerdict.BAD_TYPE_MASK  # rate mode needs roll and pitch rates
        if m & ATT_IGNORE_THROTTLE:
            return SetpointVerdict.THROTTLE_IGNORED  # PX4 PR 27627: no keep-alive, not used
        self._last_keepalive_s = now_s  # offboard_control_mode.timestamp
        self.last_setpoint = sp
        self.last_setpoint_s = now_s
        if self.mode is Px4Mode.OFFBOARD and self.armed:
            if self.publishes_raw_rates(sp):
                self._raw_rates_until_s = self.next_attitude_output_s(now_s)
            return SetpointVerdict.APPLIED
        return SetpointVerdict.STORED

    def publishes_raw_rates(self, sp: AttitudeSetpoint) -> bool:
        """Whether PX4 publishes this message's body rates as a rate setpoint of their own
        beside its attitude (``legacy_rate_competition``: type_mask & 7 == 0 with an attitude)."""
        m = sp.type_mask
        return (self.legacy_rate_competition and not m & ATT_IGNORE_ATTITUDE
                and not m & (ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE))

    def next_attitude_output_s(self, now_s: float) -> float:
        """The attitude controller's first output strictly after ``now_s`` (a message arriving
        at an output instant arrives after that output)."""
        hz = self.ATTITUDE_LOOP_HZ
        return (math.floor(now_s * hz + 1e-6) + 1) / hz

    # -- periodic ------------------------------------------------------------------------------
    def _clear_failsafe(self) -> None:
        self.in_failsafe = False
        self._failsafe_since_s = None
        self._failsafe_action_done = False

    def _check_failsafes(self, now_s: float, view: VehicleView) -> None:
        loss_t = self.params["COM_OF_LOSS_T"]
        if (self.mode is Px4Mode.OFFBOARD and self.armed
                and not now_s < self._last_keepalive_s + loss_t):
            self.in_failsafe = True
            self._failsafe_since_s = now_s
            self._failsafe_action_done = False
            hold_first = self.params["COM_FAIL_ACT_T"] > 0.0
            self._say(MAV_SEVERITY_CRITICAL,
                      "Failsafe: offboard signal lost" + (", holding" if hold_first else ""))
            self._count("offboard_lost")
            # COM_FAIL_ACT_T = 0: the action follows in this same period, no hold announced
            self._enter_hold(view, now_s, announce=hold_first)
        if self.in_failsafe and not self._failsafe_action_done and self._failsafe_since_s is not None:
            if now_s - self._failsafe_since_s >= self.params["COM_FAIL_ACT_T"]:
                self._failsafe_action_done = True
                action = int(self.params["COM_OBL_RC_ACT"])
                if action == 5:
                    self._say(MAV_SEVERITY_WARNING, "Failsafe: holding")
                elif action in (6, 7):
                    self._say(MAV_SEVERITY_CRITICAL, "Failsafe: disarming")
                    self._disarm(now_s, "failsafe")
                elif action == 3:
                    self._say(MAV_SEVERITY_WARNING, "Failsafe: returning")
                    self._count("failsafe_return")
                    self._enter_rtl(view, now_s)
                elif action == 4:
                    self._say(MAV_SEVERITY_WARNING, "Failsafe: landing")
                    self._enter_land(view, now_s)
                else:  # 0 Position, 1 Altitude, 2 Stabilized (unknown values: PX4's default, 0)
                    mode = {1: Px4Mode.ALTCTL, 2: Px4Mode.STABILIZED}.get(action, Px4Mode.POSCTL)
                    self._say(MAV_SEVERITY_WARNING, f"Failsafe: {mode.label}")
                    self._count("failsafe_manual_mode")
                    self._enter_manual_fallback(mode, view, now_s)

    # -- Return (AUTO.RTL) ---------------------------------------------------------------------
    def _low_thrust_norm(self) -> float:
        thr_min = self.params["MPC_THR_MIN"]
        return thr_min + self.params["LNDMC_LOW_T_THR"] * (self.params["MPC_THR_HOVER"] - thr_min)

    def _land_detector(self, now_s: float, view: VehicleView) -> None:
        if not self.armed:
            self._land_candidate_since_s = None
            self._takeoff_candidate_since_s = None
            if not self.landed:
                self._set_landed(True, now_s)  # PX4: a disarmed vehicle reports landed
            return
        vz = float(view.vel_ned_m_s[2])
        vxy = math.hypot(float(view.vel_ned_m_s[0]), float(view.vel_ned_m_s[1]))
        low = view.thrust_norm <= self._low_thrust_norm()
        if not self.landed:
            still = abs(vz) < self.params["LNDMC_Z_VEL_MAX"] and vxy < self.params["LNDMC_XY_VEL_MAX"]
            if low and still:
                if self._land_candidate_since_s is None:
                    self._land_candidate_since_s = now_s
                if now_s - self._land_candidate_since_s >= self.params["LNDMC_TRIG_TIME"]:
                    self._land_candidate_since_s = None
                    self._set_landed(True, now_s)
            else:
                self._land_candidate_since_s = None
        else:
            # PX4 leaves "landed" as soon as the thrust is clearly above the low-thrust level
            # and the vehicle moves up, or the thrust exceeds the hover thrust.
            rising = vz < -self.params["LNDMC_Z_VEL_MAX"] * 0.5
            if (not low and rising) or view.thrust_norm > self.params["MPC_THR_HOVER"]:
                if self._takeoff_candidate_since_s is None:
                    self._takeoff_candidate_since_s = now_s
                if now_s - self._takeoff_candidate_since_s >= 0.3:
                    self._takeoff_candidate_since_s = None
                    self._set_landed(False, now_s)
            else:
                self._takeoff_candidate_since_s = None

    def _auto_disarm(self, now_s: float) -> None:
        if not self.armed or not self.landed:
            return
        t_land = self.params["COM_DISARM_LAND"]
        t_pre = self.params["COM_DISARM_PRFLT"]
        if self._took_off_since_arming:
            since = self._landed_since_s
            if t_land >= 0 and since is not None and now_s - since >= t_land:
                self._disarm(now_s, "landed")
        elif t_pre >= 0 and now_s - self._armed_at_s >= t_pre:
            self._disarm(now_s, "no takeoff")

    def _demand(self, now_s: float, view: VehicleView) -> Demand:
        if self.mode is Px4Mode.AUTO_LOITER:
            return self._hold_demand(view)
        if self.mode is Px4Mode.AUTO_LAND:
            return self._land_demand(view, self.params["MPC_LAND_SPEED"])
        if self.mode is Px4Mode.AUTO_RTL:
            return self._rtl_demand(now_s, view)
        if self.mode is not Px4Mode.OFFBOARD:  # POSCTL, ALTCTL, STABILIZED without sticks
            return self._hold_demand(view)
        sp = self.last_setpoint
        if sp is None:  # cannot happen: OFFBOARD needs a keep-alive
            return self._hold_demand(view)
        if now_s < self._raw_rates_until_s:
            return self._raw_rate_demand(sp, view)
        return self.demand_from_setpoint(sp, view)

    def _raw_rate_demand(self, sp: AttitudeSetpoint, view: VehicleView) -> Demand:
        """Legacy competition: the rate loop tracks the message's raw body rates (the attitude
        term held at zero by setting the setpoint to the current attitude)."""
        thrust_n = min(max(sp.thrust, 0.0), 1.0) * self.vehicle.max_thrust_n
        q = tuple(float(v) for v in quat_normalize(view.q_ned_to_frd))
        return Demand(DemandKind.ATTITUDE_THRUST, q_sp_ned_to_frd=q,  # type: ignore[arg-type]
                      body_rate_ff_frd_rad_s=(sp.body_roll_rate, sp.body_pitch_rate,
                                              sp.body_yaw_rate),
                      thrust_n=thrust_n, angle_boost=False)

    def demand_from_setpoint(self, sp: AttitudeSetpoint, view: VehicleView) -> Demand:
        """PX4's attitude path: normalized thrust straight through, ``thrust_n = thrust T_max``."""
        thrust = min(max(sp.thrust, 0.0), 1.0)
        thrust_n = thrust * self.vehicle.max_thrust_n
        m = sp.type_mask
        if m & ATT_IGNORE_ATTITUDE:
            # rate mode: hold the current attitude and feed the commanded rates forward
            q = tuple(float(v) for v in quat_normalize(view.q_ned_to_frd))
            rates = (sp.body_roll_rate, sp.body_pitch_rate,
                     0.0 if m & ATT_IGNORE_YAW_RATE else sp.body_yaw_rate)
        else:
            # the attitude alone; yaw_sp_move_rate feed-forward (legacy receivers set it to 0)
            q = tuple(float(v) for v in quat_normalize(np.array(sp.q)))
            yaw_ff = m & ATT_IGNORE_YAW_RATE or self.legacy_rate_competition
            rates = (0.0, 0.0, 0.0 if yaw_ff else sp.body_yaw_rate)
        return Demand(DemandKind.ATTITUDE_THRUST, q_sp_ned_to_frd=q,  # type: ignore[arg-type]
                      body_rate_ff_frd_rad_s=rates, thrust_n=thrust_n, angle_boost=False)

