"""The pad's pose for the batch contact over a chunk: the lean, fused form of ``pad_pose``.

:func:`contact_pose` is what the batch contact (:mod:`sitl_bridge.ship_kernel`) reads over a
chunk's K steps: the deck's rotation and body rates and the centre of motion's position and
velocity (the kernel puts the lever arm in itself), by the formulas of
:func:`sitl_bridge.ship_pad.pad_pose` on one (K, B) array (a view of the motions) per component,
with the sines of roll, pitch and the wave yaw as their Taylor polynomials (only the terms the
chunk's largest angle needs: :func:`_n_terms`), the cosines as
``sqrt(1 - sin^2)`` (those angles stay far below ``SMALL_ANGLE_RAD``, 46 deg; beyond it numpy's
functions) and the heading's by the angle sum with the mean course: no transcendental function
of a (K, B) array (the reference takes six, which were 40 % of this pose's time at B = 500).

``tests/sitl_bridge/test_ship_kernel.py`` holds it to :func:`sitl_bridge.ship_pad.pad_pose` at 1e-12.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sitl_bridge.ship import ShipTrack
from sitl_bridge.ship_pad import PadPose

__all__ = ["SMALL_ANGLE_RAD", "PoseBuffers", "contact_pose"]

Array = NDArray[np.float64]

_CROSS = ((1, 2), (2, 0), (0, 1))

SMALL_ANGLE_RAD = 0.8
"""Up to this |angle| :func:`contact_pose` takes the sine as its Taylor polynomial and the cosine
as ``sqrt(1 - sin^2)``; beyond it numpy's sine and cosine."""

_SIN_TAYLOR = tuple((-1.0) ** k / float(np.prod(np.arange(1, 2 * k + 2))) for k in range(8))
"""The coefficients of x, x^3, ..., x^15 of sin x: the remainder is below x^17 / 17! < 1e-16 at
0.8 rad, under the rounding of the sum."""

_TAYLOR_TOL = 0.8 ** 17 / float(np.prod(np.arange(1, 18)))
"""The first omitted term's bound at 0.8 rad (6e-17): :func:`_sin_cos` takes the fewest terms
whose first omitted term at the arrays' largest |angle| stays under it (the same accuracy; at
0.06 rad four terms instead of eight, at 1e-8 rad one)."""


def _n_terms(a_max: float) -> int:
    """How many of :data:`_SIN_TAYLOR`'s terms sin reaches within :data:`_TAYLOR_TOL` up to ``a_max``."""
    for m in range(1, len(_SIN_TAYLOR)):
        if a_max ** (2 * m + 1) * abs(_SIN_TAYLOR[m]) <= _TAYLOR_TOL:
            return m
    return len(_SIN_TAYLOR)


def _sin_cos(a: Array) -> tuple[Array, Array]:
    """(sin a, cos a) of small angles (module docstring): Horner's scheme in a^2 on whole
    arrays costs a third of numpy's sine here."""
    a_max = float(max(a.max(), -a.min())) if a.size else 0.0
    if a_max > SMALL_ANGLE_RAD:
        return np.sin(a), np.cos(a)
    m = _n_terms(a_max)
    if m == 1:  # sin a = a within the tolerance (|a| under 7e-6: head seas' roll and yaw)
        s = np.array(a, dtype=float)
        c = np.empty_like(s)
    else:
        x2 = np.multiply(a, a)
        s = np.full_like(a, _SIN_TAYLOR[m - 1])  # Horner in a^2 from the last term kept
        for coef in _SIN_TAYLOR[m - 2::-1]:
            np.multiply(s, x2, out=s)
            np.add(s, coef, out=s)
        np.multiply(s, a, out=s)
        c = x2
    np.multiply(s, s, out=c)
    np.subtract(1.0, c, out=c)
    np.sqrt(c, out=c)
    return s, c


class PoseBuffers:
    """The output arrays of :func:`contact_pose`, kept from one chunk to the next (at B = 500 a
    chunk's pose is about 2 MB, not allocated again per chunk). A pose made into them is valid
    until the next :func:`contact_pose` into the same buffers."""

    def __init__(self) -> None:
        self._shape: tuple[int, int] | None = None
        self._bufs: dict[str, Array] = {}

    def get(self, k_n: int, b: int) -> dict[str, Array]:
        if self._shape != (k_n, b):
            self._shape = (k_n, b)
            v3 = (k_n, 3, b)
            self._bufs = {"rot": np.empty((k_n, 3, 3, b)), "wb": np.empty(v3), "p": np.empty(v3),
                          "v": np.empty(v3), "euler": np.empty(v3), "nan3": np.full(v3, np.nan),
                          "nan4": np.full((k_n, 4, b), np.nan)}
            for key in ("nan3", "nan4"):
                self._bufs[key].setflags(write=False)
        return self._bufs


def contact_pose(track: ShipTrack, t_s: Array, motion: tuple[Array, Array], lever_frd_m: Array,
                 z_g_m: float, buffers: PoseBuffers | None = None) -> PadPose:
    """The deck's frame for the contact at times ``t_s`` (K,) from the wave motions (values and
    rates (K, 7, B)) (module docstring): the rotation, the body rates, the centre of motion's
    position and velocity, the angles and the lever arm as :func:`sitl_bridge.ship_pad.pad_pose`
    (within 1e-12); the pad's own position and velocity, the NED rate, the acceleration and the
    quaternion are not made (NaN: :class:`sitl_bridge.ship_kernel.FusedShipContact` works from
    the centre of motion). ``buffers``: write the pose into these (:class:`PoseBuffers`)."""
    val, der = motion
    k_n, _, b = val.shape
    o = (buffers or PoseBuffers()).get(k_n, b)
    pos2, vel2, _, psi0 = track.mean(t_s)
    r_turn = track.turn_rate_rad_s
    su, sw, hv, ph, th, yw = (val[:, i] for i in range(6))  # (K, B) views, rows contiguous
    sud, swd, hvd, phd, thd, ywd = (der[:, i] for i in range(6))
    c0, s0 = np.cos(psi0)[:, None], np.sin(psi0)[:, None]
    sf, cf = _sin_cos(ph)
    st, ct = _sin_cos(th)
    sy, cy = _sin_cos(yw)
    cp, sp = c0 * cy - s0 * sy, s0 * cy + c0 * sy  # cos, sin of psi0 + yaw
    straight = r_turn == 0.0  # a straight course: the turn's terms are zero
    psd = ywd if straight else r_turn + ywd
    rot = o["rot"]
    r = [[rot[:, i, j] for j in range(3)] for i in range(3)]
    mul = np.multiply
    stsf, stcf = st * sf, st * cf
    mul(cp, ct, out=r[0][0])
    np.subtract(cp * stsf, sp * cf, out=r[0][1])
    np.add(cp * stcf, sp * sf, out=r[0][2])
    mul(sp, ct, out=r[1][0])
    np.add(sp * stsf, cp * cf, out=r[1][1])
    np.subtract(sp * stcf, cp * sf, out=r[1][2])
    np.negative(st, out=r[2][0])
    mul(ct, sf, out=r[2][1])
    mul(ct, cf, out=r[2][2])
    pct = psd * ct
    wb = o["wb"]
    np.subtract(phd, psd * st, out=wb[:, 0])
    np.add(thd * cf, pct * sf, out=wb[:, 1])
    np.subtract(pct * cf, thd * sf, out=wb[:, 2])
    ix, iy = (sud, swd) if straight else (sud - r_turn * sw, swd + r_turn * su)
    p = o["p"]
    v = o["v"]
    for out, mean, hx, hy in ((p, pos2, su, sw), (v, vel2, ix, iy)):  # mean + Rz(psi0) (x, y)
        mul(c0, hx, out=out[:, 0])
        np.add(out[:, 0], mean[:, 0:1], out=out[:, 0])
        np.subtract(out[:, 0], s0 * hy, out=out[:, 0])
        mul(s0, hx, out=out[:, 1])
        np.add(out[:, 1], mean[:, 1:2], out=out[:, 1])
        np.add(out[:, 1], c0 * hy, out=out[:, 1])
    np.subtract(-z_g_m, hv, out=p[:, 2])
    np.negative(hvd, out=v[:, 2])
    eu = o["euler"]
    eu[:, 0] = ph
    eu[:, 1] = th
    np.add(psi0[:, None], yw, out=eu[:, 2])
    nan3 = o["nan3"]
    return PadPose(
        pos_ned_m=nan3, vel_ned_m_s=nan3, accel_ned_m_s2=nan3, rot_deck_to_ned=rot,
        q_ned_to_deck=o["nan4"], omega_ned_rad_s=nan3, omega_frd_rad_s=wb,
        euler_rad=eu, ship_pos_ned_m=p, ship_vel_ned_m_s=v, eta_m=val[:, 6],
        lever_frd_m=np.array(lever_frd_m, dtype=float),
    )
