"""The typed samples the validators make of telemetry: position, attitude, deck, heartbeat."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from companion.autopilot import AutopilotKind

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray


@dataclass(frozen=True)
class PositionSample:
    """LOCAL_POSITION_NED: ``time_boot_ms`` and NED position (m) / velocity (m/s)."""

    time_boot_ms: int
    pos_ned_m: NDArray[np.float64]
    vel_ned_m_s: NDArray[np.float64]
    rx_wall_s: float

    @property
    def time_s(self) -> float:
        return self.time_boot_ms * 1e-3


@dataclass(frozen=True)
class AttitudeSample:
    """ATTITUDE_QUATERNION: ``q_ned_to_frd`` (w, x, y, z), normalised, and FRD body rates."""

    time_boot_ms: int
    q_ned_to_frd: NDArray[np.float64]
    rates_frd_rad_s: NDArray[np.float64]
    rx_wall_s: float


@dataclass(frozen=True)
class DeckSample:
    """The deck (ship ODOMETRY, or the beacon: companion.deck_source): the pad's position / velocity in
    the vehicle's local NED frame.

    ``rx_telemetry_s`` is the autopilot's telemetry time (latest LOCAL_POSITION_NED) when the
    sample arrived: deck age is measured on the telemetry clock (lockstep-safe).
    """

    time_usec: int
    pos_ned_m: NDArray[np.float64]
    vel_ned_m_s: NDArray[np.float64]
    q_ned_to_frd: NDArray[np.float64]
    quality: int
    rx_wall_s: float
    rx_telemetry_s: float
    rates_frd_rad_s: NDArray[np.float64] | None = None
    """The deck's body rates (ship FRD, rad/s): ODOMETRY's rollspeed..yawspeed, or the beacon's ATTITUDE."""
    accel_ned_m_s2: NDArray[np.float64] | None = None
    """The pad's acceleration (NED, m/s^2) where the source gives it (the beacon's FOLLOW_TARGET)."""


@dataclass(frozen=True)
class HeartbeatInfo:
    """The autopilot's HEARTBEAT."""

    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    rx_wall_s: float

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & 128)

    @property
    def kind(self) -> AutopilotKind | None:
        return AutopilotKind.from_heartbeat(self.autopilot)
