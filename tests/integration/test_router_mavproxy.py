"""A seeded landing through MAVProxy as the router, with a ground station on a second output.

The wiring of a companion computer that runs MAVProxy (docs/mavlink.md, "Links"): the
autopilot's two links (its onboard link, and its ground-station link, as PX4's 14540 and 14550
or two TELEM ports) are MAVProxy's two masters; its outputs are the companion and a ground
station (``gcs_station.py``, a pymavlink process). MAVProxy forwards what the masters send to
every output, and what an output sends to the master only (``mavproxy.py``,
``process_mavlink``): the ground station sees the companion's STATUSTEXT because the autopilot
forwards it on its ground-station link, as PX4 and ArduPilot do. ``set mavfwd_link 1`` sends
everything the companion writes to link 1 (the onboard link) whatever its target.

Checked: the companion exits 0, the simulator's record has the touchdown within the gain file's
bound, nothing was counted as bad input, and the ground station on MAVProxy's second output saw
the autopilot and the companion's STATUSTEXT lines up to ``DONE``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.gainfile import default_gain_file_path, load_gain_file

pytestmark = [pytest.mark.integration, pytest.mark.slow]

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # --import-mode=importlib: helpers beside us
from procs import exe as _exe  # noqa: E402
from procs import free_udp_port as _free_udp_port  # noqa: E402
from procs import kill as _kill  # noqa: E402

STATION = HERE / "gcs_station.py"
LANDING_TIMEOUT_S = 400.0


def _ports(n):
    out: list[int] = []
    while len(out) < n:
        p = _free_udp_port()
        if p not in out:
            out.append(p)
    return out


def test_landing_through_mavproxy_feeds_a_ground_station(tmp_path):
    mavproxy = _exe("mavproxy.py")
    p_ap, p_gcs_link, p_comp, p_station = _ports(4)
    rec, logs, gcs_out = tmp_path / "record", tmp_path / "companion", tmp_path / "gcs.json"
    station = router = comp = sim = None
    files = []

    def log(name):
        f = open(tmp_path / name, "w")  # noqa: SIM115 - closed below
        files.append(f)
        return f

    try:
        station = subprocess.Popen([sys.executable, str(STATION), str(p_station), str(gcs_out), "600"],
                                   stdout=subprocess.DEVNULL, stderr=log("station.err"))
        router = subprocess.Popen(
            mavproxy + [f"--master=udpin:127.0.0.1:{p_ap}", f"--master=udpin:127.0.0.1:{p_gcs_link}",
                        f"--out=udpout:127.0.0.1:{p_comp}", f"--out=udpout:127.0.0.1:{p_station}",
                        "--daemon", "--non-interactive", "--nowait", "--streamrate=-1",
                        "--default-modules=output", f"--state-basedir={tmp_path}",
                        "--cmd=set mavfwd_link 1"],
            cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=log("mavproxy.out"), stderr=subprocess.STDOUT)
        comp = subprocess.Popen(
            _exe("companion") + ["--autopilot", f"udpin:127.0.0.1:{p_comp}", "--log", str(logs),
                                 "--link-timeout", "60", "--max-time", str(LANDING_TIMEOUT_S - 30),
                                 "--time-source", "telemetry", "-v"],
            stdout=log("companion.out"), stderr=subprocess.STDOUT)
        time.sleep(0.5)
        sim = subprocess.Popen(
            _exe("sitl-bridge") + ["--url", f"udpout:127.0.0.1:{p_ap}", "--gcs-url", f"udpout:127.0.0.1:{p_gcs_link}",
                                   "--clock", "lockstep", "--lockstep-timeout", "2", "--duration", "130",
                                   "--seed", "3", "--record", str(rec), "--log-level", "warning"],
            stdout=subprocess.DEVNULL, stderr=log("sim.err"))
        code = comp.wait(timeout=LANDING_TIMEOUT_S)
        time.sleep(1.0)  # the last STATUSTEXT through the router
    finally:
        for p in (comp, sim, router, station):
            _kill(p)
        for f in files:
            f.close()
    context = (tmp_path / "companion.out").read_text()[-3000:] + (tmp_path / "mavproxy.out").read_text()[-2000:]
    assert code == 0, context
    events = [json.loads(x) for x in (rec / "events.jsonl").read_text().splitlines() if x.strip()]
    touchdowns = [e for e in events if e["kind"] == "touchdown"]
    assert touchdowns and not [e for e in events if e["kind"] in ("deck_strike", "sea")], events
    assert touchdowns[0]["impulse_n_s"] < load_gain_file(default_gain_file_path()).impulse_bound_n_s
    run = json.loads((logs / "run.json").read_text())
    assert run["phase"] == "DONE" and run["rx_bad"] == 0, run.get("rx_bad_by_kind")
    gcs = json.loads(gcs_out.read_text())
    assert gcs["heartbeats"].get("1/1"), gcs["heartbeats"]  # the autopilot, through the router
    texts = gcs["texts"].get("1/191", [])
    assert any(t.startswith("TOUCHDOWN") for t in texts) and any(t.startswith("DONE") for t in texts), gcs["texts"]
