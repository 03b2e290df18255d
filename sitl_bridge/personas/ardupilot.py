"""The ArduPilot persona: :class:`ArduCopterMode` (COPTER_MODE numbers) and
:class:`ArduPilotPersona` (its parameter table, GUIDED / GUIDED_NOGPS setpoint rules,
GUID_TIMEOUT, thrust as climb rate or throttle, land detector, auto-disarm)."""

from __future__ import annotations

import enum
import math

import numpy as np

from companion.frames import quat_normalize, yaw_of
from companion.params import VehicleParams
from sitl_bridge.personas.base import (
    AttitudeSetpoint,
    AutopilotType,
    Behaviour,
    Demand,
    DemandKind,
    Persona,
    SetpointVerdict,
    VehicleView,
    _finite,
    _level,
)
from sitl_bridge.personas.constants import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT16,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
)
from sitl_bridge.personas.params import ParamSpec, ParamStore


class ArduCopterMode(enum.IntEnum):
    """ArduCopter flight modes modelled (custom_mode numbers of ardupilotmega.xml COPTER_MODE)."""

    GUIDED = 4
    LOITER = 5
    LAND = 9
    GUIDED_NOGPS = 20



class ArduPilotPersona(Persona):
    """ArduCopter (4.x-like): autopilot id 3, GUIDED / GUIDED_NOGPS, thrust as climb rate.

    * Mode changes: GUIDED (4), LOITER (5), LAND (9), GUIDED_NOGPS (20) accepted at any time,
      armed or not; any other number: FAILED (ArduPilot's answer to a mode that fails to init).
    * SET_ATTITUDE_TARGET: target system and component ours or 0 (broadcast); obeyed only in
      GUIDED or GUIDED_NOGPS; the quaternion must be unit within 1e-3; type_mask must be 7
      (rates ignored) or 0 (rates as feed-forward), anything else is rejected.
    * Thrust: GUID_OPTIONS & 8 -> throttle (angle boost if ATC_ANGLE_BOOST), else climb rate.
    * GUID_TIMEOUT (3 s) without a setpoint in GUIDED(_NOGPS): level attitude at the current
      heading, zero climb rate, until setpoints resume (no mode change).
    * Land detector (``ArduCopter/land_detector.cpp``, simplified): landed after 1 s of
      ``motor_at_lower_limit`` (throttle at the lower limit, below 0.4 MOT_THST_HOVER, AND the
      attitude controller's throttle mix at its minimum, ``is_throttle_mix_min()``),
      ``|vz| < 1 m/s`` and ``|a| < 1 m/s^2`` (the earth-frame acceleration low-passed at 1 Hz,
      LAND_DETECTOR_ACCEL_LPF_CUTOFF; here the derivative of the estimator's velocity between
      updates, so filtered); airborne when the throttle exceeds MOT_THST_HOVER / 2.
      The throttle mix (``Copter::update_throttle_mix``) goes to its minimum only while the
      position controller demands a descent: in GUIDED / GUIDED_NOGPS angle control
      (``ModeGuided::angle_control_run``) with thrust as throttle (GUID_OPTIONS & 8) the
      position controller is not run, nothing demands a descent, the mix stays at its maximum
      and the detector **never reports landed** (only a forced disarm, 21196, ends such a
      landing); with thrust as a climb rate the mix is at its minimum only while the demanded
      climb rate is negative (not after GUID_TIMEOUT's zero climb rate). LOITER and LAND:
      mix minimum on the ground (their descent). LAND disarms at touchdown; any other mode after
      DISARM_DELAY landed.
    """

    autopilot_type = AutopilotType.ARDUPILOT
    mav_autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA

    def __init__(self, vehicle: VehicleParams, sysid: int = 1, compid: int = 1) -> None:
        super().__init__(vehicle, sysid, compid)
        self.mode = ArduCopterMode.LOITER
        self.guided_timed_out = False
        self._accel_f = np.zeros(3)
        self._last_vel: np.ndarray | None = None
        self._last_vel_s = 0.0

    def _make_params(self) -> ParamStore:
        hover = self.vehicle.hover_thrust_norm
        r, i8, i16, i32 = MAV_PARAM_TYPE_REAL32, MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_INT16, MAV_PARAM_TYPE_INT32
        return ParamStore([
            ParamSpec("MOT_THST_HOVER", hover, r, 0.125, 0.6875, "hover throttle, the sim's true 1/(T/W)"),
            ParamSpec("GUID_OPTIONS", 0, i32, 0, 2**31 - 1, "bit 3 (8): SET_ATTITUDE_TARGET thrust is throttle"),
            ParamSpec("GUID_TIMEOUT", 3.0, r, 0.1, 5.0, "guided attitude setpoint timeout, s"),
            ParamSpec("ATC_ANGLE_BOOST", 1, i8, 0, 1, "divide throttle by the tilt cosine"),
            ParamSpec("WPNAV_SPEED_UP", 250.0, r, 10.0, 1000.0, "climb speed at thrust 1, cm/s"),
            ParamSpec("WPNAV_SPEED_DN", 150.0, r, 10.0, 500.0, "descent speed at thrust 0, cm/s"),
            ParamSpec("LAND_SPEED", 50, i16, 30, 200, "final landing descent speed, cm/s"),
            ParamSpec("DISARM_DELAY", 10, i16, 0, 127, "disarm after this long landed, s (0 off)"),
            ParamSpec("MOT_SPIN_MIN", 0.15, r, 0.0, 0.3, "minimum throttle when armed"),
            ParamSpec("FOLL_ENABLE", 0, i8, 0, 1, "follow mode enabled"),
            ParamSpec("FOLL_SYSID", 0, i16, 0, 255, "system id of the followed beacon (0 = first seen)"),
            ParamSpec("SYSID_THISMAV", self.sysid, i16, self.sysid, self.sysid, "system id (read-only here)"),
        ], bytewise=False)

    @property
    def behaviour(self) -> Behaviour:
        if self.mode in (ArduCopterMode.GUIDED, ArduCopterMode.GUIDED_NOGPS):
            return Behaviour.EXTERNAL
        if self.mode is ArduCopterMode.LAND:
            return Behaviour.LAND
        return Behaviour.HOLD

    @property
    def custom_mode(self) -> int:
        return int(self.mode)

    @property
    def mode_name(self) -> str:
        return self.mode.name

    @property
    def hover_thrust_norm(self) -> float:
        return self.params["MOT_THST_HOVER"]

    def _set_mode(self, mode: ArduCopterMode, announce: bool = True) -> None:
        if mode is not self.mode and announce:
            self._say(MAV_SEVERITY_INFO, f"Mode {mode.name}")
        self.mode = mode

    def _set_mode_hold(self, announce: bool) -> None:
        self._set_mode(ArduCopterMode.LOITER, announce)

    def _set_mode_land(self) -> None:
        self._set_mode(ArduCopterMode.LAND)

    def _request_mode(self, number: int, now_s: float, view: VehicleView) -> int:
        try:
            mode = ArduCopterMode(number)
        except ValueError:
            self._say(MAV_SEVERITY_WARNING, f"Flight mode change failed: {number}")
            return MAV_RESULT_FAILED
        if mode is ArduCopterMode.LOITER and self.mode is not mode:
            self._enter_hold(view, now_s)
        elif mode is ArduCopterMode.LAND and self.mode is not mode:
            self._enter_land(view, now_s)
        elif mode in (ArduCopterMode.GUIDED, ArduCopterMode.GUIDED_NOGPS):
            if self.mode is not mode:
                # entering guided: hold the current attitude until the first setpoint
                self.last_setpoint = None
                self._hold_yaw = float(yaw_of(view.q_ned_to_frd))
                self.last_setpoint_s = now_s
                self.guided_timed_out = False
            self._set_mode(mode)
            self._count("guided_entered")
        return MAV_RESULT_ACCEPTED

    def command_set_mode(self, base_mode: float, custom_main: float, custom_sub: float,
                         now_s: float, view: VehicleView) -> int:
        if not _finite(base_mode, custom_main):
            return MAV_RESULT_DENIED
        if not int(base_mode) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MAV_RESULT_DENIED
        return self._request_mode(int(custom_main), now_s, view)

    def set_mode_message(self, base_mode: int, custom_mode: int, now_s: float,
                         view: VehicleView) -> int:
        if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MAV_RESULT_DENIED
        return self._request_mode(int(custom_mode), now_s, view)

    def on_setpoint(self, sp: AttitudeSetpoint, now_s: float) -> SetpointVerdict:
        if not self._target_ok(sp):  # MAVLink routing: ours, or broadcast (0)
            return SetpointVerdict.WRONG_TARGET
        if sp.type_mask not in (0, 7):
            return SetpointVerdict.BAD_TYPE_MASK
        used = list(sp.q) + [sp.thrust]
        if sp.type_mask == 0:
            used += [sp.body_roll_rate, sp.body_pitch_rate, sp.body_yaw_rate]
        if not _finite(*used):
            return SetpointVerdict.NOT_FINITE
        if abs(math.sqrt(sum(v * v for v in sp.q)) - 1.0) > 1e-3:
            return SetpointVerdict.BAD_QUATERNION
        if self.behaviour is not Behaviour.EXTERNAL:
            return SetpointVerdict.STORED  # ArduPilot ignores it outside guided
        self.last_setpoint = sp
        self.last_setpoint_s = now_s
        if self.guided_timed_out:
            self.guided_timed_out = False
            self._say(MAV_SEVERITY_INFO, "Guided setpoints resumed")
        return SetpointVerdict.APPLIED if self.armed else SetpointVerdict.STORED

    def _check_failsafes(self, now_s: float, view: VehicleView) -> None:
        if (self.behaviour is Behaviour.EXTERNAL and not self.guided_timed_out
                and now_s - self.last_setpoint_s > self.params["GUID_TIMEOUT"]):
            self.guided_timed_out = True
            self._hold_yaw = float(yaw_of(view.q_ned_to_frd))
            self._say(MAV_SEVERITY_WARNING, "Guided attitude target timed out: levelling")
            self._count("guided_timeout")

    ACCEL_LPF_HZ = 1.0

    def _filter_accel(self, now_s: float, vel: np.ndarray) -> None:
        """``a_f += k (dv/dt - a_f)``, ``k = dt / (dt + 1 / (2 pi f_c))``: ArduPilot's 1 Hz LPF."""
        if self._last_vel is not None and now_s > self._last_vel_s:
            dt = now_s - self._last_vel_s
            a = (vel - self._last_vel) / dt
            k = dt / (dt + 1.0 / (2.0 * math.pi * self.ACCEL_LPF_HZ))
            self._accel_f += k * (a - self._accel_f)
        self._last_vel = np.array(vel, dtype=float)
        self._last_vel_s = now_s

    def _land_detector(self, now_s: float, view: VehicleView) -> None:
        self._filter_accel(now_s, view.vel_ned_m_s)
        if not self.armed:
            self._land_candidate_since_s = None
            if not self.landed:
                self._set_landed(True, now_s)
            return
        hover = self.params["MOT_THST_HOVER"]
        if not self.landed:
            low = view.thrust_norm <= 0.4 * hover and self.throttle_mix_min()
            still = abs(float(view.vel_ned_m_s[2])) < 1.0
            quiet = float(np.linalg.norm(self._accel_f)) < 1.0
            if low and still and quiet:
                if self._land_candidate_since_s is None:
                    self._land_candidate_since_s = now_s
                if now_s - self._land_candidate_since_s >= 1.0:
                    self._land_candidate_since_s = None
                    self._set_landed(True, now_s)
            else:
                self._land_candidate_since_s = None
        elif view.thrust_norm > 0.5 * hover:
            self._set_landed(False, now_s)

    def throttle_mix_min(self) -> bool:
        """``attitude_control->is_throttle_mix_min()`` as ``Copter::update_throttle_mix`` leaves
        it (class docstring): in guided angle control only while a descent is demanded."""
        if self.behaviour is not Behaviour.EXTERNAL:
            return True
        sp = self.last_setpoint
        if sp is None or self.guided_timed_out:
            return False  # level, zero climb rate: no descent demanded
        if int(self.params["GUID_OPTIONS"]) & 8:
            return False  # thrust as throttle: the position controller is not run
        return self.climb_rate_of(sp.thrust) < 0.0

    def _auto_disarm(self, now_s: float) -> None:
        if not self.armed or not self.landed:
            return
        if self.mode is ArduCopterMode.LAND and self._took_off_since_arming:
            self._disarm(now_s, "landed")
            return
        delay = self.params["DISARM_DELAY"]
        since = self._landed_since_s
        if delay > 0 and since is not None and now_s - since >= delay:
            self._disarm(now_s, "DISARM_DELAY")

    def _arm(self, now_s: float, view: VehicleView) -> None:
        super()._arm(now_s, view)
        self.last_setpoint_s = now_s

    def _demand(self, now_s: float, view: VehicleView) -> Demand:
        if self.behaviour is Behaviour.HOLD:
            return self._hold_demand(view)
        if self.behaviour is Behaviour.LAND:
            return self._land_demand(view, self.params["LAND_SPEED"] / 100.0)
        sp = self.last_setpoint
        if sp is None or self.guided_timed_out:
            # no setpoint yet, or GUID_TIMEOUT: level at the heading, zero climb rate
            return Demand(DemandKind.ATTITUDE_CLIMB, q_sp_ned_to_frd=_level(self._hold_yaw),
                          climb_rate_m_s=0.0, angle_boost=self._angle_boost)
        return self.demand_from_setpoint(sp, view)

    def climb_rate_of(self, thrust: float) -> float:
        """ArduPilot's default mapping of ``thrust`` to a climb rate (m/s, up positive)."""
        t = min(max(thrust, 0.0), 1.0)
        if t >= 0.5:
            return (t - 0.5) * 2.0 * self.params["WPNAV_SPEED_UP"] / 100.0
        return -(0.5 - t) * 2.0 * self.params["WPNAV_SPEED_DN"] / 100.0

    def demand_from_setpoint(self, sp: AttitudeSetpoint, view: VehicleView) -> Demand:
        q = tuple(float(v) for v in quat_normalize(np.array(sp.q)))
        rates = (0.0, 0.0, 0.0) if sp.type_mask == 7 else (sp.body_roll_rate, sp.body_pitch_rate,
                                                           sp.body_yaw_rate)
        if int(self.params["GUID_OPTIONS"]) & 8:
            thrust = min(max(sp.thrust, 0.0), 1.0)
            return Demand(DemandKind.ATTITUDE_THRUST, q_sp_ned_to_frd=q,  # type: ignore[arg-type]
                          body_rate_ff_frd_rad_s=rates,
                          thrust_n=thrust * self.vehicle.max_thrust_n,
                          angle_boost=self._angle_boost)
        return Demand(DemandKind.ATTITUDE_CLIMB, q_sp_ned_to_frd=q,  # type: ignore[arg-type]
                      body_rate_ff_frd_rad_s=rates, climb_rate_m_s=self.climb_rate_of(sp.thrust),
                      angle_boost=self._angle_boost)

    @property
    def _angle_boost(self) -> bool:
        return bool(int(self.params["ATC_ANGLE_BOOST"]))
