"""SIGTERM / SIGINT mid-flight: the companion (a real process) sends its safe setpoint, asks for the
autopilot's hold mode, stops cleanly and flushes every log; and SIGKILL leaves readable logs.

The peer is the scripted autopilot of ``udp_peer.py`` on UDP loopback: it records what reaches
the wire. Checked (issue 8, item 5):

* after the signal, SET_ATTITUDE_TARGET with the safe setpoint (level at the held heading, the
  hover thrust read from MPC_THR_HOVER), STATUSTEXT ``companion stopping: signal ...``, then
  DO_SET_MODE to PX4's AUTO.LOITER (p2 = 4, p3 = 3);
* the safe setpoint echoes the last telemetry frame, which is the last tick the companion computed:
  the last row of ``ticks.csv`` (and ``run.json``'s tick count is its number of rows);
* exit status 4 (landing not completed), ``run.json`` names the signal;
* after SIGKILL, ``ticks.csv`` has no partial row, ``run.json`` is whole JSON with the health
  counters, and ``companion.tlog`` parses to its end.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the helpers beside us
from udp_peer import ScriptedAutopilot, free_udp_port  # noqa: E402

from companion import frames  # noqa: E402
from companion.logs import read_ticks  # noqa: E402
from companion.profile import PAPER_PROFILE_PATH  # noqa: E402

pytestmark = [pytest.mark.integration]

QUICK = dict(health_period_s=0.5, stream_before_engage_s=0.5, climb_min_duration_s=0.5)
"""Profile keys that shorten the way to TRACK against the still scripted vehicle."""


def short_profile(tmp: Path, **over: object) -> Path:
    """The paper's profile with some keys replaced (a YAML file in ``tmp``)."""
    lines = []
    for line in PAPER_PROFILE_PATH.read_text().splitlines():
        key = line.split(":", 1)[0].strip()
        if key in over and not line.lstrip().startswith("#"):
            v = over.pop(key)
            line = f"{key}: {v}"
        lines.append(line)
    lines += [f"{k}: {v}" for k, v in over.items()]
    path = tmp / "profile.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def start_companion(port: int, tmp: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "companion", "--autopilot", f"udpin:127.0.0.1:{port}",
                             "--log", str(tmp / "logs"), "--link-timeout", "20", "--max-time", "60", *extra],
                            stdout=subprocess.DEVNULL, stderr=open(tmp / "companion.err", "w"))


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait(timeout=10)


def last_phase(tmp: Path) -> str:
    try:
        lines = (tmp / "logs" / "ticks.csv").read_text().splitlines()
    except FileNotFoundError:
        return ""
    if len(lines) < 2:
        return ""
    head = lines[0].split(",")
    row = lines[-1].split(",")
    return row[head.index("phase")] if len(row) == len(head) else ""


def fly_until_tracking(tmp: Path, peer: ScriptedAutopilot, proc: subprocess.Popen) -> None:
    ok = peer.wait_for(lambda p: last_phase(tmp) == "TRACK" or proc.poll() is not None, 120.0)  # generous: start-up on a loaded machine
    assert ok and proc.poll() is None, (tmp / "companion.err").read_text()[-2000:]
    time.sleep(0.3)  # a few ticks of tracking


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_mid_flight_sends_the_safe_setpoint_and_flushes_the_logs(sig, tmp_path):
    port = free_udp_port()
    prof = short_profile(tmp_path, **QUICK)
    with ScriptedAutopilot(port) as peer:
        proc = start_companion(port, tmp_path, "--profile", str(prof))
        try:
            fly_until_tracking(tmp_path, peer, proc)
            n_before = len(peer.received)
            t_sig = time.monotonic()
            proc.send_signal(sig)
            code = proc.wait(timeout=60)  # generous: a guard against a hang
        finally:
            stop(proc)
        time.sleep(0.2)  # the last datagrams
        after = [r for r in peer.received[n_before:] if r.wall_s >= t_sig]
    assert code == 4
    flying = [r.msg for r in peer.received[:n_before] if r.type == "SET_ATTITUDE_TARGET"][-20:]
    assert flying and all(abs(m.q[0] - 1.0) > 1e-6 for m in flying)  # the law leans towards the pad
    # on the wire: the safe setpoints, the announcement, the hold mode
    sps = [r.msg for r in after if r.type == "SET_ATTITUDE_TARGET"]
    safe = [m for m in sps if m.thrust == pytest.approx(0.5) and abs(m.q[0] - 1.0) < 1e-9]
    assert len(safe) >= 3, [(m.time_boot_ms, m.q, m.thrust) for m in sps]
    roll, pitch, yaw = frames.euler_from_quat(np.array(safe[-1].q))
    assert roll == 0.0 and pitch == 0.0 and yaw == pytest.approx(0.0)  # level at the held heading
    texts = [r.msg.text for r in after if r.type == "STATUSTEXT"]
    assert any(t.startswith(f"companion stopping: signal {sig.name}") for t in texts), texts
    cmds = [(r.wall_s, r.msg) for r in after if r.type == "COMMAND_LONG" and r.msg.command == 176]
    assert cmds and (cmds[-1][1].param2, cmds[-1][1].param3) == (4.0, 3.0)  # PX4 AUTO.LOITER
    i_safe = max(i for i, r in enumerate(after) if r.type == "SET_ATTITUDE_TARGET")
    assert all(r.wall_s >= after[i_safe].wall_s for r in after if r.type == "COMMAND_LONG")
    # the logs: the last record is the last tick computed, the one the safe setpoint echoes
    ticks = read_ticks(tmp_path / "logs" / "ticks.csv")
    run = json.loads((tmp_path / "logs" / "run.json").read_text())
    assert run["stop_reason"] == f"signal {sig.name}" and run["exit_code"] == 4
    assert run["ticks"] == len(ticks["t_s"])
    last_tb = int(ticks["time_boot_ms"][-1])
    assert safe[-1].time_boot_ms == last_tb
    answered = [m.time_boot_ms for m in sps if m not in safe]
    assert max(answered, default=last_tb) == last_tb  # no setpoint for a tick that was not logged
    assert ticks["phase"][-1] == "TRACK" and math.isfinite(ticks["thrust"][-1])
    assert run["health_reports"] >= 1 and "health" in run


def test_sigkill_leaves_readable_logs(tmp_path):
    from companion.mav import mavutil

    port = free_udp_port()
    prof = short_profile(tmp_path, **QUICK)
    with ScriptedAutopilot(port) as peer:
        proc = start_companion(port, tmp_path, "--profile", str(prof))
        try:
            fly_until_tracking(tmp_path, peer, proc)
            time.sleep(0.7)  # a health report
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
        finally:
            stop(proc)
    logs = tmp_path / "logs"
    text = (logs / "ticks.csv").read_text()
    assert text.endswith("\n")
    head, *rows = text.splitlines()
    assert len(rows) > 50 and all(len(r.split(",")) == len(head.split(",")) for r in rows)
    run = json.loads((logs / "run.json").read_text())  # whole JSON: replaced atomically
    assert "files" in run and run["health"]["ticks"] > 0 and "exit_code" not in run
    assert all(len(sha) == 64 for _, sha in run["files"].values())
    tlog = mavutil.mavlink_connection(str(logs / "companion.tlog"))
    n = 0
    types = set()
    while True:
        m = tlog.recv_match()
        if m is None:
            break
        n += 1
        types.add(m.get_type())
    assert n > 100 and {"SET_ATTITUDE_TARGET", "LOCAL_POSITION_NED", "HEARTBEAT"} <= types
    assert "BAD_DATA" not in types  # whole frames only, to the end of the file
