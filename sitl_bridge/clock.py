"""Clocks of the simulator: how simulation time maps to wall time, and the lockstep handshake.

Simulation time is the only time on the wire (every telemetry timestamp is simulation time
since start). The clock decides when the server may advance it:

* ``realtime``: simulation time follows the wall clock, ``t_wall = t0_wall + (t_sim - t0_sim)``.
* ``speedup``: ``t_wall = t0_wall + (t_sim - t0_sim) / X`` (``--speedup X``).
* ``lockstep``: once a setpoint stream has begun, the world advances to the next telemetry frame
  only when the SET_ATTITUDE_TARGET answering the last LOCAL_POSITION_NED has arrived
  (``time_boot_ms >= frame time``, received after the frame was sent), or after
  ``lockstep_timeout_s`` of wall time. Between frames it runs as fast as the CPU allows. After
  ``max_consecutive_timeouts`` timeouts in a row it free-runs (paced at ``speedup``, default
  real time) until setpoints resume. Before the stream begins the world is **held** at its start
  time (:attr:`SimClock.holding`): the server keeps answering commands and parameters and
  re-sends the start instant's telemetry (HEARTBEAT, the frame, ...) at the nominal rates
  scaled by ``speedup`` on the wall clock, so that a companion can connect, request streams and
  start streaming however long it takes to start; the first SET_ATTITUDE_TARGET ends the hold.
  So a seeded run in lockstep does not depend on how fast the peer starts (``docs/world.md``,
  "Clock"). ``hold_at_start=False`` restores pacing before the stream instead.
* ``selfstep``: never waits and never paces (the benchmark, batch runs without a peer).

The clock does no I/O and reads the wall clock through an injected function, so that it can
be tested without sleeping.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from companion.errors import ConfigError


class ClockError(ConfigError):
    """A clock option is out of range."""


class ClockMode(enum.Enum):
    REALTIME = "realtime"
    SPEEDUP = "speedup"
    LOCKSTEP = "lockstep"
    SELFSTEP = "selfstep"

    @classmethod
    def parse(cls, text: str) -> ClockMode:
        try:
            return cls(str(text).lower())
        except ValueError:
            raise ClockError(f"clock {text!r}: expected one of "
                             + ", ".join(m.value for m in cls)) from None


@dataclass(frozen=True)
class ClockConfig:
    """Clock settings.

    ``speedup`` (-) paces SPEEDUP, and LOCKSTEP while it is not locked; ``lockstep_timeout_s``
    (s, wall) is the longest wait for a frame's setpoint; ``max_consecutive_timeouts`` (-)
    timeouts in a row switch lockstep to free-running; ``max_lag_s`` (s, wall) is how far the
    paced clock may fall behind before it gives up catching up (re-anchors, counted as an
    overrun); ``duration_s`` (s, simulation) stops the run, None runs until stopped;
    ``hold_at_start`` holds lockstep's world at its start time until the setpoint stream begins
    (otherwise it is paced at ``speedup`` until then).
    """

    mode: ClockMode = ClockMode.REALTIME
    speedup: float = 1.0
    lockstep_timeout_s: float = 0.2
    max_consecutive_timeouts: int = 3
    max_lag_s: float = 0.25
    duration_s: float | None = None
    hold_at_start: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.mode, ClockMode):
            raise ClockError(f"clock mode {self.mode!r}: expected a ClockMode")
        if not (math.isfinite(self.speedup) and 0.01 <= self.speedup <= 1e4):
            raise ClockError(f"speedup {self.speedup!r}: expected a number in 0.01..10000 (-)")
        if not (math.isfinite(self.lockstep_timeout_s) and 0.001 <= self.lockstep_timeout_s <= 60):
            raise ClockError(f"lockstep timeout {self.lockstep_timeout_s!r}: expected a number "
                             "in 0.001..60 (s)")
        if not 1 <= int(self.max_consecutive_timeouts) <= 1000:
            raise ClockError(f"max consecutive timeouts {self.max_consecutive_timeouts!r}: "
                             "expected an integer in 1..1000")
        if not (math.isfinite(self.max_lag_s) and self.max_lag_s > 0):
            raise ClockError(f"max lag {self.max_lag_s!r}: expected a number > 0 (s)")
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ClockError(f"duration {self.duration_s!r}: expected a number > 0 (s)")


class SimClock:
    """Pacing and the lockstep state machine (see the module docstring).

    Use: :meth:`start` once; before advancing the world to ``t`` ask :meth:`wall_deadline`
    (None: go at once); after a LOCAL_POSITION_NED frame call :meth:`begin_frame`, feed every
    SET_ATTITUDE_TARGET to :meth:`on_setpoint`, wait while :meth:`waiting` until
    :meth:`frame_deadline`, and call :meth:`on_timeout` if it passes.
    """

    def __init__(self, config: ClockConfig | None = None,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.config = config or ClockConfig()
        self._wall = wall
        self._anchor_sim_s = 0.0
        self._anchor_wall_s = 0.0
        self._anchor_valid = False
        self._stream_begun = False
        self._free_running = False
        self._frame_ms: int | None = None
        self._frame_wall_s = 0.0
        self._released = True
        self._consecutive_timeouts = 0
        self._frames_enabled = True
        self._hold_disabled = False
        self.stats: dict[str, int] = {"lockstep_frames": 0, "lockstep_releases": 0,
                                      "lockstep_timeouts": 0, "lockstep_freerun_entries": 0,
                                      "pacing_overruns": 0}

    # -- pacing --------------------------------------------------------------------------------
    @property
    def mode(self) -> ClockMode:
        return self.config.mode

    def start(self, sim_s: float) -> None:
        """Anchor simulation time ``sim_s`` at the wall clock's now."""
        self._anchor(sim_s)

    def _anchor(self, sim_s: float) -> None:
        self._anchor_sim_s = float(sim_s)
        self._anchor_wall_s = self._wall()
        self._anchor_valid = True

    @property
    def speed(self) -> float | None:
        """Simulated seconds per wall second now, None if unpaced."""
        mode = self.config.mode
        if mode is ClockMode.REALTIME:
            return 1.0
        if mode is ClockMode.SPEEDUP:
            return self.config.speedup
        if mode is ClockMode.LOCKSTEP and not self.locked and not self.holding:
            return self.config.speedup
        return None

    def wall_deadline(self, sim_s: float) -> float | None:
        """Wall time at which simulation time ``sim_s`` is due; None if it is due at once.

        If the paced clock has fallen more than ``max_lag_s`` behind, it re-anchors (the lost
        time is not caught up in a burst) and counts an overrun.
        """
        speed = self.speed
        if speed is None:
            self._anchor_valid = False
            return None
        if not self._anchor_valid:  # pacing resumes (lockstep unlocked): anchor here
            self._anchor(sim_s)
            return self._anchor_wall_s
        deadline = self._anchor_wall_s + (sim_s - self._anchor_sim_s) / speed
        now = self._wall()
        if now - deadline > self.config.max_lag_s:
            self.stats["pacing_overruns"] += 1
            self._anchor_sim_s = float(sim_s)
            self._anchor_wall_s = now
            return now
        return deadline

    def wall_at_sim(self, sim_s: float) -> float | None:
        """The wall time at which simulation time ``sim_s`` is due under the current pacing
        (no side effect, unlike :meth:`wall_deadline`); None when the clock does not pace."""
        speed = self.speed
        if speed is None or not self._anchor_valid:
            return None
        return self._anchor_wall_s + (float(sim_s) - self._anchor_sim_s) / speed

    def sim_at_wall(self, wall_s: float) -> float | None:
        """The simulation time the pacing maps wall time ``wall_s`` to; None when unpaced."""
        speed = self.speed
        if speed is None or not self._anchor_valid:
            return None
        return self._anchor_sim_s + (float(wall_s) - self._anchor_wall_s) * speed

    def finished(self, sim_s: float) -> bool:
        d = self.config.duration_s
        return d is not None and sim_s >= d - 1e-9

    # -- lockstep ------------------------------------------------------------------------------
    @property
    def holding(self) -> bool:
        """Lockstep holds the world at its start time: no setpoint has arrived yet (and
        ``hold_at_start``). The server must not advance simulation time."""
        return (self.config.mode is ClockMode.LOCKSTEP and self.config.hold_at_start
                and not self._hold_disabled and not self._stream_begun)

    def disable_hold(self) -> None:
        """Pace instead of holding before the stream (a link that delivers on simulation time,
        the fault injector, could never deliver the start frame while the world is held)."""
        self._hold_disabled = True

    @property
    def locked(self) -> bool:
        """Lockstep is waiting for setpoints (stream begun, not free-running, frames on)."""
        return (self.config.mode is ClockMode.LOCKSTEP and self._stream_begun
                and not self._free_running and self._frames_enabled)

    def set_frames_enabled(self, enabled: bool) -> None:
        """Whether LOCAL_POSITION_NED (the lockstep frame) is streamed; without frames
        lockstep cannot lock and only paces."""
        if not enabled:
            self._released = True
        self._frames_enabled = bool(enabled)

    @property
    def consecutive_timeouts(self) -> int:
        return self._consecutive_timeouts

    def begin_frame(self, frame_ms: int) -> None:
        """A LOCAL_POSITION_NED with ``time_boot_ms = frame_ms`` has just been sent."""
        self._frame_ms = int(frame_ms)
        self._frame_wall_s = self._wall()
        self._released = not self.locked
        if self.locked:
            self.stats["lockstep_frames"] += 1

    def on_setpoint(self, time_boot_ms: int, sim_s: float) -> None:
        """A SET_ATTITUDE_TARGET for this vehicle arrived (valid or not, it is an answer)."""
        if self.config.mode is not ClockMode.LOCKSTEP:
            return
        if not self._stream_begun or self._free_running:
            self._stream_begun = True
            self._free_running = False
            self._consecutive_timeouts = 0
            self._released = True  # the frame in flight was sent before the lock
            return
        if (not self._released and self._frame_ms is not None
                and int(time_boot_ms) >= self._frame_ms):
            self._released = True
            self._consecutive_timeouts = 0
            self.stats["lockstep_releases"] += 1

    @property
    def waiting(self) -> bool:
        """True while the current frame's setpoint is awaited."""
        return self.locked and not self._released

    def frame_deadline(self) -> float:
        """Wall time at which the wait for the current frame times out."""
        return self._frame_wall_s + self.config.lockstep_timeout_s

    def on_timeout(self, sim_s: float) -> None:
        """The current frame's setpoint did not come in time: advance anyway."""
        self._released = True
        self._consecutive_timeouts += 1
        self.stats["lockstep_timeouts"] += 1
        if self._consecutive_timeouts >= self.config.max_consecutive_timeouts:
            self._free_running = True
            self.stats["lockstep_freerun_entries"] += 1
            self._anchor_valid = False


__all__ = ["ClockConfig", "ClockError", "ClockMode", "SimClock"]
