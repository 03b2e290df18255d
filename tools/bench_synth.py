"""Benchmark of the gain synthesis: a 200-alpha sweep, nominal and noise-expanded (target < 5 s).

    python -m tools.bench_synth [--repeats 5] [--points 200]

Prints the median wall time of each stage over the repeats:

* the nominal sweep (eqs. 24 + 27, one cvxpy problem built once and re-solved with CLARABEL),
* the nominal + noise-expanded sweep of Fig. 4 with the exact Lyapunov solution of the Section
  III.B LMI (the default), and with the same LMI as a cvxpy SDP,
* the critical alpha (grid + refinement), and the noise-optimal outer search over K.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np


def _median_s(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_synth", description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--points", type=int, default=200)
    args = ap.parse_args(argv)

    from gains import paper
    from gains.design import NominalDesign, heave_disturbances, sweep_alpha
    from gains.noise import critical_alpha, noise_sweep
    from gains.optimize import optimize_gain

    ds = heave_disturbances(paper.PAPER_DELTA_SHIP_M_S2, paper.PAPER_DELTA_WIND_M_S2)
    e = np.array(paper.PAPER_NOISE_BOUND)
    u = paper.PAPER_U_MAX_M_S2
    alphas = np.linspace(0.2, 6.0, args.points)
    design = NominalDesign()
    t_build = time.perf_counter()
    design.solve(ds, (2.0, 2.0), u)  # builds and canonicalises once
    t_build = time.perf_counter() - t_build

    rows = [
        ("first solve (build + canonicalise)", t_build),
        (f"nominal sweep, {args.points} alpha", _median_s(lambda: sweep_alpha(alphas, ds, u, design=design), args.repeats)),
        (f"nominal + noise (Lyapunov), {args.points} alpha",
         _median_s(lambda: noise_sweep(alphas, ds, u, e, design=design), args.repeats)),
        (f"nominal + noise (SDP), {args.points} alpha",
         _median_s(lambda: noise_sweep(alphas, ds, u, e, design=design, method="sdp"), args.repeats)),
        ("critical alpha (59-point grid + refine)",
         _median_s(lambda: critical_alpha(np.linspace(0.2, 6.0, 59), ds, u, e, design=design), args.repeats)),
        ("noise-optimal outer search over K", _median_s(lambda: optimize_gain(ds, e, u), args.repeats)),
    ]
    print(f"gain synthesis benchmark, median of {args.repeats} (target: 200-alpha nominal + noise < 5 s)")
    for name, t in rows:
        print(f"  {name:48s} {t:8.3f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
