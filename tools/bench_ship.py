"""Benchmark: what the ship underway adds to the world's step time (issue 13: at most 20 %).

Runs :class:`sitl_bridge.world.World` hovering under a held inner setpoint, ``--steps-per-call``
physics steps per :meth:`World.step` (20 = the 50 Hz control period), with the paper's
heave-only deck and with a ship preset at speed (six RAO motions, the lever arm, the moving
pad), for B = 1 (the server's scalar backend) and the campaign's B; and the same resting on the
pad (the tilted-pad contact at every step). Prints medians over ``--repeats`` and the ratios.

    python tools/bench_ship.py [--repeats 7] [--seconds 2] [--batch 500] [--ship frigate]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from sitl_bridge.flight_control import InnerSetpoint
from sitl_bridge.world import World, WorldConfig
from tools.bench_load import cpu_busy, load_since


def _world(ship: str, batch: int, start: str) -> tuple[World, InnerSetpoint]:
    speed = 0.0 if ship == "paper" else 10.0
    w = World(WorldConfig(ship=ship, start=start, ship_speed_kn=speed), batch)
    sp = InnerSetpoint.level(batch, thrust_n=0.0 if start == "landed" else w.vehicle.weight_n)
    if start == "landed":
        w.set_armed(True)
    return w, sp


def _bench(ship: str, batch: int, start: str, sim_s: float, spc: int, repeats: int) -> tuple[float, float]:
    """(paper, ship) medians in us of this process's CPU time per physics step (a loaded machine
    stretches the wall clock, much less the CPU time), the repeats of the two interleaved (the
    shared machine's load then weighs on both alike)."""
    worlds = [_world("paper", batch, start), _world(ship, batch, start)]
    n_calls = max(1, int(round(sim_s * worlds[0][0].config.physics_rate_hz / spc)))
    for w, sp in worlds:
        w.step(sp, spc)  # warm-up (code generation, caches)
    res: list[list[float]] = [[], []]
    for _ in range(repeats):
        for i, (w, sp) in enumerate(worlds):
            t = time.process_time()
            for _ in range(n_calls):
                w.step(sp, spc)
            res[i].append((time.process_time() - t) / (n_calls * spc) * 1e6)
    return statistics.median(res[0]), statistics.median(res[1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per repeat (B = 1)")
    ap.add_argument("--batch", type=int, default=500, help="campaign batch size")
    ap.add_argument("--steps-per-call", type=int, default=20)
    ap.add_argument("--ship", default="frigate")
    a = ap.parse_args(argv)
    if a.repeats < 1 or a.seconds <= 0 or a.batch < 1 or a.steps_per_call < 1:
        print("bench_ship: --repeats, --seconds, --batch, --steps-per-call must be positive", file=sys.stderr)
        return 2
    load0 = cpu_busy()
    print(f"median CPU us per physics step ({a.steps_per_call} steps per call, {a.repeats} repeats)")
    for label, batch, start, sim_s in (("B=1, flying", 1, "hover", a.seconds),
                                       ("B=1, on the pad", 1, "landed", a.seconds),
                                       (f"B={a.batch}, flying", a.batch, "hover", a.seconds / 10),
                                       (f"B={a.batch}, on the pad", a.batch, "landed", a.seconds / 10)):
        base, ship = _bench(a.ship, batch, start, sim_s, a.steps_per_call, a.repeats)
        print(f"  {label:22s} paper {base:9.2f}   {a.ship} 10 kn {ship:9.2f}   ratio {ship / base:5.2f}")
    print(f"  ({load_since(load0)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
