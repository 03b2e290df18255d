"""The simulated flight-controller firmware: PX4 and ArduPilot copter personas.

A persona is what the companion talks to on the wire: the autopilot id in HEARTBEAT, the mode
numbers and their packing, the parameters, which setpoints it obeys and how it maps
``SET_ATTITUDE_TARGET.thrust`` onto the rotors, when it accepts OFFBOARD / GUIDED_NOGPS, its
failsafes, arming, disarming and land detection. The facts are those of
``../shared/docs/flight-stacks.md`` and the contract of ``docs/mavlink.md``.

A persona does no I/O and keeps no clock of its own: every method takes the simulation time
``now_s``. :meth:`Persona.update` turns the persona's state into a :class:`Demand` (what the
firmware's controllers are asked to do: stop, idle, hold, track attitude + thrust, track
attitude + climb rate, land), which :class:`sitl_bridge.server.WorldPlant` turns into the world's
:class:`sitl_bridge.flight_control.InnerSetpoint` with the autopilot's own outer loops.

Thrust mapping (the one place it is written):

* PX4 (attitude path of ``mavlink_receiver.cpp``): ``thrust_n = thrust * T_max``. Normalized
  thrust is passed straight through, no hover scaling, no ``1 / cos(tilt)``; with the sim's
  linear rotor model ``T = thrust * T_max`` the true hover thrust is ``1 / (T/W)`` = 0.5,
  which is what MPC_THR_HOVER reports.
* ArduPilot, GUID_OPTIONS bit 3 (value 8) set: ``thrust`` is a throttle,
  ``thrust_n = thrust * T_max`` with angle boost (ATC_ANGLE_BOOST, default on): the world
  divides by ``cos(phi) cos(theta)`` itself.
* ArduPilot, default: ``thrust`` is a climb rate, 0.5 holds, above
  ``(t - 0.5) * 2 * WPNAV_SPEED_UP`` and below ``-(0.5 - t) * 2 * WPNAV_SPEED_DN`` (cm/s in the
  parameters), flown by the autopilot's climb-rate loop.
"""

from __future__ import annotations

import enum
import functools
import logging
import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.errors import ConfigError
from companion.frames import quat_from_euler, quat_normalize, yaw_of
from companion.params import VehicleParams

log = logging.getLogger(__name__)

# MAVLink numbers used here (common.xml / minimal.xml); kept numeric so that this module does
# not need pymavlink.
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_SAFETY_ARMED = 128

MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5

MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
MAV_LANDED_STATE_LANDING = 4

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12

MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6

MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9

# SET_ATTITUDE_TARGET type_mask bits
ATT_IGNORE_ROLL_RATE = 1
ATT_IGNORE_PITCH_RATE = 2
ATT_IGNORE_YAW_RATE = 4
ATT_USE_THRUST_BODY = 32
ATT_IGNORE_THROTTLE = 64
ATT_IGNORE_ATTITUDE = 128

FORCE_MAGIC = 21196
"""MAV_CMD_COMPONENT_ARM_DISARM param2 that forces (arming checks / disarm in the air)."""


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
            raise PersonaError(f"autopilot type {text!r}: expected one of px4, ardupilot") from None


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


# ----------------------------------------------------------------------------------------------
# Parameters


@dataclass(frozen=True)
class ParamSpec:
    """One firmware parameter: name (<= 16 chars), default, MAV_PARAM_TYPE, range, meaning."""

    name: str
    default: float
    mav_type: int
    minimum: float = -math.inf
    maximum: float = math.inf
    doc: str = ""

    @property
    def is_integer(self) -> bool:
        return self.mav_type != MAV_PARAM_TYPE_REAL32


class ParamStore:
    """The persona's parameters, in a fixed order (PARAM_VALUE.param_index).

    ``bytewise`` selects PX4's encoding of integer parameters in the float field of
    PARAM_VALUE / PARAM_SET (the int32's bytes, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE);
    otherwise ArduPilot's C cast (the value as a float).
    """

    def __init__(self, specs: list[ParamSpec], bytewise: bool) -> None:
        self._specs = {s.name: s for s in specs}
        self._order = [s.name for s in specs]
        self._values = {s.name: float(s.default) for s in specs}
        self.bytewise = bytewise

    def __contains__(self, name: str) -> bool:
        return name in self._specs

    def __len__(self) -> int:
        return len(self._order)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def names(self) -> list[str]:
        return list(self._order)

    def index(self, name: str) -> int:
        return self._order.index(name)

    def name_at(self, index: int) -> str | None:
        return self._order[index] if 0 <= index < len(self._order) else None

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def set(self, name: str, value: float) -> bool:
        """Set a value (rounded for an integer type); False if unknown, not finite or out of range."""
        spec = self._specs.get(name)
        if spec is None or not math.isfinite(value):
            return False
        if spec.is_integer:
            value = float(round(value))
        if not spec.minimum <= value <= spec.maximum:
            return False
        self._values[name] = float(value)
        return True

    def encode(self, name: str) -> tuple[float, int]:
        """(param_value field, param_type) for a PARAM_VALUE."""
        spec = self._specs[name]
        v = self._values[name]
        if spec.is_integer and self.bytewise:
            return struct.unpack("<f", struct.pack("<i", int(v)))[0], spec.mav_type
        return v, spec.mav_type

    def decode(self, name: str, wire_value: float) -> float:
        """The value a PARAM_SET's float field carries for this parameter."""
        spec = self._specs[name]
        if spec.is_integer and self.bytewise:
            return float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
        return float(wire_value)

    def items(self) -> Iterator[tuple[str, float]]:
        for n in self._order:
            yield n, self._values[n]


# ----------------------------------------------------------------------------------------------
# Modes


class Px4Mode(enum.Enum):
    """PX4 modes modelled, as (main mode, sub mode) of px4_custom_mode.h."""

    AUTO_LOITER = (4, 3)
    AUTO_RTL = (4, 5)
    AUTO_LAND = (4, 6)
    OFFBOARD = (6, 0)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode packing: ``main << 16 | sub << 24``."""
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @property
    def label(self) -> str:
        return {"AUTO_LOITER": "AUTO.LOITER", "AUTO_LAND": "AUTO.LAND",
                "AUTO_RTL": "AUTO.RTL"}.get(self.name, self.name)


class RtlPhase(enum.Enum):
    """The phases of the PX4 persona's Return (navigator ``RtlDirect::RTLState`` in brackets)."""

    CLIMB = "climb"        # climb above the entry point to the return altitude (CLIMBING)
    RETURN = "return"      # fly at the return altitude to above home (MOVE_TO_LOITER)
    DESCEND = "descend"    # descend to the loiter altitude above home (LOITER_DOWN)
    LOITER = "loiter"      # hold RTL_LAND_DELAY there, -1: for ever (LOITER_HOLD)
    LAND = "land"          # land at home at MPC_LAND_SPEED (LAND)


class ArduCopterMode(enum.IntEnum):
    """ArduCopter flight modes modelled (custom_mode numbers of ardupilotmega.xml COPTER_MODE)."""

    GUIDED = 4
    LOITER = 5
    LAND = 9
    GUIDED_NOGPS = 20


# ----------------------------------------------------------------------------------------------
# The personas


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
        if self.landed:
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


class Px4Persona(Persona):
    """PX4 multicopter (v1.14-like): autopilot id 12, packed custom modes, OFFBOARD.

    * OFFBOARD is accepted only if setpoints that keep offboard alive have been streaming for
      at least ``OFFBOARD_ENTRY_STREAM_S`` (1 s) with no gap above ``OFFBOARD_MAX_GAP_S`` (0.5 s,
      i.e. >= 2 Hz) and the last one is at most 0.5 s old; otherwise TEMPORARILY_REJECTED
      (what PX4's commander answers to a refused mode change). An unknown mode: DENIED.
    * SET_ATTITUDE_TARGET: target system/component must match or be 0; every valid message
      refreshes the offboard keep-alive except one with THROTTLE_IGNORE (PX4 PR 27627); it is
      obeyed only in OFFBOARD and armed. Attitude mode: ``body_yaw_rate`` is a yaw feed-forward
      (roll/pitch rates unused); with ATTITUDE_IGNORE the rates are tracked (rate mode).
    * Offboard loss (OFFBOARD, armed, no keep-alive for COM_OF_LOSS_T): failsafe. It holds
      (AUTO.LOITER) for COM_FAIL_ACT_T (0: no hold, the action at once) then runs
      COM_OBL_RC_ACT: 3 Return (AUTO.RTL), 0-2 and 4 land (the RC-dependent actions: the sim
      has no RC, PX4's fallback), 5 hold, 6-7 disarm.
    * Return, AUTO.RTL (main 4, sub 5; navigator ``RtlDirect``, RTL_TYPE 0, simplified), entered
      by COM_OBL_RC_ACT 3, DO_SET_MODE / SET_MODE or MAV_CMD_NAV_RETURN_TO_LAUNCH. Home ``H`` is
      where the vehicle was armed (an airborne start: the start position). At entry, with
      heights ``h = -z``, ``d`` the horizontal distance to home, ``h_0`` the current height:

      - return height (``RTL::calculate_return_alt_from_cone_half_angle``): RTL_CONE_ANG = 0:
        ``h_r = max(h_0, h_H + RTL_RETURN_ALT)``; RTL_CONE_ANG > 0 (PX4's default 45): within
        NAV_ACC_RAD of home ``h_r = max(h_0, h_H + 2 d)`` (**no climb near home**), else
        ``h_r = max(h_0, h_H + 2 NAV_ACC_RAD, min(h_H + RTL_RETURN_ALT, h_H + d / tan(cone)))``,
        the cone term only for ``d <= RTL_MIN_DIST``;
      - loiter height ``h_l = min(h_H + RTL_DESCEND_ALT, h_r)``.

      Phases (:class:`RtlPhase`), each flown as a HOLD demand whose target (PX4's trajectory
      setpoint) moves every control period ``dt`` by at most ``v dt`` toward the phase's end
      point: (a) climb over the entry point to ``h_r`` at MPC_Z_V_AUTO_UP; (b) fly at ``h_r`` to
      above home at MPC_XY_CRUISE (straight line); (c) descend to ``h_l`` at MPC_Z_V_AUTO_DN;
      (d) loiter RTL_LAND_DELAY s (-1: for ever, never lands), then (e) land at home at
      MPC_LAND_SPEED (the LAND demand, landed_state LANDING). A phase ends when its target has
      reached the end point and the vehicle is within NAV_MC_ALT_RAD of it vertically and
      NAV_ACC_RAD horizontally (PX4's waypoint acceptance). Simplifications: heading held (no
      yaw to the waypoint), no terrain / geofence / rally points, RTL_LAND_DELAY 0 still
      descends to ``h_l`` first (PX4 lands straight from ``h_r``, with its land-speed profile),
      the trajectory is not jerk-limited (its velocity is fed forward to the position loop,
      ``Demand.hold_vel_ned_m_s``, as PX4's trajectory setpoint is). A landed vehicle in AUTO.RTL idles (PX4: "don't go into RTL if landed").
    * Land detector (MulticopterLandDetector, simplified): landed after LNDMC_TRIG_TIME of
      low thrust (below ``MPC_THR_MIN + LNDMC_LOW_T_THR (MPC_THR_HOVER - MPC_THR_MIN)``),
      ``|vz| < LNDMC_Z_VEL_MAX`` and ``|v_xy| < LNDMC_XY_VEL_MAX``; airborne again after 0.3 s
      of thrust above that threshold while rising, or of thrust above MPC_THR_HOVER. Disarm COM_DISARM_LAND after landing, COM_DISARM_PRFLT after an
      arming without takeoff.
    """

    autopilot_type = AutopilotType.PX4
    mav_autopilot = MAV_AUTOPILOT_PX4
    OFFBOARD_ENTRY_STREAM_S = 1.0
    OFFBOARD_MAX_GAP_S = 0.5

    def __init__(self, vehicle: VehicleParams, sysid: int = 1, compid: int = 1) -> None:
        super().__init__(vehicle, sysid, compid)
        self.mode = Px4Mode.AUTO_LOITER
        self._stream_start_s: float | None = None
        self._last_keepalive_s = -math.inf
        self._failsafe_since_s: float | None = None
        self._failsafe_action_done = False
        self.rtl_phase: RtlPhase | None = None
        """The Return's phase in AUTO.RTL, None in any other mode."""
        self._rtl_target = np.zeros(3)
        self._rtl_target_s = 0.0
        self._rtl_z = 0.0          # return height h_r as NED z
        self._rtl_loiter_z = 0.0   # loiter height h_l as NED z
        self._rtl_loiter_since_s = 0.0

    def _make_params(self) -> ParamStore:
        hover = self.vehicle.hover_thrust_norm
        r, i = MAV_PARAM_TYPE_REAL32, MAV_PARAM_TYPE_INT32
        return ParamStore([
            ParamSpec("MPC_THR_HOVER", hover, r, 0.1, 0.8, "hover thrust (normalized), the sim's true 1/(T/W)"),
            ParamSpec("MPC_THR_MIN", 0.12, r, 0.05, 1.0, "minimum collective thrust in auto modes"),
            ParamSpec("MPC_LAND_SPEED", 0.7, r, 0.6, 2.0, "landing descent speed, m/s"),
            ParamSpec("COM_OF_LOSS_T", 1.0, r, 0.0, 60.0, "offboard loss timeout, s"),
            ParamSpec("COM_OBL_RC_ACT", 0, i, 0, 7, "offboard loss action: 3 return (AUTO.RTL), 0-2 and 4 land (no RC), 5 hold, 6-7 disarm"),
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
        return {Px4Mode.AUTO_LOITER: Behaviour.HOLD, Px4Mode.AUTO_LAND: Behaviour.LAND,
                Px4Mode.OFFBOARD: Behaviour.EXTERNAL}[self.mode]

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

    def offboard_signal_ok(self, now_s: float) -> bool:
        """The entry condition of OFFBOARD: a >= 2 Hz keep-alive stream for the last 1 s."""
        return (self._stream_start_s is not None
                and now_s - self._last_keepalive_s <= self.OFFBOARD_MAX_GAP_S
                and now_s - self._stream_start_s >= self.OFFBOARD_ENTRY_STREAM_S - 1e-9)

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
        return MAV_RESULT_ACCEPTED

    @staticmethod
    def _mode_from(main: int, sub: int) -> Px4Mode | None:
        if main == 6:
            return Px4Mode.OFFBOARD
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
        self._keepalive(now_s)
        self.last_setpoint = sp
        self.last_setpoint_s = now_s
        if self.mode is Px4Mode.OFFBOARD and self.armed:
            return SetpointVerdict.APPLIED
        return SetpointVerdict.STORED

    def _keepalive(self, now_s: float) -> None:
        if self._stream_start_s is None or now_s - self._last_keepalive_s > self.OFFBOARD_MAX_GAP_S:
            self._stream_start_s = now_s
        self._last_keepalive_s = now_s

    # -- periodic ------------------------------------------------------------------------------
    def _clear_failsafe(self) -> None:
        self.in_failsafe = False
        self._failsafe_since_s = None
        self._failsafe_action_done = False

    def _check_failsafes(self, now_s: float, view: VehicleView) -> None:
        loss_t = self.params["COM_OF_LOSS_T"]
        if (self.mode is Px4Mode.OFFBOARD and self.armed
                and now_s - self._last_keepalive_s > loss_t):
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
                else:
                    self._say(MAV_SEVERITY_WARNING, "Failsafe: landing")
                    self._enter_land(view, now_s)

    # -- Return (AUTO.RTL) ---------------------------------------------------------------------
    def return_height_m(self, view: VehicleView) -> float:
        """PX4's return height ``h_r`` above the NED origin for the vehicle at ``view`` (class
        docstring; ``RTL::calculate_return_alt_from_cone_half_angle`` / RTL_CONE_ANG = 0)."""
        home_h = -float(self.home_ned_m[2])
        h_now = -float(view.pos_ned_m[2])
        ret = home_h + self.params["RTL_RETURN_ALT"]
        cone_deg = self.params["RTL_CONE_ANG"]
        if cone_deg > 0:
            d = math.hypot(float(view.pos_ned_m[0] - self.home_ned_m[0]),
                           float(view.pos_ned_m[1] - self.home_ned_m[1]))
            acc = self.params["NAV_ACC_RAD"]
            if d <= acc:
                ret = home_h + 2.0 * d
            else:
                if d <= self.params["RTL_MIN_DIST"]:
                    cone = math.radians(min(max(cone_deg, 1.0), 89.0))
                    ret = min(home_h + d / math.tan(cone), ret)
                ret = max(ret, home_h + 2.0 * acc)
        return max(ret, h_now)

    def _enter_rtl(self, view: VehicleView, now_s: float) -> None:
        """Enter AUTO.RTL: fix ``h_r`` and ``h_l`` and start the climb over the current point."""
        self._hold_yaw = float(yaw_of(view.q_ned_to_frd))
        self._rtl_target = np.array(view.pos_ned_m, dtype=float)
        self._hold_pos = self._rtl_target.copy()
        self._rtl_target_s = now_s
        h_r = self.return_height_m(view)
        home_h = -float(self.home_ned_m[2])
        self._rtl_z = -h_r
        self._rtl_loiter_z = -min(home_h + self.params["RTL_DESCEND_ALT"], h_r)
        self._set_mode(Px4Mode.AUTO_RTL)
        self.rtl_phase = RtlPhase.CLIMB
        self._count("rtl_entered")
        self._say(MAV_SEVERITY_INFO,
                  f"RTL: return at {h_r:.0f} m ({h_r - home_h:.0f} m above home)")
        if -float(view.pos_ned_m[2]) < h_r - self.params["NAV_MC_ALT_RAD"]:
            self._say(MAV_SEVERITY_INFO, "RTL: climbing")

    def _rtl_step(self, now_s: float, view: VehicleView) -> None:
        """Move the RTL target for this control period and advance the phase (class docstring)."""
        dt = max(0.0, now_s - self._rtl_target_s)
        self._rtl_target_s = now_s
        tgt = self._rtl_target
        before = tgt.copy()
        pos = view.pos_ned_m
        alt_rad = self.params["NAV_MC_ALT_RAD"]
        phase = self.rtl_phase
        if phase is RtlPhase.CLIMB:
            tgt[2] = max(tgt[2] - self.params["MPC_Z_V_AUTO_UP"] * dt, self._rtl_z)
            if tgt[2] <= self._rtl_z and abs(float(pos[2]) - self._rtl_z) <= alt_rad:
                self.rtl_phase = RtlPhase.RETURN
                self._say(MAV_SEVERITY_INFO, "RTL: returning home")
        elif phase is RtlPhase.RETURN:
            home_xy = self.home_ned_m[0:2]
            gap = home_xy - tgt[0:2]
            dist = float(np.hypot(gap[0], gap[1]))
            step = self.params["MPC_XY_CRUISE"] * dt
            tgt[0:2] = home_xy if dist <= step else tgt[0:2] + gap * (step / dist)
            tgt[2] = self._rtl_z
            off = math.hypot(float(pos[0] - home_xy[0]), float(pos[1] - home_xy[1]))
            if (dist <= step and off <= self.params["NAV_ACC_RAD"]
                    and abs(float(pos[2]) - self._rtl_z) <= alt_rad):
                self.rtl_phase = RtlPhase.DESCEND
                if self._rtl_loiter_z > self._rtl_z:
                    self._say(MAV_SEVERITY_INFO, "RTL: descending")
        elif phase is RtlPhase.DESCEND:
            tgt[2] = min(tgt[2] + self.params["MPC_Z_V_AUTO_DN"] * dt, self._rtl_loiter_z)
            if tgt[2] >= self._rtl_loiter_z and abs(float(pos[2]) - self._rtl_loiter_z) <= alt_rad:
                self.rtl_phase = RtlPhase.LOITER
                self._rtl_loiter_since_s = now_s
                if self.params["RTL_LAND_DELAY"] < 0:
                    self._say(MAV_SEVERITY_INFO, "RTL: completed, loitering")
        elif phase is RtlPhase.LOITER:
            delay = self.params["RTL_LAND_DELAY"]
            if delay >= 0 and now_s - self._rtl_loiter_since_s >= delay:
                self.rtl_phase = RtlPhase.LAND
                self._hold_pos = np.array([self.home_ned_m[0], self.home_ned_m[1], tgt[2]])
                self._say(MAV_SEVERITY_INFO, "RTL: land at home")
        if self.rtl_phase is not RtlPhase.LAND:
            self._hold_pos = tgt.copy()
            # the target's velocity this period, fed forward as PX4's trajectory setpoint is:
            # the vehicle climbs at MPC_Z_V_AUTO_UP instead of trailing the target
            self._hold_vel = (tgt - before) / dt if dt > 0.0 else np.zeros(3)
        else:
            self._hold_vel = np.zeros(3)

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
            if self.landed:  # PX4: a landed vehicle does not start a return
                self._rtl_target_s = now_s
                return self._hold_demand(view)
            self._rtl_step(now_s, view)
            if self.rtl_phase is RtlPhase.LAND:
                return self._land_demand(view, self.params["MPC_LAND_SPEED"])
            return self._hold_demand(view)
        sp = self.last_setpoint
        if sp is None:  # cannot happen: OFFBOARD needs a stream
            return self._hold_demand(view)
        return self.demand_from_setpoint(sp, view)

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
            q = tuple(float(v) for v in quat_normalize(np.array(sp.q)))
            rates = (0.0, 0.0, 0.0 if m & ATT_IGNORE_YAW_RATE else sp.body_yaw_rate)
        return Demand(DemandKind.ATTITUDE_THRUST, q_sp_ned_to_frd=q,  # type: ignore[arg-type]
                      body_rate_ff_frd_rad_s=rates, thrust_n=thrust_n, angle_boost=False)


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
    * Land detector (land_detector.cpp, simplified): landed after 1 s of throttle at the lower
      limit (below 0.4 MOT_THST_HOVER), ``|vz| < 1 m/s`` and ``|a| < 1 m/s^2`` (the earth-frame
      acceleration low-passed at 1 Hz, LAND_DETECTOR_ACCEL_LPF_CUTOFF; here the derivative of
      the estimator's velocity between updates, so filtered); airborne when the throttle exceeds
      MOT_THST_HOVER / 2. LAND disarms at touchdown; any other mode after DISARM_DELAY landed.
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
            low = view.thrust_norm <= 0.4 * hover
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


def make_persona(kind: AutopilotType | str, vehicle: VehicleParams, sysid: int = 1,
                 compid: int = 1) -> Persona:
    """The persona for ``px4`` or ``ardupilot``."""
    kind = kind if isinstance(kind, AutopilotType) else AutopilotType.parse(kind)
    if not 1 <= int(sysid) <= 255:
        raise PersonaError(f"system id {sysid!r}: expected an integer in 1..255")
    cls = Px4Persona if kind is AutopilotType.PX4 else ArduPilotPersona
    return cls(vehicle, sysid, compid)


__all__ = [
    "ArduCopterMode", "ArduPilotPersona", "AttitudeSetpoint", "AutopilotType", "Behaviour",
    "Demand", "DemandKind", "ParamSpec", "ParamStore", "Persona", "PersonaError", "Px4Mode",
    "Px4Persona", "RtlPhase", "SetpointVerdict", "VehicleView", "make_persona",
]
