"""The pad sensor end to end (issue 14 item 2): sitl-bridge with PX4's estimator-error model and the
downward camera (LANDING_TARGET on its own UDP link), the companion fusing it, in lockstep over
UDP loopback; the lateral error at touchdown (the TRUE horizontal distance to the pad, from the
ground-truth record) under 0.1 m, where without the sensor the autopilot's own position error
(0.25 m sigma per axis) puts it at 0.3-0.5 m. A shorter track (10 s) keeps the run short."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tools import landing_metrics as lm

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
PROFILE = ROOT / "companion" / "data" / "profile_beyond_pad.yaml"


def test_px4_estimator_error_with_the_pad_sensor_lands_on_the_pad(tmp_path):
    text = re.sub(r"(?m)^track_duration_s: .*$", "track_duration_s: 10.0", PROFILE.read_text())
    profile = tmp_path / "profile_pad_short.yaml"
    profile.write_text(text)
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "tools.ship_landing", "--seed", "3", "--sea-state", "6",
                        "--gains", str(ROOT / "gains" / "files" / "ss6_beyond.yaml"), "--estimator-error", "px4",
                        "--pad-sensor", "--profile", str(profile), "--duration", "70", "--out", str(out),
                        "--no-plots", "--timeout", "200"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    doc = json.loads((out / "metrics.json").read_text())
    m = doc["metrics"]
    assert m["touched_down"] and m["final_phase"] == "DONE", r.stdout + r.stderr
    assert m["lateral_error_at_touchdown_m"] < 0.1
    log = (out / lm.RUN_COMPANION_DIR / "companion.log").read_text()
    got = re.search(r"pad sensor: rx (\d+), valid (\d+)", log)
    assert got is not None and int(got.group(2)) > 500  # the fixes were fused (25 Hz over the flight)
    run = json.loads((out / lm.RUN_COMPANION_DIR / "run.json").read_text())
    assert not any(k.startswith("LANDING_TARGET") for k in run.get("rejections", {}))
    # the height too: the mean TRUE heave error over the track (PX4's z bias and drift removed)
    arrays = lm.load_run(out)["arrays"]
    track = np.asarray(arrays["phase"]) == "TRACK"
    assert track.sum() > 200
    assert abs(float(np.mean(np.asarray(arrays["e1_m"])[track]))) < 0.03
