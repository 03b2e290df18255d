"""The deck limits (issue 13): no descent and a wave-off while the deck's roll or pitch is above
the profile's limits; the peaks over the window; the rule off by default (the paper's profile)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion import frames
from companion.deck_source import DeckTiltMonitor, deck_limits_reason
from companion.profile import load_profile
from companion.statemachine import Inputs, Phase, transition

PROF = dataclasses.replace(load_profile(), deck_max_roll_deg=5.0, deck_max_pitch_deg=3.0)


def _roll_deck(mon: DeckTiltMonitor, t0: float, t1: float, roll_amp_deg: float, pitch_amp_deg: float) -> None:
    for t in np.arange(t0, t1, 0.02):
        r = math.radians(roll_amp_deg) * math.sin(0.6 * t)
        p = math.radians(pitch_amp_deg) * math.sin(0.9 * t + 1.0)
        mon.update(float(t), frames.quat_from_euler(r, p, 1.2))  # the heading plays no part


def test_the_peak_over_the_window_against_the_limits() -> None:
    mon = DeckTiltMonitor()
    _roll_deck(mon, 0.0, 30.0, 4.0, 2.0)
    assert deck_limits_reason(mon, 30.0, 5.0, 3.0, 10.0) == ""
    pk = mon.peak(30.0, 10.0)
    assert pk is not None and abs(pk[0] - 4.0) < 0.05 and abs(pk[1] - 2.0) < 0.05  # the amplitudes
    _roll_deck(mon, 30.0, 45.0, 6.0, 2.0)  # the sea gets up
    assert deck_limits_reason(mon, 45.0, 5.0, 3.0, 10.0).startswith("roll 6.0 deg > 5")
    assert deck_limits_reason(mon, 45.0, 0.0, 3.0, 10.0) == ""  # the roll limit off
    assert deck_limits_reason(mon, 45.0, 0.0, 0.0, 10.0) == ""  # no limits: nothing computed
    _roll_deck(mon, 45.0, 70.0, 3.0, 3.5)  # calmer in roll, pitching more; the window forgets
    assert deck_limits_reason(mon, 70.0, 5.0, 3.0, 10.0) == "pitch 3.5 deg > 3"
    assert len(mon.bins) <= 121  # 60 s of 0.5 s bins kept at most


def test_no_descent_and_a_wave_off_above_the_limits() -> None:
    at_t0 = Inputs(track_time_s=50.0, track_duration_s=50.0)
    assert transition(Phase.TRACK, at_t0, PROF)[0] is Phase.DESCEND
    nxt, why = transition(Phase.TRACK, dataclasses.replace(at_t0, deck_over_limits="roll 6.0 deg > 5"), PROF)
    assert nxt is Phase.WAVE_OFF and why == "deck limits: roll 6.0 deg > 5: no descent"
    early = Inputs(track_time_s=10.0, track_duration_s=50.0, deck_over_limits="roll 6.0 deg > 5")
    assert transition(Phase.TRACK, early, PROF)[0] is Phase.TRACK  # tracking goes on until t0
    descending = Inputs(track_time_s=60.0, track_duration_s=50.0)
    assert transition(Phase.DESCEND, descending, PROF)[0] is Phase.DESCEND
    nxt, why = transition(Phase.DESCEND, dataclasses.replace(descending, deck_over_limits="pitch 3.5 deg > 3"), PROF)
    assert nxt is Phase.WAVE_OFF and why == "deck limits: pitch 3.5 deg > 3"
    # contact wins: on the deck the limits no longer matter
    touched = dataclasses.replace(descending, contact_s=1.0, deck_over_limits="pitch 3.5 deg > 3")
    assert transition(Phase.DESCEND, touched, PROF)[0] is Phase.TOUCHDOWN


def test_the_paper_profile_has_no_deck_limits() -> None:
    p = load_profile()
    assert p.deck_max_roll_deg == 0.0 and p.deck_max_pitch_deg == 0.0 and p.deck_source == "odometry"
    assert p.home_on_pad_period_s == 0.0


def test_the_heading_turns_toward_the_ships_before_the_descent() -> None:
    """align_heading: the short way round, at most the rate, only where turning; and through the
    procedure's reference (CLIMB / TRACK turn, DESCEND keeps the heading)."""
    from companion.control.law import Measurement
    from companion.deck_source_heading import align_heading
    from companion.params import load_vehicle
    from companion.procedure import LandingProcedure

    deck_q = np.array([frames.quat_from_euler(0.0, 0.0, math.radians(-170.0)),
                       frames.quat_from_euler(0.01, 0.02, math.radians(30.0))])
    yaw = np.radians([170.0, 0.0])
    y, t = align_heading(yaw, np.array([True, True]), deck_q, 0.0, None, 10.0)
    assert np.array_equal(y, yaw) and t == 0.0  # the first call only starts the clock
    y, _ = align_heading(yaw, np.array([True, False]), deck_q, 0.1, 0.0, 10.0)
    assert math.degrees(y[0]) == pytest.approx(171.0) and y[1] == 0.0  # +1 deg across +-180, not -339
    y, _ = align_heading(yaw, np.array([True, False]), deck_q, 5.0, 0.0, 10.0)
    assert math.degrees(y[0]) == pytest.approx(171.0)  # a gap is not made up at once (0.1 s at most)
    for k in range(1, 100):
        yaw, _ = align_heading(yaw, np.array([True, True]), deck_q, 0.05 * k, 0.05 * (k - 1), 10.0)
    assert np.allclose(np.degrees(yaw), [-170.0, 30.0], atol=1e-9)  # there, and no overshoot

    prof = dataclasses.replace(load_profile(), align_heading_rate_deg_s=20.0)
    for phase, turns in ((Phase.TRACK, True), (Phase.CLIMB, True), (Phase.DESCEND, False)):
        proc = LandingProcedure(prof, load_vehicle(), 1, phase)
        proc.yaw_hold[0] = 0.0
        q_ship = frames.quat_from_euler(0.0, 0.03, math.radians(90.0))
        meas = Measurement(np.array([0.0, 0.0, -10.0]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.array([0.0, 0, -1]),
                           np.zeros(3), pad_q_ned_to_frd=q_ship)
        for k in range(250):  # 5 s at 50 Hz
            ref = proc.reference(0.02 * k, meas)
        assert math.degrees(float(ref.yaw_rad)) == pytest.approx(90.0 if turns else 0.0), phase

