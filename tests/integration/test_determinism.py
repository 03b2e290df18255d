"""A seeded landing over UDP in lockstep is deterministic (issue 5, item 6).

``ship-landing --seed 3`` (PX4 persona, sitl-bridge and companion as separate processes on UDP
loopback, lockstep) is run twice, the second time with both CPUs contended by busy processes:
the touchdown time and impulse, every metric, and the companion's tick log (apart from its
wall-clock latency column) must be identical. The rules that make it so (``docs/world.md``,
"Clock"; ``docs/architecture.md``): the world is held at t = 0 until the first setpoint, then
advances one frame per answering setpoint, and every input acts at the instant of the frame it
arrives for; the companion (``--time-source telemetry``) takes every decision at a frame,
before that frame's setpoint, and waits on the telemetry clock.
"""

from __future__ import annotations

import ast
import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]

WALL_COLUMNS = {"latency_us"}
"""Columns of ticks.csv that measure the wall clock (they may differ between runs)."""


WALL_EVENTS = ("lockstep_timeouts", "lockstep_freerun_entries")
"""The simulator's counters of what the wall clock decided (a frame's setpoint later than
``--lockstep-timeout``): a run with one of them is not covered by the determinism promise."""


def _landing(out: Path) -> tuple[dict, list[dict[str, str]]]:
    # --timeout: the wall-clock limit of the run (and the companion's --max-time) is generous, so
    # that a slow or loaded machine never stops a landing; -vv: the simulator logs its counters
    proc = subprocess.run([sys.executable, "-m", "tools.ship_landing", "--seed", "3", "--autopilot-type", "px4",
                           "--no-plots", "--json", "--timeout", "900", "-vv", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads((out / "metrics.json").read_text())
    metrics["sim_stats"] = _sim_stats(out / "sitl-bridge.log")
    with open(out / "companion" / "ticks.csv", newline="") as f:
        ticks = [{k: v for k, v in row.items() if k not in WALL_COLUMNS} for row in csv.DictReader(f)]
    return metrics, ticks


def _sim_stats(log: Path) -> dict[str, int]:
    """The counters sitl-bridge logs when it stops (``sitl-bridge stopped at t=... s: {...}``)."""
    for line in reversed(log.read_text().splitlines()):
        if "sitl-bridge stopped at" in line and ": {" in line:
            return ast.literal_eval(line[line.index(": {") + 2:])
    raise AssertionError(f"no counters in {log}")


def _busy(n: int) -> list[subprocess.Popen]:
    """``n`` processes that spin on the CPUs (the second run is made under load)."""
    return [subprocess.Popen([sys.executable, "-c", "import time\nend = time.monotonic() + 900\n"
                              "while time.monotonic() < end: pass"]) for _ in range(n)]


def test_a_seeded_lockstep_landing_over_udp_is_deterministic(tmp_path):
    a, ticks_a = _landing(tmp_path / "a")
    hogs = _busy(2)
    try:
        b, ticks_b = _landing(tmp_path / "b")  # the same seed with both cores contended
    finally:
        for h in hogs:
            h.kill()
            h.wait(timeout=10)
    sa, sb = a.pop("sim_stats"), b.pop("sim_stats")
    walled = {k: (sa.get(k, 0), sb.get(k, 0)) for k in WALL_EVENTS if sa.get(k, 0) or sb.get(k, 0)}
    if walled:
        # docs/world.md, "Clock": a lockstep timeout (the companion silent for 2 s of wall time,
        # a stalled machine) is decided by the wall clock and breaks determinism by design
        pytest.skip(f"a run was not in lockstep throughout (wall-clock events {walled}): not a determinism test")
    # the same requests, the same number of times: no request was retried on a wall-clock timeout
    requests = {k: (sa.get(k, 0), sb.get(k, 0)) for k in set(sa) | set(sb)
                if k.startswith(("cmd_", "param_", "ack_result_")) and sa.get(k, 0) != sb.get(k, 0)}
    assert not requests, f"requests differ between the runs (a retry?): {requests}"
    ma, mb = a["metrics"], b["metrics"]
    assert ma["touched_down"] and mb["touched_down"]
    # the simulator's side: held at t = 0 until the first setpoint, then one frame per setpoint,
    # inputs acting at their frame's instant; the companion's (--time-source telemetry): every
    # decision at a frame, before its setpoint
    assert ma["touchdown_time_s"] == mb["touchdown_time_s"]
    assert ma["touchdown_time_from_track_s"] == mb["touchdown_time_from_track_s"]
    assert ma["touchdown_impulse_n_s"] == mb["touchdown_impulse_n_s"]
    assert a["exit_codes"] == b["exit_codes"] and a["exit"] == b["exit"]
    assert len(ticks_a) == len(ticks_b) > 1000
    first = next((i for i, (x, y) in enumerate(zip(ticks_a, ticks_b, strict=True)) if x != y), None)
    assert first is None, (f"tick {first} differs: "
                           f"{ {k: (v, ticks_b[first][k]) for k, v in ticks_a[first].items() if v != ticks_b[first][k]} } "
                           f"(t_s {ticks_a[first]['t_s']}, phase {ticks_a[first]['phase']})")
    assert ma == mb
