"""The simulator's MAVLink systems: the autopilot and the ship, each an encoder and a stream table.

A :class:`MavSystem` is one MAVLink system/component on a :class:`sitl_bridge.links.Link`: its
pymavlink encoder (sequence numbers, MAVLink 2 signing) and its periodic streams
(:class:`Stream`, intervals in integer microseconds of simulation time). The stream names, their
message ids, the order of a frame and each persona's default rates live here.

Scheduling: message ``m`` with interval ``I_m`` is due at the multiples ``k I_m`` of simulation
time and sent at the first physics step at or after it (:meth:`Stream.set_interval` keeps the
phase on those multiples, so that equal rates coincide and a frame's messages share a time).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from companion.mav import mavlink2
from companion.signing import setup_signing
from sitl_bridge.links import Link, LinkWriter

M = mavlink2

MSG = {
    "HEARTBEAT": M.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": M.MAVLINK_MSG_ID_SYS_STATUS,
    "EXTENDED_SYS_STATE": M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "TIMESYNC": M.MAVLINK_MSG_ID_TIMESYNC,
    "ATTITUDE_TARGET": M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
    "ATTITUDE": M.MAVLINK_MSG_ID_ATTITUDE,
    "ODOMETRY": M.MAVLINK_MSG_ID_ODOMETRY,
    "ATTITUDE_QUATERNION": M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "LOCAL_POSITION_NED": M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "AUTOPILOT_VERSION": M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    "HOME_POSITION": M.MAVLINK_MSG_ID_HOME_POSITION,
    "GLOBAL_POSITION_INT": M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "GPS_GLOBAL_ORIGIN": M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
    "FOLLOW_TARGET": M.MAVLINK_MSG_ID_FOLLOW_TARGET,
}

STREAM_ORDER = ("HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "TIMESYNC", "ATTITUDE_TARGET",
                "ATTITUDE", "ODOMETRY", "GPS_GLOBAL_ORIGIN", "GLOBAL_POSITION_INT",
                "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED")
"""Autopilot streams in the order they are sent when due at the same step (LPN last)."""

SHIP_STREAMS = ("HEARTBEAT", "ODOMETRY", "GLOBAL_POSITION_INT", "ATTITUDE", "FOLLOW_TARGET")
"""The ship's streams, in their order: HEARTBEAT 1 Hz, the deck ODOMETRY at ``--ship-rate-hz``,
and the beacon (GLOBAL_POSITION_INT and ATTITUDE, as an ArduPilot beacon named by FOLL_SYSID
streams them, and FOLLOW_TARGET) at :data:`SHIP_BEACON_RATES_HZ` when the ship is underway."""

SHIP_BEACON_RATES_HZ = {"GLOBAL_POSITION_INT": 10.0, "ATTITUDE": 10.0, "FOLLOW_TARGET": 10.0}
"""The ship beacon's default rates (a ship preset with a hull; off for the paper's deck).
MAV_CMD_SET_MESSAGE_INTERVAL to the ship system changes them."""

PX4_DEFAULT_RATES_HZ = {"HEARTBEAT": 1.0, "ATTITUDE": 100.0, "ATTITUDE_QUATERNION": 50.0,
                        "LOCAL_POSITION_NED": 30.0, "ODOMETRY": 30.0, "TIMESYNC": 10.0,
                        "ATTITUDE_TARGET": 10.0, "EXTENDED_SYS_STATE": 5.0, "SYS_STATUS": 5.0,
                        "GLOBAL_POSITION_INT": 50.0, "GPS_GLOBAL_ORIGIN": 1.0}
"""PX4's onboard-link defaults (flight-stacks.md; PX4 src/modules/mavlink/mavlink_main.cpp,
``streams_mode_onboard``: GLOBAL_POSITION_INT 50 Hz, GPS_GLOBAL_ORIGIN 1 Hz) for the streams the
simulator has."""

ARDUPILOT_DEFAULT_RATES_HZ = {"HEARTBEAT": 1.0}
"""ArduPilot streams nothing but HEARTBEAT (and STATUSTEXT) until asked."""

ARDUPILOT_DATA_STREAMS = {1: (), 2: ("SYS_STATUS", "EXTENDED_SYS_STATE"),
                          6: ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"), 10: ("ATTITUDE",)}
"""REQUEST_DATA_STREAM groups (MAV_DATA_STREAM_*) that ArduPilot answers, for the legacy path
(POSITION = MSG_LOCATION, MSG_LOCAL_POSITION: ArduCopter/GCS_Mavlink.cpp ``STREAM_POSITION_msgs``).
ArduPilot sends GPS_GLOBAL_ORIGIN when its origin is set (AP_AHRS::set_home, MSG_ORIGIN) and on
request, not as a stream: the simulator sends it once, with its first telemetry."""

def ship_rates_hz(odometry_rate_hz: float, plant: Any) -> dict[str, float]:
    """The ship system's default rates: HEARTBEAT 1 Hz, the deck ODOMETRY, and the beacon
    (:data:`SHIP_BEACON_RATES_HZ`) when the plant's world has a ship underway."""
    underway = getattr(getattr(plant, "world", None), "ship", None) is not None
    return {"HEARTBEAT": 1.0, "ODOMETRY": odometry_rate_hz, **(SHIP_BEACON_RATES_HZ if underway else {})}


MIN_INTERVAL_US = 1000
"""The fastest stream: one message per millisecond (PX4 clamps rates to the link, too)."""


@dataclass
class Stream:
    """A periodic message: its interval (µs; None = off), its default and next due time."""

    name: str
    default_interval_us: int | None
    interval_us: int | None = None
    next_due_us: int = 0

    def set_interval(self, interval_us: int | None, now_us: int) -> None:
        self.interval_us = interval_us
        if interval_us is not None:
            # keep the phase on the multiples of the interval so that equal rates coincide
            self.next_due_us = (now_us // interval_us + 1) * interval_us if now_us > 0 else 0

    def advance(self, now_us: int) -> None:
        """The message due now has been sent: schedule the next one (skip ahead if behind)."""
        iv = self.interval_us
        if iv is None:
            return
        self.next_due_us += iv
        if self.next_due_us <= now_us:  # fell behind (rate changed, long step): skip ahead
            self.next_due_us = (now_us // iv + 1) * iv


def interval_us(rate_hz: float) -> int:
    """The stream interval (µs) of a rate (Hz), at least :data:`MIN_INTERVAL_US`."""
    return max(MIN_INTERVAL_US, int(round(1e6 / rate_hz)))


class MavSystem:
    """One MAVLink system/component on a link: its encoder (sequence numbers, signing) and its
    stream table."""

    def __init__(self, link: Link, sysid: int, compid: int, streams: dict[str, float],
                 streamable: Iterable[str]) -> None:
        self.link = link
        self.sysid = sysid
        self.compid = compid
        self.mav = M.MAVLink(LinkWriter(link), srcSystem=sysid, srcComponent=compid)
        self.mav.WIRE_PROTOCOL_VERSION = "2.0"
        self.streams: dict[str, Stream] = {}
        for name in streamable:
            rate = streams.get(name)
            iv = interval_us(rate) if rate else None
            self.streams[name] = Stream(name, iv, iv, 0)

    def setup_signing(self, secret_key: bytes, link_id: int = 0,
                      initial_timestamp: int | None = None) -> None:
        """Sign every frame this system sends (MAVLink 2 signing, off by default; the
        timestamp starts at the wall clock's now, 10 µs units since 2015)."""
        setup_signing(self.mav, secret_key, link_id, allow_unsigned=None, sign_outgoing=True,
                      initial_timestamp=initial_timestamp)

    def send(self, msg: Any) -> None:
        self.mav.send(msg)

    def due(self, now_us: int) -> list[Stream]:
        return [s for s in self.streams.values()
                if s.interval_us is not None and s.next_due_us <= now_us]

    def next_due_us(self) -> int | None:
        dues = [s.next_due_us for s in self.streams.values() if s.interval_us is not None]
        return min(dues) if dues else None


__all__ = ["ARDUPILOT_DATA_STREAMS", "ARDUPILOT_DEFAULT_RATES_HZ", "MIN_INTERVAL_US", "MSG",
           "MavSystem", "PX4_DEFAULT_RATES_HZ", "SHIP_BEACON_RATES_HZ", "SHIP_STREAMS",
           "STREAM_ORDER", "Stream", "interval_us", "ship_rates_hz"]
