"""The profile's ``quiet_unused_streams`` (companion.daemon_streams) end to end: ``sitl-bridge``
(PX4 persona, lockstep) and ``companion`` as processes over UDP loopback.

* On: the companion asks, once its set-up is done, for interval -1 on each stream it does not
  read; after the simulator's COMMAND_ACK for a stream, that stream never arrives again (the
  companion's ``companion.tlog`` holds every frame received), the landing still completes
  (exit 0, DONE) and LOCAL_POSITION_NED keeps driving the ticks to the end.
* Off (the paper's profile): no such request, and the same streams keep coming through the run
  (stopped after a count of ticks, not a wall time).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.daemon_streams import UNUSED_STREAM_IDS
from companion.link.protocol import MAV_CMD_SET_MESSAGE_INTERVAL
from companion.mav import mavlink2
from companion.profile import PAPER_PROFILE_PATH

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from procs import exe, free_udp_port, kill  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.slow]

TIMEOUT_S = 600.0  # wall; a lockstep landing takes ~10 s on an idle machine
LPN = 32


AP = 1 << 8 | 1  # the autopilot (system 1, component 1); the companion is (1, 191)


def _frames(tlog: Path) -> list[tuple[int, int, object]]:
    """(source system << 8 | component, message id, message) of every frame in the companion's
    telemetry log (sent and received)."""
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(tlog), dialect="common", robust_parsing=True)
    out = []
    while (m := mlog.recv_msg()) is not None:
        if m.get_type() != "BAD_DATA":
            out.append((m.get_srcSystem() << 8 | m.get_srcComponent(), m.get_msgId(), m))
    return out


def _run(tmp: Path, quiet: bool, stop_after_ticks: int | None) -> tuple[int, Path]:
    port = free_udp_port()
    logs = tmp / "companion"
    profile = tmp / "profile.yaml"
    profile.write_text(PAPER_PROFILE_PATH.read_text() + f"\nquiet_unused_streams: {'true' if quiet else 'false'}\n")
    sim = comp = None
    try:
        sim = subprocess.Popen(
            exe("sitl-bridge") + ["--url", f"udpout:127.0.0.1:{port}", "--autopilot-type", "px4", "--clock", "lockstep",
                                  "--duration", "220", "--seed", "3", "--lockstep-timeout", "10", "--log-level", "warning"],
            stdout=subprocess.DEVNULL, stderr=open(tmp / "sim.err", "w"))
        comp = subprocess.Popen(
            exe("companion") + ["--autopilot", f"udpin:127.0.0.1:{port}", "--log", str(logs), "--profile", str(profile),
                                "--link-timeout", "60", "--max-time", str(TIMEOUT_S - 30), "--time-source", "telemetry"],
            stdout=subprocess.DEVNULL, stderr=open(tmp / "companion.err", "w"))
        end = time.monotonic() + TIMEOUT_S
        ticks = logs / "ticks.csv"
        while comp.poll() is None and time.monotonic() < end:
            if stop_after_ticks is not None and ticks.exists() and ticks.read_bytes().count(b"\n") > stop_after_ticks:
                break
            time.sleep(0.2)
        if stop_after_ticks is not None:
            kill(comp)  # SIGTERM: the companion's own clean stop
        code = comp.wait(timeout=60)
    finally:
        kill(comp)
        kill(sim)
    return code, logs


def test_quiet_streams_stop_after_the_request_and_the_landing_completes(tmp_path):
    code, logs = _run(tmp_path, quiet=True, stop_after_ticks=None)
    err = (tmp_path / "companion.err").read_text()[-3000:]
    assert code == 0, err
    assert json.loads((logs / "run.json").read_text())["phase"] == "DONE"
    frames = _frames(logs / "companion.tlog")
    acks = {}  # stream id -> index of the simulator's answer to its request
    requested = [m.param1 for s, i, m in frames if i == 76 and m.command == MAV_CMD_SET_MESSAGE_INTERVAL
                 and m.param2 == -1.0]
    assert sorted(int(p) for p in requested) == sorted(UNUSED_STREAM_IDS), requested
    # every SET_MESSAGE_INTERVAL (the set-up's rates, then the -1s) and its answer: the link sends
    # them one at a time, in order
    pending = [(int(m.param1), m.param2) for s, i, m in frames if i == 76 and m.command == MAV_CMD_SET_MESSAGE_INTERVAL]
    for k, (s, i, m) in enumerate(frames):
        if s == AP and i == 77 and m.command == MAV_CMD_SET_MESSAGE_INTERVAL and pending:
            sid, interval = pending.pop(0)
            if m.result == 0 and interval == -1.0:
                acks[sid] = k
    assert not pending, "not every request was answered"
    # the streams the persona sends were accepted (and the rest refused: it has none of them)
    seen = {i for s, i, _m in frames if s == AP and i in UNUSED_STREAM_IDS}
    assert seen and seen <= set(acks), (seen, acks)
    for sid, k in acks.items():
        assert not [j for j, (s, i, _m) in enumerate(frames) if s == AP and i == sid and j > k], sid
    lpn = [j for j, (s, i, _m) in enumerate(frames) if s == AP and i == LPN]
    last_ack = max(acks.values())
    assert sum(1 for j in lpn if j > last_ack) > 3000  # the ticks go on (~50 Hz for the landing's ~75 s)


def test_without_the_option_the_streams_keep_coming(tmp_path):
    code, logs = _run(tmp_path, quiet=False, stop_after_ticks=1000)  # 20 s of flight
    frames = _frames(logs / "companion.tlog")
    assert not [m for s, i, m in frames if i == 76 and m.command == MAV_CMD_SET_MESSAGE_INTERVAL and m.param2 == -1.0]
    lpn = [j for j, (s, i, _m) in enumerate(frames) if s == AP and i == LPN]
    assert len(lpn) > 1000
    late = lpn[len(lpn) // 2]  # the second half of the run: long after the set-up
    for name in ("ATTITUDE", "GLOBAL_POSITION_INT", "ODOMETRY", "ATTITUDE_TARGET"):  # the PX4 persona's
        sid = int(getattr(mavlink2, "MAVLINK_MSG_ID_" + name))
        assert sum(1 for j, (s, i, _m) in enumerate(frames) if s == AP and i == sid and j > late) > 20, name
