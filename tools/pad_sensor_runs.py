"""Landings with and without the pad sensor, end to end over UDP (``ship-landing`` runs), and their
figures side by side: lateral error at touchdown (median / p99), the TRUE height offset during
the track (the mean of the true heave error e1 over TRACK; median / max of its magnitude), the
touchdown impulse (median / p99), successes.

    python -m tools.pad_sensor_runs --seeds 100-119 --personas px4,ardupilot --sea-state 6 \\
        --gains gains/files/ss6.yaml --out /tmp/pad_runs --jobs 2

Each landing: ``ship-landing --estimator-error <persona> --profile profile_beyond.yaml`` (off)
and ``... --pad-sensor --profile profile_beyond_pad.yaml`` (on), the same seed. The campaign
(``tools.campaign``) flies its batches in one process without the links, where no camera is
simulated; this tool is the pad sensor's measurement (``docs/control.md``, "The pad sensor").
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from companion.params import DATA_DIR


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def _one(run: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    from tools import landing_metrics as lm

    out = Path(args.out) / f"{run['persona']}_{run['sensor']}_{run['seed']}"
    if not (out / "metrics.json").exists():
        profile = DATA_DIR / ("profile_beyond_pad.yaml" if run["sensor"] == "on" else "profile_beyond.yaml")
        cmd = [sys.executable, "-m", "tools.ship_landing", "--sea-state", args.sea_state, "--seed", str(run["seed"]),
               "--autopilot-type", run["persona"], "--estimator-error", run["persona"], "--gains", args.gains,
               "--profile", str(profile), "--no-plots", "--json", "--out", str(out)]
        if args.accept_gains_outside_limits:
            cmd.append("--accept-gains-outside-limits")
        if run["sensor"] == "on":
            cmd.append("--pad-sensor")
        subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=1800)
    row = dict(run)
    try:
        met = json.loads((out / "metrics.json").read_text())["metrics"]
        arr = lm.load_run(out)["arrays"]
    except (OSError, ValueError, lm.MetricsError) as exc:
        row["error"] = str(exc)
        return row
    track = np.asarray(arr["phase"]) == "TRACK"
    e1 = np.asarray(arr["e1_m"], dtype=float)[track]
    row.update(success=bool(met.get("success")), lateral_m=met.get("lateral_error_at_touchdown_m"),
               impulse_n_s=met.get("touchdown_impulse_n_s"),
               track_offset_m=float(np.nanmean(e1)) if e1.size else math.nan)
    return row


def _summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    cells: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        cells.setdefault((r["persona"], r["sensor"]), []).append(r)
    out = []
    for (persona, sensor), rs in sorted(cells.items()):
        def col(k: str, rs: list[dict[str, Any]] = rs) -> Any:
            return np.array([float(r[k]) if r.get(k) is not None else math.nan for r in rs])
        lat, imp, off = col("lateral_m"), col("impulse_n_s"), np.abs(col("track_offset_m"))
        out.append({"persona": persona, "pad_sensor": sensor, "n": len(rs),
                    "success": sum(bool(r.get("success")) for r in rs),
                    "lateral_median_m": float(np.nanmedian(lat)), "lateral_p99_m": float(np.nanpercentile(lat, 99)),
                    "track_offset_median_m": float(np.nanmedian(off)), "track_offset_max_m": float(np.nanmax(off)),
                    "impulse_median_n_s": float(np.nanmedian(imp)), "impulse_p99_n_s": float(np.nanpercentile(imp, 99))})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.pad_sensor_runs", description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default="100-119", help="seeds, e.g. 100-119 or 1,2,5")
    p.add_argument("--personas", default="px4,ardupilot")
    p.add_argument("--sensor", default="off,on", help="off, on or both")
    p.add_argument("--sea-state", default="6")
    p.add_argument("--gains", default="gains/files/ss6.yaml")
    p.add_argument("--out", required=True, help="directory of the runs (a run already there is reused)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--accept-gains-outside-limits", action="store_true",
                   help="passed to ship-landing: fly a gain file whose loop with the estimator the loader refuses "
                        "(companion.gain_fit)")
    args = p.parse_args(argv)
    try:
        seeds = _seeds(args.seeds)
    except ValueError:
        print(f"pad_sensor_runs: error: --seeds {args.seeds!r}: expected e.g. 100-119 or 1,2,5", file=sys.stderr)
        return 2
    runs = [{"persona": pe, "sensor": se, "seed": s} for pe in args.personas.split(",")
            for se in args.sensor.split(",") for s in seeds]
    Path(args.out).mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as ex:
        rows = list(ex.map(lambda r: _one(r, args), runs))
    table = _summary(rows)
    (Path(args.out) / "pad_sensor_runs.json").write_text(json.dumps({"rows": rows, "summary": table}, indent=1))
    for t in table:
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in t.items()))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
