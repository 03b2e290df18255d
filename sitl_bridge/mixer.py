"""The quadrotor's rotor geometry and control allocation (:class:`Mixer`).

Motor numbering and spin directions are PX4's (and ArduPilot's, identical for these frames),
seen from above; CCW = counter-clockwise seen from above:

* quad-X (``rotor_configuration: x``): 1 front-right CCW, 2 rear-left CCW, 3 front-left CW,
  4 rear-right CW, on the diagonals at ``l`` from the centre (x = +-l/sqrt2, y = +-l/sqrt2).
* plus (``plus``): 1 right CCW, 2 left CCW, 3 front CW, 4 rear CW.

The moments follow from the geometry: a rotor at ``r_i = (x_i, y_i, 0)`` (FRD) pushing
``-T_i e3`` gives ``r_i x (-T_i e3) = (-y_i T_i, x_i T_i, 0)``; a rotor spinning CCW seen from
above is driven by a torque along -z (up), so the body feels ``+k_d w_i^2`` about +z (yaw
right): ``s_i = +1`` for CCW, -1 for CW. Hence the allocation ``[T, Mx, My, Mz] = A w^2``::

    A = [[k_l, ...], [-k_l y_i], [k_l x_i], [k_d s_i]]

which for quad-X reproduces PX4's mixer signs (motor 1: roll -, pitch +, yaw +). Rotor thrust
is ``k_l w_i^2`` (along -z body), reaction torque ``k_d w_i^2``. Re-exported by
:mod:`sitl_bridge.vehicle`.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.params import VehicleParams

__all__ = ["Mixer"]

Array = NDArray[np.float64]


class Mixer:
    """Control allocation of the quadrotor, derived from its geometry (module docstring).

    Attributes:
        positions_frd_m: (4, 3) rotor positions in body FRD (PX4 motor order).
        spin_ccw: (4,) +1 for a rotor spinning CCW seen from above, -1 for CW.
        allocation: (4, 4) ``[T, Mx, My, Mz] = allocation @ w^2`` (N, N m; w in rad/s).
        allocation_inv: its inverse.
        rotor_speed_min_rad_s, rotor_speed_max_rad_s: armed idle and top rotor speeds.
    """

    def __init__(self, params: VehicleParams) -> None:
        arm = params.arm_length_m
        if params.rotor_configuration == "x":
            ang = np.radians([45.0, -135.0, -45.0, 135.0])  # from forward, positive to the right
        else:  # plus
            ang = np.radians([90.0, -90.0, 0.0, 180.0])
        pos = np.stack([arm * np.cos(ang), arm * np.sin(ang), np.zeros(4)], axis=1)
        pos[np.abs(pos) < 1e-15] = 0.0
        self.positions_frd_m: Array = pos
        self.spin_ccw: Array = np.array([1.0, 1.0, -1.0, -1.0])
        kl, kd = params.lift_factor_n_s2, params.drag_factor_n_m_s2
        self.allocation: Array = np.vstack([
            np.full(4, kl), -kl * pos[:, 1], kl * pos[:, 0], kd * self.spin_ccw])
        self.allocation_inv: Array = cast(Array, np.linalg.inv(self.allocation))
        self.rotor_speed_min_rad_s = float(params.rotor_speed_min_rad_s)
        self.rotor_speed_max_rad_s = float(params.rotor_speed_max_rad_s)
        self.params = params
        for arr in (self.positions_frd_m, self.spin_ccw, self.allocation, self.allocation_inv):
            arr.setflags(write=False)

    def mix(self, thrust_n: ArrayLike, moments_frd_n_m: ArrayLike, *, armed: bool = True,
            desaturate: bool = True) -> Array:
        """Rotor speed commands (..., 4) rad/s for a total thrust (...,) N and moments (..., 3) N m.

        ``w^2 = A^-1 [T, M]``; with ``desaturate`` a command above the top speed lowers all four
        ``w^2`` by the excess (thrust is given up before the moments, as PX4's mixer does at full
        throttle); then clipped to ``[w_min, w_max]`` (armed) or ``[0, w_max]`` and square-rooted.
        """
        t = np.asarray(thrust_n, dtype=float)
        m = np.asarray(moments_frd_n_m, dtype=float)
        u = np.concatenate([t[..., None], m], axis=-1)
        w2 = u @ self.allocation_inv.T
        top = self.rotor_speed_max_rad_s**2
        if desaturate:
            excess = np.maximum(w2.max(axis=-1, keepdims=True) - top, 0.0)
            w2 = w2 - excess
        lo = self.rotor_speed_min_rad_s**2 if armed else 0.0
        return np.sqrt(np.clip(w2, lo, top))

    def unmix(self, rotor_speed_rad_s: ArrayLike) -> tuple[Array, Array]:
        """(thrust_n (...,), moments_frd_n_m (..., 3)) produced by rotor speeds (..., 4) rad/s."""
        w = np.asarray(rotor_speed_rad_s, dtype=float)
        u = (w * w) @ self.allocation.T
        return u[..., 0], u[..., 1:4]

