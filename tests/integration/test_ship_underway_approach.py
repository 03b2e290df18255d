"""The approach from the ship's stern sector (issue 13), end to end over UDP in lockstep: the
frigate at 10 kn (course 30 deg, head seas, sea state 5), PX4, the deck from ODOMETRY. The
companion flies to the approach point 25 m from the pad at 30 deg to starboard of dead astern,
keeps station there moving with the ship while its heading turns to the ship's, closes in over the
pad and lands. Checked on the simulator's truth (record.npz) against the point computed here from
the ship's course: the vehicle passed through it and held there, stayed in the stern sector, was
aligned with the ship before the descent, and landed within the certified bound.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
COURSE_DEG = 30.0
SHIP = ["--ship", "frigate", "--ship-speed-kn", "10", "--ship-course-deg", f"{COURSE_DEG:g}", "--wave-from-deg",
        f"{COURSE_DEG:g}", "--sea-state", "5"]
DISTANCE_M, BEARING_DEG = 25.0, 30.0
APPROACH = {"approach_distance_m": DISTANCE_M, "approach_bearing_deg": BEARING_DEG, "approach_speed_m_s": 2.5,
            "approach_hold_s": 3.0}


def approach_profile(path: Path) -> Path:
    """The paper's profile with the ship fields of tests/integration/test_ship_underway.py (ODOMETRY,
    its pad acceleration estimated and led 0.3 s, the heading turned at 10 deg/s, the home on the
    pad, the deck limits, 20 s tracking) and the approach."""
    import yaml

    from companion.profile import PAPER_PROFILE_PATH, load_profile

    data = yaml.safe_load(PAPER_PROFILE_PATH.read_text(encoding="utf-8"))
    data.update(deck_source="odometry", home_on_pad_period_s=1.0, track_duration_s=20.0,
                align_heading_rate_deg_s=10.0, odometry_accel_filter_s=0.1, pad_accel_lead_s=0.3,
                deck_max_roll_deg=5.0, deck_max_pitch_deg=3.0, **APPROACH)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    load_profile(path)
    return path


def the_point_ned(pad_ne: np.ndarray) -> np.ndarray:
    """The approach point (n, 2) from the pads (n, 2): at the compass bearing course + 180 - beta."""
    brg = math.radians(COURSE_DEG + 180.0 - BEARING_DEG)
    return pad_ne + DISTANCE_M * np.array([math.cos(brg), math.sin(brg)])


def test_the_approach_from_astern_then_the_landing(tmp_path: Path) -> None:
    prof = approach_profile(tmp_path / "profile.yaml")
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "tools.ship_landing", "--autopilot-type", "px4", "--seed", "3", *SHIP,
                        "--profile", str(prof), "--out", str(run), "--no-plots", "--duration", "95",
                        "--timeout", "400"], cwd=ROOT, capture_output=True, text=True, timeout=450)
    assert r.returncode == 0, r.stdout + r.stderr
    m = json.loads((run / "metrics.json").read_text())["metrics"]
    assert m["touched_down"] and m["final_phase"] == "DONE" and not m["deck_strike"] and m["wave_offs"] == 0
    assert 0.0 < m["touchdown_impulse_n_s"] < m["impulse_bound_n_s"]
    assert m["lateral_error_at_touchdown_m"] < 0.2
    assert "approach from the stern sector" in (run / "companion" / "companion.log").read_text()

    rec = np.load(run / "record" / "record.npz")
    t = rec["time_s"]
    veh = rec["pos_ned_m"][:, 0, :2]
    pad = rec["pad_pos_ned_m"][:, 0, :2]
    rows = list(csv.DictReader((run / "companion" / "ticks.csv").open()))
    tt = np.array([float(x["t_s"]) for x in rows])
    ph = np.array([x["phase"] for x in rows])
    t_climb, t_descend = tt[ph == "CLIMB"][0], tt[ph == "DESCEND"][0]

    # through the approach point, and held there (moving with the ship) for most of the hold
    near = np.hypot(*(veh - the_point_ned(pad)).T)
    assert near.min() < 1.0
    dt = float(np.median(np.diff(t)))
    assert np.count_nonzero(near < 1.5) * dt >= 2.0

    # in the stern sector: never ahead of the pad (the ship's frame) until over it
    c, s = math.cos(math.radians(COURSE_DEG)), math.sin(math.radians(COURSE_DEG))
    rel = veh - pad
    fwd = c * rel[:, 0] + s * rel[:, 1]
    away = (t >= t_climb) & (t < t_descend) & (np.hypot(*rel.T) > 3.0)
    assert away.sum() > 0 and fwd[away].max() < 1.0
    # the approach came first: at the point well before the descent, over the pad (within 0.3 m) at it
    assert t[np.argmin(near)] < t_descend - 10.0
    k = int(np.searchsorted(t, t_descend))
    assert np.hypot(*rel[k]) < 0.3

    # the heading was the ship's before the descent
    from companion import frames

    yaw = float(np.degrees(np.ravel(frames.yaw_of(np.asarray(rec["q_ned_to_frd"])[k]))[0])) % 360.0
    assert abs(yaw - COURSE_DEG) < 3.0
