"""The endpoint's input side: datagrams from the links, bounded, decoded and dispatched.

:class:`InputPump` reads what the links have into a bounded inbox and decodes and hands every
message to the dispatcher, within bounds on the work per poll (a flood delays input, never
telemetry; ``docs/safety.md``). It counts into the endpoint's :class:`sitl_bridge.health.Counters`
and gets the dispatcher as a callable: it knows nothing of :mod:`sitl_bridge.server`.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

from sitl_bridge.decode import FrameDecoder
from sitl_bridge.health import Counters
from sitl_bridge.links import Link

# the server's logger: these messages were always the endpoint's (``sitl_bridge.server: ...``)
log = logging.getLogger("sitl_bridge.server")

# Bounds on the work that input can cause (a flood must not stall the loop):
MAX_DATAGRAM_BYTES = 2048
"""Longer datagrams are not parsed (``rx_bad_oversize``): a MAVLink 2 frame is at most 280 bytes."""
RX_READ_BATCH = 256
"""Datagrams read from one link per poll (the rest wait in the kernel's buffer)."""
RX_INBOX_MAX = 1024
"""Datagrams read but not yet decoded; beyond, the oldest are dropped (``rx_shed``)."""
RX_POLL_MAX = 256
"""Datagrams decoded and handled per poll at most."""
RX_POLL_BUDGET_S = 0.002
"""Wall time one poll may spend decoding and handling (and never past the wait's deadline)."""


class InputPump:
    """The inbox and the per-link decoders of one endpoint.

    ``dispatch(msg, link)`` handles one decoded message (its exceptions are caught and counted
    here as ``rx_handler_errors``); ``wall()`` is the endpoint's wall clock (the poll budget)."""

    def __init__(self, counters: Counters, dispatch: Callable[[Any, Link], None],
                 wall: Callable[[], float]) -> None:
        self.counters = counters
        self._dispatch = dispatch
        self._wall = wall
        self.inbox: deque[tuple[Link, bytes]] = deque()
        self.decoders: dict[int, FrameDecoder] = {}

    def add_link(self, link: Link, sysid: int, compid: int) -> None:
        """Decode what ``link`` delivers (for the autopilot ``sysid``/``compid``)."""
        self.decoders[id(link)] = FrameDecoder(self.counters, sysid, compid)

    def clear(self) -> None:
        self.inbox.clear()

    def poll(self, links: Iterable[Link], deadline_wall_s: float | None = None,
             stop: Callable[[], bool] | None = None) -> None:
        """Read what the links have (at most :data:`RX_READ_BATCH` each) into the inbox, then
        decode and handle from it for at most :data:`RX_POLL_MAX` datagrams and
        :data:`RX_POLL_BUDGET_S` of wall time (and not past ``deadline_wall_s``): a flood
        delays inputs, it cannot delay telemetry. At least one datagram is handled per call;
        when the inbox is full the oldest datagram is dropped (``rx_shed``). ``stop()`` true
        after a datagram (lockstep: the frame's setpoint has released the world) leaves the
        rest in the inbox."""
        inbox = self.inbox
        c = self.counters
        for link in links:
            for data in link.recv(RX_READ_BATCH):
                if len(inbox) >= RX_INBOX_MAX:
                    inbox.popleft()
                    c.add("rx_shed", warn=True)
                inbox.append((link, data))
        if not inbox:
            return
        end = self._wall() + RX_POLL_BUDGET_S
        if deadline_wall_s is not None:
            end = min(end, deadline_wall_s)
        n = 0
        while inbox and n < RX_POLL_MAX:
            link, data = inbox.popleft()
            self.handle_datagram(data, link)
            n += 1
            if stop is not None and stop():
                break
            if self._wall() >= end:
                break

    def handle_datagram(self, data: bytes, link: Link | None) -> None:
        """Decode one datagram from ``link`` and dispatch every message in it. Never raises."""
        c = self.counters
        c.add("rx_datagrams")
        if len(data) > MAX_DATAGRAM_BYTES:
            c.add("rx_bad_oversize", warn=True)
            return
        dec = self.decoders.get(id(link)) if link is not None else None
        if dec is None:
            return
        assert link is not None
        for msg in dec.decode(data):
            try:
                self._dispatch(msg, link)
            except Exception:  # noqa: BLE001 - a handler bug must not stop the simulator
                c.add("rx_handler_errors", warn=True)
                log.exception("handler failed for %s", msg.get_type())


__all__ = ["MAX_DATAGRAM_BYTES", "RX_INBOX_MAX", "RX_POLL_BUDGET_S", "RX_POLL_MAX", "RX_READ_BATCH",
           "InputPump"]
