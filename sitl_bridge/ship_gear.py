"""The gear on the ship's pad: the stick-slip friction state, and one vehicle's contact in one
generated function.

Stick-slip friction (ship presets only)
---------------------------------------
The level pad's regularised Coulomb law (:mod:`sitl_bridge.gear`) has no stiction: under a
steady side load below ``mu N`` the gear creeps at ``v_s F / sqrt((mu N)^2 - F^2)`` (a vehicle
resting on a ship making 15 kn crept about 0.9 m aft under 3-4 N of apparent-wind drag against
``mu N = 7.4 N``). On a ship underway (every preset but ``paper``) each foot carries instead the
elasto-plastic bristle state of the reset-integrator model (D. A. Haessig and B. Friedland,
"On the modeling and simulation of friction", ASME J. Dyn. Syst. Meas. Control 113 (1991)
354-362; the same spring-anchor idea as Dahl's model and the elasto-plastic model of Dupont et
al., IEEE TAC 47 (2002) 787-792): a tangential deflection ``s`` (m, in the pad's axes) of the
foot from its anchor on the deck. Per physics step, with ``u`` the foot's tangential velocity
relative to the deck and ``N`` its normal force::

    s* = s + u dt
    slipping before: slip on while |k_t s*| > mu_k N or |u| > v_st, else stick
    sticking before: slip if |k_t s*| > mu_s N, else stick
    slip:  s = s* mu_k N / |k_t s*|,  F_t = -k_t s     (|F_t| = mu_k N: Coulomb)
    stick: s = s*,  F_t = -(k_t s + c_t u)

``k_t = m g / (4 stick_deflection_m)`` per foot (default 3 mm: the vertical stiffness; the
translational mode at 57 rad/s and the pitch mode through the feet, ``h_g`` below the centre of
mass, at about 106 rad/s, both well inside the explicit hold at 1 kHz) and
``c_t = 2 zeta_t sqrt(4 k_t m) / 4`` (``stick_damping_ratio``, default 1); a slipping foot
sticks again once slower than ``v_st`` (``stick_speed_m_s``, default 5 mm/s: Karnopp's
dead band, D. Karnopp, ASME J. Dyn. Syst. Meas. Control 107 (1985) 100-103, so that a small
wobble of the normal force does not re-stick a sliding foot). A foot off the pad,
or not touching, has no deflection. So a vehicle at rest stays put under any side force below
``mu_s N`` (``static_friction_coefficient``, default 0.7) with a deflection of at most
``mu_s N / k_t`` (about 2 mm) and slides above it against ``mu_k N`` (``friction_coefficient``);
``tests/sitl_bridge/test_ship_gear.py`` checks it against the closed form of a block on an
accelerating plane. The paper's level pad (``ship="paper"``) keeps the regularised law bit for bit.

One vehicle (B = 1)
-------------------
:func:`build_one_contact` generates, for a ship, its pad's lever arm and the gear, one Python
function that makes the pad's frame at a step from the ship's motions and its mean track
(the formulas of :func:`sitl_bridge.ship_pad.pad_contact_rows_one`), transforms the vehicle into
it, evaluates the gear's law with the stick-slip friction and returns the force (NED) and moment
(body FRD). It is a shorter route to the same quantities as
:meth:`sitl_bridge.ship_pad.ShipContact.forces_cm` (the reference, numpy), which the tests hold it
to: the vehicle relative to the centre of motion in the deck's axes ``e = R^T (x - P)``, its
position over the pad ``e - l`` and velocity ``R^T (v - V) - w_b x e`` (``w_b`` the deck's body
rates), the attitude relative to the deck as the matrix ``R^T R_b`` (no quaternion).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.constants import GRAVITY_M_S2
from companion.params import VehicleParams
from sitl_bridge.gear import ContactParams
from sitl_bridge.ship import ShipTrack

__all__ = ["OneContact", "StickSlip", "build_one_contact", "stick_constants"]

Array = NDArray[np.float64]

OneContact = Callable[..., tuple[float, float, float, float, float, float, bool, float, float]]
"""``f(xs, t_s, val, der, state) -> (force NED x3, moment FRD x3, touching, deepest
penetration, closing speed)``; ``state``: the 12 floats of the stick-slip state (s_x, s_y of the
four feet, then their slipping flags 0/1), updated in place."""


def stick_constants(vehicle: VehicleParams, params: ContactParams) -> tuple[float, float, float, float]:
    """(k_t N/m, c_t N s/m per foot, mu_s, mu_k) of the stick-slip law (module docstring)."""
    m = vehicle.mass_kg
    kt = m * GRAVITY_M_S2 / (4.0 * params.stick_deflection_m)
    ct = 2.0 * params.stick_damping_ratio * math.sqrt(4.0 * kt * m) / 4.0
    return kt, ct, params.static_friction_coefficient, params.friction_coefficient


class StickSlip:
    """The stick-slip friction of B vehicles' four feet, component-major (module docstring).

    :meth:`friction` is the batch form of the law (the reference the one-vehicle function is
    held to); the state is ``s`` (2, 4, B) m in the pad's axes and ``slipping`` (4, B)."""

    def __init__(self, vehicle: VehicleParams, params: ContactParams, batch: int, dt_s: float) -> None:
        self.kt, self.ct, self.mu_s, self.mu_k = stick_constants(vehicle, params)
        self.vs2 = params.stick_speed_m_s**2
        self.dt_s = float(dt_s)
        self.s = np.zeros((2, 4, batch))
        self.slipping = np.zeros((4, batch), dtype=bool)
        self._bufs: tuple[NDArray[Any], ...] | None = None  # friction_into_pair's work buffers

    def friction(self, n: Array, ux: Array, uy: Array, touching: NDArray[np.bool_]) -> tuple[Array, Array]:
        """The tangential force (F_x, F_y) (4, B) on each foot from its normal force ``n``, its
        tangential velocity relative to the deck (``ux``, ``uy``) and whether it touches
        (4, B); advances the state by one step."""
        gx, gy = np.empty_like(n), np.empty_like(n)
        self.friction_into(n, ux, uy, touching, gx, gy)
        return gx, gy

    def friction_into(self, n: Array, ux: Array, uy: Array, touching: NDArray[np.bool_], gx: Array,
                      gy: Array) -> None:
        """:meth:`friction` written into ``gx``, ``gy``."""
        g2 = np.empty((2,) + n.shape)
        self.friction_into_pair(n, np.stack([ux, uy]), touching, g2)
        gx[...] = g2[0]
        gy[...] = g2[1]

    def friction_into_pair(self, n: Array, u2: Array, touching: NDArray[np.bool_], g2: Array) -> None:
        """:meth:`friction` with the tangential velocity as one (2, 4, B) array ``u2`` (x, y),
        written into ``g2`` (2, 4, B) (the gear's kernel buffers: both components per call)."""
        mul, add = np.multiply, np.add
        s = self.s
        b = self._bufs
        if b is None or b[0].shape != u2.shape:
            sh = u2.shape[1:]
            b = self._bufs = (np.empty(u2.shape), np.empty(sh), np.empty(sh), np.empty(sh),
                              np.empty(sh, dtype=bool), np.empty(sh, dtype=bool), np.empty(sh, dtype=bool))
        t2, e2, tt, ratio, slip, moving, stick = b
        mul(u2, self.dt_s, out=t2)
        add(s, t2, out=s)
        mul(s, touching, out=s)  # a foot not touching has no deflection
        mul(s, s, out=t2)
        add(t2[0], t2[1], out=e2)
        mul(e2, self.kt * self.kt, out=e2)
        lim = mul(n, np.where(self.slipping, self.mu_k, self.mu_s))
        mul(lim, lim, out=lim)
        np.greater(e2, lim, out=slip)
        mul(u2, u2, out=t2)
        add(t2[0], t2[1], out=tt)
        np.greater(tt, self.vs2, out=moving)
        moving &= self.slipping
        np.greater(e2, 0.0, out=stick)
        moving &= stick
        slip |= moving
        slip &= touching
        ratio.fill(1.0)
        np.divide(mul(n, self.mu_k), np.sqrt(e2), out=ratio, where=slip)
        mul(s, ratio, out=s)
        np.logical_not(slip, out=stick)  # sticking feet add the damping
        stick &= touching
        mul(u2, self.ct, out=t2)
        mul(t2, stick, out=t2)
        mul(s, self.kt, out=g2)
        add(g2, t2, out=g2)
        np.negative(g2, out=g2)
        self.slipping[:] = slip


def _stick_lines(f: int, ind: str) -> list[str]:
    """The stick-slip law of foot ``f`` on floats (the operations of :meth:`StickSlip.friction`)."""
    i, j, k = 2 * f, 2 * f + 1, 8 + f
    return [f"{ind}sx = st[{i}] + ux * DT",
            f"{ind}sy = st[{j}] + uy * DT",
            f"{ind}e2 = (sx * sx + sy * sy) * KT2",
            f"{ind}if st[{k}]:",
            f"{ind}    lim = n * MUK",
            f"{ind}    slip = e2 > lim * lim or (ux * ux + uy * uy > VS2 and e2 > 0.0)",
            f"{ind}else:",
            f"{ind}    lim = n * MUS",
            f"{ind}    slip = e2 > lim * lim",
            f"{ind}if slip:",
            f"{ind}    ratio = (n * MUK) / e2 ** 0.5",
            f"{ind}    sx = sx * ratio",
            f"{ind}    sy = sy * ratio",
            f"{ind}    gx = -(KT * sx)",
            f"{ind}    gy = -(KT * sy)",
            f"{ind}    st[{k}] = 1.0",
            f"{ind}else:",
            f"{ind}    gx = -(KT * sx + CT * ux)",
            f"{ind}    gy = -(KT * sy + CT * uy)",
            f"{ind}    st[{k}] = 0.0",
            f"{ind}st[{i}] = sx",
            f"{ind}st[{j}] = sy"]


def build_one_contact(vehicle: VehicleParams, params: ContactParams, feet_frd_m: Array, track: ShipTrack,
                      lever_frd_m: tuple[float, float, float], z_g_m: float, dt_s: float) -> OneContact:
    """The one-vehicle contact with the ship's pad as one generated function (module docstring)."""
    m = vehicle.mass_kg
    k_ = m * GRAVITY_M_S2 / (4.0 * params.static_deflection_m)
    c_ = 2.0 * params.damping_ratio * math.sqrt(4.0 * k_ * m) / 4.0
    kt, ct, mus, muk = stick_constants(vehicle, params)
    u, r, psi00 = track.speed_m_s, track.turn_rate_rad_s, track.course_rad
    n0, e0 = track.start_ne_m
    lx, ly, lz = lever_frd_m
    consts: dict[str, Any] = {"cos": math.cos, "sin": math.sin, "DT": float(dt_s), "KT": kt, "KT2": kt * kt,
                              "CT": ct, "MUS": mus, "MUK": muk, "VS2": params.stick_speed_m_s**2}
    L = ["def _contact(xs, t, v, d, st):",
         "    su, sw, hv, ph, th, yw, _e = v",
         "    sud, swd, hvd, phd, thd, ywd, _d = d",
         "    px, py, pz, vx, vy, vz, qw, qx, qy, qz, w0_, w1_, w2_ = xs[0:13]"]
    if r == 0.0:
        c0, s0 = math.cos(psi00), math.sin(psi00)
        L += [f"    pn = {n0!r} + {u!r} * t * {c0!r}",
              f"    pe = {e0!r} + {u!r} * t * {s0!r}",
              f"    c0 = {c0!r}", f"    s0 = {s0!r}", f"    ps = {psi00!r} + yw",
              f"    vn = {u * c0!r}", f"    ve = {u * s0!r}",
              "    psd = 0.0 + ywd", "    ix = sud", "    iy = swd"]
    else:
        L += [f"    psi0 = {psi00!r} + {r!r} * t", "    c0 = cos(psi0)", "    s0 = sin(psi0)",
              f"    pn = {n0!r} + {u / r!r} * (s0 - {math.sin(psi00)!r})",
              f"    pe = {e0!r} + {u / r!r} * ({math.cos(psi00)!r} - c0)",
              f"    vn = {u!r} * c0", f"    ve = {u!r} * s0", "    ps = psi0 + yw",
              f"    psd = {r!r} + ywd", f"    ix = sud - {r!r} * sw", f"    iy = swd + {r!r} * su"]
    L += ["    cf = cos(ph)", "    sf = sin(ph)", "    ct = cos(th)", "    sn = sin(th)",
          "    cp = cos(ps)", "    sp = sin(ps)",
          "    r00 = cp * ct", "    r01 = cp * sn * sf - sp * cf", "    r02 = cp * sn * cf + sp * sf",
          "    r10 = sp * ct", "    r11 = sp * sn * sf + cp * cf", "    r12 = sp * sn * cf - cp * sf",
          "    r20 = -sn", "    r21 = ct * sf", "    r22 = ct * cf",
          "    b0 = phd - psd * sn", "    b1 = thd * cf + psd * sf * ct", "    b2 = -thd * sf + psd * cf * ct",
          # the vehicle relative to the centre of motion, in the deck's axes
          "    g0 = px - (pn + c0 * su - s0 * sw)",
          "    g1 = py - (pe + s0 * su + c0 * sw)",
          f"    g2 = pz - ({-z_g_m!r} - hv)",
          "    h0 = vx - (vn + c0 * ix - s0 * iy)",
          "    h1 = vy - (ve + s0 * ix + c0 * iy)",
          "    h2 = vz + hvd",
          "    e0 = r00 * g0 + r10 * g1 + r20 * g2",
          "    e1 = r01 * g0 + r11 * g1 + r21 * g2",
          "    e2_ = r02 * g0 + r12 * g1 + r22 * g2",
          f"    X0 = e0 - {lx!r}", f"    X1 = e1 - {ly!r}", f"    X2 = e2_ - {lz!r}",
          f"    if X0 * X0 + X1 * X1 > {params.pad_radius_m**2!r}:",
          "        st[:] = ZERO12",
          "        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, float('-inf'), 0.0",
          "    U0 = (r00 * h0 + r10 * h1 + r20 * h2) - (b1 * e2_ - b2 * e1)",
          "    U1 = (r01 * h0 + r11 * h1 + r21 * h2) - (b2 * e0 - b0 * e2_)",
          "    U2 = (r02 * h0 + r12 * h1 + r22 * h2) - (b0 * e1 - b1 * e0)",
          # the vehicle's rotation (body FRD to NED), then relative to the deck: R^T R_b
          "    c00 = 1.0 - 2.0 * (qy * qy + qz * qz)", "    c01 = 2.0 * (qx * qy - qw * qz)",
          "    c02 = 2.0 * (qx * qz + qw * qy)", "    c10 = 2.0 * (qx * qy + qw * qz)",
          "    c11 = 1.0 - 2.0 * (qx * qx + qz * qz)", "    c12 = 2.0 * (qy * qz - qw * qx)",
          "    c20 = 2.0 * (qx * qz - qw * qy)", "    c21 = 2.0 * (qy * qz + qw * qx)",
          "    c22 = 1.0 - 2.0 * (qx * qx + qy * qy)"]
    for i in range(3):
        for j in range(3):
            L.append(f"    R{i}{j} = r0{i} * c0{j} + r1{i} * c1{j} + r2{i} * c2{j}")
    L += ["    wx = (R00 * w0_ + R01 * w1_ + R02 * w2_) - b0",
          "    wy = (R10 * w0_ + R11 * w1_ + R12 * w2_) - b1",
          "    wz = (R20 * w0_ + R21 * w1_ + R22 * w2_) - b2",
          "    fx = fy = fz = mx = my = mz = 0.0",
          "    pen = -1e300",
          "    touching = False"]
    feet = np.asarray(feet_frd_m, dtype=float)
    a, h = abs(float(feet[0, 0])), float(feet[0, 2])
    square = bool(np.allclose(np.abs(feet[:, 0:2]), a, rtol=1e-12, atol=0.0) and np.all(feet[:, 2] == h))
    if square:  # feet at (+-a, +-a, h): the offsets as sums of three scaled columns
        for i in range(3):
            L += [f"    A{i} = R{i}0 * {a!r}", f"    B{i} = R{i}1 * {a!r}", f"    C{i} = R{i}2 * {h!r}"]
    for f in range(4):
        rx, ry, rz = (float(v) for v in feet[f])
        if square:
            sx_, sy_ = ("+" if rx > 0 else "-"), ("+" if ry > 0 else "-")
            L += [f"    ox = C0 {sx_} A0 {sy_} B0", f"    oy = C1 {sx_} A1 {sy_} B1", f"    oz = C2 {sx_} A2 {sy_} B2"]
        else:
            L += [f"    ox = R00 * {rx!r} + R01 * {ry!r} + R02 * {rz!r}",
                  f"    oy = R10 * {rx!r} + R11 * {ry!r} + R12 * {rz!r}",
                  f"    oz = R20 * {rx!r} + R21 * {ry!r} + R22 * {rz!r}"]
        L += ["    dd = oz + X2",
              "    if dd > pen:",
              "        pen = dd",
              "    if dd > 0.0:",
              "        touching = True",
              "        ux = (wy * oz - wz * oy) + U0",
              "        uy = (wz * ox - wx * oz) + U1",
              "        uz = (wx * oy - wy * ox) + U2",
              f"        n = dd * {k_!r} + uz * {c_!r}",
              "        if n < 0.0:",
              "            n = 0.0"]
        L += _stick_lines(f, "        ")
        L += ["        fx += gx", "        fy += gy", "        fz -= n",
              "        mx += oy * -n - oz * gy", "        my += oz * gx - ox * -n", "        mz += ox * gy - oy * gx",
              "    else:",
              f"        st[{2 * f}] = st[{2 * f + 1}] = st[{8 + f}] = 0.0"]
    L += ["    bx = R00 * mx + R10 * my + R20 * mz",
          "    by = R01 * mx + R11 * my + R21 * mz",
          "    bz = R02 * mx + R12 * my + R22 * mz",
          "    return (r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz, r20 * fx + r21 * fy + r22 * fz,",
          "            bx, by, bz, touching, pen, U2)"]
    consts["ZERO12"] = [0.0] * 12
    src = "\n".join(L) + "\n"
    # the law's constants as literals (a constant load is cheaper than a global's; repr is exact)
    for name in ("DT", "KT2", "KT", "CT", "MUS", "MUK", "VS2"):
        src = re.sub(rf"\b{name}\b", repr(float(consts[name])), src)
    exec(compile(src, "<sitl_bridge.ship_gear one-vehicle contact>", "exec"), consts)  # noqa: S102
    fn: OneContact = consts["_contact"]
    return fn
