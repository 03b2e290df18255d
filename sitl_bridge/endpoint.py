"""What the parts of the MAVLink endpoint see of it: its settings and two small Protocols.

:class:`ServerConfig` is the endpoint's settings. :class:`EndpointState` is what the encoders
(:class:`sitl_bridge.telemetry.Telemetry`) read of the endpoint, :class:`DispatchHost` what
the handlers (:class:`sitl_bridge.dispatch.Dispatcher`) read and poke:
:class:`sitl_bridge.server.SitlServer` is both, and passes itself to them, so that neither
imports :mod:`sitl_bridge.server`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from companion.errors import ConfigError
from sitl_bridge.health import Counters
from sitl_bridge.personas import AutopilotType, Persona, VehicleView
from sitl_bridge.plant import Plant
from sitl_bridge.stream import check_link_url
from sitl_bridge.systems import MavSystem


@dataclass(frozen=True)
class ServerConfig:
    """Endpoint settings (ids, URLs, rates, the geodetic home for HOME_POSITION).

    ``gcs_url``: the autopilot's ground-station link (:mod:`sitl_bridge.gcs`; None: off)."""

    autopilot: AutopilotType = AutopilotType.PX4
    url: str = "udpout:127.0.0.1:14540"
    ship_url: str | None = None
    gcs_url: str | None = None
    sysid: int = 1
    compid: int = 1
    ship_sysid: int = 2
    ship_compid: int = 1
    ship_odometry_rate_hz: float = 50.0
    autopilot_rate_hz: float = 100.0
    start_airborne: bool = True
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    stats_log_period_s: float = 10.0
    health_period_s: float = 5.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.health_period_s) and self.health_period_s >= 0):
            raise ConfigError(f"health period {self.health_period_s!r}: expected a number >= 0 "
                              "(s; 0: no health report)")
        for name in ("sysid", "ship_sysid"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 1 <= v <= 255:
                raise ConfigError(f"{name.replace('_', '-')} {v!r}: expected an integer in 1..255")
        if self.sysid == self.ship_sysid:
            raise ConfigError(f"ship-sysid {self.ship_sysid}: expected a system id other than "
                              f"the vehicle's ({self.sysid})")
        for name in ("compid", "ship_compid"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 1 <= v <= 255:
                raise ConfigError(f"{name} {v!r}: expected an integer in 1..255")
        if not (math.isfinite(self.ship_odometry_rate_hz) and 0 < self.ship_odometry_rate_hz <= 1000):
            raise ConfigError(f"ship odometry rate {self.ship_odometry_rate_hz!r}: expected a "
                              "number in (0, 1000] (Hz)")
        if not (math.isfinite(self.autopilot_rate_hz) and 1 <= self.autopilot_rate_hz <= 1000):
            raise ConfigError(f"autopilot rate {self.autopilot_rate_hz!r}: expected a number in "
                              "1..1000 (Hz)")
        check_link_url(self.url)  # UDP, serial or TCP (sitl_bridge.stream)
        if self.ship_url is not None:
            check_link_url(self.ship_url)
        if self.gcs_url is not None:
            check_link_url(self.gcs_url)


class SetpointClock(Protocol):
    """The part of :class:`sitl_bridge.clock.SimClock` the handlers use."""

    def on_setpoint(self, time_boot_ms: int, sim_s: float) -> None: ...


class EndpointState(Protocol):
    """What the telemetry encoders read of the endpoint (the server implements it)."""

    @property
    def config(self) -> ServerConfig: ...

    @property
    def counters(self) -> Counters: ...

    @property
    def persona(self) -> Persona: ...

    @property
    def plant(self) -> Plant: ...

    @property
    def ap(self) -> MavSystem | None: ...

    @property
    def ship(self) -> MavSystem | None: ...

    @property
    def home_ned_m(self) -> np.ndarray: ...

    @property
    def time_us(self) -> int: ...

    @property
    def time_s(self) -> float: ...

    def vehicle_view(self) -> VehicleView: ...


class DispatchHost(EndpointState, Protocol):
    """What the message handlers read and poke of the endpoint (the server implements it)."""

    @property
    def clock(self) -> SetpointClock: ...

    def mark_dirty(self) -> None:
        """A setpoint or command arrived: run the autopilot's update at this step."""

    def clock_frames_check(self) -> None:
        """A stream interval changed: tell the clock whether lockstep frames are on."""


__all__ = ["DispatchHost", "EndpointState", "ServerConfig", "SetpointClock"]
