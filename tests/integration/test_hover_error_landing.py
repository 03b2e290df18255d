"""A hover-thrust parameter wrong by 30 %, end to end (issue 14 item 1): sitl-bridge's persona reports
MPC_THR_HOVER / MOT_THST_HOVER = true * (1 +- 0.3), the companion reads it over the parameter
protocol and flies the integral-action gain file in lockstep; the steady height error during the
track (the mean TRUE e1 over the TRACK phase, from the ground-truth record) stays under 2 cm."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tools import landing_metrics as lm

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
GAINS = ROOT / "gains" / "files" / "ss6_integral.yaml"


@pytest.mark.parametrize("persona, error", [("px4", -0.3), ("ardupilot", 0.3)])
def test_integral_law_holds_the_height_with_a_wrong_hover_thrust(tmp_path, persona, error):
    out = tmp_path / persona
    r = subprocess.run([sys.executable, "-m", "tools.ship_landing", "--autopilot-type", persona, "--seed", "2",
                        "--gains", str(GAINS), f"--hover-thrust-error={error:g}", "--out", str(out), "--no-plots",
                        "--timeout", "200"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["metrics"]["touched_down"] and doc["metrics"]["final_phase"] == "DONE", r.stdout + r.stderr
    meta = json.loads((out / lm.RUN_RECORD_DIR / "meta.json").read_text())["sitl_bridge"]
    assert meta["hover_thrust_error"] == pytest.approx(error)
    assert meta["hover_thrust_param"] == pytest.approx(meta["hover_thrust_true"] * (1 + error))
    log = (out / "companion.out").read_text()
    assert f"hover thrust {meta['hover_thrust_param']:.3f}" in log  # what the companion read and flew with
    arrays = lm.load_run(out)["arrays"]
    track = np.asarray(arrays["phase"]) == "TRACK"
    assert track.sum() > 1000
    assert abs(float(np.mean(np.asarray(arrays["e1_m"])[track]))) < 0.02
