"""The endpoint's waits: reading its links until a wall-clock deadline or a lockstep release.

:class:`LinkWaiter` owns the wake-up socket pair (so that :meth:`LinkWaiter.wake`, from another
thread or a signal handler, ends a ``select()`` at once) and runs the wait loop: poll the inputs,
service the links, sleep in ``select()`` until the next link event or the deadline, and spin
the last :data:`SPIN_S` before a telemetry instant. The stop flag, the wall clock and the input
poll are passed in: nothing here imports :mod:`sitl_bridge.server`.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable, Sequence

from sitl_bridge.links import Link

SPIN_S = 0.0003
"""In a paced wait the last 0.3 ms before a telemetry instant are spun, not slept."""

Poll = Callable[[Sequence[Link], "float | None", "Callable[[], bool] | None"], None]
"""``poll(links, deadline_wall_s, stop)``: read and handle inputs (:meth:`InputPump.poll`)."""


class LinkWaiter:
    """The wait loop of one endpoint (``stop``: its stop flag, ``wall``: its wall clock,
    ``poll``: its input poll)."""

    def __init__(self, stop: threading.Event, wall: Callable[[], float], poll: Poll) -> None:
        self._stop = stop
        self._wall = wall
        self._poll = poll
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None

    def open(self) -> None:
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)

    def close(self) -> None:
        for s in (self._wake_r, self._wake_w):
            if s is not None:
                s.close()
        self._wake_r = self._wake_w = None

    def wake(self) -> None:
        """End the current wait's sleep (thread- and signal-handler-safe)."""
        w = self._wake_w
        if w is not None:
            try:
                w.send(b"x")
            except OSError:
                pass

    def wait(self, links: Sequence[Link], deadline_wall_s: float,
             done: Callable[[], bool] | None) -> None:
        """Read inputs until ``deadline_wall_s``, or, with ``done`` (lockstep), until ``done()``
        after a datagram: the inputs after the one that releases are left for the next wait."""
        lockstep = done is not None
        maybe = [lk.fileno() for lk in links]
        pollable = all(f is not None for f in maybe)  # a link without a socket is polled at 1 kHz
        fds: list[int] = [f for f in maybe if f is not None]
        if self._wake_r is not None:
            fds.append(self._wake_r.fileno())
        while not self._stop.is_set():
            self._poll(links, None if lockstep else deadline_wall_s, done)
            if done is not None and done():
                return
            now = self._wall()
            for link in links:
                link.service(now)
            limit = deadline_wall_s
            for link in links:
                ev = link.next_event_wall_s()
                if ev is not None:
                    limit = min(limit, ev)
            timeout = limit - now
            if timeout <= 0:
                if limit >= deadline_wall_s:
                    return
                continue
            if not pollable:
                timeout = min(timeout, 0.001)
            if not lockstep and limit >= deadline_wall_s:
                # wake SPIN_S early and spin to the deadline: the timer slack of select()
                # (~0.1 ms) would otherwise land on every telemetry instant
                if timeout <= SPIN_S:
                    continue
                timeout -= SPIN_S
            try:
                ready, _, _ = select.select(fds, [], [], timeout)
            except (OSError, ValueError):
                time.sleep(min(timeout, 0.001))
                ready = []
            if ready:
                self._drain_wake()

    def _drain_wake(self) -> None:
        if self._wake_r is None:
            return
        try:
            while self._wake_r.recv(64):
                pass
        except (BlockingIOError, OSError):
            pass


__all__ = ["SPIN_S", "LinkWaiter"]
