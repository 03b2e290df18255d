"""A full Section IV.B landing: ``sitl-bridge`` and ``companion`` as separate processes over UDP.

Lockstep clock (the simulator advances a frame only when the companion's setpoint for it has
arrived), free loopback ports, one landing per persona. Checked against the simulator's ground
truth (its record) and the companion's own logs:

* the companion exits 0 (landed and disarmed);
* the touchdown impulse the simulator measured is below the gain file's certified bound;
* the true heave error ``e`` stays inside ``P_noise``'s ellipsoid from the attraction time of
  eq. 28 after the start of tracking until the contact (V = e^T P_noise^-1 e <= 1), and so does
  the measured one the monitor published;
* the lateral distance from the pad's centre at touchdown is under 0.2 m.

Every wait has a timeout and both processes are killed at the end whatever happens.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from companion import ellipsoid
from companion.gainfile import default_gain_file_path, load_gain_file
from companion.logs import read_ticks

pytestmark = [pytest.mark.integration, pytest.mark.slow]

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from procs import exe as _exe  # noqa: E402
from procs import free_udp_port as _free_udp_port  # noqa: E402
from procs import kill as _kill  # noqa: E402

LANDING_TIMEOUT_S = 600.0  # wall; a lockstep landing takes ~10 s on an idle machine








def _land(persona: str, tmp: Path, seed: int) -> dict:
    port = _free_udp_port()
    rec, logs = tmp / "record", tmp / "companion"
    sim = comp = None
    try:
        sim = subprocess.Popen(
            _exe("sitl-bridge") + ["--url", f"udpout:127.0.0.1:{port}", "--autopilot-type", persona,
                                   "--clock", "lockstep", "--duration", "220", "--seed", str(seed),
                                   # a generous wall-clock timeout (the default 0.2 s is met by a
                                   # loaded machine, and three in a row free-run the world): the
                                   # companion is never silent by design here
                                   "--lockstep-timeout", "10",
                                   "--record", str(rec), "--log-level", "warning"],
            stdout=subprocess.DEVNULL, stderr=open(tmp / "sim.err", "w"))
        comp = subprocess.Popen(
            # --time-source telemetry: every decision at a frame, as ship-landing runs it in lockstep,
            # so that a loaded machine cannot move the engage steps against the world's clock
            _exe("companion") + ["--autopilot", f"udpin:127.0.0.1:{port}", "--log", str(logs),
                                 "--link-timeout", "60", "--max-time", str(LANDING_TIMEOUT_S - 30),
                                 "--time-source", "telemetry"],
            stdout=subprocess.PIPE, stderr=open(tmp / "companion.err", "w"), text=True)
        out, _ = comp.communicate(timeout=LANDING_TIMEOUT_S)
        code = comp.returncode
    finally:
        _kill(comp)
        _kill(sim)
    deadline = time.monotonic() + 30.0
    while not (rec / "events.jsonl").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    return {"code": code, "stdout": out, "record": rec, "logs": logs,
            "stderr": (tmp / "companion.err").read_text()}


@pytest.mark.parametrize("persona,seed", [("px4", 0), ("ardupilot", 1)])
def test_section_ivb_landing_over_udp(persona, seed, tmp_path):
    gains = load_gain_file(default_gain_file_path())
    r = _land(persona, tmp_path, seed)
    assert r["code"] == 0, f"companion exit {r['code']}: {r['stdout']}\n{r['stderr'][-3000:]}"

    events = [json.loads(line) for line in (r["record"] / "events.jsonl").read_text().splitlines() if line.strip()]
    touchdowns = [e for e in events if e["kind"] == "touchdown"]
    assert touchdowns, events
    td = touchdowns[0]
    assert td["impulse_n_s"] < gains.impulse_bound_n_s, td
    assert not [e for e in events if e["kind"] in ("deck_strike", "sea")], events

    rec = np.load(r["record"] / "record.npz")
    t = rec["time_s"]
    n = t.size
    pos = rec["pos_ned_m"].reshape(n, -1)[:, :3]
    vel = rec["vel_ned_m_s"].reshape(n, -1)[:, :3]
    pad = rec["pad_pos_ned_m"].reshape(n, -1)[:, :3]
    heave = rec["heave_m"].reshape(n)
    heave_rate = rec["heave_rate_m_s"].reshape(n)
    i_td = int(np.searchsorted(t, td["time_s"]))
    lateral = float(np.hypot(*(pos[i_td, :2] - pad[i_td, :2])))
    assert lateral < 0.2, f"lateral error at touchdown {lateral:.3f} m"

    run = json.loads((r["logs"] / "run.json").read_text())
    assert run["phase"] == "DONE" and run["attempts"] == 1, run["transitions"]
    ticks = read_ticks(r["logs"] / "ticks.csv")
    tt = np.array(ticks["t_s"])
    phase = np.array(ticks["phase"])
    track_start = tt[np.argmax(phase == "TRACK")]
    t_from = track_start + run["attraction_time_s"]
    window = (tt >= t_from) & (tt < td["time_s"] - 0.5) & np.isin(phase, ["TRACK", "DESCEND"])
    assert window.sum() > 2000
    # the measured error the monitor published
    assert np.max(np.array(ticks["v_noise"])[window]) <= 1.0
    # the true error, from the ground truth: e1 = h - d_s - H, e2 = h_dot - d_s_dot - H_dot
    j = np.clip(np.searchsorted(t, tt[window]), 0, n - 1)
    e1 = -pos[j, 2] - heave[j] - np.array(ticks["ref_h_m"])[window]
    e2 = -vel[j, 2] - heave_rate[j] - np.array(ticks["ref_rate_m_s"])[window]
    v_true = ellipsoid.lyapunov_value(gains.p_noise, np.stack([e1, e2], axis=-1))
    assert np.max(v_true) <= 1.0, f"true V max {np.max(v_true):.3f}"
    # the wire: the setpoints answered every frame (lockstep never timed out for long)
    assert run["ticks"] > 3500 and run["tick_errors"] == 0  # ~50 Hz for ~80 s
    assert os.path.getsize(r["logs"] / "companion.tlog") > 100_000
