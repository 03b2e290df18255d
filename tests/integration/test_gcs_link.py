"""The ground-station link (``sitl-bridge --gcs-url``, :mod:`sitl_bridge.gcs`) end to end.

``ship-landing --gcs-url udpout:127.0.0.1:PORT`` runs a seeded lockstep landing (sitl-bridge and
companion as processes) while a separate pymavlink ground station (``gcs_station.py``) listens
on PORT and sends its own HEARTBEAT (sysid 255) once a second, as QGroundControl does. The
ground station must get the autopilot's HEARTBEAT and streams, every phase transition's
STATUSTEXT the companion sent (``run.json`` transitions: ``"<PHASE>: <reason>"``, forwarded by
the persona's firmware routing; with ArduPilot, which forwards a broadcast only to a channel with
a learned route, the first one may precede the station's route) and the companion's NAMED_VALUE_FLOAT ``ell_*`` and its
NAMED_VALUE_INT ``rx_bad``. ArduPilot's router also forwards the ground station's HEARTBEAT to
the companion, which must count it as ignored input, not bad input.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from procs import free_udp_port, kill, short_profile, wait_udp_bound  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.slow]

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
STATION = HERE / "gcs_station.py"
STATUSTEXT_LEN = 50




def _landing_with_gcs(tmp_path: Path, persona: str) -> tuple[dict, dict, subprocess.CompletedProcess[str]]:
    port = free_udp_port()
    gcs_out = tmp_path / "gcs.json"
    station = None
    try:
        station = subprocess.Popen([sys.executable, str(STATION), str(port), str(gcs_out), "500"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        # the station listening before the landing starts (under load its start outlasted the
        # companion's first STATUSTEXT, which was then lost)
        assert wait_udp_bound(port), "the ground station did not bind its port within 120 s"
        r = subprocess.run([sys.executable, "-m", "tools.ship_landing", "--autopilot-type", persona,
                            "--seed", "7", "--gcs-url", f"udpout:127.0.0.1:{port}",
                            "--out", str(tmp_path / "run"), "--no-plots", "--timeout", "300",
                            "--profile", str(short_profile(tmp_path))],
                           cwd=ROOT, capture_output=True, text=True, timeout=420)
    finally:
        kill(station)  # SIGTERM: the station writes what it received and exits
    assert gcs_out.exists(), "the ground station wrote nothing"
    gcs = json.loads(gcs_out.read_text())
    run_json = tmp_path / "run" / "companion" / "run.json"
    assert run_json.exists(), r.stdout + r.stderr
    return gcs, json.loads(run_json.read_text()), r


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_ground_station_sees_the_autopilot_and_the_companions_messages(tmp_path, persona):
    gcs, run, r = _landing_with_gcs(tmp_path, persona)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    context = f"gcs: {json.dumps(gcs)[:3000]}\nrun.json rx_bad {run.get('rx_bad')} " \
              f"rejections {run.get('rejections')} rx_ignored {run.get('rx_ignored')}"
    assert gcs["bad"] == 0, context
    # the autopilot: HEARTBEAT (quadrotor, the persona's autopilot id) and the low-rate streams
    mav_autopilot = {"px4": 12, "ardupilot": 3}[persona]
    hb = gcs["heartbeats"].get("1/1")
    assert hb is not None and hb[0] == 2 and hb[1] == mav_autopilot and hb[2] >= 10, context
    ap_types = gcs["types"]["1/1"]
    for name in ("SYS_STATUS", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"):
        assert ap_types.get(name, 0) >= 10, (name, context)
    assert ap_types["ATTITUDE"] < 20 * hb[2], context  # low rate: ~10 Hz against HEARTBEAT's 1 Hz
    # the companion's messages, forwarded with its own ids
    comp = [src for src in gcs["types"] if src.startswith("1/") and src != "1/1"]
    assert len(comp) == 1, context
    texts = gcs["texts"][comp[0]]
    transitions = run["transitions"]
    assert transitions and transitions[-1][2] == "DONE", context
    wants = [f"{new}: {reason}".encode()[:STATUSTEXT_LEN].decode("utf-8", "ignore")
             for _t, _old, new, reason in transitions]
    if persona == "ardupilot":
        # ArduPilot forwards a broadcast only to a channel with a learned route
        # (MAVLink_routing::check_and_forward, sitl_bridge/gcs.py): the companion's first STATUSTEXT
        # can precede the ground station's first HEARTBEAT at the autopilot, which the station
        # sends as soon as it hears the autopilot. At most that first one may be lost.
        first = next((i for i, w in enumerate(wants) if w in texts), len(wants))
        assert first <= 1, (wants, context)
        wants = wants[first:]
    for want in wants:
        assert want in texts, (want, context)
    named = gcs["named"][comp[0]]
    for name in ("ell_V", "ell_e1", "ell_e2"):
        assert named.get(f"NAMED_VALUE_FLOAT:{name}", 0) > 100, (name, context)
    assert named.get("NAMED_VALUE_INT:rx_bad", 0) >= 1, context
    # what the ground station sends reaches the companion only as ArduPilot routes it
    ignored = run.get("rx_ignored") or {}
    rejections = run.get("rejections") or {}
    # lockstep's hold at t = 0 re-sends the t = 0 frame: the companion ignores it as a repeat
    assert run["rx_bad"] == 0 and not rejections, context
    assert not [x for x in texts if "rx_bad" in x], context  # no bad-input warning reached the GCS
    if persona == "ardupilot":  # the ground station's HEARTBEAT, sysid 255, forwarded
        assert ignored.get("foreign", 0) >= 5, context
    else:
        assert ignored.get("foreign", 0) == 0, context
