"""Benchmark of the world's disturbance models; prints median timings (no assertions).

Targets (issue 3): deck heave, rate and acceleration at one time with N = 500 in at most 10 us
amortised in the simulator's loop, and a 130 s realisation at 1 kHz in under 0.5 s.

Usage::

    python tools/bench_sea.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np

from sitl_bridge.deck import DeckHeave, StochasticDeck
from sitl_bridge.noise import SensorNoise
from sitl_bridge.sea import paper_sea
from sitl_bridge.wind import Wind

DT_S = 1e-3
N_STEPS = 130_000  # 130 s at 1 kHz, the paper's landing


def _median_s(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm-up (caches, BLAS threads)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and print one line per figure."""
    parser = argparse.ArgumentParser(
        description="Benchmark sea, deck, wind and noise models (medians)."
    )
    parser.add_argument("--repeat", type=int, default=7, help="repetitions per figure (default 7)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        print(
            f"bench_sea: --repeat={args.repeat} is out of range: expected an integer >= 1",
            file=sys.stderr,
        )
        return 2
    rep = args.repeat
    sea = paper_sea()
    deck = DeckHeave.from_sea(sea, np.random.default_rng(1), n_waves=500)
    rows: list[tuple[str, float, str]] = []

    t = _median_s(lambda: DeckHeave.from_sea(sea, np.random.default_rng(1), n_waves=500), rep)
    rows.append(("DeckHeave.from_sea (N=500)", t * 1e3, "ms"))

    n_calls = 2000
    ts = np.linspace(0.0, 100.0, n_calls)

    def scalar_calls() -> None:
        for x in ts:
            deck.evaluate(float(x))

    t = _median_s(scalar_calls, max(1, rep // 2))
    rows.append(("evaluate(t) scalar time, N=500, per call", t / n_calls * 1e6, "us"))

    t = _median_s(lambda: deck.evaluate_block(0.0, DT_S, N_STEPS), rep)
    rows.append(("evaluate_block 130 s @ 1 kHz, N=500 (target < 0.5 s)", t, "s"))
    rows.append(("  -> per time step amortised (target <= 10 us)", t / N_STEPS * 1e6, "us"))

    t = _median_s(lambda: deck.evaluate_block(0.0, DT_S, 1000), rep)
    rows.append(("evaluate_block 1000 steps (1 s chunk), per step", t / 1000 * 1e6, "us"))

    def stepper_run() -> None:
        st = deck.stepper(0.0, DT_S, block_steps=1000)
        for _ in range(N_STEPS):
            st.step()

    t = _median_s(stepper_run, max(1, rep // 2))
    rows.append(("DeckStepper.step() 130 s @ 1 kHz, per step", t / N_STEPS * 1e6, "us"))

    t = _median_s(lambda: deck.evaluate(DT_S * np.arange(N_STEPS)), max(1, rep // 2))
    rows.append(("evaluate(evenly spaced array of 130k times), N=500", t, "s"))
    rand_t = np.sort(np.random.default_rng(0).uniform(0.0, 130.0, 13_000))
    t = _median_s(lambda: deck.evaluate(rand_t), max(1, rep // 2))
    rows.append(("evaluate(13k uneven times), N=500, per time", t / rand_t.size * 1e6, "us"))

    for b in (64, 500):
        bdeck = DeckHeave.from_sea(sea, np.random.default_rng(2), batch=b)
        t = _median_s(functools.partial(bdeck.evaluate_block, 0.0, DT_S, 1000), rep)
        rows.append(
            (f"batch B={b}: evaluate_block 1000 steps, per step per sea", t / 1000 / b * 1e6, "us")
        )
        rows.append((f"  -> B={b} x 130 s @ 1 kHz extrapolated", t * N_STEPS / 1000, "s"))

    sd = StochasticDeck.from_sea(sea, np.random.default_rng(3))
    t = _median_s(lambda: sd.evaluate_block(sd.time_s, DT_S, N_STEPS), rep)
    rows.append(("StochasticDeck.evaluate_block 130 s @ 1 kHz", t, "s"))
    sdb = StochasticDeck.from_sea(sea, np.random.default_rng(3), batch=64)
    t = _median_s(lambda: sdb.evaluate_block(sdb.time_s, DT_S, 1000), rep)
    rows.append(("StochasticDeck B=64, 1000 steps, per step per deck", t / 1000 / 64 * 1e6, "us"))

    wind = Wind(15.4, 0.0, 0.5, np.random.default_rng(4))
    t = _median_s(lambda: wind.velocity_block_ned_m_s(0.0, DT_S, N_STEPS), rep)
    rows.append(("Wind.velocity_block 130 s @ 1 kHz", t, "s"))
    windb = Wind(15.4, 0.0, 0.5, np.random.default_rng(4), batch=64)
    t = _median_s(lambda: windb.velocity_block_ned_m_s(0.0, DT_S, 1000), rep)
    rows.append(("Wind B=64, 1000 steps, per step per wind", t / 1000 / 64 * 1e6, "us"))

    noise = SensorNoise(np.random.default_rng(5))
    t = _median_s(lambda: noise.sample_vertical(N_STEPS), rep)
    rows.append(("SensorNoise.sample_vertical 130k samples", t * 1e3, "ms"))

    width = max(len(r[0]) for r in rows)
    print(f"bench_sea: medians of {rep} runs (numpy {np.__version__})")
    for name, val, unit in rows:
        print(f"{name:<{width}}  {val:10.3f} {unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
