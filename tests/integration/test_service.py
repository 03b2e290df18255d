"""The landing service (``companion --service``, :mod:`companion.service`) end to end over UDP in
lockstep, with a ground station (:class:`tools.gcs_request.GroundStation`) on the simulated
autopilot's ground-station link (``sitl-bridge --gcs-url``).

* Sorties: ``tools/soak_service.py --sorties 3 --cancel 2`` (the 50-sortie soak's short form):
  the vehicle lands, takes off again under the autopilot (MAV_CMD_NAV_TAKEOFF), the second
  landing is cancelled mid-descent (a wave-off to the safe height, then the autopilot's hold),
  the third lands; logs bounded as configured, RSS flat, every sortie in ``service.json``.
* A restart during a landing's track: the companion is killed (SIGKILL) while it tracks the
  deck, a second one is started in service mode; the autopilot's offboard-loss failsafe has the
  vehicle, and the new companion sends nothing that flies it (the autopilot never shows the
  companion's mode again) until a new request, which it then accepts and engages.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from procs import free_udp_port, kill  # noqa: E402

from tools.gcs_request import GroundStation  # noqa: E402
from tools.soak_service import soak_profile  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]


def test_three_sorties_one_cancelled_logs_bounded(tmp_path):
    out = tmp_path / "soak"
    r = subprocess.run([sys.executable, "-m", "tools.soak_service", "--sorties", "3", "--cancel", "2",
                        "--log-keep-sorties", "2", "--log-max-total-mb", "15", "--track-s", "8", "--descent-s", "12",
                        "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    res = json.loads((out / "soak.json").read_text())
    context = r.stdout[-3000:] + r.stderr[-3000:]
    per = res["per_sortie"]
    assert [s.get("end", "")[:4] for s in per] == ["DONE", "FAIL", "DONE"], context
    assert per[1]["cancel_ack"] == 0 and per[1]["cancelled_in"] == "DESCEND", context
    assert per[1]["in_autopilot_hold"], context  # the autopilot's hold after the wave-off
    # cancelled well into the sigmoid (its reference below 8 m), then the wave-off climbed back to
    # the safe height (10 m above the deck's heave surface, within the 0.5 m climb tolerance)
    assert per[1]["descent_ref_at_cancel_m"] < 8.0, context
    assert abs(per[1]["above_deck_at_end_m"] - 10.0) <= 0.6, context
    assert res["recorded_outcomes"] == ["DONE", "FAILED", "DONE"] and res["cancelled"] == [2], context
    assert res["sortie_dirs_on_disk"] <= 2 and res["logs_deleted"] >= 1, context  # kept 2 of 3
    assert res["log_bytes_max"] <= 15e6, context
    assert res["rss_growth"] < 0.05, context
    assert res["pass"] and r.returncode == 0, context


def _companion(port: int, log_dir: Path, profile: Path, out: Path) -> subprocess.Popen[bytes]:
    with open(out, "ab") as f:
        return subprocess.Popen([sys.executable, "-m", "companion", "--service", "--autopilot", f"udpin:127.0.0.1:{port}",
                                 "--autopilot-type", "px4", "--profile", str(profile), "--time-source", "telemetry",
                                 "--log", str(log_dir), "--link-timeout", "30", "-v"],
                                cwd=ROOT, stdout=f, stderr=subprocess.STDOUT)


def _wait_text(gs: GroundStation, prefix: str, since: int, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        gs.spin(0.05)
        if any(src == (1, 191) and t.startswith(prefix) for _w, src, t in gs.seen.texts[since:]):
            return True
    return False


def test_restart_during_track_leaves_the_vehicle_to_the_autopilot(tmp_path):
    gport, port = free_udp_port(), free_udp_port()
    profile = soak_profile(tmp_path / "profile.yaml", 30.0, 15.0)
    gs = GroundStation(gport).open()
    first = second = sim = None
    try:
        first = _companion(port, tmp_path / "logs1", profile, tmp_path / "companion1.out")
        time.sleep(0.5)
        sim = subprocess.Popen([sys.executable, "-m", "sitl_bridge.cli", "--clock", "lockstep",
                                "--url", f"udpout:127.0.0.1:{port}", "--gcs-url", f"udpout:127.0.0.1:{gport}",
                                "--autopilot-type", "px4", "--seed", "4", "--speedup", "10",
                                "--lockstep-timeout", "0.5", "--log-level", "warning"],
                               cwd=ROOT, stdout=subprocess.DEVNULL, stderr=open(tmp_path / "sim.log", "wb"))
        assert gs.wait_peer(30.0)
        assert _wait_text(gs, "companion: ready", 0, 60.0), gs.seen.texts
        ack = gs.request("land", 10.0)
        assert ack is not None and int(ack.result) == 0
        assert _wait_text(gs, "TRACK", 0, 120.0), gs.seen.texts
        gs.spin(0.5)  # well into the track
        assert gs.autopilot_mode_is_companions(gs.seen.modes[-1][1]), gs.seen.modes
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=10)
        n_modes = len(gs.seen.modes)
        since = len(gs.seen.texts)
        second = _companion(port, tmp_path / "logs2", profile, tmp_path / "companion2.out")
        assert _wait_text(gs, "companion: ready", since, 60.0), gs.seen.texts[since:]
        gs.spin(8.0)  # the vehicle under the autopilot's failsafe, the new companion waiting
        after = gs.seen.modes[n_modes:]
        assert after, "no HEARTBEAT after the kill"
        # the offboard-loss failsafe took the vehicle (PX4 AUTO.RTL as the companion set it up,
        # climbing clear, never landing), and nothing put it back into OFFBOARD
        assert not any(gs.autopilot_mode_is_companions(m) for _t, m, _a in after), after
        assert after[-1][2], after  # still armed: in the air under the autopilot
        svc = json.loads((tmp_path / "logs2" / "service.json").read_text())
        assert svc["state"] == "waiting" and svc["sorties"] == [], svc
        assert not list((tmp_path / "logs2").glob("sortie-*"))
        # a new request, and only then, re-engages
        since = len(gs.seen.texts)
        ack = gs.request("land", 10.0)
        assert ack is not None and int(ack.result) == 0, ack
        assert _wait_text(gs, "CLIMB", since, 60.0), gs.seen.texts[since:]
    finally:
        gs.close()
        for p in (second, first, sim):
            kill(p)
