"""Benchmark: 1000 sea-state-6 landings of the paper's 130 s profile (target: under 10 minutes on 2 cores).

Every landing is simulated for the whole 130 s (``full_horizon``: the physics keeps running at
1 kHz on the deck after the touchdown) through :func:`tools.campaign.run_batch`, the paper's gain
file and the PX4 persona, in batches of ``--batch`` over at most 2 worker processes. Prints the
wall time, landings per second, simulated seconds per wall second and the split of the workers'
time (controller, state machine and bookkeeping, physics and the rest); with ``--repeat`` the
median of the repeats.

    python -m tools.bench_campaign            # 1000 landings
    python -m tools.bench_campaign --n 100    # a quick check
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Sequence

from tools import campaign as cp


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench_campaign", description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="landings")
    ap.add_argument("--batch", type=int, default=125, help="landings per vectorised batch")
    ap.add_argument("--workers", type=int, default=cp.MAX_WORKERS, help="worker processes (1..2)")
    ap.add_argument("--controller", choices=cp.CONTROLLERS, default="ie")
    ap.add_argument("--repeat", type=int, default=1, help="repeats (the median is printed)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if not 1 <= a.workers <= cp.MAX_WORKERS or a.n < 1 or a.repeat < 1:
        print("bench_campaign: error: --workers 1..2, --n >= 1, --repeat >= 1", file=sys.stderr)
        return 2
    spec = cp.CampaignSpec(n=a.n, seed=a.seed, seas=["paper"], personas=["px4"], controllers=[a.controller],
                           gain_files=["paper"], batch=a.batch, horizon_s=130.0, full_horizon=True)
    tasks = spec.tasks()
    walls = []
    for r in range(a.repeat):
        t0 = time.perf_counter()
        res = cp.run_tasks(tasks, a.workers, progress=sys.stderr.isatty())
        wall = time.perf_counter() - t0
        walls.append(wall)
        rows = [row for x in res for row in x["rows"]]
        sim = sum(x["stats"]["simulated_s"] * x["stats"]["batch"] for x in res)
        ws = sum(x["stats"]["wall_s"] for x in res)
        cs = sum(x["stats"]["controller_s"] for x in res)
        ss = sum(x["stats"]["sequencer_s"] for x in res)
        ok = sum(1 for row in rows if row["success"])
        print(f"run {r + 1}: {len(rows)} landings x 130 s in {wall:.1f} s wall: {len(rows) / wall:.2f} landings/s, "
              f"{sim / wall:.0f} simulated s per wall s ({sim * 1000 / wall:.3g} physics steps/s at 1 kHz); "
              f"success {ok}/{len(rows)}")
        print(f"        worker time {ws:.1f} s: controller {100 * cs / ws:.0f} %, state machine + truth {100 * ss / ws:.0f} %, "
              f"physics and the rest {100 * (ws - cs - ss) / ws:.0f} %")
    med = statistics.median(walls)
    print(f"median wall time {med:.1f} s for {a.n} landings ({a.n / med:.2f} landings/s); "
          f"target 600 s for 1000: {'met' if med * 1000 / a.n < 600 else 'NOT met'} "
          f"(extrapolated {med * 1000 / a.n:.0f} s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
