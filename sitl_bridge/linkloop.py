"""The endpoint's waits: reading its links until a wall-clock deadline or a lockstep release.

:class:`LinkWaiter` owns the wake-up socket pair (so that :meth:`LinkWaiter.wake`, from another
thread or a signal handler, ends a ``select()`` at once) and runs the wait loop: poll the inputs,
service the links, sleep in ``select()`` until the next link event or the deadline, and spin
the last :data:`SPIN_S` before a telemetry instant. The stop flag, the wall clock and the input
poll are passed in: nothing here imports :mod:`sitl_bridge.server`. A link with ``filenos()`` (a
TCP server: its listening socket and its clients) is asked for its descriptors at every turn; a
link with ``tx_pending()`` true (bytes the kernel has not taken yet) is polled every millisecond.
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

def _false() -> bool:
    return False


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
        fds, pollable = self._fds(links)
        dynamic = any(hasattr(lk, "filenos") for lk in links)  # a TCP server gains clients
        while not self._stop.is_set():
            if dynamic:
                fds, pollable = self._fds(links)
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
            if not pollable or any(getattr(lk, "tx_pending", _false)() for lk in links):
                timeout = min(timeout, 0.001)  # no descriptor, or bytes left to write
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

    def _fds(self, links: Sequence[Link]) -> tuple[list[int], bool]:
        """The descriptors to wait on (a stream server's: its listening socket and clients),
        and whether every link has one (a link without is polled at 1 kHz)."""
        fds: list[int] = []
        pollable = True
        for lk in links:
            many = getattr(lk, "filenos", None)
            if many is not None:
                fds.extend(many())
                continue
            fd = lk.fileno()
            if fd is None:
                pollable = False
            else:
                fds.append(fd)
        if self._wake_r is not None:
            fds.append(self._wake_r.fileno())
        return fds, pollable

    def _drain_wake(self) -> None:
        if self._wake_r is None:
            return
        try:
            while self._wake_r.recv(64):
                pass
        except (BlockingIOError, OSError):
            pass


__all__ = ["SPIN_S", "LinkWaiter"]
