"""The landing as a state machine: a pure transition function, testable without a link.

Phases (issue 6)::

    WAIT_LINK -> STREAM -> ENGAGE -> CLIMB -> TRACK -> DESCEND -> TOUCHDOWN -> DONE
                                       ^                  |
                                       +---- WAVE_OFF <---+  (retry up to max_retries, then HOLD)
    any -> FAILED (link lost, engage refused, disarmed or mode taken away in flight, setup failed)

:func:`transition` maps the current phase and one :class:`Inputs` snapshot (times, link and
deck freshness, V, contact, validity flags) to ``(next phase, reason)``; the reason is a short
sentence that the daemon logs and announces with STATUSTEXT. It has no side effects and no
clock of its own: the daemon measures every time and passes it in.

Wave-off rules (flight phases CLIMB, TRACK, DESCEND): the deck data go stale
(``deck_age_s > deck_timeout_s``); the inputs stay invalid for ``invalid_input_timeout_s`` (a
non-finite or implausible sample, stale attitude); during the descent, once the attraction time
of eq. 28 has passed, the error stays outside the certified ellipsoid ``P_noise`` by more than
the margin (``V > 1 + wave_off_v_margin``) for ``wave_off_persist_s``; no contact
``descent_timeout_s`` after the end of the sigmoid. A wave-off climbs to the safe height on the
vehicle's own state; it then retries (CLIMB) while attempts remain and the deck is fresh, or
holds (HOLD) otherwise. Losing the autopilot link, the offboard mode or the arming in flight
ends the companion's command (FAILED): the autopilot's own failsafe is then in charge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum


class Phase(Enum):
    """Phases of the landing (values are the names written to logs and STATUSTEXT)."""

    WAIT_LINK = "WAIT_LINK"
    STREAM = "STREAM"
    ENGAGE = "ENGAGE"
    CLIMB = "CLIMB"
    TRACK = "TRACK"
    DESCEND = "DESCEND"
    TOUCHDOWN = "TOUCHDOWN"
    DONE = "DONE"
    WAVE_OFF = "WAVE_OFF"
    HOLD = "HOLD"
    FAILED = "FAILED"

    @property
    def commanding(self) -> bool:
        """True where the companion's setpoints are meant to fly the vehicle."""
        return self in COMMANDING

    @property
    def terminal(self) -> bool:
        return self in (Phase.DONE, Phase.FAILED)


COMMANDING = frozenset({Phase.CLIMB, Phase.TRACK, Phase.DESCEND, Phase.TOUCHDOWN, Phase.WAVE_OFF, Phase.HOLD})
FLIGHT_PHASES = frozenset({Phase.CLIMB, Phase.TRACK, Phase.DESCEND})
WARNING_PHASES = frozenset({Phase.WAVE_OFF, Phase.HOLD, Phase.FAILED})


@dataclass(frozen=True)
class Inputs:
    """A snapshot of what the transition rules need. Times in seconds; ``inf`` = never."""

    phase_time_s: float = 0.0
    """Time in the current phase (telemetry clock)."""
    link_ok: bool = True
    """A message from the autopilot within ``heartbeat_timeout_s`` (wall clock)."""
    link_deadline_passed: bool = False
    """No autopilot HEARTBEAT within the start-up deadline (``--link-timeout``)."""
    heartbeat_seen: bool = True
    setup_done: bool = True
    """Message intervals requested, hover thrust read, ArduPilot's GUID_OPTIONS set and verified."""
    setup_error: str = ""
    """Non-empty: setup failed for this reason."""
    setup_elapsed_s: float = 0.0
    """Wall time since the first HEARTBEAT (setup, telemetry and deck must be ready in time)."""
    telemetry_fresh: bool = True
    """A valid position and an attitude no older than ``attitude_timeout_s``."""
    deck_age_s: float = 0.0
    invalid_s: float = 0.0
    """How long the tick inputs have been invalid in a row (0 when valid)."""
    streamed_s: float = 0.0
    """How long setpoints have been streamed at the telemetry rate."""
    engaged: bool = True
    """HEARTBEAT shows OFFBOARD (PX4) / GUIDED_NOGPS (ArduPilot)."""
    armed: bool = True
    engage_error: str = ""
    """Non-empty: the mode switch or arming failed for good (attempts exhausted)."""
    climb_done: bool = False
    """The climb reference has ended and ``|e1| <= climb_tolerance_m`` (or its timeout passed)."""
    track_time_s: float = 0.0
    """Time since the start of tracking: the clock of eq. 33."""
    track_duration_s: float = 50.0
    """``t0`` of eq. 33 for this attempt."""
    attracted: bool = True
    """The eq. 28 attraction time since the start of tracking has passed."""
    v_noise: float = 0.0
    """``V = e^T P_noise^-1 e`` this tick."""
    v_excess_s: float = 0.0
    """How long ``V > 1 + margin`` has held in a row."""
    contact_s: float = 0.0
    """How long the vehicle has been in contact, in a row: within ``touchdown_height_m`` of the
    pad and held there (``e1 >= touchdown_e1_m`` while the reference keeps descending)."""
    landed: bool = False
    """EXTENDED_SYS_STATE says on ground (fresh)."""
    disarm_error: str = ""
    """Non-empty: the disarm after touchdown failed for good."""
    attempts: int = 1
    """Landing attempts started (tracking phases entered), the first included."""


def transition(phase: Phase, inp: Inputs, profile) -> tuple[Phase, str]:  # noqa: ANN001 - LandingProfile
    """The next phase and the reason for the change (``(phase, "")`` if it stays)."""
    p = profile
    stay = (phase, "")
    if phase.terminal:
        return stay

    if phase is Phase.WAIT_LINK:
        if inp.setup_error:
            return Phase.FAILED, f"setup failed: {inp.setup_error}"
        if not inp.heartbeat_seen:
            if inp.link_deadline_passed:
                return Phase.FAILED, "no HEARTBEAT from the autopilot"
            return stay
        if inp.setup_done and inp.telemetry_fresh and inp.deck_age_s <= p.deck_timeout_s and inp.link_ok:
            return Phase.STREAM, "link up, telemetry and deck data fresh"
        if inp.setup_elapsed_s > p.setup_timeout_s:
            missing = [w for w, ok in (("setup", inp.setup_done), ("telemetry", inp.telemetry_fresh),
                                       ("deck data", inp.deck_age_s <= p.deck_timeout_s)) if not ok]
            return Phase.FAILED, f"no {', '.join(missing) or 'link'} within {p.setup_timeout_s:g} s"
        return stay

    if phase is Phase.STREAM:
        if not inp.link_ok:
            return Phase.WAIT_LINK, "autopilot link lost"
        if not inp.telemetry_fresh:
            return Phase.WAIT_LINK, "telemetry stale"
        if inp.deck_age_s > p.deck_timeout_s:
            return Phase.WAIT_LINK, f"deck data stale ({_age(inp.deck_age_s)})"
        if inp.streamed_s >= p.stream_before_engage_s:
            return Phase.ENGAGE, f"setpoints streamed for {inp.streamed_s:.1f} s"
        return stay

    if phase is Phase.ENGAGE:
        if not inp.link_ok:
            return Phase.FAILED, "autopilot link lost while engaging"
        if inp.engage_error:
            return Phase.FAILED, f"engage refused: {inp.engage_error}"
        if inp.engaged and inp.armed:
            return Phase.CLIMB, "offboard control active, armed"
        return stay

    # --- phases in which the companion flies the vehicle
    if not inp.link_ok:
        return Phase.FAILED, "autopilot link lost: its own failsafe is in charge"
    if phase is Phase.TOUCHDOWN:
        if not inp.armed:
            return Phase.DONE, "disarmed on the deck"
        if inp.disarm_error:
            return Phase.FAILED, f"disarm failed: {inp.disarm_error}"
        return stay
    if not inp.armed:
        return Phase.FAILED, "disarmed in flight"
    if not inp.engaged:
        return Phase.FAILED, "the autopilot left offboard control"

    if phase in FLIGHT_PHASES:
        if inp.invalid_s > p.invalid_input_timeout_s:
            return Phase.WAVE_OFF, f"invalid input for {inp.invalid_s:.2f} s"
        if inp.deck_age_s > p.deck_timeout_s:
            return Phase.WAVE_OFF, f"deck data stale ({_age(inp.deck_age_s)})"

    if phase is Phase.CLIMB:
        if inp.climb_done:
            return Phase.TRACK, f"at the tracking height, attempt {inp.attempts}"
        return stay

    if phase is Phase.TRACK:
        if inp.track_time_s >= inp.track_duration_s:
            return Phase.DESCEND, f"descent starts (t0 = {inp.track_duration_s:g} s)"
        return stay

    if phase is Phase.DESCEND:
        if inp.landed or inp.contact_s >= p.touchdown_confirm_s:
            return Phase.TOUCHDOWN, "contact with the pad" + (" (autopilot: on ground)" if inp.landed else "")
        if inp.attracted and inp.v_excess_s >= p.wave_off_persist_s:
            return Phase.WAVE_OFF, (f"error left the certified ellipsoid: V = {inp.v_noise:.2f} > "
                                    f"{1.0 + p.wave_off_v_margin:g} for {inp.v_excess_s:.2f} s")
        if inp.track_time_s > inp.track_duration_s + p.descent_duration_s + p.descent_timeout_s:
            return Phase.WAVE_OFF, "no contact at the end of the descent"
        return stay

    if phase is Phase.WAVE_OFF:
        if not inp.climb_done:
            return stay
        if inp.attempts > p.max_retries:
            return Phase.HOLD, f"no retries left after {inp.attempts} attempts"
        if inp.deck_age_s <= p.deck_timeout_s and inp.invalid_s == 0.0:
            return Phase.CLIMB, f"retry {inp.attempts} of {p.max_retries}"
        if inp.phase_time_s > p.climb_timeout_s + p.climb_min_duration_s:
            return Phase.HOLD, "deck data not back"
        return stay

    return stay  # HOLD: stays until stopped or the link is lost


def severity_of(phase: Phase) -> str:
    """``warning`` for WAVE_OFF, HOLD and FAILED, ``info`` otherwise."""
    return "warning" if phase in WARNING_PHASES else "info"


def _age(age_s: float) -> str:
    return "never received" if math.isinf(age_s) else f"{age_s:.2f} s old"
