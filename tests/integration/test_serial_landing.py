"""A seeded landing over a serial link: ``ship-landing --link pty``, each persona (and one over TCP).

sitl-bridge and companion open the two ends of a pseudo-terminal cable
(:class:`sitl_bridge.stream_pty.PtyCable`, both ends raw at a nominal 921600 baud) with
pymavlink's serial URL ``/dev/pts/N,921600``: pyserial on the companion's side, termios on the
simulator's, the stream framer on both. Lockstep and ``--time-source telemetry`` as over UDP.
Checked: the exit status, the touchdown in the simulator's record (touched down, no deck strike,
the impulse under the gain file's bound, the procedure DONE), and that the bytes went over the
cable (none dropped).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from procs import short_profile  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_seeded_landing_over_a_pty_at_921600_baud(tmp_path, persona):
    pytest.importorskip("serial")  # pymavlink's serial connection needs pyserial
    out = tmp_path / persona
    r = subprocess.run([sys.executable, "-m", "tools.ship_landing", "--link", "pty", "--autopilot-type", persona,
                        "--seed", "3", "--out", str(out), "--no-plots", "--json", "--timeout", "300",
                        "--profile", str(short_profile(tmp_path))],
                       cwd=ROOT, capture_output=True, text=True, timeout=360)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    doc = json.loads((out / "metrics.json").read_text())
    m = doc["metrics"]
    assert m["touched_down"] and not m["deck_strike"] and not m["in_sea"] and m["final_phase"] == "DONE"
    assert 0.0 < m["touchdown_impulse_n_s"] < m["impulse_bound_n_s"]
    assert doc["exit_codes"] == {"sitl-bridge": 0, "companion": 0}
    # the link really was the serial one
    assert doc["scenario"]["link"] == "pty"
    comp_url = doc["scenario"]["companion_argv"][doc["scenario"]["companion_argv"].index("--autopilot") + 1]
    assert comp_url.startswith("/dev/") and comp_url.endswith(",921600")
    pty = doc["pty"]
    assert pty["baud"] == 921600 and pty["dropped"] == 0
    assert pty["bytes_sim_to_companion"] > 100_000 and pty["bytes_companion_to_sim"] > 10_000
    # per simulated second, the landing's traffic fits a real 921600-baud line (8N1: 92160 bytes/s)
    assert 0.0 < max(pty["line_load"]) < 1.0
    assert (out / "record" / "record.npz").exists()


def test_seeded_landing_over_tcp(tmp_path):
    """``--link tcp``: the companion listens (pymavlink's ``tcpin:``), sitl-bridge connects."""
    out = tmp_path / "tcp"
    r = subprocess.run([sys.executable, "-m", "tools.ship_landing", "--link", "tcp", "--seed", "3", "--out",
                        str(out), "--no-plots", "--json", "--timeout", "300", "--profile", str(short_profile(tmp_path))],
                       cwd=ROOT, capture_output=True, text=True, timeout=360)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    doc = json.loads((out / "metrics.json").read_text())
    m = doc["metrics"]
    assert m["touched_down"] and m["final_phase"] == "DONE" and doc["scenario"]["link"] == "tcp"
    assert 0.0 < m["touchdown_impulse_n_s"] < m["impulse_bound_n_s"]
    argv = doc["scenario"]["companion_argv"]
    assert argv[argv.index("--autopilot") + 1].startswith("tcpin:127.0.0.1:")
