"""Benchmark of the simulator's numeric core: microseconds per physics step and x real time.

Runs :class:`sitl_bridge.world.World` hovering under a held inner setpoint (the paper's sea state
6 at 30 kt, 15.4 m/s wind, 500 waves, 1 kHz physics), ``--steps-per-call`` physics steps per
:meth:`World.step` (the control period: 20 = 50 Hz telemetry), for B = 1 (scalar and NumPy
backends) and the campaign's B = 500, plus the same with the gear resting on the heaving pad
(contact forces every step) and the bare rigid-body step. Prints medians over ``--repeats``.

    python tools/bench_world.py [--repeats 7] [--seconds 2] [--batch 500]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from sitl_bridge.flight_control import InnerSetpoint
from sitl_bridge.vehicle import RigidBodyStepper, hover_state, scalar_stepper
from sitl_bridge.world import World, WorldConfig


def _bench_world(batch: int, backend: str, start: str, sim_s: float, spc: int, repeats: int) -> float:
    cfg = WorldConfig(backend=backend, start=start)
    w = World(cfg, batch)
    thrust = 0.0 if start == "landed" else w.vehicle.weight_n
    sp = InnerSetpoint.level(batch, thrust_n=thrust)
    if start == "landed":
        w.set_armed(True)
    n_calls = max(1, int(round(sim_s * cfg.physics_rate_hz / spc)))
    w.step(sp, spc)  # warm-up (code generation, caches)
    res = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n_calls):
            w.step(sp, spc)
        res.append((time.perf_counter() - t) / (n_calls * spc) * 1e6)
    return statistics.median(res)


def _bench_stepper(batch: int, repeats: int, n: int = 2000) -> float:
    from companion.params import load_vehicle

    p = load_vehicle()
    s = RigidBodyStepper(p, batch, 1e-3)
    s.x[:] = hover_state(p, batch=batch).T
    s.rotor_cmd[:] = p.hover_rotor_speed_rad_s
    res = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            s.advance()
        res.append((time.perf_counter() - t) / n * 1e6)
    return statistics.median(res)


def _bench_scalar_stepper(repeats: int, n: int = 20000) -> float:
    from companion.params import load_vehicle

    p = load_vehicle()
    f = scalar_stepper(p, 1e-3)
    x = hover_state(p).tolist()
    c = (p.hover_rotor_speed_rad_s,) * 4
    z = (0.0, 0.0, 0.0)
    res = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            x = f(x, c, z, z)
        res.append((time.perf_counter() - t) / n * 1e6)
    return statistics.median(res)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="repetitions (median reported)")
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per repetition")
    ap.add_argument("--batch", type=int, default=500, help="campaign batch size")
    ap.add_argument("--steps-per-call", type=int, default=20, help="physics steps per World.step")
    a = ap.parse_args(argv)
    if a.repeats < 1 or a.seconds <= 0 or a.batch < 1 or a.steps_per_call < 1:
        print("bench_world: --repeats, --seconds, --batch, --steps-per-call must be positive", file=sys.stderr)
        return 2
    dt_us = 1000.0  # 1 kHz physics
    rows = []
    rows.append(("rigid-body step, scalar (B=1)", _bench_scalar_stepper(a.repeats)))
    rows.append(("rigid-body step, numpy B=1", _bench_stepper(1, a.repeats)))
    rows.append((f"rigid-body step, numpy B={a.batch}", _bench_stepper(a.batch, a.repeats, 500)))
    for label, b, backend, start in (
        ("World B=1 scalar, flying", 1, "scalar", "hover"),
        ("World B=1 numpy, flying", 1, "numpy", "hover"),
        ("World B=1 scalar, on the pad", 1, "scalar", "landed"),
        (f"World B={a.batch} numpy, flying", a.batch, "numpy", "hover"),
        (f"World B={a.batch} numpy, on the pad", a.batch, "numpy", "landed"),
    ):
        secs = a.seconds if b == 1 else max(0.2, a.seconds / 4)
        rows.append((label, _bench_world(b, backend, start, secs, a.steps_per_call, a.repeats)))
    print(f"median over {a.repeats} runs, 1 kHz physics, {a.steps_per_call} steps per World.step")
    print(f"{'case':42s} {'us/step':>10s} {'x real time':>12s} {'us/step/member':>15s}")
    for label, us in rows:
        b = a.batch if f"B={a.batch}" in label else 1
        print(f"{label:42s} {us:10.1f} {dt_us / us:12.1f} {us / b:15.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
