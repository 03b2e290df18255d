"""The landing procedure's phase codes and masks, and the float forms of its references' maths
at B = 1 (:func:`_quintic_one`, :func:`_descent_one`): the same operations as the arrays of
:mod:`companion.control.reference`, which stay the reference (``tests/companion/test_single_path.py``
holds the two equal)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.control import reference as refs
from companion.statemachine import Phase

PHASES: tuple[Phase, ...] = tuple(Phase)
"""Phase of each code in :attr:`LandingProcedure.codes` (the enum's order)."""
_CODE = {ph: i for i, ph in enumerate(PHASES)}


def _mask(*phases: Phase) -> np.ndarray:
    """A lookup table over the codes: ``_mask(...)[codes]`` is "in one of ``phases``" (B,), a
    gather (np.isin costs some 20 us a call, which the daemon's tick paid five times)."""
    m = np.zeros(len(PHASES), dtype=bool)
    m[[_CODE[p] for p in phases]] = True
    return m


_LIVE = _mask(Phase.CLIMB, Phase.TRACK, Phase.DESCEND, Phase.TOUCHDOWN, Phase.WAVE_OFF)
_TRACKING = _mask(Phase.TRACK, Phase.DESCEND, Phase.TOUCHDOWN)
_CLIMBING = _mask(Phase.CLIMB, Phase.WAVE_OFF)
_PREFLIGHT_TRANSFER_OFF = _mask(Phase.WAIT_LINK, Phase.STREAM, Phase.ENGAGE)
_DESCEND = _CODE[Phase.DESCEND]
_TOUCHDOWN = _CODE[Phase.TOUCHDOWN]
_HOLD = _CODE[Phase.HOLD]


def _quintic_one(t: float, T: float, p0: float, v0: float, a0: float, p1: float) -> tuple[float, float, float]:
    """:func:`companion.control.reference.quintic` on floats, as numpy computes it on arrays
    (``T**2`` is numpy's square, ``T * T``; the other powers ``pow``; the clip to ``[0, T]``)."""
    d = p1 - p0
    t2 = T * T
    c3 = (20.0 * d - 12.0 * v0 * T - 3.0 * a0 * t2) / (2.0 * T**3)
    c4 = (-30.0 * d + 16.0 * v0 * T + 3.0 * a0 * t2) / (2.0 * T**4)
    c5 = (12.0 * d - 6.0 * v0 * T - a0 * t2) / (2.0 * T**5)
    m = t if (t != t or t >= 0.0) else 0.0  # np.clip(t, 0, T): minimum(maximum(t, 0), T), NaN kept
    tau = m if (m != m or m <= T) else T
    pos = p0 + tau * (v0 + tau * (0.5 * a0 + tau * (c3 + tau * (c4 + tau * c5))))
    vel = v0 + tau * (a0 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5)))
    acc = a0 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5))
    if t >= T:
        return p1, 0.0, 0.0
    if t < 0.0:
        return pos, v0, a0
    return pos, vel, acc


def _descent_one(desc: refs.LandingDescent, t: float) -> tuple[float, float, float]:
    """A B = 1 :class:`companion.control.reference.LandingDescent` at ``t`` on floats (eq. 33 via
    :func:`companion.control.reference.sigmoid_descent`, then the sink), as numpy computes it."""
    h0 = float(desc.h0_m)  # type: ignore[arg-type]
    dh = float(desc.hf_m) - h0  # type: ignore[arg-type]
    kappa = 12.0 / float(desc.dt_s)  # type: ignore[arg-type]
    x = kappa * (t - float(np.ravel(desc.t0_s)[0])) - 6.0
    th = float(np.tanh(0.5 * x))  # numpy's tanh (not libm's) as on the arrays
    s = 0.5 * (1.0 + th)
    s1 = 0.25 * (1.0 - th * th)
    sig = (h0 + dh * s, dh * kappa * s1, dh * kappa * kappa * s1 * (1.0 - 2.0 * s))
    tc = float(np.ravel(desc.sink_start_s)[0])
    if not t > tc:
        return sig
    a = float(np.ravel(desc._a)[0])
    r0 = float(np.ravel(desc._rc)[0])
    t_ramp = float(np.ravel(desc._t_ramp)[0])
    r_end = float(np.ravel(desc._r_end)[0])
    d = t - tc
    tau = d if (d != d or d >= 0.0) else 0.0  # np.maximum(t - tc, 0)
    tr = tau if (tau != tau or tau <= t_ramp) else t_ramp  # np.minimum(tau, t_ramp)
    h = float(np.ravel(desc._hc)[0]) + r0 * tr - 0.5 * a * tr * tr + r_end * (tau - tr)
    if tau < t_ramp:
        return h, r0 - a * tau, -a
    return h, r_end, 0.0


def _deck_mean_one(proc: Any, t: float, pad_pos_ned_m: np.ndarray, deck_ok: np.ndarray) -> None:
    """:meth:`companion.procedure.LandingProcedure.update_deck_mean` at B = 1 in floats (the
    same operations)."""
    if not bool(np.ravel(deck_ok)[0]):
        return
    px, py, pz = np.ravel(np.asarray(pad_pos_ned_m, dtype=float)).tolist()
    ds = -pz - proc.p.pad_above_deck_m
    dm = float(proc.deck_mean[0])
    new = math.isnan(dm)
    d = t - (t if new else float(proc.deck_mean_t[0]))
    d = d if (d != d or d >= 0.0) else 0.0  # np.clip(d, 0, 1)
    dt = d if (d != d or d <= 1.0) else 1.0
    x = dt / proc.p.deck_mean_time_constant_s
    gain = x if (x != x or x < 1.0) else 1.0  # np.minimum(1.0, x)
    proc.deck_mean[0] = ds if new else dm + (ds - dm) * gain
    proc.deck_mean_t[0] = t
    proc.pad_xy[0, 0] = px
    proc.pad_xy[0, 1] = py


__all__ = ["PHASES", "_CLIMBING", "_CODE", "_DESCEND", "_HOLD", "_LIVE", "_PREFLIGHT_TRANSFER_OFF",
           "_TOUCHDOWN", "_TRACKING", "_deck_mean_one", "_descent_one", "_mask", "_quintic_one"]
