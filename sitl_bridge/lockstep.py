"""The endpoint's glue to its clock: the links' view of simulation time, and lockstep's hold.

* :class:`ClockLinkHost` is the :class:`sitl_bridge.links.LinkHost` of the endpoint's links:
  simulation time from the clock and the world's time, lockstep's frame and setpoint hooks;
* :func:`peek_setpoint` reads the frame time of a SET_ATTITUDE_TARGET that a fault link holds
  back or drops (so that it still answers the lockstep frame);
* :class:`HoldSchedule` is the re-send table of lockstep's hold at the start
  (:attr:`sitl_bridge.clock.SimClock.holding`).

Everything is passed in (the clock, the time and wall-clock sources, the streams): nothing here
imports :mod:`sitl_bridge.server`.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from sitl_bridge.clock import ClockMode, SimClock
from sitl_bridge.health import Counters
from sitl_bridge.systems import MavSystem

HOLD_MIN_INTERVAL_S = 0.01
"""Lockstep's hold at the start re-sends a stream at most every 10 ms of wall time."""


class ClockLinkHost:
    """The endpoint as the :class:`sitl_bridge.links.LinkHost` of its links (simulation clock,
    lockstep hooks): ``time_s()`` is the time the world has reached, ``wall()`` the endpoint's
    wall clock, ``setpoint_seen(data)`` what to do with a setpoint datagram a link shows."""

    def __init__(self, clock: SimClock, time_s: Callable[[], float], wall: Callable[[], float],
                 setpoint_seen: Callable[[bytes], None]) -> None:
        self._clock = clock
        self._time_s = time_s
        self._wall = wall
        self._setpoint_seen = setpoint_seen

    @property
    def lockstep(self) -> bool:
        return self._clock.mode is ClockMode.LOCKSTEP

    def _deterministic(self) -> bool:
        return self._clock.mode in (ClockMode.LOCKSTEP, ClockMode.SELFSTEP)

    def now_sim_s(self) -> float:
        t = self._time_s()
        if self._deterministic():
            return t
        mapped = self._clock.sim_at_wall(self._wall())
        return t if mapped is None else min(t, mapped)

    def wall_at_sim_s(self, sim_s: float) -> float | None:
        if self._deterministic():
            return None  # the world stops at the instant (next_event_sim_s) instead
        return self._clock.wall_at_sim(sim_s)

    def frame_delivered(self, frame_ms: int) -> None:
        self._clock.begin_frame(int(frame_ms))

    def setpoint_seen(self, data: bytes) -> None:
        self._setpoint_seen(data)


def peek_setpoint(data: bytes, sysid: int, counters: Counters, clock: SimClock,
                  sim_s: float) -> None:
    """A SET_ATTITUDE_TARGET that a fault link holds back or drops: in lockstep it still
    answers the frame (header and payload peeked, not validated; a timing hint only)."""
    if len(data) < 14 or data[0] != 0xFD:
        return
    payload = bytes(data[10:10 + data[1]]).ljust(39, b"\x00")
    time_boot_ms = struct.unpack_from("<I", payload, 0)[0]
    if payload[36] in (0, sysid):
        counters.add("lockstep_setpoints_in_flight")
        clock.on_setpoint(time_boot_ms, sim_s)


class HoldSchedule:
    """When lockstep's hold at the start re-sends each enabled stream: at its nominal interval
    scaled by ``speedup`` on the wall clock, at most every :data:`HOLD_MIN_INTERVAL_S`."""

    def __init__(self) -> None:
        self.due: dict[tuple[str, str], float] | None = None

    def reset(self) -> None:
        """The hold has ended (a later hold starts a new table)."""
        self.due = None

    def turn(self, ap: MavSystem, ship: MavSystem, now_us: int, now: float,
             speedup: float) -> tuple[set[str], set[str], float]:
        """One turn at simulation time ``now_us`` and wall time ``now``: the autopilot's and the
        ship's streams to re-send now, and the wall time of the next re-send."""
        speed = max(speedup, 1e-9)
        table = self.due if self.due is not None else {}
        first = self.due is None
        due_ap: set[str] = set()
        due_ship: set[str] = set()
        live: set[tuple[str, str]] = set()
        for tag, sysm, due in (("ap", ap, due_ap), ("ship", ship, due_ship)):
            for st in sysm.streams.values():
                if st.interval_us is None or st.next_due_us <= now_us:
                    continue  # off, or not yet sent at this instant (send_due sends it)
                key = (tag, st.name)
                live.add(key)
                iv = max(st.interval_us * 1e-6 / speed, HOLD_MIN_INTERVAL_S)
                t_due = table.get(key)
                if t_due is None or first:
                    table[key] = now + iv  # the instant's message has just gone out
                elif t_due <= now:
                    due.add(st.name)
                    table[key] = max(t_due + iv, now)
        for key in list(table):
            if key not in live:
                del table[key]
        self.due = table
        deadline = min(table.values()) if table else now + HOLD_MIN_INTERVAL_S
        return due_ap, due_ship, deadline


__all__ = ["HOLD_MIN_INTERVAL_S", "ClockLinkHost", "HoldSchedule", "peek_setpoint"]
