"""What the daemon is started with (:class:`DaemonConfig`) and what it exits with
(:class:`ExitCode`); :mod:`companion.daemon` re-exports both."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

from companion.autopilot import AutopilotKind
from companion.control.thrust import HOVER_MAX, HOVER_MIN, ThrustMapping
from companion.statemachine import Phase

TIME_SOURCES = ("wall", "telemetry")
"""Values of :attr:`DaemonConfig.time_source` (``companion --time-source``)."""

WALL_GUARD_FACTOR = 10.0
"""With ``time_source: telemetry`` a wait of d seconds also ends after d times this factor of
wall time (a simulator that stands still must not hold the daemon forever); lockstep runs
faster than real time, so the guard never decides a seeded run."""

ELL_DECIMATION = 5
"""The NAMED_VALUE_FLOAT ``ell_V``, ``ell_e1``, ``ell_e2`` go out on every ELL_DECIMATION-th tick
(10 Hz at the 50 Hz telemetry): they are for a ground station's plot, and three more packs and
sends on every tick were a tenth of the tick's time (``ticks.csv`` has every tick's values)."""


class ExitCode(IntEnum):
    """Exit status of ``companion`` (documented in ``companion --help``)."""

    LANDED = 0
    ERROR = 1
    USAGE = 2
    LINK = 3
    ABORTED = 4


@dataclass
class DaemonConfig:
    """What the daemon flies with: the three validated files and the start-up options."""

    profile: Any
    """:class:`companion.profile.LandingProfile`."""
    vehicle: Any
    """:class:`companion.params.VehicleParams`."""
    gains: Any
    """:class:`companion.gainfile.GainSet`."""
    link_timeout_s: float = 10.0
    """Deadline for the autopilot's first HEARTBEAT (wall clock)."""
    forced_kind: AutopilotKind | None = None
    controller: str = "ie"
    """Altitude law (:data:`companion.control.baseline.CONTROLLERS`): ``ie`` the invariant-ellipsoid
    law of the gain file, ``pid`` the PID baseline tuned at the gain file's ``u_max``."""
    identity: dict[str, Any] = field(default_factory=dict)
    """Extra items for ``run.json`` (files and their hashes, options)."""
    time_source: str = "wall"
    """What the daemon's decisions wait on (:data:`TIME_SOURCES`). ``wall``: a real autopilot;
    the set-up and engage waits run on the faster of the wall and the telemetry clock, and the
    set-up task advances at every loop pass. ``telemetry``: a lockstep simulator; every decision
    is taken at a frame (a LOCAL_POSITION_NED tick), before that frame's setpoint, and the waits
    run on the telemetry clock, so a seeded landing is the same however the CPUs are loaded
    (the wall clock stays a guard: :data:`WALL_GUARD_FACTOR`, and the link-loss rules)."""

    rx_nap: bool = True
    """After a tick on a frame that came at a real-time pace, sleep until shortly before the next
    one instead of waking for every other datagram (:mod:`companion.daemon_nap`; never when
    frame-driven); ``companion --no-rx-nap``: wait on ``select`` only."""

    def __post_init__(self) -> None:
        if self.time_source not in TIME_SOURCES:
            raise ValueError(f"time_source {self.time_source!r}: expected one of {', '.join(TIME_SOURCES)}")


def thrust_mapping(cfg: DaemonConfig, kind: AutopilotKind, hover: float | None, source: str) -> ThrustMapping:
    """The thrust mapping at the autopilot's hover thrust ``hover`` (read from ``source``); outside
    HOVER_MIN-HOVER_MAX or None, the profile's fallback (or the vehicle's)."""
    if hover is None or not (HOVER_MIN <= hover <= HOVER_MAX):
        fb = cfg.profile.hover_thrust_fallback
        hover = fb if fb > 0.0 else cfg.vehicle.hover_thrust_norm
        source = "fallback"
    return ThrustMapping(kind, float(hover), float(cfg.vehicle.mass_kg), source)


def outcome_of(phase: Phase, transitions: list[tuple[float, str, str, str]]) -> ExitCode:
    """The exit status for the final ``phase`` (FAILED from WAIT_LINK: the link's)."""
    if phase is Phase.DONE:
        return ExitCode.LANDED
    if phase is Phase.FAILED:
        failed_from = transitions[-1][1] if transitions else Phase.WAIT_LINK.value
        return ExitCode.LINK if failed_from == Phase.WAIT_LINK.value else ExitCode.ABORTED
    return ExitCode.ABORTED
