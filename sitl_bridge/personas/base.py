"""What every simulated firmware shares: the :class:`Persona` base class (arming, disarming,
STATUSTEXT queue, setpoint target check, hold / land demands, the periodic update frame) and the
types that cross the persona boundary (:class:`Demand`, :class:`DemandKind`,
:class:`VehicleView`, :class:`AttitudeSetpoint`, :class:`SetpointVerdict`, :class:`Behaviour`,
:class:`AutopilotType`, :class:`PersonaError`).

It imports no firmware module: a firmware is a subclass of :class:`Persona` in a module of its
own (:mod:`sitl_bridge.personas.px4`, :mod:`sitl_bridge.personas.ardupilot`), registered in
:mod:`sitl_bridge.personas`.
"""

from __future__ import annotations

import enum
import functools
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.errors import ConfigError
from companion.frames import quat_from_euler, yaw_of
from companion.params import VehicleParams
from sitl_bridge.personas.constants import (
    FORCE_MAGIC,
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_MODE_FLAG_AUTO_ENABLED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_MODE_FLAG_STABILIZE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
)
from sitl_bridge.personas.params import ParamStore

# the logger of the single module this package was split from: log records keep their name
log = logging.getLogger("sitl_bridge.personas")


class PersonaError(ConfigError):
    """A persona was asked for with a bad name or bad settings."""


class AutopilotType(enum.Enum):
    """The flight stack the simulator impersonates."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"

    @classmethod
    def parse(cls, text: str) -> AutopilotType:
        try:
            return cls(str(text).lower())
        except ValueError:
            names = ", ".join(t.value for t in cls)
            raise PersonaError(f"autopilot type {text!r}: expected one of {names}") from None


class Behaviour(enum.Enum):
    """What the firmware's controllers do in a mode, independent of the stack's numbering."""

    HOLD = "hold"            # hold position and altitude (PX4 AUTO.LOITER, ArduPilot LOITER;
                             # PX4 AUTO.RTL before its landing: a moving hold target)
    EXTERNAL = "external"    # obey the companion's attitude setpoints (OFFBOARD, GUIDED(_NOGPS))
    LAND = "land"            # descend at the land speed holding horizontal position (AUTO.LAND,
                             # LAND, the last phase of AUTO.RTL)


class DemandKind(enum.Enum):
    """Kinds of :class:`Demand`."""

    DISARMED = "disarmed"          # rotors stopped
    IDLE = "idle"                  # armed on the ground: idle rotor speed, no lift
    HOLD = "hold"                  # hold ``hold_pos_ned_m`` and ``yaw_rad``
    ATTITUDE_THRUST = "attitude"   # track ``q_sp`` with ``thrust_n`` (angle boost optional)
    ATTITUDE_CLIMB = "climb"       # track ``q_sp`` with the climb-rate loop at ``climb_rate_m_s``
    LAND = "land"                  # descend at ``descent_speed_m_s`` holding ``hold_pos_ned_m``


@dataclass(frozen=True)
class Demand:
    """What the persona asks of the autopilot's controllers this control period.

    ``q_sp_ned_to_frd`` (w, x, y, z), ``body_rate_ff_frd_rad_s`` feed-forward, ``thrust_n`` total
    thrust (N) for ATTITUDE_THRUST, ``angle_boost`` (the world divides the thrust by the tilt
    cosine), ``climb_rate_m_s`` (up positive) for ATTITUDE_CLIMB, ``hold_pos_ned_m`` and
    ``yaw_rad`` for HOLD and LAND, ``hold_vel_ned_m_s`` the HOLD target's own velocity (the
    velocity feed-forward of a moving target: PX4's trajectory setpoint in AUTO.RTL), ``descent_speed_m_s`` (positive down) for LAND.
    """

    kind: DemandKind
    q_sp_ned_to_frd: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    body_rate_ff_frd_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thrust_n: float = 0.0
    angle_boost: bool = False
    climb_rate_m_s: float = 0.0
    hold_pos_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hold_vel_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    descent_speed_m_s: float = 0.0


@dataclass(frozen=True)
class VehicleView:
    """What the autopilot's estimator knows of its vehicle (one vehicle, no batch axis).

    ``thrust_norm`` is the collective thrust the autopilot last commanded over ``T_max``, in
    [0, 1] (the land detectors read it as the firmware reads its thrust setpoint).
    """

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    q_ned_to_frd: np.ndarray
    omega_frd_rad_s: np.ndarray
    thrust_norm: float


@dataclass(frozen=True)
class AttitudeSetpoint:
    """A decoded SET_ATTITUDE_TARGET (the fields of common.xml, q as (w, x, y, z))."""

    time_boot_ms: int
    target_system: int
    target_component: int
    type_mask: int
    q: tuple[float, float, float, float]
    body_roll_rate: float
    body_pitch_rate: float
    body_yaw_rate: float
    thrust: float

    @classmethod
    def from_message(cls, msg: Any) -> AttitudeSetpoint:
        """From a pymavlink MAVLink_set_attitude_target_message."""
        return cls(int(msg.time_boot_ms), int(msg.target_system), int(msg.target_component),
                   int(msg.type_mask), tuple(float(v) for v in msg.q),  # type: ignore[arg-type]
                   float(msg.body_roll_rate), float(msg.body_pitch_rate),
                   float(msg.body_yaw_rate), float(msg.thrust))


class SetpointVerdict(enum.Enum):
    """What a persona did with a SET_ATTITUDE_TARGET; the server counts each."""

    APPLIED = "applied"                    # obeyed now (OFFBOARD / GUIDED and armed)
    STORED = "stored"                      # valid, kept (PX4: refreshes keep-alive), not obeyed in this mode
    WRONG_TARGET = "wrong_target"          # addressed to another system / component
    NOT_FINITE = "not_finite"              # NaN or infinity in a used field
    BAD_QUATERNION = "bad_quaternion"      # not a unit quaternion (ArduPilot: within 1e-3)
    BAD_TYPE_MASK = "bad_type_mask"        # a type_mask the stack refuses
    THROTTLE_IGNORED = "throttle_ignored"  # PX4: THROTTLE_IGNORE, does not keep offboard alive


class Persona:
    """Common firmware behaviour: arming, setpoint bookkeeping, the land-detector frame.

    Subclasses give the stack's mode table, parameters, setpoint rules, thrust mapping,
    failsafes and land detector. ``sysid`` / ``compid`` are the autopilot's own ids (for the
    target check of setpoints).
    """

    autopilot_type: AutopilotType
    mav_autopilot: int

    def __init__(self, vehicle: VehicleParams, sysid: int = 1, compid: int = 1) -> None:
        self.vehicle = vehicle
        self.sysid = int(sysid)
        self.compid = int(compid)
        self.params = self._make_params()
        self.armed = False
        self.landed = True
        self.in_failsafe = False
        self.last_setpoint: AttitudeSetpoint | None = None
        self.last_setpoint_s = -math.inf
        self._hold_pos = np.zeros(3)
        self._hold_vel = np.zeros(3)  # the hold target's velocity (a trajectory's feed-forward)
        self._hold_yaw = 0.0
        self.home_ned_m = np.zeros(3)
        """Home: where the vehicle was last armed (at the start: the start position)."""
        self._armed_at_s = -math.inf
        self._landed_since_s: float | None = None
        self._land_candidate_since_s: float | None = None
        self._takeoff_candidate_since_s: float | None = None
        self._took_off_since_arming = False
        self._taking_off = False
        """MAV_CMD_NAV_TAKEOFF accepted on the ground: the hold demand lifts off until airborne."""
        self._texts: list[tuple[int, str]] = []
        self.events: dict[str, int] = {}

    # -- construction-time state ---------------------------------------------------------------
    def _make_params(self) -> ParamStore:  # pragma: no cover - abstract
        raise NotImplementedError

    def start(self, airborne: bool, view: VehicleView, now_s: float = 0.0) -> None:
        """Initial state: airborne armed hovering in the hold mode, or landed disarmed.

        Home is the start position (an airborne start counts as armed there)."""
        self.home_ned_m = np.array(view.pos_ned_m, dtype=float)
        self._enter_hold(view, now_s, announce=False)
        self.armed = bool(airborne)
        self.landed = not airborne
        self._took_off_since_arming = bool(airborne)
        self._armed_at_s = now_s if airborne else -math.inf

    # -- what HEARTBEAT says -------------------------------------------------------------------
    @property
    def behaviour(self) -> Behaviour:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def custom_mode(self) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def mode_name(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def base_mode(self) -> int:
        """HEARTBEAT.base_mode: custom mode enabled, the armed bit, the mode's flags."""
        # every modelled mode is an autonomous one (PX4 sets AUTO | GUIDED | STABILIZE for
        # AUTO.* and OFFBOARD; ArduPilot for GUIDED, LOITER, LAND)
        flags = (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
                 | MAV_MODE_FLAG_GUIDED_ENABLED | MAV_MODE_FLAG_AUTO_ENABLED)
        if self.armed:
            flags |= MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    @property
    def system_status(self) -> int:
        if self.in_failsafe:
            return MAV_STATE_CRITICAL
        return MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY

    @property
    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE.landed_state from the persona's own land detector."""
        if self.landed or not self.armed:
            return MAV_LANDED_STATE_ON_GROUND
        if self.behaviour is Behaviour.LAND:
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_IN_AIR

    @property
    def hover_thrust_norm(self) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- STATUSTEXT queue ----------------------------------------------------------------------
    MAX_QUEUED_TEXTS = 16
    """STATUSTEXTs queued between two updates at most (a flood of refused commands is not
    echoed as a flood); the rest are dropped and counted as ``events["status_text_dropped"]``."""

    def _say(self, severity: int, text: str) -> None:
        if len(self._texts) >= self.MAX_QUEUED_TEXTS:
            self._count("status_text_dropped")
            return
        self._texts.append((severity, text[:50]))
        log.info("%s: %s", self.autopilot_type.value, text)

    def pop_status_texts(self) -> list[tuple[int, str]]:
        """STATUSTEXTs (severity, text <= 50 chars) queued since the last call."""
        out, self._texts = self._texts, []
        return out

    def _count(self, key: str) -> None:
        self.events[key] = self.events.get(key, 0) + 1

    # -- commands ------------------------------------------------------------------------------
    def command_set_mode(self, base_mode: float, custom_main: float, custom_sub: float,
                         now_s: float, view: VehicleView) -> int:  # pragma: no cover - abstract
        """MAV_CMD_DO_SET_MODE; returns the MAV_RESULT."""
        raise NotImplementedError

    def set_mode_message(self, base_mode: int, custom_mode: int, now_s: float,
                         view: VehicleView) -> int:  # pragma: no cover - abstract
        """The legacy SET_MODE message (custom_mode packed as in HEARTBEAT)."""
        raise NotImplementedError

    def command_land(self, now_s: float, view: VehicleView) -> int:
        """MAV_CMD_NAV_LAND: switch to the land mode."""
        if not self.armed:
            return MAV_RESULT_TEMPORARILY_REJECTED
        self._enter_land(view, now_s)
        return MAV_RESULT_ACCEPTED

    TAKEOFF_HEIGHT_M = 2.5
    """MAV_CMD_NAV_TAKEOFF's height when param7 is NaN (PX4's MIS_TAKEOFF_ALT default)."""

    def command_takeoff(self, height_m: float, now_s: float, view: VehicleView) -> int:
        """MAV_CMD_NAV_TAKEOFF (a ground station's, between sorties): armed on the ground, climb
        to ``height_m`` above the take-off point (param7; simplification: relative, not AMSL),
        then hold there in the hold mode (PX4: AUTO.TAKEOFF, then AUTO.LOITER,
        ``src/modules/navigator/takeoff.cpp``; ArduCopter: ``Mode::do_user_takeoff`` of
        ``ArduCopter/takeoff.cpp``, armed and ``land_complete`` in a mode with a user takeoff,
        LOITER among them, holding where it ends). Simplification: the PX4 persona shows
        AUTO.LOITER during the climb (no AUTO.TAKEOFF mode modelled). Disarmed:
        TEMPORARILY_REJECTED; in the air or a height outside 0.5-100 m: DENIED."""
        h = self.TAKEOFF_HEIGHT_M if math.isnan(height_m) else float(height_m)
        if not math.isfinite(h) or not 0.5 <= h <= 100.0:
            return MAV_RESULT_DENIED
        if not self.armed:
            self._say(MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            return MAV_RESULT_TEMPORARILY_REJECTED
        if not self.landed:
            return MAV_RESULT_DENIED
        self._enter_hold(view, now_s)
        self._hold_pos[2] = float(view.pos_ned_m[2]) - h
        self._taking_off = True
        self._say(MAV_SEVERITY_INFO, f"Takeoff to {h:.1f} m")
        self._count("takeoff_commanded")
        return MAV_RESULT_ACCEPTED

    def command_return(self, now_s: float, view: VehicleView) -> int:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: UNSUPPORTED unless the persona models a return mode."""
        return MAV_RESULT_UNSUPPORTED

    def command_arm(self, arm: float, force: float, now_s: float, view: VehicleView) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM: param1 1 arm / 0 disarm, param2 21196 forces.

        Arming is accepted on the ground (forced: anywhere); disarming is accepted on the
        ground and denied in the air unless forced (then the rotors stop and it falls).
        """
        forced = int(round(force)) == FORCE_MAGIC if math.isfinite(force) else False
        if not math.isfinite(arm) or arm not in (0.0, 1.0):
            return MAV_RESULT_DENIED
        if arm == 1.0:
            if self.armed:
                return MAV_RESULT_ACCEPTED
            if not self.landed and not forced:
                self._say(MAV_SEVERITY_CRITICAL, "Arming denied: not landed")
                return MAV_RESULT_DENIED
            refusal = self._arming_refusal(now_s)
            if refusal and not forced:
                self._say(MAV_SEVERITY_CRITICAL, f"Arming denied: {refusal}")
                return MAV_RESULT_DENIED
            self._arm(now_s, view)
            return MAV_RESULT_ACCEPTED
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if not self.landed and not forced:
            self._say(MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return MAV_RESULT_DENIED
        self._disarm(now_s, "commanded" + (" (forced)" if forced else ""))
        return MAV_RESULT_ACCEPTED

    def _arming_refusal(self, now_s: float) -> str | None:
        return None

    def _arm(self, now_s: float, view: VehicleView) -> None:
        self.armed = True
        self._armed_at_s = now_s
        self._took_off_since_arming = not self.landed
        self._landed_since_s = now_s if self.landed else None
        self._hold_pos = np.array(view.pos_ned_m, dtype=float)
        self.home_ned_m = np.array(view.pos_ned_m, dtype=float)
        self._say(MAV_SEVERITY_INFO, "Armed")
        self._count("armed")

    def _disarm(self, now_s: float, why: str) -> None:
        self.armed = False
        self._taking_off = False
        self.in_failsafe = False
        self._say(MAV_SEVERITY_INFO, f"Disarmed ({why})")
        self._count("disarmed")

    # -- setpoints -----------------------------------------------------------------------------
    def _target_ok(self, sp: AttitudeSetpoint) -> bool:
        return sp.target_system in (0, self.sysid) and sp.target_component in (0, self.compid)

    def on_setpoint(self, sp: AttitudeSetpoint, now_s: float) -> SetpointVerdict:
        """Take a SET_ATTITUDE_TARGET. Subclasses validate per their stack's rules."""
        raise NotImplementedError  # pragma: no cover

    # -- the periodic update -------------------------------------------------------------------
    def update(self, now_s: float, view: VehicleView) -> Demand:
        """One control period: failsafes, land detector, auto-disarm, then the demand."""
        self._check_failsafes(now_s, view)
        self._land_detector(now_s, view)
        self._auto_disarm(now_s)
        if not self.armed:
            return Demand(DemandKind.DISARMED)
        return self._demand(now_s, view)

    def _check_failsafes(self, now_s: float, view: VehicleView) -> None:  # pragma: no cover
        raise NotImplementedError

    def _land_detector(self, now_s: float, view: VehicleView) -> None:  # pragma: no cover
        raise NotImplementedError

    def _auto_disarm(self, now_s: float) -> None:  # pragma: no cover
        raise NotImplementedError

    def _demand(self, now_s: float, view: VehicleView) -> Demand:  # pragma: no cover
        raise NotImplementedError

    def _set_landed(self, landed: bool, now_s: float) -> None:
        if landed == self.landed:
            return
        self.landed = landed
        if landed:
            self._landed_since_s = now_s
            self._say(MAV_SEVERITY_INFO, "Landing detected")
            self._count("landed")
        else:
            self._landed_since_s = None
            self._taking_off = False
            self._took_off_since_arming = True
            self._say(MAV_SEVERITY_INFO, "Takeoff detected")
            self._count("takeoff")

    def _enter_hold(self, view: VehicleView, now_s: float, announce: bool = True) -> None:
        self._hold_pos = np.array(view.pos_ned_m, dtype=float)
        self._hold_vel = np.zeros(3)
        self._hold_yaw = float(yaw_of(view.q_ned_to_frd))
        self._set_mode_hold(announce)

    def _enter_land(self, view: VehicleView, now_s: float) -> None:
        self._hold_pos = np.array(view.pos_ned_m, dtype=float)
        self._hold_vel = np.zeros(3)
        self._hold_yaw = float(yaw_of(view.q_ned_to_frd))
        self._set_mode_land()

    def _set_mode_hold(self, announce: bool) -> None:  # pragma: no cover
        raise NotImplementedError

    def _set_mode_land(self) -> None:  # pragma: no cover
        raise NotImplementedError

    def _hold_demand(self, view: VehicleView) -> Demand:
        if self.landed and not self._taking_off:
            return Demand(DemandKind.IDLE, q_sp_ned_to_frd=_level(self._hold_yaw))
        return Demand(DemandKind.HOLD, q_sp_ned_to_frd=_level(self._hold_yaw),
                      hold_pos_ned_m=_vec3(self._hold_pos), yaw_rad=self._hold_yaw,
                      hold_vel_ned_m_s=_vec3(self._hold_vel))

    def _land_demand(self, view: VehicleView, speed_m_s: float) -> Demand:
        if self.landed:
            return Demand(DemandKind.IDLE, q_sp_ned_to_frd=_level(self._hold_yaw))
        return Demand(DemandKind.LAND, q_sp_ned_to_frd=_level(self._hold_yaw),
                      hold_pos_ned_m=_vec3(self._hold_pos), yaw_rad=self._hold_yaw,
                      descent_speed_m_s=speed_m_s)


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _level(yaw_rad: float) -> tuple[float, float, float, float]:
    """Level attitude at heading ``yaw_rad``: ``(cos(psi/2), 0, 0, sin(psi/2))`` (eq. 3, phi = theta = 0)."""
    return _level_cached(float(yaw_rad))


@functools.lru_cache(maxsize=64)
def _level_cached(yaw_rad: float) -> tuple[float, float, float, float]:
    return tuple(float(v) for v in quat_from_euler(0.0, 0.0, yaw_rad))  # type: ignore[return-value]


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)

