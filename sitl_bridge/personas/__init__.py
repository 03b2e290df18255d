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

Modules (one per firmware over a shared base; ``base`` imports no firmware module):
:mod:`~sitl_bridge.personas.constants` (MAVLink numbers), :mod:`~sitl_bridge.personas.params`
(parameter tables), :mod:`~sitl_bridge.personas.base` (:class:`Persona` and the types crossing
its boundary), :mod:`~sitl_bridge.personas.px4` with :mod:`~sitl_bridge.personas.px4_rtl` (its
Return), :mod:`~sitl_bridge.personas.ardupilot`. A new firmware is a new module with a
:class:`Persona` subclass, an :class:`AutopilotType` member and an entry in :data:`PERSONAS`.
"""

from __future__ import annotations

from companion.params import VehicleParams
from sitl_bridge.personas.ardupilot import (
    ArduCopterMode,
    ArduPilotPersona,
)
from sitl_bridge.personas.base import (
    AttitudeSetpoint,
    AutopilotType,
    Behaviour,
    Demand,
    DemandKind,
    Persona,
    PersonaError,
    SetpointVerdict,
    VehicleView,
)
from sitl_bridge.personas.constants import (
    ATT_IGNORE_ATTITUDE,
    ATT_IGNORE_PITCH_RATE,
    ATT_IGNORE_ROLL_RATE,
    ATT_IGNORE_THROTTLE,
    ATT_IGNORE_YAW_RATE,
    ATT_USE_THRUST_BODY,
    FORCE_MAGIC,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_MODE_FLAG_AUTO_ENABLED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_MODE_FLAG_STABILIZE_ENABLED,
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT16,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
)
from sitl_bridge.personas.params import (
    ParamSpec,
    ParamStore,
)
from sitl_bridge.personas.px4 import (
    Px4Mode,
    Px4Persona,
)
from sitl_bridge.personas.px4_rtl import (
    Px4Return,
    RtlPhase,
)

PERSONAS: dict[AutopilotType, type[Persona]] = {
    AutopilotType.PX4: Px4Persona,
    AutopilotType.ARDUPILOT: ArduPilotPersona,
}
"""The persona class of each :class:`AutopilotType` (what :func:`make_persona` builds)."""


def make_persona(kind: AutopilotType | str, vehicle: VehicleParams, sysid: int = 1,
                 compid: int = 1) -> Persona:
    """The persona for ``px4`` or ``ardupilot``."""
    kind = kind if isinstance(kind, AutopilotType) else AutopilotType.parse(kind)
    if not 1 <= int(sysid) <= 255:
        raise PersonaError(f"system id {sysid!r}: expected an integer in 1..255")
    cls = PERSONAS[kind]
    return cls(vehicle, sysid, compid)


__all__ = [
    "ATT_IGNORE_ATTITUDE",
    "ATT_IGNORE_PITCH_RATE",
    "ATT_IGNORE_ROLL_RATE",
    "ATT_IGNORE_THROTTLE",
    "ATT_IGNORE_YAW_RATE",
    "ATT_USE_THRUST_BODY",
    "FORCE_MAGIC",
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_PX4",
    "MAV_LANDED_STATE_IN_AIR",
    "MAV_LANDED_STATE_LANDING",
    "MAV_LANDED_STATE_ON_GROUND",
    "MAV_MODE_FLAG_AUTO_ENABLED",
    "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "MAV_MODE_FLAG_GUIDED_ENABLED",
    "MAV_MODE_FLAG_SAFETY_ARMED",
    "MAV_MODE_FLAG_STABILIZE_ENABLED",
    "MAV_PARAM_TYPE_INT16",
    "MAV_PARAM_TYPE_INT32",
    "MAV_PARAM_TYPE_INT8",
    "MAV_PARAM_TYPE_REAL32",
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_DENIED",
    "MAV_RESULT_FAILED",
    "MAV_RESULT_TEMPORARILY_REJECTED",
    "MAV_RESULT_UNSUPPORTED",
    "MAV_SEVERITY_CRITICAL",
    "MAV_SEVERITY_INFO",
    "MAV_SEVERITY_NOTICE",
    "MAV_SEVERITY_WARNING",
    "MAV_STATE_ACTIVE",
    "MAV_STATE_CRITICAL",
    "MAV_STATE_STANDBY",
    "PERSONAS",
    "ArduCopterMode",
    "ArduPilotPersona",
    "AttitudeSetpoint",
    "AutopilotType",
    "Behaviour",
    "Demand",
    "DemandKind",
    "ParamSpec",
    "ParamStore",
    "Persona",
    "PersonaError",
    "Px4Mode",
    "Px4Persona",
    "Px4Return",
    "RtlPhase",
    "SetpointVerdict",
    "VehicleView",
    "make_persona",
]
