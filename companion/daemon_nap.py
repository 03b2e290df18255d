"""The receive loop's nap: fewer wake-ups between the frames of a real-time autopilot.

An autopilot streams more than the frames that drive the ticks (LOCAL_POSITION_NED): PX4's
ATTITUDE at 100 Hz, GLOBAL_POSITION_INT, TIMESYNC, ... each datagram of its own instant, so a
loop that waits on ``select`` wakes for each one (230-300 wake-ups a second in a real-time
landing at 50 Hz, ``tools/bench_companion.py``; with the nap 160-180, and some 12-15 % less of
the process's CPU, on a machine busy with other work). The
companion reads nothing of them before the next frame; so after a tick on a frame that came at a
real-time pace the loop sleeps (:class:`RxNap`), then reads every datagram queued meanwhile in
one drain (the link's poll reads them all, in their order), and waits on ``select`` again, in time
for the next frame:

* **When**: only with ``--time-source wall`` (a frame-driven daemon never naps: its decisions,
  and a lockstep run, stay bit for bit as without it) and only once the last
  :data:`NAP_WINDOW` frames each came at least :data:`NAP_MIN_INTERVAL_S` after the one before
  (wall time of their reading). A lockstep or faster-than-real-time simulator answers each
  setpoint with its next frame at once: never that slow, no nap.
* **How long**: until :data:`NAP_FRACTION` of the period (the median interval) after the frame
  was due (the earliest time the window's frames, projected at that period, put it at: a frame
  read late does not move the nap's end towards the next one), at most :data:`NAP_MAX_S` after
  it was read and never longer than the loop's own wait (every wait has a timeout). A frame on
  time comes after the nap and is served as without it.
* **A frame early** (found waiting when the nap ends: it came during it) is served at the nap's
  end, so at most the nap late; then no nap for ``2**n`` frames after the ``n``-th early one in a
  row (at most :data:`NAP_HOLDOFF_FRAMES`) and the window starts again: a frame's jitter costs
  a few naps, and a source that is not paced as measured soon gets none.

HEARTBEAT, the link-loss rules and the command timeouts are served by the loop right after the
nap (at most :data:`NAP_MAX_S` later than without it; each of their limits is 100 ms or more).
``companion --no-rx-nap`` (``no_rx_nap: true`` in ``--config``) waits on ``select`` as before.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import Protocol

NAP_MIN_INTERVAL_S = 0.010
"""Frames closer than this (wall) are not paced in real time at the rates a nap pays for."""
NAP_WINDOW = 8
"""Intervals (between the last ``NAP_WINDOW + 1`` frames) that must each be at least
:data:`NAP_MIN_INTERVAL_S` before a nap."""
NAP_FRACTION = 0.6
"""The nap ends this fraction of the frames' period after the latest frame was due."""
NAP_MAX_S = 0.025
"""The longest nap (s) after a frame was read: the latest that anything else is served after a tick."""
NAP_HOLDOFF_FRAMES = 256
"""The most frames without a nap after frames came early (5 s at 50 Hz): ``2**n`` after the
``n``-th early frame in a row (jitter costs a frame or two; a source that is not paced as
measured soon naps no more)."""


class _Waits(Protocol):
    def wait_readable(self, timeout_s: float) -> bool: ...


class RxNap:
    """The nap of the daemon's loop (module docstring). ``clock`` the wall clock of the frames'
    ``rx_wall_s`` (the link's), ``sleep`` the nap itself (both injected: tests use a fake clock)."""

    def __init__(self, enabled: bool, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):
        self.enabled = enabled
        self.clock = clock
        self.sleep = sleep
        self._rx: deque[float] = deque(maxlen=NAP_WINDOW + 1)
        self._until: float | None = None
        self._napped = False  # the last wait was a nap
        self._nap_since_frame = False
        self._streak = 0  # early frames in a row
        self.holdoff = 0
        self.naps = 0
        """Naps taken."""
        self.early = 0
        """Frames found waiting at the end of a nap."""

    def wait(self, link: _Waits, timeout_s: float) -> None:
        """The loop's wait: the nap if one is due (bounded by ``timeout_s``), else ``select``."""
        until, self._until = self._until, None
        if until is not None:
            d = min(until - self.clock(), timeout_s)
            if d > 0.0:
                self.sleep(d)
                self.naps += 1
                self._napped = self._nap_since_frame = True
                return
        link.wait_readable(timeout_s)

    def after_poll(self, frame_rx_s: float | None) -> None:
        """After the poll that follows :meth:`wait`: ``frame_rx_s`` the reading time of the frame
        the daemon ticked on in it (None: no tick). Measures the pace, arms the next nap."""
        napped, self._napped = self._napped, False
        if frame_rx_s is None or not self.enabled:
            return
        rx = self._rx
        if napped:  # the frame came during the nap: served at its end; no nap for a while
            self._nap_since_frame = False
            self.early += 1
            self._streak += 1
            self.holdoff = min(2 ** self._streak, NAP_HOLDOFF_FRAMES)
            rx.clear()
            rx.append(frame_rx_s)
            return
        if self._nap_since_frame:
            self._streak = 0  # the last nap ended before this frame came
        self._nap_since_frame = False
        rx.append(frame_rx_s)
        if self.holdoff > 0:
            self.holdoff -= 1
            return
        if len(rx) <= NAP_WINDOW:
            return
        t = list(rx)
        iv = sorted(t[k + 1] - t[k] for k in range(len(t) - 1))
        if iv[0] < NAP_MIN_INTERVAL_S:
            return
        period = iv[len(iv) // 2]  # the median interval
        # the latest frame's due time: the earliest the window's frames put it at (a frame read
        # late does not push the nap's end towards the next frame)
        n = len(t) - 1
        due = min(tj + (n - j) * period for j, tj in enumerate(t))
        self._until = min(due + NAP_FRACTION * period, frame_rx_s + NAP_MAX_S)

    def counts(self) -> dict[str, int | bool]:
        """For ``run.json``'s ``rx_nap``: on or off, naps taken, frames found early."""
        return {"enabled": self.enabled, "naps": self.naps, "early": self.early}

    @property
    def armed(self) -> bool:
        """A nap is due at the next :meth:`wait`."""
        return self._until is not None


__all__ = ["NAP_FRACTION", "NAP_HOLDOFF_FRAMES", "NAP_MAX_S", "NAP_MIN_INTERVAL_S", "NAP_WINDOW", "RxNap"]
