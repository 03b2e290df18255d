"""Every transition of the landing state machine and every wave-off cause (pure function)."""

import dataclasses
import math

import pytest

from companion.profile import load_profile
from companion.statemachine import Inputs, Phase, severity_of, transition

P = load_profile()
OK = Inputs()  # everything healthy, in the air, nothing happening


def step(phase, **kw):
    return transition(phase, dataclasses.replace(OK, **kw), P)


def test_wait_link():
    assert step(Phase.WAIT_LINK, heartbeat_seen=False) == (Phase.WAIT_LINK, "")
    nxt, why = step(Phase.WAIT_LINK, heartbeat_seen=False, link_deadline_passed=True)
    assert nxt is Phase.FAILED and "HEARTBEAT" in why
    nxt, why = step(Phase.WAIT_LINK, setup_error="cannot set GUID_OPTIONS")
    assert nxt is Phase.FAILED and "GUID_OPTIONS" in why
    assert step(Phase.WAIT_LINK, setup_done=False) == (Phase.WAIT_LINK, "")
    nxt, why = step(Phase.WAIT_LINK, setup_done=False, setup_elapsed_s=P.setup_timeout_s + 1)
    assert nxt is Phase.FAILED and "setup" in why
    nxt, why = step(Phase.WAIT_LINK, deck_age_s=math.inf, setup_elapsed_s=P.setup_timeout_s + 1)
    assert nxt is Phase.FAILED and "deck" in why
    assert step(Phase.WAIT_LINK)[0] is Phase.STREAM


def test_stream():
    assert step(Phase.STREAM, streamed_s=0.5) == (Phase.STREAM, "")
    assert step(Phase.STREAM, streamed_s=P.stream_before_engage_s)[0] is Phase.ENGAGE
    assert step(Phase.STREAM, link_ok=False)[0] is Phase.WAIT_LINK
    assert step(Phase.STREAM, telemetry_fresh=False)[0] is Phase.WAIT_LINK
    nxt, why = step(Phase.STREAM, deck_age_s=math.inf)
    assert nxt is Phase.WAIT_LINK and "never received" in why


def test_engage():
    assert step(Phase.ENGAGE, engaged=False) == (Phase.ENGAGE, "")
    assert step(Phase.ENGAGE, armed=False) == (Phase.ENGAGE, "")
    assert step(Phase.ENGAGE)[0] is Phase.CLIMB
    nxt, why = step(Phase.ENGAGE, engaged=False, engage_error="TEMPORARILY_REJECTED (3 attempts)")
    assert nxt is Phase.FAILED and "refused" in why
    assert step(Phase.ENGAGE, link_ok=False)[0] is Phase.FAILED


def test_climb_track_descend_touchdown_done():
    assert step(Phase.CLIMB) == (Phase.CLIMB, "")
    assert step(Phase.CLIMB, climb_done=True)[0] is Phase.TRACK
    assert step(Phase.TRACK, track_time_s=10.0, track_duration_s=50.0) == (Phase.TRACK, "")
    assert step(Phase.TRACK, track_time_s=50.0, track_duration_s=50.0)[0] is Phase.DESCEND
    assert step(Phase.DESCEND, track_time_s=60.0, contact_s=0.05) == (Phase.DESCEND, "")
    assert step(Phase.DESCEND, track_time_s=75.0, contact_s=P.touchdown_confirm_s)[0] is Phase.TOUCHDOWN
    nxt, why = step(Phase.DESCEND, track_time_s=75.0, landed=True)
    assert nxt is Phase.TOUCHDOWN and "on ground" in why
    assert step(Phase.TOUCHDOWN) == (Phase.TOUCHDOWN, "")
    assert step(Phase.TOUCHDOWN, armed=False, engaged=False)[0] is Phase.DONE
    nxt, why = step(Phase.TOUCHDOWN, disarm_error="still armed")
    assert nxt is Phase.FAILED and "disarm" in why


@pytest.mark.parametrize("phase", [Phase.CLIMB, Phase.TRACK, Phase.DESCEND])
def test_wave_off_on_stale_deck_and_invalid_input_in_every_flight_phase(phase):
    nxt, why = step(phase, deck_age_s=P.deck_timeout_s + 0.01)
    assert nxt is Phase.WAVE_OFF and "deck data stale" in why
    nxt, why = step(phase, invalid_s=P.invalid_input_timeout_s + 0.01)
    assert nxt is Phase.WAVE_OFF and "invalid input" in why
    assert step(phase, invalid_s=P.invalid_input_timeout_s / 2)[0] is not Phase.WAVE_OFF


def test_wave_off_when_the_error_leaves_the_certified_ellipsoid_during_the_descent():
    v = 1.0 + P.wave_off_v_margin + 0.5
    nxt, why = step(Phase.DESCEND, track_time_s=60.0, v_noise=v, v_excess_s=P.wave_off_persist_s)
    assert nxt is Phase.WAVE_OFF and "ellipsoid" in why
    # not before the attraction time, not for a shorter excursion, not while tracking
    assert step(Phase.DESCEND, track_time_s=60.0, v_noise=v, v_excess_s=1.0, attracted=False)[0] is Phase.DESCEND
    assert step(Phase.DESCEND, track_time_s=60.0, v_noise=v, v_excess_s=P.wave_off_persist_s / 2)[0] is Phase.DESCEND
    assert step(Phase.TRACK, track_time_s=10.0, v_noise=v, v_excess_s=5.0)[0] is Phase.TRACK


def test_wave_off_when_no_contact_after_the_descent():
    late = P.track_duration_s + P.descent_duration_s + P.descent_timeout_s + 0.1
    nxt, why = step(Phase.DESCEND, track_time_s=late, track_duration_s=P.track_duration_s)
    assert nxt is Phase.WAVE_OFF and "no contact" in why


@pytest.mark.parametrize("phase", [Phase.CLIMB, Phase.TRACK, Phase.DESCEND, Phase.WAVE_OFF, Phase.HOLD])
def test_in_flight_link_loss_disarm_and_mode_loss_fail(phase):
    nxt, why = step(phase, link_ok=False)  # issue 8: an outage is LINK_LOST (resume or hold), not FAILED
    assert nxt is Phase.LINK_LOST and "link lost" in why
    if phase is not Phase.HOLD:
        assert step(phase, armed=False)[0] is Phase.FAILED
        nxt, why = step(phase, engaged=False)
        assert nxt is Phase.FAILED and "offboard" in why


def test_wave_off_retries_then_holds():
    assert step(Phase.WAVE_OFF, climb_done=False) == (Phase.WAVE_OFF, "")
    nxt, why = step(Phase.WAVE_OFF, climb_done=True, attempts=1)
    assert nxt is Phase.CLIMB and "retry" in why
    assert step(Phase.WAVE_OFF, climb_done=True, attempts=P.max_retries)[0] is Phase.CLIMB
    nxt, why = step(Phase.WAVE_OFF, climb_done=True, attempts=P.max_retries + 1)
    assert nxt is Phase.HOLD and "no retries" in why
    # deck still stale after the climb: wait, then hold
    assert step(Phase.WAVE_OFF, climb_done=True, deck_age_s=math.inf, phase_time_s=1.0)[0] is Phase.WAVE_OFF
    nxt, why = step(Phase.WAVE_OFF, climb_done=True, deck_age_s=math.inf,
                    phase_time_s=P.climb_timeout_s + P.climb_min_duration_s + 1)
    assert nxt is Phase.HOLD and "deck" in why
    assert step(Phase.HOLD) == (Phase.HOLD, "")


def test_terminal_phases_stay_and_severities():
    for ph in (Phase.DONE, Phase.FAILED):
        assert step(ph, link_ok=False, armed=False) == (ph, "")
        assert ph.terminal
    assert severity_of(Phase.WAVE_OFF) == "warning" and severity_of(Phase.TRACK) == "info"
    assert Phase.TRACK.commanding and not Phase.STREAM.commanding


@pytest.mark.parametrize("phase", [Phase.CLIMB, Phase.TRACK, Phase.DESCEND, Phase.WAVE_OFF, Phase.HOLD])
def test_a_telemetry_gap_is_an_outage_and_wins_over_the_mode_change(phase):
    nxt, why = step(phase, telemetry_gap_s=P.link_gap_s + 0.1, engaged=False)
    assert nxt is Phase.LINK_LOST and "link lost" in why
    assert step(phase, telemetry_gap_s=P.link_gap_s - 0.1)[0] is phase
    assert not Phase.LINK_LOST.commanding and not Phase.LINK_LOST.terminal
    assert severity_of(Phase.LINK_LOST) == "warning"


def test_touchdown_link_loss_still_fails():
    assert step(Phase.TOUCHDOWN, link_ok=False)[0] is Phase.FAILED
    assert step(Phase.TOUCHDOWN, telemetry_gap_s=5.0) == (Phase.TOUCHDOWN, "")


def test_link_lost_waits_then_resumes_or_holds():
    back = dict(link_down=False, link_back_s=P.link_settle_s + 0.1, lost_wall_s=3.0)
    assert step(Phase.LINK_LOST, link_down=True, lost_wall_s=1.0) == (Phase.LINK_LOST, "")
    assert step(Phase.LINK_LOST, link_ok=False, lost_wall_s=1.0) == (Phase.LINK_LOST, "")
    nxt, why = step(Phase.LINK_LOST, link_down=True, lost_wall_s=P.link_recovery_timeout_s + 1)
    assert nxt is Phase.FAILED and "not back" in why
    # back, but settling: the autopilot's failsafe keeps the vehicle
    assert step(Phase.LINK_LOST, **{**back, "link_back_s": P.link_settle_s - 0.1})[0] is Phase.LINK_LOST
    nxt, why = step(Phase.LINK_LOST, **back, attempts=1)
    assert nxt is Phase.STREAM and "resuming" in why and "attempt 2" in why  # never straight into the descent
    hold = dataclasses.replace(P, on_link_loss="hold")
    nxt, why = transition(Phase.LINK_LOST, dataclasses.replace(OK, **back), hold)
    assert nxt is Phase.FAILED and "hold" in why
    nxt, why = step(Phase.LINK_LOST, **back, attempts=P.max_retries + 1)
    assert nxt is Phase.FAILED and "no retries" in why
    assert step(Phase.LINK_LOST, **back, armed=False)[0] is Phase.FAILED
    nxt, why = step(Phase.LINK_LOST, **back, landed=True)
    assert nxt is Phase.FAILED and "nothing to resume" in why
    # the deck must be back too
    assert step(Phase.LINK_LOST, **back, deck_age_s=math.inf)[0] is Phase.LINK_LOST
