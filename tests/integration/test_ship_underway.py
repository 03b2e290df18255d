"""Landing on a ship that makes way (issue 13), end to end over UDP in lockstep: the frigate at
10 kn into head seas (waves from the course) at sea state 5, each persona, each deck source
(ODOMETRY; the beacon's GLOBAL_POSITION_INT + ATTITUDE with FOLLOW_TARGET's acceleration), with
the deck limits on and the autopilot's home kept on the pad.

The test tier runs the representative case (PX4 through the beacon: the new conversion, the
extrapolation, the home on the pad); the whole matrix (2 personas x 3 deck sources) runs with
``python -m tests.integration.test_ship_underway [OUT_DIR]`` and prints a table, or here with
``SHIPDECK_SHIP_MATRIX=1``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
SHIP = ["--ship", "frigate", "--ship-speed-kn", "10", "--ship-course-deg", "30", "--wave-from-deg", "30",
        "--sea-state", "5"]
LIMITS = {"deck_max_roll_deg": 5.0, "deck_max_pitch_deg": 3.0}
MATRIX = [(ap, src) for ap in ("px4", "ardupilot") for src in ("odometry", "beacon", "auto")]
REPRESENTATIVE = {("px4", "beacon")}


def ship_profile(path: Path, deck_source: str) -> Path:
    """The paper's profile with the deck source, the deck limits, the home on the pad (1 s), the
    heading turned toward the ship's (10 deg/s), ODOMETRY's pad acceleration estimated (0.1 s), the
    pad's acceleration led 0.3 s (docs/control.md section 11) and a 20 s tracking phase (a lean test:
    the descent is the paper's)."""
    import yaml

    from companion.profile import PAPER_PROFILE_PATH, load_profile

    data = yaml.safe_load(PAPER_PROFILE_PATH.read_text(encoding="utf-8"))
    data.update(deck_source=deck_source, home_on_pad_period_s=1.0, track_duration_s=20.0,
                align_heading_rate_deg_s=10.0, odometry_accel_filter_s=0.1, pad_accel_lead_s=0.3, **LIMITS)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    load_profile(path)
    return path


def home_acks(tlog: Path) -> dict[int, int]:
    """COMMAND_ACKs of MAV_CMD_DO_SET_HOME in the companion's telemetry log, by result."""
    from companion.mav import mavutil

    m = mavutil.mavlink_connection(str(tlog))
    out: dict[int, int] = {}
    try:
        while (x := m.recv_match(type="COMMAND_ACK")) is not None:
            if int(x.command) == 179:
                out[int(x.result)] = out.get(int(x.result), 0) + 1
    finally:
        m.close()
    return out


def land(out: Path, persona: str, deck_source: str, seed: int = 3) -> dict[str, Any]:
    """One landing; the metrics, the companion's touchdown record and the home updates."""
    out.mkdir(parents=True, exist_ok=True)
    prof = ship_profile(out / f"profile_{deck_source}.yaml", deck_source)
    run = out / "run"
    r = subprocess.run([sys.executable, "-m", "tools.ship_landing", "--autopilot-type", persona, "--seed", str(seed),
                        *SHIP, "--profile", str(prof), "--out", str(run), "--no-plots", "--duration", "90",
                        "--timeout", "400"], cwd=ROOT, capture_output=True, text=True, timeout=450)
    doc = json.loads((run / "metrics.json").read_text())
    comp = json.loads((run / "companion" / "run.json").read_text())
    heading = float("nan")
    if (comp.get("touchdown") or {}).get("t_s") is not None:
        import numpy as np

        from companion import frames

        rec = np.load(run / "record" / "record.npz")
        i = int(np.searchsorted(rec["time_s"], comp["touchdown"]["t_s"]))
        heading = float(np.degrees(np.ravel(frames.yaw_of(np.asarray(rec["q_ned_to_frd"])[i]))[0])) % 360.0
    return {"rc": r.returncode, "log": r.stdout + r.stderr, "metrics": doc["metrics"], "scenario": doc["scenario"],
            "touchdown": comp.get("touchdown") or {}, "companion": comp, "heading_deg": heading,
            "home_acks": home_acks(run / "companion" / "companion.tlog")}


def _check(res: dict[str, Any], deck_source: str) -> None:
    m = res["metrics"]
    assert res["rc"] == 0, res["log"]
    assert m["touched_down"] and m["final_phase"] == "DONE" and not m["deck_strike"] and m["wave_offs"] == 0
    assert 0.0 < m["touchdown_impulse_n_s"] < m["impulse_bound_n_s"]  # within the certified bound
    assert m["lateral_error_at_touchdown_m"] < 0.2
    assert res["scenario"]["ship"]["preset"] == "frigate"
    assert res["companion"]["deck_source"] == deck_source and res["companion"]["rx_bad"] == 0
    td = res["touchdown"]
    assert abs(td["deck_roll_deg"]) <= LIMITS["deck_max_roll_deg"] and abs(td["deck_pitch_deg"]) <= LIMITS["deck_max_pitch_deg"]
    assert td["deck_roll_deg"] != 0.0 or td["deck_pitch_deg"] != 0.0  # the frigate's deck does move
    assert abs(res["heading_deg"] - 30.0) < 3.0  # turned from north to the ship's course before the descent
    acks = res["home_acks"]
    assert acks.get(0, 0) >= 20 and set(acks) == {0}  # about one a second while flying, all accepted


_FULL = os.environ.get("SHIPDECK_SHIP_MATRIX") == "1"


@pytest.mark.parametrize("persona,deck_source", [c for c in MATRIX if _FULL or c in REPRESENTATIVE])
def test_a_landing_on_the_frigate_underway(tmp_path, persona, deck_source) -> None:
    res = land(tmp_path, persona, deck_source)
    _check(res, deck_source)


def main(argv: list[str]) -> int:
    """The whole matrix, once, with a table (lateral error and deck tilt at touchdown)."""
    base = Path(argv[0]) if argv else Path("runs") / "ship_underway"
    print(f"{'persona':<10} {'deck source':<10} {'ok':<4} {'impulse N s':>11} {'bound':>6} {'lateral m':>9} "
          f"{'deck roll':>9} {'deck pitch':>10} {'heading':>7} {'home acks':>9}")
    bad = 0
    for persona, src in MATRIX:
        res = land(base / f"{persona}_{src}", persona, src)
        m, td = res["metrics"], res["touchdown"]
        try:
            _check(res, src)
            ok = "yes"
        except AssertionError:
            ok, bad = "NO", bad + 1
        print(f"{persona:<10} {src:<10} {ok:<4} {m['touchdown_impulse_n_s']:>11.3f} {m['impulse_bound_n_s']:>6.3f} "
              f"{m['lateral_error_at_touchdown_m']:>9.3f} {td.get('deck_roll_deg', float('nan')):>9.2f} "
              f"{td.get('deck_pitch_deg', float('nan')):>10.2f} {res['heading_deg']:>7.1f} "
              f"{res['home_acks'].get(0, 0):>9d}", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
