"""The committed descent (issue 13, the deck strikes in HOLD): below the profile's
``deck_limits_commit_height_m`` above the pad the deck limits no longer wave a descent off, since a
wave-off's climb from there cannot clear a rising deck before it meets the gear (the campaign's
strikes: wave-offs 0.19 m and 0.30 m above the pad, contact 0.05 s and 0.18 s later). The commit
time is checked against the descent's own reference (:class:`companion.control.reference.LandingDescent`,
eq. 33 then the final sink), evaluated independently of the closed form."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from companion.control import reference as refs
from companion.profile import load_profile
from companion.statemachine import Inputs, Phase, descent_commit_time_s, transition

SHIP_PROFILE = Path(__file__).resolve().parents[2] / "tools" / "campaign" / "ship_profile.yaml"


def _descent(p, t0: float) -> refs.LandingDescent:
    """The procedure's descent reference of one member (as LandingProcedure._landing_descent)."""
    return refs.LandingDescent(p.hover_height_m, p.final_height_m, np.array([t0]), p.descent_duration_s,
                               p.pad_above_deck_m + p.final_sink_height_m, p.final_sink_rate_m_s,
                               p.final_sink_accel_m_s2)


def _height_above_pad(p, desc: refs.LandingDescent, t: float) -> float:
    return float(np.ravel(desc(np.array([t])).height_m)[0]) - p.pad_above_deck_m


@pytest.mark.parametrize("t0", [20.0, 50.0])
def test_the_commit_is_where_the_descents_reference_passes_the_commit_height(t0: float) -> None:
    p = load_profile(SHIP_PROFILE)
    assert p.deck_limits_commit_height_m == 0.5 and p.final_sink_height_m < 0.5
    tc = descent_commit_time_s(p, t0)
    desc = _descent(p, t0)
    assert t0 < tc < t0 + p.descent_duration_s
    assert _height_above_pad(p, desc, tc) == pytest.approx(0.5, abs=1e-9)
    assert _height_above_pad(p, desc, tc - 0.02) > 0.5 > _height_above_pad(p, desc, tc + 0.02)
    # below the final sink's height: committed when the sink begins (the reference leaves eq. 33 there)
    low = dataclasses.replace(p, deck_limits_commit_height_m=0.1)
    assert descent_commit_time_s(low, t0) == pytest.approx(float(np.ravel(desc.sink_start_s)[0]), abs=1e-9)
    assert _height_above_pad(p, desc, descent_commit_time_s(low, t0)) == pytest.approx(p.final_sink_height_m, abs=1e-9)
    # off (the paper's) and out of range
    assert descent_commit_time_s(load_profile(), t0) == math.inf
    assert descent_commit_time_s(dataclasses.replace(p, deck_limits_commit_height_m=20.0), t0) == -math.inf


def test_a_committed_descent_is_not_waved_off_by_the_deck_limits() -> None:
    p = load_profile(SHIP_PROFILE)
    t0 = p.track_duration_s
    tc = descent_commit_time_s(p, t0)
    over = "roll 5.0 deg > 5"
    before = Inputs(track_time_s=tc - 0.02, track_duration_s=t0, deck_over_limits=over)
    after = dataclasses.replace(before, track_time_s=tc + 0.02)
    nxt, why = transition(Phase.DESCEND, before, p)
    assert nxt is Phase.WAVE_OFF and why == f"deck limits: {over}"
    assert transition(Phase.DESCEND, after, p) == (Phase.DESCEND, "")  # committed: the descent goes on
    assert transition(Phase.DESCEND, dataclasses.replace(after, contact_s=1.0), p)[0] is Phase.TOUCHDOWN
    # the other wave-offs still apply once committed
    ell = dataclasses.replace(after, attracted=True, v_noise=3.0, v_excess_s=1.0)
    assert transition(Phase.DESCEND, ell, p)[0] is Phase.WAVE_OFF
    late = dataclasses.replace(after, track_time_s=t0 + p.descent_duration_s + p.descent_timeout_s + 1.0)
    assert transition(Phase.DESCEND, late, p)[1] == "no contact at the end of the descent"
    # no descent above the limits at t0, committed or not (the commit is the descent's)
    assert transition(Phase.TRACK, dataclasses.replace(after, track_time_s=t0), p)[0] is Phase.WAVE_OFF
    # without a commit height (the default) the limits wave off to the end, as before
    off = dataclasses.replace(p, deck_limits_commit_height_m=0.0)
    assert transition(Phase.DESCEND, after, off)[0] is Phase.WAVE_OFF
    assert transition(Phase.DESCEND, dataclasses.replace(after, track_time_s=t0 + 60.0), off)[0] is Phase.WAVE_OFF
