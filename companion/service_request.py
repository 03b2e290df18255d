"""The landing request of the service (``docs/mavlink.md``, "The landing service"): the command
a ground station addresses to the companion, its answers, and the readiness rule.

The request is a COMMAND_LONG ``MAV_CMD_USER_1`` (31010) addressed to the companion: target
system the vehicle's (``vehicle_system_id``), target component 191 (MAV_COMP_ID_ONBOARD_COMPUTER,
the companion's HEARTBEAT). ``param1``: :data:`ACTION_LAND` (1) land now, :data:`ACTION_CANCEL`
(0) cancel (a wave-off to the safe height, then the autopilot's hold), :data:`ACTION_QUERY` (2)
ask whether a request would be accepted now. Not MAV_CMD_NAV_LAND: the same command with a
broadcast or autopilot target makes the autopilot land by itself (PX4 AUTO.LAND, ArduPilot
LAND), blind to the deck's heave; a USER_1 that reaches the autopilot is refused (UNSUPPORTED)
and does nothing.

The answer is a COMMAND_ACK to the sender with ``result`` ACCEPTED, TEMPORARILY_REJECTED (not
now: try again when the reason is gone) or DENIED (not in this state, or a bad ``param1``), the
reason's code in ``result_param2`` (:data:`REASONS`) and a STATUSTEXT that says it in words.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from companion.link import MAV_LANDED_STATE_ON_GROUND
from companion.link.protocol import MAV_COMP_ID_ONBOARD_COMPUTER

if TYPE_CHECKING:
    from companion.link import CompanionLink
    from companion.profile import LandingProfile

MAV_CMD_USER_1 = 31010
REQUEST_COMMAND = MAV_CMD_USER_1
"""The command of the landing request (module docstring)."""
REQUEST_COMPONENT = MAV_COMP_ID_ONBOARD_COMPUTER

ACTION_CANCEL = 0
ACTION_LAND = 1
ACTION_QUERY = 2

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3

REASON_NONE = 0
REASON_SETUP = 1
REASON_LINK = 2
REASON_DECK = 3
REASON_NOT_FLYING = 4
REASON_NOTHING_TO_CANCEL = 5
REASON_ON_DECK = 6
REASON_BAD_ACTION = 7
REASON_STOPPING = 8
REASONS = {REASON_NONE: "", REASON_SETUP: "set-up not done", REASON_LINK: "autopilot telemetry stale",
           REASON_DECK: "deck data stale", REASON_NOT_FLYING: "vehicle not flying (disarmed or on the ground)",
           REASON_NOTHING_TO_CANCEL: "no landing to cancel", REASON_ON_DECK: "on the deck: the disarm finishes",
           REASON_BAD_ACTION: "param1 must be 0 cancel, 1 land or 2 query", REASON_STOPPING: "companion stopping"}
"""``COMMAND_ACK.result_param2`` of a refusal, and its words (the STATUSTEXT)."""


def action_of(msg: Any) -> int | None:
    """``param1`` of a request as an action, None if it is none of them."""
    try:
        p1 = float(msg.param1)
    except (TypeError, ValueError):
        return None
    if not math.isfinite(p1) or p1 not in (ACTION_CANCEL, ACTION_LAND, ACTION_QUERY):
        return None
    return int(p1)


def is_request(msg: Any) -> bool:
    return int(getattr(msg, "command", -1)) == REQUEST_COMMAND


def readiness(link: CompanionLink, profile: LandingProfile, setup_done: bool, now: float) -> int:
    """Why a landing request cannot be accepted now (:data:`REASON_NONE` when it can): the set-up
    done, the autopilot's telemetry (HEARTBEAT, position, attitude) fresh, the deck data fresh,
    and the vehicle armed and in the air (a service never takes a vehicle off the deck)."""
    if not setup_done:
        return REASON_SETUP
    pos, att, hb = link.position, link.attitude, link.heartbeat
    # the daemon's own rule out of WAIT_LINK: the autopilot heard within heartbeat_timeout_s, a
    # position and an attitude of the same instant (a lockstep simulator holding its world
    # repeats one frame, which keeps the first copy's receive time: not stale)
    if (hb is None or pos is None or att is None or link.autopilot_age_s(now) > profile.heartbeat_timeout_s
            or link.attitude_age_s() > profile.attitude_timeout_s):
        return REASON_LINK
    if link.deck is None or link.deck_age_s() > profile.deck_timeout_s:
        return REASON_DECK
    if not hb.armed or link.landed_state == MAV_LANDED_STATE_ON_GROUND:
        return REASON_NOT_FLYING
    return REASON_NONE


__all__ = ["ACTION_CANCEL", "ACTION_LAND", "ACTION_QUERY", "REASONS", "REQUEST_COMMAND", "REQUEST_COMPONENT",
           "action_of", "is_request", "readiness"]
