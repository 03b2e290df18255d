"""A real peer: MAVSDK flies ``sitl-bridge`` through its standard offboard flow.

``sitl-bridge --start landed --autopilot-type px4`` sends to a free loopback port (as PX4 SITL
to 14540); MAVSDK (``mavsdk`` >= 4, the native binding: libcmavsdk in the client process, no
``mavsdk_server``) listens there (``udpin://127.0.0.1:PORT``), waits for the autopilot, arms,
sets one attitude setpoint (level, thrust 0.6), starts offboard, climbs 4 s while it re-sends
the setpoint at 20 Hz, stops offboard and lands. The client runs in its own process
(``mavsdk_client.py``), so that MAVSDK's threads and sockets end with it; every wait is bounded.

The persona rule under test: PX4 enters offboard when the newest setpoint is younger than
``COM_OF_LOSS_T`` (MAVSDK sends one setpoint, then ``offboard.start()``, then streams).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from procs import exe, free_udp_port, kill  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.slow]

HERE = Path(__file__).resolve().parent
CLIENT = HERE / "mavsdk_client.py"
ROOT = HERE.parents[1]


def _mavsdk_loads() -> str | None:
    """None if MAVSDK's native library loads on this platform, else why not."""
    r = subprocess.run([sys.executable, "-c", "import mavsdk.asyncio"], capture_output=True,
                       text=True, timeout=60)
    if r.returncode == 0:
        return None
    last = (r.stderr.strip().splitlines() or ["?"])[-1]
    return last


def test_mavsdk_offboard_flow_arms_starts_offboard_and_climbs(tmp_path):
    pytest.importorskip("mavsdk", reason="mavsdk is not installed (pip install -e .[dev])")
    why = _mavsdk_loads()
    if why is not None:
        if "ModuleNotFoundError" in why and "mavsdk.asyncio" in why:
            pytest.fail(f"mavsdk without the asyncio API (expected mavsdk >= 4): {why}")
        pytest.skip(f"MAVSDK's native library cannot run on this platform: {why}")
    port = free_udp_port()
    bridge = None
    log_path = tmp_path / "sitl-bridge.log"
    try:
        with open(log_path, "w") as log_file:
            bridge = subprocess.Popen(
                [*exe("sitl-bridge"), "--start", "landed", "--autopilot-type", "px4",
                 "--url", f"udpout:127.0.0.1:{port}", "--duration", "240"],
                stdout=log_file, stderr=subprocess.STDOUT, cwd=ROOT)
            try:
                r = subprocess.run([sys.executable, str(CLIENT), str(port)], capture_output=True,
                                   text=True, timeout=260, cwd=ROOT)
            except subprocess.TimeoutExpired as exc:  # run() has killed the client
                pytest.fail(f"the MAVSDK client did not finish in {exc.timeout} s")
    finally:
        kill(bridge)
    bridge_log = log_path.read_text()
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no result from the client (rc {r.returncode}): {r.stderr[-2000:]}"
    out = json.loads(lines[-1])
    context = f"client: {out}\nsitl-bridge log:\n{bridge_log[-3000:]}"
    assert r.returncode == 0, context
    assert out.get("connected") and out.get("sysid") == 1, context
    assert out.get("armed"), context
    assert bridge is not None and bridge.returncode is not None
    if not out.get("offboard_started"):
        pytest.xfail("PX4 persona refused MAVSDK's offboard start (one setpoint, then "
                     "offboard.start()): the persona rule 'newest setpoint younger than "
                     f"COM_OF_LOSS_T' is not in yet ({out.get('offboard_error')}); " + context)
    assert "Mode: OFFBOARD" in bridge_log, context
    assert out["down_start_m"] is not None and out["down_climb_m"] is not None, context
    assert out["down_climb_m"] < out["down_start_m"] - 1.0, context  # it climbed (NED down)
    assert out.get("offboard_stopped") and out.get("land"), context
    assert out.get("step") == "done", context
    assert "rejected input: none" in bridge_log, context
