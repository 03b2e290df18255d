"""``ship-landing`` end to end: sitl-bridge and companion as real processes over UDP loopback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tools import landing_metrics as lm

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]


def _run(args: list[str], timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tools.ship_landing", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def _table(stdout: str) -> dict[str, str]:
    labels = {v: k for k, v in lm.METRIC_LABELS.items()}
    out = {}
    for line in stdout.splitlines():
        for lab, key in labels.items():
            if line.startswith(lab + "  "):
                out[key] = line[len(lab):].strip()
    return out


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_seeded_landing_completes_within_the_bound(tmp_path, persona):
    out = tmp_path / persona
    r = _run(["--autopilot-type", persona, "--seed", "7", "--out", str(out), "--no-plots", "--timeout", "200"])
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads((out / "metrics.json").read_text())
    m = doc["metrics"]
    assert m["touched_down"] and m["final_phase"] == "DONE" and not m["deck_strike"]
    assert 0.0 < m["touchdown_impulse_n_s"] < m["impulse_bound_n_s"]
    assert m["share_inside_p_noise"] == 1.0
    assert m["lateral_error_at_touchdown_m"] < 0.2
    assert doc["scenario"]["autopilot"] == persona and doc["exit_codes"]["sitl-bridge"] == 0
    # the printed table is the JSON
    table = _table(r.stdout)
    assert set(table) == set(lm.TABLE_KEYS)
    for k in lm.TABLE_KEYS:
        assert table[k] == lm.format_value(k, m[k]), k
    # both logs are there for the figure tools
    assert (out / "record" / "record.npz").exists() and (out / "companion" / "ticks.csv").exists()


def test_bad_input_is_one_line_and_status_2(tmp_path):
    r = _run(["--seed", "-1", "--out", str(tmp_path)], timeout=30)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "--seed" in r.stderr
    r = _run(["--gains", str(tmp_path / "missing.yaml"), "--out", str(tmp_path)], timeout=30)
    assert r.returncode == 2 and "missing.yaml" in r.stderr


def _children_of(out: Path) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if str(out) in cmd and "tools.ship_landing" not in cmd:
                pids.append(int(d.name))
    return pids


def test_ctrl_c_stops_both_processes(tmp_path):
    out = tmp_path / "int"
    p = subprocess.Popen([sys.executable, "-m", "tools.ship_landing", "--out", str(out), "--no-plots", "--realtime"],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and len(_children_of(out)) < 2:
            time.sleep(0.2)
        assert len(_children_of(out)) == 2
        time.sleep(1.0)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1
    assert "interrupted" in err
    assert _children_of(out) == []
    assert not any(os.path.exists(f"/proc/{pid}") for pid in _children_of(out))
