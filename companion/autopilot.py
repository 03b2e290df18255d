"""What differs between PX4 and ArduPilot on the wire (see ../shared/docs/flight-stacks.md).

No pymavlink here: the numbers are MAVLink's and the stacks' own, written out, so that the
numeric core (:mod:`companion.control.thrust`) can use :class:`AutopilotKind` without importing
pymavlink.

=====================  =================================  ==================================
                       PX4                                ArduPilot copter
=====================  =================================  ==================================
HEARTBEAT.autopilot    12 (MAV_AUTOPILOT_PX4)             3 (MAV_AUTOPILOT_ARDUPILOTMEGA)
offboard mode          DO_SET_MODE p1 = 1, p2 = 6         DO_SET_MODE p1 = 1, p2 = 20
                       (OFFBOARD main mode)               (GUIDED_NOGPS)
custom_mode in HB      main << 16 | sub << 24             the mode number
hold mode              AUTO.LOITER (4 << 16 | 3 << 24)    LOITER (5)
thrust field           normalized thrust, passed through  throttle with GUID_OPTIONS = 8,
                                                          angle boost divides by the tilt
hover parameter        MPC_THR_HOVER                      MOT_THST_HOVER
setpoint before mode   any setpoint younger than          not required
                       COM_OF_LOSS_T (offboardCheck.cpp)
type_mask              3: attitude + yaw-rate feed-       7 or 0 only
                       forward (roll/pitch rates ignored)
landed state           reported by its land detector      never in GUIDED_NOGPS with thrust
                                                          as throttle (land_detector.cpp):
                                                          only a forced disarm ends it
yaw                    absolute heading in q              absolute heading in q
setpoint timeout       COM_OF_LOSS_T (1 s), then the      GUID_TIMEOUT (3 s), then level at
                       failsafe: COM_OBL_RC_ACT (default  zero climb rate (stays in GUIDED)
                       0 = Position hold; the companion
                       sets 3 = Return, docs/safety.md)
=====================  =================================  ==================================
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from companion.errors import ConfigError

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_AUTOPILOT_INVALID = 8
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

PX4_MAIN_MODE_AUTO = 4
PX4_MAIN_MODE_OFFBOARD = 6
PX4_SUB_MODE_AUTO_LOITER = 3
PX4_SUB_MODE_AUTO_LAND = 6

ARDUPILOT_MODE_GUIDED = 4
ARDUPILOT_MODE_LOITER = 5
ARDUPILOT_MODE_LAND = 9
ARDUPILOT_MODE_GUIDED_NOGPS = 20

ARDUPILOT_GUID_OPTIONS_THRUST = 8
"""GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET.thrust is a thrust (throttle), not a climb rate."""

TYPE_MASK_IGNORE_BODY_RATES = 7
TYPE_MASK_USE_BODY_RATES = 0
TYPE_MASK_IGNORE_ROLL_PITCH_RATES = 3
"""Bits 1 and 2: the attitude with its yaw-rate feed-forward only. Current PX4
(src/modules/mavlink/mavlink_receiver.cpp, handle_message_set_attitude_target) takes the attitude
alone whenever it is given (the yaw rate as ``yaw_sp_move_rate``), so 3 flies exactly like 0
there; PX4 up to v1.11 also published the roll and pitch rates as a rate setpoint of their own,
which competed with its attitude controller's, unless one of them was ignored. 3 is right on
both (docs/mavlink.md)."""


class AutopilotKind(Enum):
    """The flight stack on the other end of the link."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"

    @classmethod
    def from_heartbeat(cls, autopilot_field: int) -> AutopilotKind | None:
        """From HEARTBEAT.autopilot: 12 PX4, 3 ArduPilot; ``None`` for anything else."""
        return {MAV_AUTOPILOT_PX4: cls.PX4, MAV_AUTOPILOT_ARDUPILOTMEGA: cls.ARDUPILOT}.get(int(autopilot_field))

    @classmethod
    def parse(cls, text: str) -> AutopilotKind | None:
        """``px4`` / ``ardupilot`` -> the kind, ``auto`` -> ``None``; ConfigError otherwise."""
        t = str(text).strip().lower()
        if t == "auto":
            return None
        for k in cls:
            if k.value == t:
                return k
        raise ConfigError(f"autopilot type {text!r}: expected one of auto, px4, ardupilot")


@dataclass(frozen=True)
class AutopilotProfile:
    """The per-stack numbers the daemon needs."""

    kind: AutopilotKind
    offboard_mode_param2: int
    """``param2`` of MAV_CMD_DO_SET_MODE that enters the companion's mode."""
    hold_mode_param2: int
    hold_mode_param3: int
    hover_param: str
    """Name of the hover-thrust parameter (normalized 0..1)."""
    required_param_bits: tuple[tuple[str, int], ...]
    """Integer parameters whose bits must be set (read, OR-ed in, set and verified) before
    flying: (name, bits)."""
    stream_before_engage: bool
    type_mask: int
    """SET_ATTITUDE_TARGET type_mask with the body-rate feed-forward."""
    reports_landed: bool = True
    """The stack's land detector reports ``landed_state`` 1 (EXTENDED_SYS_STATE) in the
    companion's mode. False for ArduPilot in GUIDED_NOGPS with thrust as throttle
    (ArduCopter/land_detector.cpp waits for the attitude controller's throttle mix at its minimum,
    which nothing sets in that mode): the disarm task then forces the disarm once the idle on the
    deck is over, instead of waiting ``disarm_timeout_s`` for a landed state that never comes."""
    setpoint_timeout_param: str = ""
    """The float parameter (s) for which the autopilot flies the last setpoint after the stream
    stops, before its own failsafe: set by the daemon to the profile's
    ``autopilot_setpoint_timeout_s`` (``docs/safety.md``)."""
    return_failsafe_params: tuple[tuple[str, float], ...] = ()
    """(name, value) set and verified at setup when the profile's ``offboard_loss_action`` is
    ``return``: the autopilot's own answer to a lost companion climbs clear of the deck and
    waits there, instead of landing blind on a heaving deck (``docs/safety.md``). Empty: the
    stack has no such setting (ArduPilot levels at zero climb rate after GUID_TIMEOUT)."""

    def is_offboard(self, custom_mode: int) -> bool:
        """True if HEARTBEAT.custom_mode shows the companion's mode (OFFBOARD / GUIDED[_NOGPS])."""
        cm = int(custom_mode)
        if self.kind is AutopilotKind.PX4:
            return (cm >> 16) & 0xFF == PX4_MAIN_MODE_OFFBOARD
        return cm in (ARDUPILOT_MODE_GUIDED_NOGPS, ARDUPILOT_MODE_GUIDED)

    def mode_name(self, custom_mode: int) -> str:
        cm = int(custom_mode)
        if self.kind is AutopilotKind.PX4:
            main, sub = (cm >> 16) & 0xFF, (cm >> 24) & 0xFF
            names = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                     7: "STABILIZED", 8: "RATTITUDE"}
            subs = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
            name = names.get(main, f"main{main}")
            return f"{name}.{subs.get(sub, sub)}" if main == PX4_MAIN_MODE_AUTO else name
        names = {0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
                 9: "LAND", 16: "POSHOLD", 17: "BRAKE", 20: "GUIDED_NOGPS"}
        return names.get(cm, f"mode{cm}")


PX4_PROFILE = AutopilotProfile(
    kind=AutopilotKind.PX4,
    offboard_mode_param2=PX4_MAIN_MODE_OFFBOARD,
    hold_mode_param2=PX4_MAIN_MODE_AUTO,
    hold_mode_param3=PX4_SUB_MODE_AUTO_LOITER,
    hover_param="MPC_THR_HOVER",
    required_param_bits=(),
    stream_before_engage=True,
    type_mask=TYPE_MASK_IGNORE_ROLL_PITCH_RATES,
    setpoint_timeout_param="COM_OF_LOSS_T",
    # offboard loss -> Return at once (no 5 s hold low over the deck), climb to RTL_RETURN_ALT
    # even next to home (cone off), then loiter at RTL_DESCEND_ALT for ever (no auto-landing)
    return_failsafe_params=(("COM_OBL_RC_ACT", 3.0), ("COM_FAIL_ACT_T", 0.0), ("RTL_CONE_ANG", 0.0),
                            ("RTL_LAND_DELAY", -1.0)),
)

ARDUPILOT_PROFILE = AutopilotProfile(
    kind=AutopilotKind.ARDUPILOT,
    offboard_mode_param2=ARDUPILOT_MODE_GUIDED_NOGPS,
    hold_mode_param2=ARDUPILOT_MODE_LOITER,
    hold_mode_param3=0,
    hover_param="MOT_THST_HOVER",
    required_param_bits=(("GUID_OPTIONS", ARDUPILOT_GUID_OPTIONS_THRUST),),
    stream_before_engage=False,
    type_mask=TYPE_MASK_USE_BODY_RATES,
    reports_landed=False,
    setpoint_timeout_param="GUID_TIMEOUT",
)


def profile_for(kind: AutopilotKind) -> AutopilotProfile:
    """The :class:`AutopilotProfile` of a stack."""
    return PX4_PROFILE if kind is AutopilotKind.PX4 else ARDUPILOT_PROFILE
