"""The rules of an autopilot-link outage and of a takeover (``docs/safety.md``), which the loop
consults at its ticks and between them.

An outage in flight (no message for ``heartbeat_timeout_s``, or a telemetry gap above
``link_gap_s``) enters LINK_LOST: no setpoint goes out, the autopilot's own failsafe has the
vehicle; when the link is back the companion resumes (STREAM, ENGAGE, CLIMB) or leaves the
vehicle in the autopilot's hold mode, as the profile's ``on_link_loss`` says. The companion never
fights a takeover: once the HEARTBEAT shows another mode (a pilot, a ground station, or the
autopilot's failsafe) it asks for nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from companion.link import MAV_CMD_DO_SET_MODE, MAV_LANDED_STATE_ON_GROUND
from companion.statemachine import Phase

if TYPE_CHECKING:
    from companion.autopilot import AutopilotProfile
    from companion.link import CommandTransaction, CompanionLink
    from companion.profile import LandingProfile


def link_ok(link: CompanionLink, profile: LandingProfile, phase: Phase, now: float) -> bool:
    """A message from the autopilot within ``heartbeat_timeout_s`` (wall); while the companion
    flies the vehicle (or waits for the link in LINK_LOST) a LOCAL_POSITION_NED too: HEARTBEATs
    alone fly nothing."""
    if link.autopilot_age_s(now) > profile.heartbeat_timeout_s:
        return False
    if phase.commanding or phase is Phase.LINK_LOST:
        pos = link.position
        return pos is not None and now - pos.rx_wall_s <= profile.heartbeat_timeout_s
    return True


def link_down(link: CompanionLink, phase: Phase, link_back_tel_s: float | None) -> bool:
    """LINK_LOST: no tick since the outage (``link_back_tel_s`` None: the telemetry time of the
    tick that showed the link's return), or no autopilot HEARTBEAT since the link came back."""
    if phase is not Phase.LINK_LOST:
        return False
    hb_t = link.heartbeat_rx_telemetry_s
    return link_back_tel_s is None or hb_t is None or hb_t < link_back_tel_s


def airborne_with_link(link: CompanionLink, profile: LandingProfile) -> bool:
    """The latest HEARTBEAT shows armed, not on the ground, and is recent."""
    hb = link.heartbeat
    landed = link.landed_state == MAV_LANDED_STATE_ON_GROUND
    return (hb is not None and hb.armed and not landed
            and link.autopilot_age_s() <= profile.heartbeat_timeout_s)


def still_ours(link: CompanionLink, ap: AutopilotProfile | None) -> bool:
    """The latest HEARTBEAT shows the companion's mode (OFFBOARD / GUIDED), armed."""
    hb = link.heartbeat
    return bool(hb is not None and ap is not None and hb.armed and ap.is_offboard(hb.custom_mode))


def return_failsafe_in_place(offboard_loss: dict[str, Any]) -> bool:
    """``offboard_loss_action: return`` set and verified at setup (``run.json``: offboard_loss)."""
    return bool(offboard_loss.get("action") == "return")


def hold_on_failure(link: CompanionLink, profile: LandingProfile, ap: AutopilotProfile | None,
                    offboard_loss: dict[str, Any], old: Phase) -> bool:
    """Entering FAILED from ``old``: whether the companion asks for the autopilot's hold mode."""
    if old.commanding and old is not Phase.TOUCHDOWN and still_ours(link, ap):
        # the companion gives up a vehicle it still flies: the autopilot's hold mode. Never
        # on the deck, and never after a takeover (a pilot, a ground station, or the
        # autopilot's own failsafe, e.g. its Return, has it: the companion does not fight it)
        return True
    # link back, no resume (on_link_loss: hold, no retries left): the autopilot's hold mode,
    # rather than its failsafe's blind landing on a heaving deck; a Return set up by the
    # companion (climbing clear, never landing) is left to fly
    return old is Phase.LINK_LOST and airborne_with_link(link, profile) and (
        still_ours(link, ap) or not return_failsafe_in_place(offboard_loss))


def request_hold_mode(link: CompanionLink, ap: AutopilotProfile | None,
                      timeout_s: float | None = None) -> CommandTransaction | None:
    """Ask for the autopilot's hold mode (two attempts); None when the autopilot is not known."""
    if ap is None:
        return None
    return link.command(MAV_CMD_DO_SET_MODE, (1, ap.hold_mode_param2, ap.hold_mode_param3),
                        "DO_SET_MODE hold", timeout_s=timeout_s, attempts=2)
