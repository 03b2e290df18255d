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
  as ``mu_s + slipping (mu_k - mu_s)`` (over ``k_t``) instead of a ``where``;
- in the world the kernel's buffers leave the cache between steps, so fewer and smaller arrays
  count as much as fewer calls: the cross products' six products from slices of a (5, 4, B)
  array holding the components 0, 1, 2, 0, 1 (a ``take`` on (3, 4, B) costs a few
  multiplications), the sums over the four feet as two additions (not ``add.reduce``), and one
  scratch array shared by stages whose arrays never live at once.

Same law, same state, another order of the floating-point operations:
``tests/sitl_bridge/test_ship_kernel.py`` holds it to the reference at 1e-9 over many steps of
sticking, slipping and lifting feet. The paper's level pad never comes here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sitl_bridge.gear import GearContact
from sitl_bridge.ship_gear import StickSlip

__all__ = ["FusedShipContact"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_CROSS_A = np.array([1, 2, 0, 2, 0, 1], dtype=np.intp)  # a x b = a[A[:3]] b[B[:3]] - a[A[3:]] b[B[3:]]
_CROSS_B = np.array([2, 0, 1, 1, 2, 0], dtype=np.intp)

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
        # (index 3 j + c = M[c, j]), into rows 0..2 of o5 (step)
        g = np.zeros((12, 9))
        for c in range(3):
            for f in range(4):
                for j in range(3):
                    g[4 * c + f, 3 * j + c] = feet[f, j]
        self._gmat = g
        self._lev_src: Array | None = None
        self._lev_col = np.zeros((3, 1))
        self._k, self._c = gear.stiffness_n_m, gear.damping_n_s_m
        self._r2 = gear.params.pad_radius_m ** 2
        kt = stick.kt
        self._mus_kt, self._dmu_kt = stick.mu_s / kt, (stick.mu_k - stick.mu_s) / kt  # mu / k_t by slipping (0/1)
        self._muk_kt = stick.mu_k / kt
        # scratch shared by stages whose arrays do not live at once (a smaller working set in
        # the cache): sc holds qq2 and qq, then w6 and e6, then p6; g5 then t33 and wn6
        sc = np.empty((30, b))
        self._qq2, self._qq, self._w6, self._e6 = sc[0:20], sc[20:30], sc[0:6], sc[6:12]
        self._p6 = sc[0:24].reshape(6, 4, b)
        self._g5 = np.empty((5, 3, b))
        g15 = self._g5.reshape(15, b)
        self._t33, self._wn6 = g15[0:9].reshape(3, 3, b), g15[9:15]
        self._y5 = np.empty((5, 3, b))
        self._vp = np.empty((3, b))
        self._dp = np.empty((3, b))
        self._b1 = np.empty(b)
        self._b1b = np.empty(b)
        self._wn = np.empty((3, b))
        # a cross product's six products by slices, not by a take (slow on (3, 4, B)): the
        # components 0, 1, 2, 0, 1 of a (5, 4, B) array; rows 1..3 are the components j and
        # rows 2..4 the components k of (j, k) = (1, 2), (2, 0), (0, 1)
        self._o5 = np.empty((5, 4, b))  # the feet's offsets in the pad's axes, components 0, 1, 2, 0, 1
        self._f5 = np.empty((5, 4, b))  # the feet's forces in the pad's axes, the same
        self._t32 = np.empty((3, 2, b))
        self._d2 = np.empty((2, b))
        self._a2 = np.empty((2, b), dtype=bool)
        self._vf = np.empty((3, 4, b))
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
        g5, y5 = self._g5, self._y5
        sub(x[0:3], cm_pos, out=g5[0])
        sub(x[3:6], cm_vel, out=g5[1])
        x[6:10].take(self._qq_idx, 0, self._qq2, "clip")
        mul(self._qq2[:10], self._qq2[10:], out=self._qq)
        np.matmul(self._cmat_t, self._qq, out=g5[2:5].reshape(9, -1))
        # y5[0] = e, y5[1] = R^T (v - V), y5[2 + j, c] = (R^T R_b)[c, j] = M[c, j]
        np.einsum("ijb,cib->cjb", rot, g5, out=y5)
        e, mt = y5[0], y5[2:5]
        vp, dp, w6, e6 = self._vp, self._dp, self._w6, self._e6
        w_frd.take(_CROSS_A, 0, w6)  # vp = R^T (v - V) - w_b x e, the six products in one call
        e.take(_CROSS_B, 0, e6)
        mul(w6, e6, out=e6)
        sub(y5[1], e6[0:3], out=vp)
        add(vp, e6[3:6], out=vp)
        if lever_frd_m is not self._lev_src:
            self._lev_src = lever_frd_m
            self._lev_col[:, 0] = lever_frd_m
        sub(e, self._lev_col, out=dp)
        vf, t4, o5, f5, t32 = self._vf, self._t4, self._o5, self._f5, self._t32
        np.matmul(self._gmat, mt.reshape(9, -1), out=o5[0:3].reshape(12, -1))  # the feet's offsets, pad axes
        o5[3:5] = o5[0:2]
        off = o5[0:3]
        wn, t33 = self._wn, self._t33  # the relative rate in the pad's axes: M omega - w_b
        mul(mt, x[10:13][:, None, :], out=t33)
        add(t33[0], t33[1], out=wn)
        add(wn, t33[2], out=wn)
        sub(wn, w_frd, out=wn)
        wn6, p6 = self._wn6, self._p6  # the feet's velocity relative to the deck: vp + wn x off
        wn.take(_CROSS_A, 0, wn6)
        mul(wn6[0:3, None, :], o5[2:5], out=p6[0:3])
        mul(wn6[3:6, None, :], o5[1:4], out=p6[3:6])
        sub(p6[0:3], p6[3:6], out=vf)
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
        f = f5[0:3]
        self._friction(n, vf[0:2], act, f5[0:2])
        np.negative(n, out=f5[2])
        add(f[:, 0:2], f[:, 2:4], out=t32)  # the sums over the four feet as two additions
        add(t32[:, 0], t32[:, 1], out=self._fp)
        f5[3:5] = f5[0:2]  # the moment about the centre of mass, pad axes: off[j] f[k] - off[k] f[j]
        mul(o5[1:4], f5[2:5], out=p6[3:6])
        mul(o5[2:5], f5[1:4], out=p6[0:3])
        sub(p6[3:6], p6[0:3], out=p6[3:6])
        add(p6[3:6, 0:2], p6[3:6, 2:4], out=t32)
        add(t32[:, 0], t32[:, 1], out=self._mn)
        mul(mt, self._mn[None, :, :], out=t33)  # into FRD: M^T m
        add(t33[:, 0], t33[:, 1], out=moment_out)
        add(moment_out, t33[:, 2], out=moment_out)
        np.einsum("ijb,jb->ib", rot, self._fp, out=force_out)
        d2, a2 = self._d2, self._a2  # the deepest foot and "any foot touching", by pairs
        np.maximum(delta[0:2], delta[2:4], out=d2)
        np.maximum(d2[0], d2[1], out=b1)
        pen = np.where(on, b1, -np.inf)
        np.logical_or(act[0:2], act[2:4], out=a2)
        return np.logical_or(a2[0], a2[1]), pen, vp[2].copy()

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
        mul(slipping, self._dmu_kt, out=lim)  # mu / k_t by the state
        add(lim, self._mus_kt, out=lim)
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
