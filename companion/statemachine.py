"""The landing as a state machine: a pure transition function, testable without a link.

Phases (issue 6)::

    WAIT_LINK -> STREAM -> ENGAGE -> CLIMB -> TRACK -> DESCEND -> TOUCHDOWN -> DONE
                                       ^                  |
                                       +---- WAVE_OFF <---+  (retry up to max_retries, then HOLD)
    flying -> LINK_LOST (autopilot link lost) -> STREAM -> ENGAGE -> CLIMB ...  (on_link_loss: resume)
                                              -> FAILED                       (on_link_loss: hold)
    any -> FAILED (engage refused, disarmed or mode taken away in flight, setup failed)

:func:`transition` maps the current phase and one :class:`Inputs` snapshot (times, link and
deck freshness, V, contact, validity flags) to ``(next phase, reason)``; the reason is a short
sentence that the daemon logs and announces with STATUSTEXT. It has no side effects and no
clock of its own: the daemon measures every time and passes it in.

Wave-off rules (flight phases CLIMB, TRACK, DESCEND): the deck data go stale
(``deck_age_s > deck_timeout_s``); the inputs stay invalid for ``invalid_input_timeout_s`` (a
non-finite or implausible sample, stale attitude); during the descent, once the attraction time
of eq. 28 has passed, the error stays outside the certified ellipsoid ``P_noise`` by more than
the margin (``V > 1 + wave_off_v_margin``) for ``wave_off_persist_s``; no contact
``descent_timeout_s`` after the end of the sigmoid (plus the time waited in the hold of the
touchdown rule, ``touchdown_rule: predicted``); that rule finding no touchdown window within
``touchdown_max_wait_s`` (``docs/control.md``); the deck's largest roll or pitch over
``deck_limit_window_s`` above the profile's deck limits (``deck_max_roll_deg``,
``deck_max_pitch_deg``; at t0: no descent, during one: a wave-off, until the descent is committed below
``deck_limits_commit_height_m``, :func:`descent_commit_time_s`). A wave-off climbs to the safe height on the
vehicle's own state; it then retries (CLIMB) while attempts remain and the deck is fresh, or
holds (HOLD) otherwise. Losing the offboard mode or the arming in flight ends the companion's
command (FAILED): someone else (pilot, ground station, the autopilot's failsafe) has the vehicle.

Autopilot-link outage (``docs/safety.md``): no message, or no LOCAL_POSITION_NED, from the
autopilot for ``heartbeat_timeout_s`` (wall clock), or a gap of more than ``link_gap_s`` in the
telemetry clock between two LOCAL_POSITION_NED (a lockstep simulation runs through an outage
faster than the wall clock), in any phase where the companion flies the vehicle but TOUCHDOWN
(on the deck a lost link is FAILED, as before): LINK_LOST. The companion stops
commanding (no setpoint goes out, so the autopilot's own offboard-loss failsafe takes the vehicle)
and waits for the link to come back: ticks again and a HEARTBEAT since, then ``link_settle_s`` of
telemetry time without commanding, so that whatever the autopilot's failsafe decided is what the
companion finds. Then, if the vehicle is still armed and in the air: ``on_link_loss: resume`` goes
through STREAM and ENGAGE (offboard again, the setpoint stream first) into CLIMB, a new landing
attempt counted against ``max_retries`` (never straight into the descent); ``hold`` (or no retries
left) ends in FAILED with the autopilot asked for its hold mode. No usable link within
``link_recovery_timeout_s`` (wall): FAILED, the autopilot's failsafe stays in charge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from companion.profile import LandingProfile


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
    LINK_LOST = "LINK_LOST"
    """Not commanding: the autopilot link was lost in flight (appended last: the integer codes of
    the other phases, ``tools.landing_metrics.PHASE_CODE``, do not change)."""

    @property
    def commanding(self) -> bool:
        """True where the companion's setpoints are meant to fly the vehicle."""
        return self in COMMANDING

    @property
    def terminal(self) -> bool:
        return self in (Phase.DONE, Phase.FAILED)


COMMANDING = frozenset({Phase.CLIMB, Phase.TRACK, Phase.DESCEND, Phase.TOUCHDOWN, Phase.WAVE_OFF, Phase.HOLD})
FLIGHT_PHASES = frozenset({Phase.CLIMB, Phase.TRACK, Phase.DESCEND})
WARNING_PHASES = frozenset({Phase.WAVE_OFF, Phase.HOLD, Phase.FAILED, Phase.LINK_LOST})
LINK_LOSS_ACTIONS = ("resume", "hold")
"""``on_link_loss`` of the landing profile."""


@dataclass(frozen=True)
class Inputs:
    """A snapshot of what the transition rules need. Times in seconds; ``inf`` = never."""

    phase_time_s: float = 0.0
    """Time in the current phase (telemetry clock)."""
    link_ok: bool = True
    """A message from the autopilot within ``heartbeat_timeout_s`` (wall clock); in the flying
    phases and LINK_LOST a LOCAL_POSITION_NED too."""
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
    telemetry_gap_s: float = 0.0
    """Telemetry-clock gap between this tick's LOCAL_POSITION_NED and the previous one."""
    link_down: bool = False
    """LINK_LOST: the link has not come back yet (no tick since the outage, or no HEARTBEAT since)."""
    link_back_s: float = math.inf
    """LINK_LOST: telemetry time since the link came back."""
    lost_wall_s: float = 0.0
    """LINK_LOST: wall time since the outage was declared."""
    touchdown_wait_s: float = 0.0
    """DESCEND, ``touchdown_rule: predicted``: time waited in the hold for a touchdown window
    (the descent's timeout counts it out)."""
    touchdown_missed: bool = False
    """DESCEND: the wait ended without a window (:mod:`companion.control.touchdown`): wave off."""
    deck_over_limits: str = ""
    """Non-empty: the deck's roll or pitch is above the profile's deck limits (the reason,
    :func:`companion.deck_source.deck_limits_reason`): no descent (TRACK waves off at t0), and a
    descent waves off."""


def transition(phase: Phase, inp: Inputs, profile: LandingProfile) -> tuple[Phase, str]:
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

    if phase is Phase.LINK_LOST:
        return _link_lost(inp, p)

    # --- phases in which the companion flies the vehicle
    if phase is Phase.TOUCHDOWN:
        # on the deck at idle: nothing to resume, the autopilot's failsafe (or its land detector)
        # finishes; a gap in the telemetry alone is no reason to give up the disarm
        if not inp.link_ok:
            return Phase.FAILED, "autopilot link lost: its own failsafe is in charge"
    elif not inp.link_ok:
        return Phase.LINK_LOST, "autopilot link lost: failsafe in charge"
    elif inp.telemetry_gap_s > p.link_gap_s:
        return Phase.LINK_LOST, f"link lost for {inp.telemetry_gap_s:.1f} s: failsafe in charge"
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
        if inp.track_time_s >= inp.track_duration_s and inp.deck_over_limits:
            return Phase.WAVE_OFF, f"deck limits: {inp.deck_over_limits}: no descent"
        if inp.track_time_s >= inp.track_duration_s:
            return Phase.DESCEND, f"descent starts (t0 = {inp.track_duration_s:g} s)"
        return stay

    if phase is Phase.DESCEND:
        if inp.landed or inp.contact_s >= p.touchdown_confirm_s:
            return Phase.TOUCHDOWN, "contact with the pad" + (" (autopilot: on ground)" if inp.landed else "")
        if inp.attracted and inp.v_excess_s >= p.wave_off_persist_s:
            return Phase.WAVE_OFF, (f"error left the certified ellipsoid: V = {inp.v_noise:.2f} > "
                                    f"{1.0 + p.wave_off_v_margin:g} for {inp.v_excess_s:.2f} s")
        if inp.touchdown_missed:
            return Phase.WAVE_OFF, f"no touchdown window within {p.touchdown_max_wait_s:g} s"
        if inp.deck_over_limits and inp.track_time_s < descent_commit_time_s(p, inp.track_duration_s):
            return Phase.WAVE_OFF, f"deck limits: {inp.deck_over_limits}"
        if inp.track_time_s > inp.track_duration_s + p.descent_duration_s + p.descent_timeout_s + inp.touchdown_wait_s:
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


def descent_commit_time_s(profile: LandingProfile, track_duration_s: float) -> float:
    """The track time from which a descent is committed to the deck: the deck limits no longer
    wave it off (``deck_limits_commit_height_m`` > 0; ``inf``: never, the paper's). Eq. 33 passes
    that height above the pad (``pad_above_deck_m``) at ``t0 + dt (ln(s / (1 - s)) + 6) / 12``,
    ``s = (H0 - h) / (H0 - Hf)``; at the latest when the final sink begins (``final_sink_height_m``),
    below which the reference leaves eq. 33. Near the deck a wave-off's climb cannot clear a rising
    deck before it meets the gear, so a contact there would be a deck strike (docs/world.md)."""
    c = float(profile.deck_limits_commit_height_m)
    if c <= 0.0:
        return math.inf
    h = float(profile.pad_above_deck_m) + max(c, float(profile.final_sink_height_m))
    h0, hf = float(profile.hover_height_m), float(profile.final_height_m)
    s = (h0 - h) / (h0 - hf)
    if s <= 0.0:
        return -math.inf  # at or above the hover height: committed from the start of the descent
    if s >= 1.0:
        return math.inf  # at or below eq. 33's floor: never reached
    return float(track_duration_s) + float(profile.descent_duration_s) * (math.log(s / (1.0 - s)) + 6.0) / 12.0


def _link_lost(inp: Inputs, p: LandingProfile) -> tuple[Phase, str]:
    """LINK_LOST: wait for the link and the settling time, then resume or give the vehicle up."""
    stay = (Phase.LINK_LOST, "")
    if inp.link_down or not inp.link_ok or not inp.telemetry_fresh:
        if inp.lost_wall_s > p.link_recovery_timeout_s:
            return Phase.FAILED, f"autopilot link not back within {p.link_recovery_timeout_s:g} s"
        return stay
    if inp.link_back_s < p.link_settle_s:
        return stay
    if not inp.armed or inp.landed:
        return Phase.FAILED, "link back, vehicle disarmed or landed: nothing to resume"
    if p.on_link_loss != "resume":
        return Phase.FAILED, "link back: autopilot hold (on_link_loss: hold)"
    if inp.attempts > p.max_retries:
        return Phase.FAILED, f"link back, no retries left after {inp.attempts} attempts"
    if inp.deck_age_s > p.deck_timeout_s:
        if inp.lost_wall_s > p.link_recovery_timeout_s:
            return Phase.FAILED, f"deck data not back within {p.link_recovery_timeout_s:g} s"
        return stay
    return Phase.STREAM, f"link back: resuming, attempt {inp.attempts + 1}"


def severity_of(phase: Phase) -> str:
    """``warning`` for WAVE_OFF, HOLD, FAILED and LINK_LOST, ``info`` otherwise."""
    return "warning" if phase in WARNING_PHASES else "info"


def _age(age_s: float) -> str:
    return "never received" if math.isinf(age_s) else f"{age_s:.2f} s old"
