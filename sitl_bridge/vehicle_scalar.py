"""The rigid-body RK4 step for ONE vehicle on Python floats, generated as source code.

:func:`scalar_stepper` writes out the step of :class:`sitl_bridge.vehicle.RigidBodyStepper`
(the same arithmetic, in the same order) from the coefficient tables of
:mod:`sitl_bridge.vehicle_tables` and compiles it: for one vehicle Python floats beat NumPy's
per-call overhead by about 4x. :func:`_linear_expr` is shared with the contact law's generated
one-vehicle form (:mod:`sitl_bridge.gear`). Re-exported by :mod:`sitl_bridge.vehicle`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from companion.constants import GRAVITY_M_S2
from companion.params import VehicleParams
from sitl_bridge.vehicle_state import VehicleModelError
from sitl_bridge.vehicle_tables import _tables

__all__ = ["scalar_stepper"]

ScalarStep = Callable[..., list[float]]
"""``f(x, cmd, acc, ang) -> list`` of 17 floats (see :func:`scalar_stepper`)."""


def _factored(pairs: list[tuple[float, str]]) -> str:
    """``sum c_i t_i`` as Python source, with a common |c| factored out when all are equal."""
    pairs = [(c, t) for c, t in pairs if c != 0.0]
    if not pairs:
        return "0.0"
    mag = abs(pairs[0][0])
    if all(abs(abs(c) - mag) <= 1e-12 * mag for c, _ in pairs):
        body = "".join(("+ " if c > 0 else "- ") + t + " " for c, t in pairs).strip()
        body = body[2:] if body.startswith("+ ") else body
        return body if mag == 1.0 else f"{mag!r} * ({body})"
    return " + ".join(f"{c!r} * {t}" for c, t in pairs)


def _bilinear_expr(terms: list[tuple[int, int, float]], names: tuple[str, ...]) -> str:
    return _factored([(c, f"{names[a]} * {names[b]}") for a, b, c in terms])


def _linear_expr(row: np.ndarray, names: tuple[str, ...]) -> str:
    return _factored([(float(c), n) for c, n in zip(row, names, strict=True)])


_BASE7 = ("q0", "q1", "q2", "q3", "w0", "w1", "w2")


@functools.lru_cache(maxsize=32)
def scalar_stepper(params: VehicleParams, dt_s: float) -> ScalarStep:
    """A pure-Python RK4 step for ONE vehicle, the same arithmetic as :class:`RigidBodyStepper`.

    Returns ``f(x, cmd, acc, ang) -> list`` with ``x`` the 17 state floats (any sequence),
    ``cmd`` the 4 rotor commands (rad/s, already in [0, w_max]), ``acc`` the external force / m
    (3, NED, m/s^2) and ``ang`` the external J^-1 M (3, FRD, rad/s^2). For one vehicle, Python
    floats beat NumPy's per-call overhead by about 4x (``tools/bench_world.py``). The source is
    generated from the same coefficient tables (hence from :mod:`companion.frames`); the tests
    check it against the batched stepper.
    """
    if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and 0.0 < dt_s <= 0.01):
        raise VehicleModelError(f"dt_s={dt_s!r} is out of range: expected 0 < dt_s <= 0.01 s")
    h = float(dt_s)
    tab = _tables(params)
    alloc = tab["alloc_scaled"]
    tau = params.motor_time_constant_s
    e_half, e_full = math.exp(-0.5 * h / tau), math.exp(-h / tau)
    qt = tab["q_terms_list"]
    gt = tab["g_terms_list"]
    zt = tab["z_terms_list"]
    zc = tab["z_const"]
    L: list[str] = []
    L.append("def _step(x, cmd, acc, ang):")
    L.append("    px, py, pz, vx, vy, vz, q0, q1, q2, q3, w0, w1, w2, r0, r1, r2, r3 = x")
    L.append("    c0, c1, c2, c3 = cmd")
    L.append("    ax, ay, az = acc")
    L.append(f"    az += {GRAVITY_M_S2!r}")
    L.append("    bx, by, bz = ang")
    for i in range(4):
        L.append(f"    d{i} = r{i} - c{i}")
        L.append(f"    h{i} = c{i} + d{i} * {e_half!r}")
        L.append(f"    f{i} = c{i} + d{i} * {e_full!r}")
    for tag, src in (("0", "r"), ("1", "h"), ("2", "f")):
        for i in range(4):
            L.append(f"    s{tag}{i} = {src}{i} * {src}{i}")
        names = tuple(f"s{tag}{i}" for i in range(4))
        L.append(f"    T{tag} = {_linear_expr(alloc[0], names)}")
        for r, ext in ((1, "bx"), (2, "by"), (3, "bz")):
            L.append(f"    M{tag}{r} = {_linear_expr(alloc[r], names)} + {ext}")
    stage_time = ("0", "1", "1", "2")
    inc = (0.5 * h, 0.5 * h, h)
    cur: tuple[str, ...] = _BASE7
    for s_ in range(4):
        tg = stage_time[s_]
        for i in range(4):
            L.append(f"    k{s_}_{i} = {_bilinear_expr(qt[i], cur)}")
        for i in range(3):
            L.append(f"    k{s_}_{4 + i} = {_bilinear_expr(gt[i], cur)} + M{tg}{i + 1}")
        for i in range(3):
            L.append(f"    Z{s_}_{i} = T{tg} * ({_bilinear_expr(zt[i], cur)} + {float(zc[i])!r})")
        if s_ < 3:
            nxt = tuple(f"y{s_}_{i}" for i in range(7))
            for i in range(7):
                L.append(f"    {nxt[i]} = {_BASE7[i]} + {inc[s_]!r} * k{s_}_{i}")
            cur = nxt
    for i in range(7):
        L.append(f"    n{i} = {_BASE7[i]} + ({h / 6.0!r} * k0_{i} + {h / 3.0!r} * k1_{i} + {h / 3.0!r} * k2_{i} + {h / 6.0!r} * k3_{i})")
    L.append("    nn = 1.0 / (n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3) ** 0.5")
    for i, (pn, vn, an) in enumerate((("px", "vx", "ax"), ("py", "vy", "ay"), ("pz", "vz", "az"))):
        L.append(f"    P{i} = {pn} + ({-h * h / 6.0!r} * Z0_{i} + {-h * h / 6.0!r} * Z1_{i} + {-h * h / 6.0!r} * Z2_{i} + {h!r} * {vn} + {0.5 * h * h!r} * {an})")
        L.append(f"    V{i} = {vn} + ({-h / 6.0!r} * Z0_{i} + {-h / 3.0!r} * Z1_{i} + {-h / 3.0!r} * Z2_{i} + {-h / 6.0!r} * Z3_{i} + {h!r} * {an})")
    L.append("    return [P0, P1, P2, V0, V1, V2, n0 * nn, n1 * nn, n2 * nn, n3 * nn, n4, n5, n6, f0, f1, f2, f3]")
    src = "\n".join(L) + "\n"
    ns: dict[str, Any] = {}
    exec(compile(src, f"<sitl_bridge.vehicle scalar step dt={h}>", "exec"), ns)  # noqa: S102
    fn: ScalarStep = ns["_step"]
    fn.__doc__ = "Generated scalar RK4 step (see scalar_stepper).\n\n" + src
    return fn
