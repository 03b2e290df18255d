"""Identities and timeouts of the companion's link (:class:`LinkConfig`)."""

from __future__ import annotations

from dataclasses import dataclass

from companion.autopilot import AutopilotKind
from companion.link.protocol import MAV_COMP_ID_AUTOPILOT1, MAV_COMP_ID_ONBOARD_COMPUTER


@dataclass
class LinkConfig:
    """Identities and timeouts of :class:`CompanionLink`."""

    vehicle_system_id: int = 1
    autopilot_component_id: int = MAV_COMP_ID_AUTOPILOT1
    companion_component_id: int = MAV_COMP_ID_ONBOARD_COMPUTER
    ship_system_id: int = 2
    heartbeat_period_s: float = 1.0
    command_timeout_s: float = 0.5
    command_retries: int = 3
    forced_kind: AutopilotKind | None = None
    deck_source: str = "odometry"
    odometry_accel_filter_s: float = 0.0
    """The profile's ``odometry_accel_filter_s`` (0: ODOMETRY gives no pad acceleration)."""
    """The profile's ``deck_source``: odometry, beacon or auto (companion.deck_source)."""
