"""Faults end to end (issue 8, item 2): ``sitl-bridge`` with its link fault injection and
``companion`` as separate processes over UDP loopback, lockstep clock, PX4 persona.

Each test names the fault and the outcome the companion's rules promise (``docs/safety.md``):

* 10 % loss and 20 ms jitter, both directions: the landing completes, touchdown impulse below
  the gain file's bound;
* the deck data (ship, system 2) lost for 2 s during the descent: wave-off on the vehicle's own
  state (a climb to the safe height over the mean deck), retry when the deck data return, landing;
  with MAVLink 2 signing on both sides (signing end to end: every frame signed and checked);
* the autopilot link lost for 3 s (every frame, both directions) during the descent: the companion
  stops commanding (no setpoint reaches the simulator), PX4's offboard-loss failsafe takes the
  vehicle (AUTO.RTL, as the companion set it up); with ``on_link_loss: resume`` the companion re-engages from a climb and
  lands, with ``hold`` it leaves the vehicle to the autopilot's Return (set up by the companion),
  climbing clear, airborne;
* the companion killed (SIGKILL) mid-descent: the simulated autopilot's failsafe, set up by the
  companion as a Return that never lands by itself, climbs the vehicle clear of the deck; no
  contact at all, no fall into the sea; the companion's logs are readable.

A shortened profile (20 s of tracking, 10 s on a retry) keeps each run to some 60-110 s of
simulated time. Times of the fault windows are simulation time; the companion is started first
so that the simulator's clock starts with its stream. Every process is killed at the end.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from companion.gainfile import default_gain_file_path, load_gain_file
from companion.logs import read_ticks
from companion.params import load_vehicle
from companion.profile import PAPER_PROFILE_PATH

pytestmark = [pytest.mark.integration, pytest.mark.slow]

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from procs import exe as _exe  # noqa: E402
from procs import free_udp_port as _free_udp_port  # noqa: E402
from procs import kill as _kill  # noqa: E402

RUN_TIMEOUT_S = 240.0
KEY = bytes(range(7, 39))
TRACK_S = 20.0
"""t0 of eq. 33 in the test profile: the descent starts about TRACK_S + 4 s into the run."""
DESCENT_START_S = TRACK_S + 4.0
STRIKE_SPEED_M_S = 2.0
"""The deck-operations limit of the simulator's contact model (``deck_strike`` at or above)."""




def _need_fault_options() -> None:
    out = subprocess.run(_exe("sitl-bridge") + ["--help"], capture_output=True, text=True, timeout=60).stdout
    for opt in ("--loss", "--jitter-ms", "--outage", "--fault-systems", "--signing-key"):
        if opt not in out:
            pytest.skip(f"sitl-bridge has no {opt} yet")






def _profile(tmp: Path, **over: object) -> Path:
    # heartbeat_timeout_s: the companion's wall-clock rule (no autopilot message at all for that
    # long): 10 s instead of 3 s here, generous, so that a simulator process starved of the CPU on
    # a loaded machine is not an outage; the outages of these tests are on the telemetry clock
    # (link_gap_s), the same whatever the load (a 3 s stall once read as a link loss before the fault)
    over = {"track_duration_s": TRACK_S, "retry_track_duration_s": 10.0, "health_period_s": 2.0,
            "heartbeat_timeout_s": 10.0, **over}
    lines = []
    for line in PAPER_PROFILE_PATH.read_text().splitlines():
        key = line.split(":", 1)[0].strip()
        if key in over and not line.lstrip().startswith("#"):
            line = f"{key}: {over.pop(key)}"
        lines.append(line)
    lines += [f"{k}: {v}" for k, v in over.items()]
    path = tmp / "profile.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _key(tmp: Path) -> Path:
    p = tmp / "mavlink.key"
    p.write_text(KEY.hex())
    os.chmod(p, 0o600)
    return p


def _last_row(path: Path) -> dict[str, str] | None:
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        return None
    if len(lines) < 2:
        return None
    head, row = lines[0].split(","), lines[-1].split(",")
    return dict(zip(head, row, strict=True)) if len(row) == len(head) else None


def _fly(tmp: Path, sim_args: list[str], comp_args: list[str], duration_s: float,
         kill_when=None, autopilot: str = "px4") -> dict:  # noqa: ANN001
    """Run the companion, then the simulator; wait for the companion (or SIGKILL it when
    ``kill_when(last ticks.csv row)`` says so, then let the simulator run to its end)."""
    _need_fault_options()
    port = _free_udp_port()
    rec, logs = tmp / "record", tmp / "companion"
    sim = comp = None
    killed_at = None
    try:
        comp = subprocess.Popen(
            _exe("companion") + ["--autopilot", f"udpin:127.0.0.1:{port}", "--log", str(logs), "--link-timeout", "60",
                                 "--max-time", str(RUN_TIMEOUT_S - 30), *comp_args],
            stdout=subprocess.PIPE, stderr=open(tmp / "companion.err", "w"), text=True)
        sim = subprocess.Popen(
            _exe("sitl-bridge") + ["--url", f"udpout:127.0.0.1:{port}", "--autopilot-type", autopilot, "--clock", "lockstep",
                                   "--speedup", "10", "--duration", str(duration_s), "--record", str(rec),
                                   "--log-level", "info", *sim_args],
            stdout=subprocess.DEVNULL, stderr=open(tmp / "sim.err", "w"))
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while comp.poll() is None and time.monotonic() < deadline:
            if kill_when is not None:
                row = _last_row(logs / "ticks.csv")
                if row is not None and kill_when(row):
                    comp.send_signal(signal.SIGKILL)
                    killed_at = float(row["t_s"])
                    break
            time.sleep(0.01)
        comp.wait(timeout=30)
        out = comp.stdout.read() if comp.stdout else ""
        code = comp.returncode
        if kill_when is not None or code != 0:
            sim.wait(timeout=RUN_TIMEOUT_S)  # the simulator flies on to its --duration
    finally:
        _kill(comp)
        _kill(sim)
    deadline = time.monotonic() + 30.0
    while not (rec / "record.npz").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    events = [json.loads(line) for line in (rec / "events.jsonl").read_text().splitlines() if line.strip()]
    run = json.loads((logs / "run.json").read_text())
    return {"code": code, "stdout": out, "run": run, "events": events, "record": np.load(rec / "record.npz"),
            "ticks": read_ticks(logs / "ticks.csv"), "killed_at": killed_at,
            "sim_err": (tmp / "sim.err").read_text(), "comp_err": (tmp / "companion.err").read_text()}


def _transitions(run: dict) -> list[str]:
    return [t[2] for t in run["transitions"]]


def _why(r: dict) -> str:
    return (f"exit {r['code']} {r['stdout']}\n{r['run'].get('transitions')}\n{r['events']}\n"
            f"{r['comp_err'][-1500:]}\n{r['sim_err'][-1500:]}")


def _touchdown_ok(r: dict, bound: float) -> dict:
    td = [e for e in r["events"] if e["kind"] == "touchdown"]
    assert td, _why(r)
    assert td[0]["impulse_n_s"] < bound, td
    assert not [e for e in r["events"] if e["kind"] in ("deck_strike", "sea")], r["events"]
    return td[0]


def _series(r: dict, name: str) -> np.ndarray:
    a = r["record"][name]
    return a.reshape(a.shape[0], -1)


def test_ten_percent_loss_and_20ms_jitter_landing_within_the_bound(tmp_path):
    gains = load_gain_file(default_gain_file_path())
    r = _fly(tmp_path, ["--loss", "0.1", "--jitter-ms", "20", "--fault-seed", "11", "--seed", "2"],
             ["--profile", str(_profile(tmp_path))], 200)
    assert r["code"] == 0, _why(r)
    td = _touchdown_ok(r, gains.impulse_bound_n_s)
    run = r["run"]
    assert _transitions(run)[-3:] == ["DESCEND", "TOUCHDOWN", "DONE"] and run["attempts"] == 1
    # the faults were there: a tenth of the frames lost, the ticks answered what arrived
    t_end = run["transitions"][-1][0]
    assert 0.75 * 50 * t_end < run["ticks"] < 0.95 * 50 * t_end and run["tick_errors"] == 0
    assert run["link_losses"] == 0  # 10 % loss never makes a gap of link_gap_s
    print(f"loss+jitter: impulse {td['impulse_n_s']:.3f} N s (bound {gains.impulse_bound_n_s:.3f}), "
          f"{run['ticks']} ticks in {t_end:.1f} s, rx_bad {run['rx_bad']} {run['rejections']}")


def test_deck_outage_in_the_descent_waves_off_on_own_state_then_lands_signed(tmp_path):
    """Also MAVLink 2 signing end to end: both processes sign, both check (no jitter here: a
    reordered signed frame is a replay to MAVLink's signing, docs/safety.md)."""
    gains = load_gain_file(default_gain_file_path())
    key = _key(tmp_path)
    t_out = DESCENT_START_S + 8.0
    r = _fly(tmp_path, ["--outage", f"{t_out},2", "--fault-systems", "2", "--fault-direction", "to-companion",
                        "--seed", "4", "--signing-key", str(key)],
             ["--profile", str(_profile(tmp_path)), "--signing-key", str(key)], 200)
    assert r["code"] == 0, _why(r)
    _touchdown_ok(r, gains.impulse_bound_n_s)
    tr = r["run"]["transitions"]
    names = [t[2] for t in tr]
    i = names.index("WAVE_OFF")
    assert names[i - 1] == "DESCEND" and "deck data stale" in tr[i][3] and t_out < tr[i][0] < t_out + 1.0
    assert names[i:] == ["WAVE_OFF", "CLIMB", "TRACK", "DESCEND", "TOUCHDOWN", "DONE"]
    assert r["run"]["attempts"] == 2
    # the wave-off flew on the vehicle's own state: it climbed while the deck data were missing
    ticks = r["ticks"]
    t = np.array(ticks["t_s"])
    phase = np.array(ticks["phase"])
    h = np.array(ticks["h_m"])
    during = (phase == "WAVE_OFF") & (t < t_out + 2.0)
    assert during.sum() > 50 and h[during][-1] > h[during][0] + 0.5
    assert np.all(np.isfinite(np.array(ticks["thrust"])[during]))
    # signing end to end: the companion took only well-signed frames, the simulator rejected none
    run = r["run"]
    link = run["link"]
    assert run["signing"] and link["autopilot.signing.signed_ok"] > 10000
    assert link["autopilot.signing.rejected"] == 0 and run["rx_bad"] == 0
    assert "rx_bad_signature" not in r["sim_err"] and "rx_unsigned" not in r["sim_err"]


def _outage_run(tmp_path, on_link_loss: str, duration_s: float, autopilot: str = "px4") -> tuple[dict, float]:
    t_out = DESCENT_START_S + 8.0
    r = _fly(tmp_path, ["--outage", f"{t_out},3", "--seed", "5"],
             ["--profile", str(_profile(tmp_path, on_link_loss=on_link_loss))], duration_s, autopilot=autopilot)
    return r, t_out


def _setpoint_times(r: dict) -> tuple[np.ndarray, np.ndarray]:
    t = r["record"]["time_s"].reshape(-1)
    sp = _series(r, "extra_sp_time_boot_ms")[:, 0]
    return t, sp


def test_autopilot_link_outage_hands_over_to_the_failsafe_then_resumes_from_a_climb(tmp_path):
    gains = load_gain_file(default_gain_file_path())
    r, t_out = _outage_run(tmp_path, "resume", 200)
    assert r["code"] == 0, _why(r)
    _touchdown_ok(r, gains.impulse_bound_n_s)
    tr = r["run"]["transitions"]
    names = [x[2] for x in tr]
    i = names.index("LINK_LOST")
    assert names[i - 1] == "DESCEND" and "link lost" in tr[i][3]
    assert names[i:] == ["LINK_LOST", "STREAM", "ENGAGE", "CLIMB", "TRACK", "DESCEND", "TOUCHDOWN", "DONE"]
    t_lost, t_resume = tr[i][0], tr[i + 1][0]
    assert t_out + 2.5 < t_lost < t_out + 3.5  # found at the link's return
    assert t_resume - t_lost >= 1.4  # the settling time, without commanding
    # the simulator: PX4's failsafe took the vehicle, and no setpoint came while LINK_LOST
    assert "Failsafe: offboard signal lost" in r["sim_err"]
    t, sp_tb = _setpoint_times(r)
    window = (t > t_lost + 0.1) & (t < t_resume - 0.05)
    newest = np.nanmax(sp_tb[window]) * 1e-3
    assert newest < t_out + 0.05, f"a setpoint for {newest:.2f} s reached the simulator while LINK_LOST"
    fs = _series(r, "extra_ap_failsafe")[:, 0].astype(bool)
    assert fs[(t > t_out + 1.2) & (t < t_lost)].all()
    assert r["run"]["link_losses"] == 1 and r["run"]["resumes"] == 1 and r["run"]["attempts"] == 2


def test_ardupilot_link_outage_drift_then_resume_lands_on_the_pad(tmp_path):
    """ArduPilot's answer to lost setpoints (GUID_TIMEOUT: level, zero climb rate) lets the 30 kt
    wind carry the vehicle far downwind during a 3 s outage; the resume's lateral transfer back
    is long, and the descent waits for it (tracking lasts the transfer plus transfer_settle_s):
    the landing is on the pad, within the bound (before that rule it descended beside the pad,
    caught its edge and fell into the sea)."""
    gains = load_gain_file(default_gain_file_path())
    r, t_out = _outage_run(tmp_path, "resume", 200, autopilot="ardupilot")
    assert r["code"] == 0, _why(r)
    td = _touchdown_ok(r, gains.impulse_bound_n_s)
    names = _transitions(r["run"])
    assert "LINK_LOST" in names and names[-3:] == ["DESCEND", "TOUCHDOWN", "DONE"] and r["run"]["resumes"] == 1
    t = r["record"]["time_s"].reshape(-1)
    off = np.hypot(*(_series(r, "pos_ned_m")[:, :2] - _series(r, "pad_pos_ned_m")[:, :2]).T)
    drift = off[(t > t_out) & (t < t_out + 8.0)].max()
    assert drift > 5.0  # the case this test is about: far from the pad after the outage
    at_td = off[np.searchsorted(t, td["time_s"])]
    assert at_td < 0.5, f"touchdown {at_td:.2f} m from the pad centre"
    print(f"ArduPilot outage: drift {drift:.1f} m, touchdown {at_td:.2f} m from the pad centre, "
          f"impulse {td['impulse_n_s']:.3f} N s (bound {gains.impulse_bound_n_s:.3f})")


def test_autopilot_link_outage_with_hold_leaves_the_vehicle_holding(tmp_path):
    r, t_out = _outage_run(tmp_path, "hold", DESCENT_START_S + 30.0)
    assert r["code"] == 4, _why(r)
    names = _transitions(r["run"])
    assert names[-2:] == ["LINK_LOST", "FAILED"] and "on_link_loss: hold" in r["run"]["reason"]
    t = r["record"]["time_s"].reshape(-1)
    mode = _series(r, "extra_ap_custom_mode")[:, 0].astype(np.int64)
    armed = _series(r, "armed")[:, 0].astype(bool)
    after = t > t_out + 1.0  # COM_OF_LOSS_T = 0.5 s after the last setpoint: the Return set up
    # the companion leaves the Return it set up (climbing clear, never landing) to fly: no hold
    # request over it, AUTO.RTL and armed to the end
    assert np.all(mode[after] == (4 << 16 | 5 << 24)) and armed[after].all()
    assert not r["events"], r["events"]  # airborne: no contact at all
    assert "Failsafe: landing" not in r["sim_err"] and "RTL: climbing" in r["sim_err"]
    height = -_series(r, "pos_ned_m")[:, 2] + _series(r, "pad_pos_ned_m")[:, 2]
    assert height[-1] > 20.0  # climbed clear of the deck


def test_uplink_only_outage_is_a_takeover_left_to_the_return(tmp_path):
    """Only the companion's setpoints are lost (telemetry keeps coming): PX4 leaves OFFBOARD for the
    Return the companion set up with no gap in the telemetry, which the companion cannot tell
    from a takeover: FAILED (exit 4), no mode request over it, the vehicle climbs clear."""
    t_out = DESCENT_START_S + 12.0
    r = _fly(tmp_path, ["--seed", "2", "--outage", f"{t_out},3", "--fault-direction", "from-companion"],
             ["--profile", str(_profile(tmp_path))], DESCENT_START_S + 35.0)
    assert r["code"] == 4, _why(r)
    tr = r["run"]["transitions"]
    assert tr[-1][2] == "FAILED" and "left offboard" in tr[-1][3] and r["run"]["link_losses"] == 0
    assert not [e for e in r["events"] if e["kind"] in ("touchdown", "bounce", "deck_strike", "sea")]
    mode = _series(r, "extra_ap_custom_mode")[:, 0].astype(np.int64)
    assert mode[-1] == (4 << 16 | 5 << 24) and "RTL: climbing" in r["sim_err"]  # still AUTO.RTL
    height = -_series(r, "pos_ned_m")[:, 2] + _series(r, "pad_pos_ned_m")[:, 2]
    assert height[-1] > 20.0


@pytest.mark.parametrize("into_descent_s", [10.0, 22.0])  # 7 m and 0.5 m above the pad
def test_sigkill_mid_descent_leaves_the_autopilot_to_its_failsafe_without_a_deck_strike(tmp_path, into_descent_s):
    """The companion is SIGKILLed just after ``kill_t``; to the simulator it dies at exactly
    ``kill_t`` (everything it sends from then on is dropped), so that the run is the same whatever
    the few milliseconds the kill takes. The companion's set-up (``offboard_loss_action:
    return``) has made PX4's offboard-loss failsafe a Return at once that climbs and never lands by
    itself (COM_OBL_RC_ACT = 3, COM_FAIL_ACT_T = 0, RTL_CONE_ANG = 0, RTL_LAND_DELAY = -1): the
    vehicle climbs away from the heaving deck and waits there, armed, with no contact at all,
    even when killed 0.5 m above the pad: its last setpoint is flown for the 0.5 s of
    COM_OF_LOSS_T the companion set (PX4's defaults: 1 s of it, a 5 s hold low over the deck,
    then a blind landing: 1.48 m/s, 1.89 N s against the 1.435 N s bound when killed 10 s in)."""
    gains = load_gain_file(default_gain_file_path())
    gear_m = load_vehicle().landing_gear_height_m
    kill_t = DESCENT_START_S + into_descent_s
    r = _fly(tmp_path, ["--seed", "1", "--outage", f"{kill_t},1000", "--fault-direction", "from-companion"],
             ["--profile", str(_profile(tmp_path))], DESCENT_START_S + 40.0,
             kill_when=lambda row: row["phase"] == "DESCEND" and float(row["t_s"]) >= kill_t + 0.04)
    assert r["killed_at"] is not None and r["code"] == -signal.SIGKILL, _why(r)
    assert "Failsafe: offboard signal lost" in r["sim_err"] and "Failsafe: returning" in r["sim_err"]
    assert [p["state"] for p in r["run"]["offboard_loss"]["params"]] == ["set and verified"] * 4
    # no contact of any kind: the failsafe never meets the deck (so no impulse, none above the bound)
    contacts = [e for e in r["events"] if e["kind"] in ("touchdown", "bounce", "deck_strike", "sea")]
    assert not contacts, contacts
    t = r["record"]["time_s"].reshape(-1)
    mode = _series(r, "extra_ap_custom_mode")[:, 0].astype(np.int64)
    armed = _series(r, "armed")[:, 0].astype(bool)
    height = -_series(r, "pos_ned_m")[:, 2]
    deck = -_series(r, "pad_pos_ned_m")[:, 2]
    after = t > kill_t + 1.5  # COM_OF_LOSS_T = 1 s after the last setpoint, then AUTO.RTL at once
    assert np.all(mode[after] == (4 << 16 | 5 << 24)) and armed[after].all()  # AUTO.RTL, airborne
    gap = height - deck
    near = (t > kill_t) & (t < kill_t + 10.0)
    assert gap[near].min() > gear_m  # the gear never reaches the pad
    assert gap[t > kill_t + 12.0].min() > 20.0  # climbed clear of the deck's heave (+-3.4 m)
    # the companion's logs after SIGKILL: every ticks.csv row whole, run.json whole
    assert r["run"]["health"]["ticks"] > 0 and "exit_code" not in r["run"]
    print(f"SIGKILL at {r['killed_at']:.2f} s: PX4 Return failsafe; closest to the pad "
          f"{gap[near].min():.2f} m, {gap[-1]:.1f} m above it at the end; no contact "
          f"(certified bound {gains.impulse_bound_n_s:.3f} N s)")
