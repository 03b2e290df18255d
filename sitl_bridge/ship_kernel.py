"""The gear's contact with the ship's pad for B vehicles as one fused component-major kernel.

:meth:`sitl_bridge.ship_pad.ShipContact.forces_cm_reference` computes the contact in three
stages (the vehicle into the pad's frame, :meth:`sitl_bridge.gear.GearContact.forces_cm` with the
stick-slip friction of :class:`sitl_bridge.ship_gear.StickSlip`, the force back to NED), each with
its own small array operations. At the campaign's B = 500 the cost is the number of numpy calls,
not their size, so :class:`FusedShipContact` makes the same quantities with fewer, larger ones:

- the vehicle relative to the ship's centre of motion, not to the pad: the pose it reads
  (:func:`sitl_bridge.ship_contact_pose.contact_pose`) needs neither the pad's own position and
  velocity nor the NED rate, and the lever arm is a constant subtracted in the deck's axes;
- one product by ``R^T`` (the deck's rotation at the step) of the position and velocity relative
  to the centre of motion and of the vehicle's rotation (its columns), which gives the attitude
  relative to the deck ``M = R^T R_b`` without a second transform;
- the relative rate in the pad's axes as ``M omega - w_b`` (``w_b`` the deck's body rates), the
  reference's ``M (omega - M^T w_b)`` with the product ``M M^T = I`` done;
- the stick-slip law on the same state arrays (``StickSlip.s``, ``.slipping``) with the
  constant factors folded (``|s| > mu N / k_t`` instead of ``|k_t s| > mu N``) and the limit
  picked by a table look-up instead of a ``where``.

Same law, same state, another order of the floating-point operations:
``tests/sitl_bridge/test_ship_kernel.py`` holds it to the reference at 1e-9 over many steps of
sticking, slipping and lifting feet. The paper's level pad never comes here.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from numpy.typing import NDArray

from sitl_bridge.gear import GearContact
from sitl_bridge.ship_gear import StickSlip

__all__ = ["FusedShipContact"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_CROSS = ((1, 2), (2, 0), (0, 1))
_CROSS_A = np.array([1, 2, 0, 2, 0, 1], dtype=np.intp)  # a x b = a[A[:3]] b[B[:3]] - a[A[3:]] b[B[3:]]
_CROSS_B = (2, 0, 1, 1, 2, 0)

class FusedShipContact:
    """The fused contact kernel of B vehicles on their ships' pads (module docstring); it reads
    the gear's constants and advances ``stick``'s state in place."""

    def __init__(self, gear: GearContact, stick: StickSlip, batch: int) -> None:
        b = int(batch)
        self.gear, self.stick, self.batch = gear, stick, b
        feet = gear.feet_frd_m
        # the quadratic form table of the gear, its rows reordered to give R_b^T row-major
        # (row 3 j + m = R_b[m, j]): the columns of R_b as the rows 2..4 of the (5, 3, B) input
        perm = [3 * m + j for j in range(3) for m in range(3)]
        self._cmat_t = np.ascontiguousarray(gear._cmat[perm])
        self._qq_idx = gear._qq_idx
        # feet offsets in the pad's axes, off[c, f] = sum_j M[c, j] r_f[f, j], from M^T row-major
        # (index 3 j + c = M[c, j]), as off6: the offsets' components in the order 2, 0, 1, 1, 2, 0 (the second factors of the
        # cross product w x off: its six products in one multiplication)
        g = np.zeros((24, 9))
        for row, c in enumerate(_CROSS_B):
            for f in range(4):
                for j in range(3):
                    g[4 * row + f, 3 * j + c] = feet[f, j]
        self._gmat6 = g
        self._lev_src: Array | None = None
        self._lev_col = np.zeros((3, 1))
        self._k, self._c = gear.stiffness_n_m, gear.damping_n_s_m
        self._r2 = gear.params.pad_radius_m ** 2
        kt = stick.kt
        self._lim_tab = np.array([stick.mu_s / kt, stick.mu_k / kt])  # by slipping (0/1)
        self._muk_kt = stick.mu_k / kt
        self._g5 = np.empty((5, 3, b))
        self._y5 = np.empty((5, 3, b))
        self._qq2 = np.empty((20, b))
        self._qq = np.empty((10, b))
        self._b3 = np.empty((3, b))
        self._vp = np.empty((3, b))
        self._dp = np.empty((3, b))
        self._b1 = np.empty(b)
        self._b1b = np.empty(b)
        self._wn = np.empty((3, b))
        self._t33 = np.empty((3, 3, b))
        self._off6 = np.empty((6, 4, b))
        self._wn6 = np.empty((6, b))
        self._p6 = np.empty((6, 4, b))
        self._vf = np.empty((3, 4, b))
        self._f = np.empty((3, 4, b))
        self._mf = np.empty((3, 4, b))
        self._t4 = np.empty((4, b))
        self._e2 = np.empty((4, b))
        self._lim = np.empty((4, b))
        self._ratio = np.empty((4, b))
        self._n = np.empty((4, b))
        self._t24 = np.empty((2, 4, b))
        self._delta = np.empty((4, b))
        self._on = np.empty(b, dtype=bool)
        self._act = np.empty((4, b), dtype=bool)
        self._slip = np.empty((4, b), dtype=bool)
        self._mv = np.empty((4, b), dtype=bool)
        self._st = np.empty((4, b), dtype=bool)
        self._fp = np.empty((3, b))
        self._mn = np.empty((3, b))

    def forces(self, x: Array, rot: Array, cm_pos: Array, cm_vel: Array, w_frd: Array, lever_frd_m: Array,
               force_out: Array, moment_out: Array) -> tuple[NDArray[np.bool_], Array, Array]:
        """Force (3, B) NED and moment (3, B) FRD on the vehicles ``x`` (17, B) of the pad at the
        lever arm ``lever_frd_m`` (3,) from the ship's centre of motion, whose position ``cm_pos``
        and velocity ``cm_vel`` (3, B) NED, rotation deck-to-NED ``rot`` (3, 3, B) and body rates
        ``w_frd`` (3, B) are the step's; returns (touching, deepest penetration (-inf off the disc),
        closing speed (B,)), as the reference. In the deck's axes the vehicle is at
        ``e = R^T (x - P)`` from the centre of motion, ``e - l`` from the pad, and moves at
        ``R^T (v - V) - w_b x e`` relative to the deck point there (the pad's ``R^T (x - P_pad)``
        and ``R^T (v - V_pad - w x (x - P_pad))``, with ``P_pad = P + R l``,
        ``V_pad = V + w x R l``)."""
        mul, add, sub = np.multiply, np.add, np.subtract
        g5, y5, b3 = self._g5, self._y5, self._b3
        sub(x[0:3], cm_pos, out=g5[0])
        sub(x[3:6], cm_vel, out=g5[1])
        x[6:10].take(self._qq_idx, 0, self._qq2, "clip")
        mul(self._qq2[:10], self._qq2[10:], out=self._qq)
        np.matmul(self._cmat_t, self._qq, out=g5[2:5].reshape(9, -1))
        # y5[0] = e, y5[1] = R^T (v - V), y5[2 + j, c] = (R^T R_b)[c, j] = M[c, j]
        np.einsum("ijb,cib->cjb", rot, g5, out=y5)
        e, mt = y5[0], y5[2:5]
        vp, dp = self._vp, self._dp
        for i, (j, k) in enumerate(_CROSS):  # vp = R^T (v - V) - w_b x e
            mul(w_frd[j], e[k], out=b3[i])
            mul(w_frd[k], e[j], out=self._b1)
            sub(b3[i], self._b1, out=b3[i])
        sub(y5[1], b3, out=vp)
        if lever_frd_m is not self._lev_src:
            self._lev_src = lever_frd_m
            self._lev_col[:, 0] = lever_frd_m
        sub(e, self._lev_col, out=dp)
        vf, t4, off6 = self._vf, self._t4, self._off6
        np.matmul(self._gmat6, mt.reshape(9, -1), out=off6.reshape(24, -1))
        off = (off6[1], off6[2], off6[0])  # the feet's offsets in the pad's axes, by component
        wn = self._wn  # the relative rate in the pad's axes: M omega - w_b
        mul(mt, x[10:13][:, None, :], out=self._t33)
        add.reduce(self._t33, axis=0, out=wn)
        sub(wn, w_frd, out=wn)
        wn.take(_CROSS_A, 0, self._wn6)  # the feet's velocity relative to the deck: vp + wn x off
        mul(self._wn6[:, None, :], off6, out=self._p6)
        sub(self._p6[:3], self._p6[3:], out=vf)
        add(vf, vp[:, None, :], out=vf)
        on, b1 = self._on, self._b1
        mul(dp[0], dp[0], out=b1)
        mul(dp[1], dp[1], out=self._b1b)
        add(b1, self._b1b, out=b1)
        np.less_equal(b1, self._r2, out=on)
        delta, act = self._delta, self._act
        add(off[2], dp[2][None, :], out=delta)
        np.greater(delta, 0.0, out=act)
        np.logical_and(act, on, out=act)
        n = self._n
        mul(delta, self._k, out=n)
        mul(vf[2], self._c, out=t4)
        add(n, t4, out=n)
        np.maximum(n, 0.0, out=n)
        mul(n, act, out=n)
        f = self._f
        self._friction(n, vf[0:2], act, f[0:2])
        np.negative(n, out=f[2])
        add.reduce(f, axis=1, out=self._fp)
        mf = self._mf
        for i, (j, k) in enumerate(_CROSS):  # the moment about the centre of mass, pad axes
            mul(off[j], f[k], out=mf[i])
            mul(off[k], f[j], out=t4)
            sub(mf[i], t4, out=mf[i])
        add.reduce(mf, axis=1, out=self._mn)
        mul(mt, self._mn[None, :, :], out=self._t33)  # into FRD: M^T m
        add.reduce(self._t33, axis=1, out=moment_out)
        np.einsum("ijb,jb->ib", rot, self._fp, out=force_out)
        pen = np.where(on, delta.max(axis=0), -np.inf)
        return cast(BoolArray, act.any(axis=0)), pen, vp[2].copy()

    def _friction(self, n: Array, u2: Array, act: NDArray[np.bool_], g2: Array) -> None:
        """:meth:`sitl_bridge.ship_gear.StickSlip.friction_into_pair` (the same law and state):
        the deflection's length ``|s|`` against ``mu N / k_t``; a foot not touching has ``s = 0``,
        so ``|s| > 0`` also stands for "touching" in the slip test."""
        mul, add = np.multiply, np.add
        st = self.stick
        s, slipping = st.s, st.slipping
        t2, e2, lim, tt, ratio = self._t24, self._e2, self._lim, self._t4, self._ratio
        slip, mv, sk = self._slip, self._mv, self._st
        mul(u2, st.dt_s, out=t2)
        add(s, t2, out=s)
        mul(s, act, out=s)  # a foot not touching has no deflection
        mul(s, s, out=t2)
        add(t2[0], t2[1], out=e2)
        np.sqrt(e2, out=e2)  # |s|
        self._lim_tab.take(slipping.view(np.uint8), out=lim)  # mu / k_t by the state
        mul(lim, n, out=lim)
        np.greater(e2, lim, out=slip)
        mul(u2, u2, out=t2)
        add(t2[0], t2[1], out=tt)
        np.greater(tt, st.vs2, out=mv)
        mv &= slipping  # a slipping foot still moving keeps slipping
        slip |= mv
        np.greater(e2, 0.0, out=sk)
        slip &= sk
        mul(n, self._muk_kt, out=lim)
        ratio.fill(1.0)
        np.divide(lim, e2, out=ratio, where=slip)
        mul(s, ratio, out=s)
        np.logical_not(slip, out=sk)  # sticking feet add the damping
        sk &= act
        mul(u2, sk, out=t2)
        mul(t2, -st.ct, out=t2)
        mul(s, -st.kt, out=g2)
        add(g2, t2, out=g2)
        st.slipping, self._slip = slip, slipping  # the new state; the old array is the next buffer
