"""The ship underway in the campaign (issue 13): the options, the deck limits and the pad's
acceleration per member against the daemon's own one-vehicle code, the wave-off causes against the
state machine's reasons, the figures against the moving pad, the files and the deck-tilt figure."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from companion import frames
from companion.deck_source import (
    DeckTiltMonitor,
    VelocityDerivative,
    deck_limits_reason,
    deck_limits_reasons,
)
from companion.profile import load_profile
from companion.statemachine import Inputs, Phase, transition
from tools import campaign as cp
from tools.campaign import ship as cs
from tools.campaign.summary import ship_table
from tools.landing_metrics import DESCEND, PHASE_CODE, TRACK


def test_wave_headings_are_relative_to_the_course():
    assert cs.wave_heading_deg("head") == 0.0 and cs.wave_heading_deg("Following") == 180.0
    assert cs.wave_heading_deg("bow-quartering") == 45.0 and cs.wave_heading_deg("beam") == 90.0
    assert cs.wave_heading_deg("30") == 30.0
    for bad in ("abeam", "400", "nan"):
        with pytest.raises(ValueError, match="wave heading"):
            cs.wave_heading_deg(bad)
    t = cp.BatchTask(seed=1, sea="5", persona="px4", controller="ie", gain_file="paper", batch=1, ship="frigate",
                     ship_speed_kn=10.0, wave_heading="beam", ship_course_deg=300.0)
    assert t.wave_from_deg == pytest.approx(30.0)  # 300 + 90 deg, the waves on the starboard beam
    f = t.ship_fields()
    assert f["ship"] == "frigate" and f["wave_from_deg"] == pytest.approx(30.0)
    u = 10.0 * 1852.0 / 3600.0  # the vehicles start hovering with the ship
    assert f["initial_vel_ned_m_s"] == pytest.approx((u * math.cos(math.radians(300)), u * math.sin(math.radians(300)), 0))
    assert cp.BatchTask(seed=1, sea="5", persona="px4", controller="ie", gain_file="paper", batch=1).ship_fields() == {}


def test_ship_cells_share_the_seas_and_split_into_batches():
    spec = cp.CampaignSpec(n=3, batch=2, seas=["4", "5"], ships=["frigate", "patrol"], ship_speeds_kn=[0, 15],
                           wave_headings=["head", "beam", "following"])
    t = spec.tasks()
    assert len(t) == 2 * 2 * 2 * 3 * 2 and sum(x.batch for x in t) == 2 * 12 * 3
    assert {(x.ship, x.ship_speed_kn, x.wave_heading) for x in t} == \
        {(s, v, h) for s in ("frigate", "patrol") for v in (0.0, 15.0) for h in ("head", "beam", "following")}
    # common random numbers: every ship cell of a sea state and batch index meets the same waves
    assert len({x.world_seed for x in t if x.sea == "5" and x.batch_index == 0}) == 1
    default = cp.CampaignSpec(n=3).tasks()
    assert all(x.ship == "paper" and x.ship_fields() == {} for x in default)


@pytest.mark.parametrize("kw,text", [
    (dict(ships=["tanker"]), "--ships 'tanker'"),
    (dict(ships=["frigate"], ship_speeds_kn=[20.0]), "--ship-speeds-kn 20.0"),
    (dict(ships=["frigate"], wave_headings=["abeam"]), "--wave-headings"),
    (dict(ships=["paper"], ship_speeds_kn=[5.0]), "--ships paper"),
    (dict(ships=["frigate"], deck="stochastic"), "--deck stochastic"),
    (dict(ships=["frigate"], ship_turn_rate_deg_s=20.0), "--ship-turn-rate-deg-s"),
])
def test_bad_ship_options_are_one_line_errors(kw, text):
    with pytest.raises(cp.CampaignError, match=text.replace("(", r"\(")) as exc:
        cp.CampaignSpec(**kw).tasks()
    assert "\n" not in str(exc.value)


def test_the_cli_rejects_bad_ship_options_with_exit_2(capsys):
    assert cp.main(["--ships", "frigate", "--ship-speeds-kn", "5,fast", "--quiet"]) == 2
    assert cp.main(["--ships", "frigate", "--wave-headings", "sideways", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--ship-speeds-kn '5,fast'" in err[0] and "sideways" in err[1]
    assert "Traceback" not in "".join(err)


def _random_deck(rng, n, b, amp_deg):
    roll = np.radians(amp_deg) * np.sin(np.linspace(0, 12, n)[:, None] + rng.uniform(0, 6, b)) * rng.uniform(0.3, 1.3, b)
    pitch = np.radians(amp_deg * 0.6) * np.cos(np.linspace(0, 9, n)[:, None] + rng.uniform(0, 6, b))
    yaw = rng.uniform(-3, 3, (n, b))
    return frames.quat_from_euler(roll, pitch, yaw)


def test_deck_limits_per_member_are_the_daemons_monitor():
    """The campaign's deck limits are the daemon's monitor at B members: equal to B one-deck
    monitors member by member (a non-finite attitude of one member left out of its peaks only)."""
    rng = np.random.default_rng(7001)
    n, b, dt = 900, 5, 0.02
    q = _random_deck(rng, n, b, 6.0)
    q[100:140, 2] = np.nan  # member 2's deck attitude lost for 0.8 s
    batch = DeckTiltMonitor(b)
    mons = [DeckTiltMonitor() for _ in range(b)]
    seen = set()
    for k in range(n):
        t = 3.0 + k * dt
        batch.update_batch(t, q[k])
        got = deck_limits_reasons(batch, t, 5.0, 3.0, 4.0)
        for i in range(b):
            mons[i].update(t, q[k, i])
            want = deck_limits_reason(mons[i], t, 5.0, 3.0, 4.0)
            assert got[i] == want, (k, i)
            one, pk = mons[i].peak(t, 4.0), batch.peaks(t, 4.0)
            assert one is not None and pk is not None and (pk[0][i], pk[1][i]) == one
            seen.add(bool(want))
    assert seen == {True, False}  # both within and beyond the limits occurred
    assert deck_limits_reasons(DeckTiltMonitor(b), 1.0, 5.0, 3.0, 10.0) == [""] * b  # no attitude yet
    assert deck_limits_reasons(batch, 1.0, 0.0, 0.0, 10.0) == [""] * b  # no limits


def test_pad_acceleration_per_member_is_the_daemons_derivative():
    """The campaign's pad acceleration is the daemon's estimate at B members: equal to B one-pad
    estimates on ODOMETRY's microseconds (None at the first sample and after a gap, as the daemon's)."""
    rng = np.random.default_rng(7002)
    b, dt = 3, 0.02
    est = VelocityDerivative(0.1, b)
    one = [VelocityDerivative(0.1) for _ in range(b)]
    a = None
    for k in range(200):
        t = k * dt + (1.0 if k >= 120 else 0.0)  # a 1 s gap restarts both
        v = np.stack([5.0 * np.cos(0.7 * t + rng.uniform(0, 0.01, b)), 2.0 * np.sin(1.3 * t) * np.ones(b),
                      0.3 * np.ones(b)], axis=1)
        a = est.update_batch(t, v)
        for i in range(b):
            w = one[i].update(int(round(t * 1e6)), v[i])
            assert (a is None) == (w is None), k
            if w is not None:
                np.testing.assert_allclose(a[i], w, atol=1e-9)
    assert a is not None and abs(a[0, 0]) > 0.5 and a[0, 2] == 0.0  # it does estimate; the vertical is left out


def test_wave_off_causes_read_the_state_machines_reasons():
    p = load_profile()
    base = dict(phase_time_s=1.0, deck_age_s=0.0, streamed_s=5.0, engaged=True, armed=True, landed=False,
                invalid_s=0.0, climb_done=True, track_time_s=100.0, track_duration_s=50.0, attracted=True,
                v_noise=0.5, v_excess_s=0.0, contact_s=0.0, attempts=1)
    cases = [
        (Phase.TRACK, dict(deck_over_limits="roll 6.0 deg > 5"), "wave_offs_deck_limits"),
        (Phase.DESCEND, dict(track_time_s=60.0, deck_over_limits="pitch 4.0 deg > 3"), "wave_offs_deck_limits"),
        (Phase.DESCEND, dict(track_time_s=60.0, v_noise=3.0, v_excess_s=5.0), "wave_offs_ellipsoid"),
        (Phase.DESCEND, dict(track_time_s=1000.0), "wave_offs_no_contact"),
        (Phase.DESCEND, dict(track_time_s=60.0, invalid_s=10.0), "wave_offs_invalid_input"),
        (Phase.DESCEND, dict(track_time_s=60.0, deck_age_s=10.0), "wave_offs_deck_stale"),
    ]
    transitions = []
    for i, (ph, kw, _) in enumerate(cases):
        nxt, reason = transition(ph, Inputs(**{**base, **kw}), p)
        assert nxt is Phase.WAVE_OFF, reason
        transitions.append((1.0, i, ph.value, nxt.value, reason))
    transitions.append((2.0, 0, "WAVE_OFF", "CLIMB", "retry 1 of 2"))
    transitions.append((3.0, 1, "DESCEND", "WAVE_OFF", "a reason nobody wrote"))
    got = cs.wave_off_causes(transitions, len(cases))
    for i, (_, _, key) in enumerate(cases):
        assert got[key][i] == 1 and sum(int(v[i]) for v in got.values()) == (2 if i == 1 else 1)
    assert got["wave_offs_other"].tolist() == [0, 1, 0, 0, 0, 0]


def test_ship_metrics_against_a_direct_computation():
    rng = np.random.default_rng(7003)
    n, b = 400, 3
    t = np.arange(n) * 0.02
    phase = np.full((n, b), PHASE_CODE["CLIMB"], dtype=np.int8)
    phase[50:250] = TRACK
    phase[250:] = DESCEND
    e1 = rng.normal(0, 0.05, (n, b))
    lat = rng.uniform(0, 0.3, (n, b))
    lat[50:80] += 2.0  # the transfer: far from the pad, but not meant to be over it
    target = rng.uniform(0, 0.2, (n, b))
    over = np.ones((n, b), dtype=bool)
    over[50:80] = False
    roll = np.radians(rng.uniform(-4, 4, (n, b)))
    pitch = np.radians(rng.uniform(-2, 2, (n, b)))
    contact = np.array([t[300] + 0.01, np.nan, t[120] + 0.01])  # member 2 touched in TRACK (a strike)
    m = cs.ship_metrics(t, phase, e1, lat, target, over, roll, pitch, contact, 3.0, 0.0)
    for i in range(b):
        end = {0: 301, 1: n, 2: 121}[i]
        ticks = [k for k in range(50, end)]
        station = [k for k in ticks if k >= 80]
        assert m["lateral_error_p99_m"][i] == pytest.approx(np.percentile(lat[station, i], 99))
        assert m["lateral_target_error_p99_m"][i] == pytest.approx(np.percentile(target[ticks, i], 99))
        assert m["heave_error_p99_m"][i] == pytest.approx(np.percentile(np.abs(e1[ticks, i]), 99))
    assert m["lateral_error_p99_m"][0] < 0.3  # the transfer left out
    assert m["deck_roll_at_touchdown_deg"][0] == pytest.approx(math.degrees(roll[300, 0]))
    assert m["deck_pitch_at_touchdown_deg"][2] == pytest.approx(math.degrees(pitch[120, 2]))
    assert math.isnan(m["deck_roll_at_touchdown_deg"][1])
    assert bool(m["deck_over_limits_at_touchdown"][0]) == (abs(math.degrees(roll[300, 0])) > 3.0)
    assert not m["deck_over_limits_at_touchdown"][2]  # a strike in TRACK is no touchdown
    # the window of the UDP measurements: 2 s after the transfer's end (tick 80 + 100 ticks)
    m2 = cs.ship_metrics(t, phase, e1, lat, target, over, roll, pitch, contact, 3.0, 0.0, settle_s=2.0)
    assert m2["lateral_error_p99_m"][0] == pytest.approx(np.percentile(lat[180:301, 0], 99))
    assert math.isnan(m2["lateral_error_p99_m"][2])  # member 2 touched before it settled
    assert m2["lateral_target_error_p99_m"][0] == m["lateral_target_error_p99_m"][0]


def _ship_rows(n=40, seed=7004):
    rng = np.random.default_rng(seed)
    rows = []
    for j in range(n):
        td = j % 7 != 0
        rows.append({"ship": ("frigate", "patrol", "workboat")[j % 3], "ship_speed_kn": 15.0, "wave_heading": "beam",
                     "deck_roll_at_touchdown_deg": float(rng.normal(0, 2.5)) if td else math.nan,
                     "deck_pitch_at_touchdown_deg": float(rng.normal(0, 1.2)) if td else math.nan,
                     "deck_max_roll_deg": 5.0, "deck_max_pitch_deg": 3.0})
    return rows


def test_deck_tilt_figure_and_its_cli(tmp_path):
    from tools.campaign.results import CSV_COLUMNS, csv_columns, write_csv
    from tools.plot_ship import DECK_TILT_PNG, main, plot_deck_tilt

    rows = _ship_rows()
    with pytest.raises(ValueError, match="no touchdown"):
        plot_deck_tilt([{**r, "deck_roll_at_touchdown_deg": math.nan} for r in rows], tmp_path / "x.png")
    # a campaign directory: the ship columns follow the paper's, which stay as they were
    assert csv_columns([{"landing": 0}]) == CSV_COLUMNS
    cols = csv_columns(rows)
    assert cols[: len(CSV_COLUMNS)] == CSV_COLUMNS and cols[len(CSV_COLUMNS):] == cs.SHIP_KEYS
    write_csv(rows, tmp_path / "camp" / "landings.csv", cols)
    with open(tmp_path / "camp" / "landings.csv", encoding="utf-8") as f:
        assert tuple(next(csv.reader(f))) == cols
    assert main(["--campaign", str(tmp_path / "camp")]) == 0
    assert (tmp_path / "camp" / DECK_TILT_PNG).stat().st_size > 5000
    assert main(["--campaign", str(tmp_path / "nowhere")]) == 2


def test_summaries_per_ship_cell_and_over_the_sea_states():
    rows = []
    for sea in ("3", "6"):
        for j, r in enumerate(_ship_rows(12, seed=int(sea))):
            rows.append({**r, "sea_state": sea, "persona": "px4", "controller": "ie", "gain_file": "matched",
                         "touchdown_impulse_n_s": 0.1 + 0.01 * j, "impulse_bound_n_s": 1.0, "success": 1.0,
                         "wave_offs": float(j % 2), "wave_offs_deck_limits": float(j % 2), "touchdown_rel_speed_m_s": 0.2,
                         "lateral_error_at_touchdown_m": 0.01 * j, "lateral_error_p99_m": 0.02 * j,
                         "deck_over_limits_at_touchdown": 0.0})
    per_sea = cp.summarize(rows)
    assert len(per_sea) == 2 * 3 and {s["ship"] for s in per_sea} == {"frigate", "patrol", "workboat"}
    table = ship_table(rows)
    assert len(table) == 3 and all(r["landings"] == 8 and r["sea_states"] == "3,6" for r in table)
    fr = next(r for r in table if r["ship"] == "frigate")
    mine = [r for r in rows if r["ship"] == "frigate"]
    assert fr["impulse_median_n_s"] == pytest.approx(np.median([r["touchdown_impulse_n_s"] for r in mine]))
    assert fr["lateral_error_p99_max_m"] == pytest.approx(max(r["lateral_error_p99_m"] for r in mine))
    assert fr["wave_offs_deck_limits"] == sum(int(r["wave_offs_deck_limits"]) for r in mine)
    rolls = [abs(r["deck_roll_at_touchdown_deg"]) for r in mine if not math.isnan(r["deck_roll_at_touchdown_deg"])]
    assert fr["deck_roll_at_touchdown_max_deg"] == pytest.approx(max(rolls))


@pytest.mark.slow
def test_a_batch_lands_on_the_frigate_underway(tmp_path):
    """Two landings on the frigate at 10 kn in head seas, sea state 5, through the ship profile:
    down within the bound, the heave error measured against the moving pad (cm, not the pad's
    height above the waterline), the deck's tilt at touchdown within the limits."""
    out = cp.run_batch(cp.BatchTask(seed=7005, sea="5", persona="px4", controller="ie", gain_file="matched", batch=2,
                                    ship="frigate", ship_speed_kn=10.0, wave_heading="head",
                                    profile="tools/campaign/ship_profile.yaml"))
    for r in out["rows"]:
        assert r["ship"] == "frigate" and r["wave_from_deg"] == 0.0
        assert r["touched_down"] and r["final_phase"] == "DONE" and not r["deck_strike"]
        assert 0.0 < r["touchdown_impulse_n_s"] < r["impulse_bound_n_s"]
        assert r["heave_error_p99_m"] < 0.3 and r["max_abs_e1_m"] < 0.3
        assert r["lateral_error_at_touchdown_m"] < 0.3
        assert abs(r["deck_roll_at_touchdown_deg"]) <= 5.0 and abs(r["deck_pitch_at_touchdown_deg"]) <= 3.0
        assert r["deck_roll_at_touchdown_deg"] != 0.0 and not r["deck_over_limits_at_touchdown"]
    doc = cp.write_outputs([out], tmp_path, plots=False)
    assert doc["ship_summary"][0]["landings"] == 2 and (tmp_path / "ship_summary.csv").exists()


def test_a_ship_landing_run_measures_the_heave_error_against_the_pad():
    """``ship-landing``'s metrics (tools.landing_metrics.run_arrays) on a ship underway: the world's
    ship "heave" is the pad's motion about its mean height above the waterline, so the true deck is
    the pad's height less pad_above_deck_m (else e1 carries the pad's 4.7 m)."""
    from tools.landing_metrics import run_arrays

    n = 6
    t = np.linspace(0.0, 1.0, n)
    motion = 0.3 * np.sin(2.0 * t)  # the pad about its mean height
    pad_h = 5.7
    href = 10.0
    err = 0.05 * np.cos(3.0 * t)  # the vehicle's true error
    pad_z = -(pad_h + motion)
    h = pad_h + motion - 1.0 + href + err
    a = {"time_s": t, "pos_ned_m": np.stack([0 * t, 0 * t, -h], 1)[:, None], "vel_ned_m_s": np.zeros((n, 1, 3)),
         "q_ned_to_frd": np.tile([1.0, 0, 0, 0], (n, 1, 1)), "heave_m": motion[:, None],
         "heave_rate_m_s": np.zeros((n, 1)), "heave_accel_m_s2": np.zeros((n, 1)),
         "pad_pos_ned_m": np.stack([0 * t, 0 * t, pad_z], 1)[:, None], "pad_vel_ned_m_s": np.zeros((n, 1, 3)),
         "thrust_n": np.zeros((n, 1))}
    ticks = {"t_s": list(t), "phase": ["TRACK"] * n, "ref_h_m": [href] * n, "ref_rate_m_s": [0.0] * n,
             "deck_m": list(-pad_z - 1.0), "pad_z_m": list(pad_z), "h_m": list(h), "e1_m": list(err),
             "deck_age_s": [0.0] * n}
    ship = run_arrays(ticks, {"arrays": a, "metadata": {"world_config": {"ship": "frigate"}}})
    np.testing.assert_allclose(ship["e1_m"], err, atol=1e-9)
    paper = run_arrays(ticks, {"arrays": a, "metadata": {"world_config": {"ship": "paper"}}})
    np.testing.assert_allclose(paper["e1_m"], err + pad_h - 1.0, atol=1e-9)  # the paper's heave as recorded


@pytest.mark.slow
def test_plot_ship_still_draws_the_track_and_the_six_motions(tmp_path, capsys):
    from tools.plot_ship import main

    assert main(["--ship", "patrol", "--speed-kn", "8", "--sea-state", "4", "--seconds", "3", "--out", str(tmp_path)]) == 0
    for name in ("ship_track.png", "pad_motions.png"):
        assert (tmp_path / name).stat().st_size > 5000
    assert "roll std" in capsys.readouterr().out
    assert main(["--ship", "tanker", "--seconds", "1", "--out", str(tmp_path)]) == 2


def test_a_member_that_landed_leaves_the_others_their_pad_feed_forward():
    """The campaign's beam-sea lateral error (issue 13): the procedure's batch measurement drops the
    deck attitude and the pad acceleration of every member once one is not live (landed, DONE);
    the batch puts back each live member's own, as the daemon flying it alone would have them."""
    from companion.approach import PadAccelLead
    from companion.control.law import Measurement
    from companion.params import load_vehicle
    from companion.procedure import LandingProcedure

    prof = load_profile(cp.__path__[0] + "/ship_profile.yaml")
    proc = LandingProcedure(prof, load_vehicle(), 2, Phase.TRACK)
    q = frames.quat_from_euler(np.radians([3.0, -2.0]), np.radians([1.0, 0.5]), np.radians([10.0, 20.0]))
    acc = np.array([[0.3, -0.8, 0.0], [0.1, 0.2, 0.0]])
    meas = Measurement(np.zeros((2, 3)), np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)), np.ones((2, 3)),
                       np.zeros((2, 3)), q, acc)
    cm, live = proc.measurement(meas, np.ones(2, dtype=bool))
    assert cm is meas and cs.keep_live_deck(cm, meas, live) is meas  # all live: untouched
    proc.set_phase(1, Phase.DONE)
    cm, live = proc.measurement(meas, np.ones(2, dtype=bool))
    assert live.tolist() == [True, False] and cm.pad_accel_ned_m_s2 is None  # what the procedure gives
    fixed = cs.keep_live_deck(cm, meas, live)
    np.testing.assert_array_equal(fixed.pad_accel_ned_m_s2, [acc[0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(fixed.pad_q_ned_to_frd[0], q[0])
    assert np.isnan(fixed.pad_q_ned_to_frd[1]).all()
    np.testing.assert_array_equal(fixed.pad_pos_ned_m, cm.pad_pos_ned_m)  # the frozen pad kept
    # the lead: a member that is not live restarts, as the daemon's does without a pad acceleration
    lead, one = PadAccelLead(0.3, 2), PadAccelLead(0.3, 1)
    for k, (lv, a) in enumerate([(True, 0.0), (True, 0.5), (False, 0.0), (True, 1.0), (True, 1.2)]):
        t = 0.02 * k
        lead.update(t, np.array([[a, 0, 0], [a, 0, 0]]), np.array([True, lv]))
        one.update(t, np.array([[a, 0, 0]]) if lv else None)
        assert lead.accel_m_s2[1].tolist() == one.accel_m_s2[0].tolist(), k
    assert lead.accel_m_s2[0, 0] > one.accel_m_s2[0, 0] > 0.0  # the live member kept its rate
