"""Landing metrics against hand-computed oracles (tools/landing_metrics.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from companion.ellipsoid import attraction_time_s, lyapunov_value
from tools import landing_metrics as lm

P_NOM = np.array([[0.0558, -0.1117], [-0.1117, 0.6316]])
P_NOISE = np.array([[0.5296, -1.5888], [-1.5888, 6.2453]])
P_TIGHT = np.array([[0.104, -0.2], [-0.2, 1.32]])
BOUNDS = lm.Bounds(P_NOM, P_NOISE, P_TIGHT, rate_1_s=2.0, impulse_bound_n_s=1.435, mass_kg=1.25)

CLIMB, TRACK, DESCEND, TOUCHDOWN, DONE = (lm.PHASE_CODE[p] for p in ("CLIMB", "TRACK", "DESCEND", "TOUCHDOWN", "DONE"))


def _series(b: int = 2, n: int = 101, dt: float = 0.1) -> lm.LandingSeries:
    t = np.arange(n) * dt
    phase = np.full((n, b), TRACK, dtype=np.int8)
    phase[:5] = CLIMB
    phase[50:] = DESCEND
    phase[90:] = TOUCHDOWN
    e1 = np.zeros((n, b))
    e2 = np.zeros((n, b))
    e1[5, 0] = 1.0  # member 0's first tracking sample is outside P2: eq. 28 gives a positive attraction time
    e1[30, b - 1] = 0.5 if b > 1 else 0.0  # member 1 starts inside (no attraction time): this sample is in its window
    e2[:, b - 1] = 0.2 if b > 1 else 0.0
    pitch = np.full((n, b), -math.radians(15.0))
    roll = np.zeros((n, b))
    lat = np.linspace(1.0, 0.0, n)[:, None] * np.ones(b)
    sat = np.zeros((n, b), dtype=bool)
    sat[5:15, 0] = True  # 10 of the 90 flight ticks (CLIMB+TRACK+DESCEND) of member 0
    return lm.LandingSeries(t, phase, e1, e2, pitch, roll, lat, sat)


def _events(t_td: float = 8.95) -> list[dict]:
    return [
        {"time_s": t_td, "kind": "touchdown", "index": 0, "rel_vertical_speed_m_s": 0.24, "impulse_n_s": 0.3},
        {"time_s": t_td + 0.5, "kind": "bounce", "index": 0, "rel_vertical_speed_m_s": 0.05, "impulse_n_s": 0.1},
        {"time_s": t_td, "kind": "touchdown", "index": 1, "rel_vertical_speed_m_s": 1.6, "impulse_n_s": 2.0},
    ]


def test_touchdown_and_bounds_per_member():
    s = _series()
    c = lm.ContactSummary.from_events(_events(), 2)
    m = lm.compute_metrics(s, c, BOUNDS)
    assert m["touchdown_time_s"].tolist() == [8.95, 8.95]
    assert m["touchdown_impulse_n_s"].tolist() == [0.3, 2.0]
    assert m["bounces"].tolist() == [1, 0]
    # member 0 within the bound, member 1 above it
    assert m["success"].tolist() == [True, False]
    assert m["impulse_bound_paper_n_s"][0] == pytest.approx(1.25 * math.sqrt(6.2453))
    # m |e2| of the last tick before the contact (t = 8.9 s): e2 = 0 and 0.2 m/s
    assert m["touchdown_e2_impulse_n_s"].tolist() == pytest.approx([0.0, 0.25])
    # the lateral error at that tick: linspace(1, 0) at index 89
    assert m["lateral_error_at_touchdown_m"][0] == pytest.approx(1.0 - 89 / 100)


def test_attraction_time_window_and_shares_match_eq28():
    s = _series()
    c = lm.ContactSummary.from_events(_events(), 2)
    m = lm.compute_metrics(s, c, BOUNDS)
    t_attr = float(attraction_time_s(P_NOISE, np.array([1.0, 0.0]), 2.0, 1.05))
    assert t_attr > 0.1
    assert m["attraction_time_s"][0] == pytest.approx(t_attr)
    assert m["attraction_time_s"][1] == 0.0  # (0, 0.2) starts inside: V < sigma
    # member 0: after the attraction time every sample is e = 0
    assert m["max_abs_e1_m"][0] == 0.0
    assert m["share_inside_p_noise"][0] == 1.0
    # member 1: e = (0, 0.2) throughout: inside P2 and P_tight, outside P1? V1 = 0.04 * (P1^-1)_22
    # the window: TRACK + DESCEND ticks before the contact at 8.95 s, indices 5..89 (85 samples)
    win = np.stack([s.e1_m[5:90, 1], s.e2_m_s[5:90, 1]], axis=-1)
    for key, p in (("share_inside_p_nominal", P_NOM), ("share_inside_p_noise", P_NOISE),
                   ("share_inside_p_noise_tight", P_TIGHT)):
        assert m[key][1] == pytest.approx(float(np.mean(lyapunov_value(p, win) <= 1.0)))
    assert m["share_inside_p_nominal"][1] == pytest.approx(84 / 85)  # e = (0.5, 0.2) is outside P1
    assert m["max_abs_e2_m_s"][1] == pytest.approx(0.2)
    assert m["max_abs_e1_m"][1] == pytest.approx(0.5)


def test_saturation_share_and_mean_pitch():
    s = _series()
    m = lm.compute_metrics(s, lm.ContactSummary.from_events(_events(), 2), BOUNDS)
    assert m["thrust_saturation_share"].tolist() == pytest.approx([10 / 90, 0.0])
    assert m["mean_pitch_deg"][0] == pytest.approx(-15.0)
    assert m["mean_tilt_deg"][0] == pytest.approx(15.0)


def test_contact_during_tracking_is_a_deck_strike():
    s = _series()
    ev = [{"time_s": 3.05, "kind": "touchdown", "index": 0, "rel_vertical_speed_m_s": 0.5, "impulse_n_s": 0.6}]
    m = lm.compute_metrics(s, lm.ContactSummary.from_events(ev, 2), BOUNDS)
    assert bool(m["deck_strike"][0]) and not bool(m["touched_down"][0]) and not bool(m["success"][0])
    assert not bool(m["touched_down"][1])  # no contact at all: not a landing


def test_unresolved_wave_off_and_sea_fail():
    s = _series()
    c = lm.ContactSummary.from_events(_events() + [
        {"time_s": 9.5, "kind": "sea", "index": 1, "rel_vertical_speed_m_s": 1.0, "impulse_n_s": 1.25}], 2)
    m = lm.compute_metrics(s, c, BOUNDS, final_phase=["HOLD", "DONE"], wave_offs=[3, 0])
    assert m["success"].tolist() == [False, False]
    assert m["wave_offs"].tolist() == [3, 0]
    assert bool(m["in_sea"][1])


def test_wave_offs_counted_from_phases():
    s = _series(b=1)
    wo = lm.PHASE_CODE["WAVE_OFF"]
    s.phase[20:25, 0] = wo
    s.phase[40:45, 0] = wo
    m = lm.compute_metrics(s, lm.ContactSummary.from_events([], 1), BOUNDS)
    assert m["wave_offs"].tolist() == [2]


def test_row_is_json_and_table_prints_every_value():
    s = _series()
    m = lm.compute_metrics(s, lm.ContactSummary.from_events(_events(), 2), BOUNDS)
    row = lm.metrics_row(m, 1)
    doc = json.loads(json.dumps(row))
    assert set(doc) == set(lm.METRIC_KEYS)
    text = lm.format_table(row)
    assert len(text.splitlines()) == len(lm.METRIC_KEYS)
    assert "2" in text.splitlines()[lm.METRIC_KEYS.index("touchdown_impulse_n_s")]
    empty = lm.metrics_row(lm.compute_metrics(s, lm.ContactSummary.from_events([], 2), BOUNDS), 0)
    assert empty["touchdown_impulse_n_s"] is None and lm.format_value("x", None) == "n/a"


def test_bad_shapes_raise():
    with pytest.raises(lm.MetricsError, match="e2_m_s"):
        lm.LandingSeries(np.arange(3.0), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((4, 2)),
                         np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2), bool))
    with pytest.raises(lm.MetricsError, match="index"):
        lm.ContactSummary.from_events([{"time_s": 1, "kind": "touchdown", "index": 5,
                                        "rel_vertical_speed_m_s": 0, "impulse_n_s": 0}], 2)


def test_run_arrays_rebuild_the_true_error_from_record_and_ticks():
    """The truth interpolated at the ticks and H from the tick's own measured error (noise cancels)."""
    n = 50
    t_rec = np.arange(2 * n) * 0.01
    heave = 0.3 * np.sin(t_rec)
    rate = 0.3 * np.cos(t_rec)
    h_true = 10.0 + heave + 0.05  # e1_true = 0.05 with H = 10
    pos = np.zeros((2 * n, 1, 3))
    pos[:, 0, 2] = -h_true
    vel = np.zeros((2 * n, 1, 3))
    vel[:, 0, 2] = -(rate + 0.1)  # e2_true = 0.1
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2 * n, 1, 1))
    pad = np.zeros((2 * n, 1, 3))
    pad[:, 0, 2] = -(1.0 + heave)
    arrays = {"time_s": t_rec, "pos_ned_m": pos, "vel_ned_m_s": vel, "q_ned_to_frd": q,
              "heave_m": heave[:, None], "heave_rate_m_s": rate[:, None], "heave_accel_m_s2": -heave[:, None],
              "pad_pos_ned_m": pad, "thrust_n": np.full((2 * n, 1), 12.0)}
    tt = t_rec[::2]
    rng = np.random.default_rng(0)
    noise_h, noise_v = rng.uniform(-0.14, 0.14, n), rng.uniform(-0.14, 0.14, n)
    deck_meas = np.interp(tt, t_rec, heave) + noise_h
    ticks = {
        "t_s": tt.tolist(), "phase": ["TRACK"] * n, "h_m": np.interp(tt, t_rec, h_true).tolist(),
        "vz_m_s": np.interp(tt, t_rec, -(rate + 0.1)).tolist(),
        "deck_m": deck_meas.tolist(), "pad_z_m": (-(1.0 + deck_meas)).tolist(),
        "pad_vz_m_s": (-(np.interp(tt, t_rec, rate) + noise_v)).tolist(),
        "e1_m": (0.05 - noise_h).tolist(), "e2_m_s": (0.1 - noise_v).tolist(),
        "thrust_saturated": [0.0] * n,
    }
    a = lm.run_arrays(ticks, {"arrays": arrays})
    assert np.allclose(a["ref_h_m"], 10.0, atol=1e-9)
    assert np.allclose(a["e1_m"], 0.05, atol=1e-9)
    assert np.allclose(a["e2_m_s"], 0.1, atol=1e-9)
    assert a["live_deck"].all()
    s = lm.series_from_run(a)
    assert s.batch == 1 and s.e1_m.shape == (n, 1)


def test_still_flying_at_the_end_or_contact_in_a_wave_off_is_no_success():
    s = _series()
    m = lm.compute_metrics(s, lm.ContactSummary.from_events(_events(), 2), BOUNDS, final_phase=["DESCEND", "DONE"])
    assert m["success"].tolist() == [False, False]  # member 1: above the bound
    s.phase[60:90, 0] = lm.PHASE_CODE["WAVE_OFF"]
    m = lm.compute_metrics(s, lm.ContactSummary.from_events(_events(), 2), BOUNDS)
    assert bool(m["deck_strike"][0]) and not bool(m["success"][0])
