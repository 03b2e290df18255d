"""The landing gear on the pad: the contact force law (geometry, spring-damper, friction).

Geometry
--------
The gear has four feet at ``r_f = (rho cos a, rho sin a, h_g)`` in body FRD, a = 45, 135, 225,
315 deg (under the quad-X arms), ``rho = foot_radius_m`` and ``h_g = landing_gear_height_m`` (the
vehicle's parameter: the centre of mass is h_g above the feet). The pad is a level disc of radius
``pad_radius_m`` centred at ``(x_c, y_c)`` whose surface is at ``z_pad(t)`` (NED, heaving with the
deck) and moves with ``v_pad`` (heave, plus an optional lateral ship velocity). Outside the disc
is the sea, whose surface is the heave surface of the deck, ``z = -d(t)`` (unit RAO, paper
Section IV.A), ``pad_above_deck_m`` below the pad.

Contact force (spring-damper with regularised Coulomb friction), per foot with penetration
``delta = z_foot - z_pad > 0`` while the centre of mass is over the disc (horizontal distance from
the centre at most ``pad_radius_m``)::

    N = max(0, k delta + c delta'),   delta' = v_foot,z - v_pad,z
    F_t = -mu N v_t / sqrt(|v_t|^2 + v_s^2),   v_t = v_foot,xy - v_pad,xy
    F = (F_t, -N) (NED) at the foot,  M = sum r_f x R^T F (body)

``v_foot = v + R (omega x r_f)``. The friction is regularised (no stiction state): a steady side
load F below mu N makes the gear creep at ``v_s F / sqrt((mu N)^2 - F^2)``, e.g. 1 cm/s under the
paper's 30-kt wind (3.2 N, 44 % of mu N) with ``v_s = 0.02 m/s``; ``v_s`` cannot be much smaller at
1 kHz: the friction acts at the feet, h_g below the centre of mass, and its pitch damping
``mu N / v_s h_g^2 / J`` must stay below 2 / dt for the explicit hold (v_s >= 0.015 m/s). The stiffness gives the static deflection
``static_deflection_m`` under the weight on four feet, ``k = m g / (4 delta_s)``, and the damping
the ratio ``damping_ratio`` of the vertical mode, ``c = 2 zeta sqrt(4 k m) / 4``. Defaults: 3 mm
(vertical mode 57 rad/s) and 1.5. With the force clamped at zero (the pad does not pull) the
coefficient of restitution of this law is 0.30 / 0.21 / 0.14 / 0.075 / 0.048 at zeta = 0.5 /
0.7 / 1 / 1.5 / 2 (without gravity); 1.5 makes a skid gear that barely bounces unless the rotors
lift it, so that the impulse below is m v_in to within a few % (the paper's measure, m |e_2|,
``../shared/docs/science.md``). An at-rest vehicle rides the heaving pad. The force and moment are evaluated
at the start of each physics step and held over it (stable for these stiffnesses at 1 kHz: the
explicit hold needs zeta > omega h / 4 = 0.014).


:class:`GearContact` evaluates this law in three forms with the same arithmetic: row-major
(:meth:`GearContact.forces`), component-major for the world's hot loop
(:meth:`GearContact.forces_cm`) and generated Python floats for one vehicle
(:meth:`GearContact.forces_scalar`). The events built on it (touchdown, bounce, deck strike,
sea, landed) are :class:`sitl_bridge.contact.PadContact`'s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.errors import ShipLandingError
from companion.frames import rotation_frd_to_ned
from companion.params import VehicleParams, param
from sitl_bridge.vehicle_scalar import _linear_expr
from sitl_bridge.vehicle_tables import quadratic_form_table

__all__ = ["ContactError", "ContactParams", "GearContact"]

Array = NDArray[np.float64]

ScalarForces = Callable[..., tuple[float, float, float, float, float, float, bool, float]]
"""The generated one-vehicle force law (:meth:`GearContact.forces_scalar`)."""


class ContactError(ShipLandingError, ValueError):
    """Bad input to the contact model: the message names the value and its valid range."""


@dataclass(frozen=True)
class ContactParams:
    """The pad, the gear's contact law and the event thresholds (module docstring)."""

    pad_radius_m: float = param("m", default=2.5, gt=0.0, doc="radius of the landing pad disc")
    foot_radius_m: float = param("m", default=0.2, gt=0.0, doc="feet's distance from the body z axis")
    static_deflection_m: float = param("m", default=0.003, gt=0.0, lt=0.1,
                                       doc="gear compression under the weight on a level pad")
    damping_ratio: float = param("-", default=1.5, gt=0.0, le=3.0, doc="of the vertical contact mode")
    friction_coefficient: float = param("-", default=0.6, ge=0.0, doc="Coulomb friction of the feet")
    friction_slip_speed_m_s: float = param("m/s", default=0.02, ge=0.015,
                                           doc="regularisation speed of the friction law")
    static_friction_coefficient: float = param("-", default=0.7, ge=0.0,
                                               doc="stiction limit of the ship's stick-slip friction "
                                                   "(sitl_bridge.ship_gear; ship presets only)")
    stick_deflection_m: float = param("m", default=0.003, gt=0.0, lt=0.1,
                                      doc="tangential gear deflection per m g / 4 of side force (stick-slip)")
    stick_damping_ratio: float = param("-", default=1.0, gt=0.0, le=3.0,
                                       doc="of the tangential mode while sticking (stick-slip)")
    stick_speed_m_s: float = param("m/s", default=0.005, gt=0.0,
                                   doc="a slipping foot sticks again below this speed (stick-slip)")
    release_gap_m: float = param("m", default=0.002, ge=0.0, doc="gap that ends a contact")
    impact_window_s: float = param("s", default=0.3, gt=0.0, doc="duration of an impact at most")
    strike_speed_m_s: float = param("m/s", default=2.0, gt=0.0,
                                    doc="closing speed from which a contact is a deck strike")
    landed_time_s: float = param("s", default=0.5, gt=0.0, doc="continuous contact that means landed")


class GearContact:
    """The gear's contact force law for a batch of B vehicles and their pads (module docstring).

    Holds the law's constants (stiffness, damping, feet) and the buffers of its kernels; the
    contact state and events are :class:`sitl_bridge.contact.PadContact`'s (a subclass).
    """

    def __init__(self, vehicle: VehicleParams, params: ContactParams | None = None, batch: int = 1,
                 pad_center_ne_m: ArrayLike = (0.0, 0.0)) -> None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ContactError(f"batch={batch!r} is out of range: expected an integer >= 1")
        self.vehicle = vehicle
        self.params = p = params or ContactParams()
        self.batch = b = int(batch)
        c = np.asarray(pad_center_ne_m, dtype=float)
        if c.shape not in ((2,), (b, 2)) or not np.all(np.isfinite(c)):
            raise ContactError(f"pad_center_ne_m has shape {c.shape}: expected (2,) or ({b}, 2) finite metres")
        self.pad_center_ne_m = np.array(np.broadcast_to(c, (b, 2)))
        m = vehicle.mass_kg
        self.stiffness_n_m = m * GRAVITY_M_S2 / (4.0 * p.static_deflection_m)
        self.damping_n_s_m = 2.0 * p.damping_ratio * math.sqrt(4.0 * self.stiffness_n_m * m) / 4.0
        ang = np.radians([45.0, 135.0, 225.0, 315.0])
        self.feet_frd_m = np.stack([p.foot_radius_m * np.cos(ang), p.foot_radius_m * np.sin(ang),
                                    np.full(4, vehicle.landing_gear_height_m)], axis=1)
        self.reach_m = float(np.linalg.norm(self.feet_frd_m[0]))
        self._inertia = np.array(vehicle.inertia_kg_m2)
        self.last_penetration_m = np.full((b, 4), -np.inf)
        self.last_max_penetration_m = np.full(b, -np.inf)
        self._build_cm(b)
        self._scalar_forces: ScalarForces | None = None
        # the ship's stick-slip friction (sitl_bridge.ship_gear.StickSlip) in forces_cm instead of
        # the regularised law; None (the paper's pad): the regularised law
        self.stick: Any = None

    # ------------------------------------------------------------------ forces
    def forces(self, pos_ned_m: Array, vel_ned_m_s: Array, q_ned_to_frd: Array, omega_frd_rad_s: Array,
               pad_z_ned_m: Array, pad_vel_ned_m_s: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
        """(force_ned_n (B, 3), moment_frd_n_m (B, 3), touching (B,)) of the pad on the gear.

        Inputs are (B, ...) row-major: position, velocity, attitude, body rates; the pad surface
        z (B,) and the pad velocity (B, 3), NED."""
        p = self.params
        r = rotation_frd_to_ned(q_ned_to_frd)  # (B, 3, 3)
        off = np.einsum("bij,fj->bfi", r, self.feet_frd_m)  # (B, 4, 3) feet offsets in NED
        foot = pos_ned_m[:, None, :] + off
        wxr = np.cross(omega_frd_rad_s[:, None, :], self.feet_frd_m[None, :, :])  # (B, 4, 3) body
        vfoot = vel_ned_m_s[:, None, :] + np.einsum("bij,bfj->bfi", r, wxr)
        dxy = pos_ned_m[:, 0:2] - self.pad_center_ne_m
        on_pad = np.broadcast_to(((dxy * dxy).sum(axis=1) <= p.pad_radius_m**2)[:, None], (self.batch, 4))
        delta = foot[:, :, 2] - pad_z_ned_m[:, None]
        self.last_penetration_m = np.where(on_pad, delta, -np.inf)
        self.last_max_penetration_m = self.last_penetration_m.max(axis=1)
        act = on_pad & (delta > 0.0)
        ddot = vfoot[:, :, 2] - pad_vel_ned_m_s[:, None, 2]
        n = np.where(act, np.maximum(self.stiffness_n_m * delta + self.damping_n_s_m * ddot, 0.0), 0.0)
        vt = vfoot[:, :, 0:2] - pad_vel_ned_m_s[:, None, 0:2]
        ft = (-p.friction_coefficient * n / np.sqrt((vt * vt).sum(axis=2) + p.friction_slip_speed_m_s**2))[:, :, None] * vt
        f = np.concatenate([ft, -n[:, :, None]], axis=2)  # (B, 4, 3) NED
        force = f.sum(axis=1)
        m_ned = np.cross(off, f).sum(axis=1)
        moment = np.einsum("bji,bj->bi", r, m_ned)
        return force, moment, act.any(axis=1)

    def _build_cm(self, b: int) -> None:
        """Tables and buffers of the component-major kernel :meth:`forces_cm`."""
        c = quadratic_form_table()  # (3, 3, 4, 4): R_ab = q^T C_ab q (from companion.frames)
        pairs = [(i, j) for i in range(4) for j in range(i, 4)]
        self._qq_idx = np.array([i for i, _ in pairs] + [j for _, j in pairs], dtype=np.intp)
        cmat = np.zeros((9, len(pairs)))
        for a in range(3):
            for bb in range(3):
                for k, (i, j) in enumerate(pairs):
                    cmat[3 * a + bb, k] = c[a, bb, i, j] * (1.0 if i == j else 2.0)
        self._cmat = cmat
        # feet offsets in NED: off[comp, foot] = sum_j R[comp, j] r_f[foot, j]
        g = np.zeros((12, 9))
        for comp in range(3):
            for f in range(4):
                for j in range(3):
                    g[4 * comp + f, 3 * comp + j] = self.feet_frd_m[f, j]
        self._gmat = g
        self._qq2 = np.empty((20, b))
        self._qq = np.empty((10, b))
        self._r9 = np.empty((9, b))
        self._off = np.empty((3, 4, b))
        self._wn = np.empty((3, b))
        self._r33w = np.empty((3, 3, b))
        self._vf = np.empty((3, 4, b))
        self._t4 = np.empty((4, b))
        self._u4 = np.empty((4, b))
        self._f = np.empty((3, 4, b))
        self._mf = np.empty((3, 4, b))
        self._mn = np.empty((3, b))
        self._on = np.empty(b, dtype=bool)
        self._b1 = np.empty(b)
        self._act = np.empty((4, b), dtype=bool)
        self._delta = np.empty((4, b))

    def forces_cm(self, x: Array, pad_z_ned_m: Array, pad_vel_ned_m_s: Array, force_out: Array,
                  moment_out: Array, rotation_ready: bool = False) -> tuple[NDArray[np.bool_], Array]:
        """Component-major :meth:`forces` for the world's hot loop (same law).

        ``x (17, B)`` state rows; ``pad_z_ned_m (B,)``; ``pad_vel_ned_m_s (3, B)``. Writes the
        force (3, B) N NED and the moment (3, B) N m FRD; returns (touching (B,), deepest
        penetration over the disc (B,), -inf if none). ``rotation_ready``: the caller has put
        the vehicle's rotation (body to the pad's axes, row-major (9, B)) in ``self._r9`` and
        ``x[6:10]`` is not read (the ship's pad: ``R^T R_b``, :class:`sitl_bridge.ship_pad.ShipContact`)."""
        p = self.params
        mul, add, sub = np.multiply, np.add, np.subtract
        if not rotation_ready:
            q = x[6:10]
            q.take(self._qq_idx, 0, self._qq2, "clip")
            mul(self._qq2[:10], self._qq2[10:], out=self._qq)
            np.matmul(self._cmat, self._qq, out=self._r9)
        off = self._off
        np.matmul(self._gmat, self._r9, out=off.reshape(12, -1))
        r33 = self._r9.reshape(3, 3, -1)
        mul(r33, x[10:13][None, :, :], out=self._r33w)
        add.reduce(self._r33w, axis=1, out=self._wn)  # omega in NED
        wn = self._wn
        vf = self._vf
        t4 = self._t4
        # v_foot = v + omega_ned x off
        for i, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
            mul(wn[j], off[k], out=vf[i])
            mul(wn[k], off[j], out=t4)
            sub(vf[i], t4, out=vf[i])
            add(vf[i], x[3 + i], out=vf[i])
            sub(vf[i], pad_vel_ned_m_s[i], out=vf[i])  # relative to the pad
        # on the disc (centre of mass), penetration of each foot
        b1 = self._b1
        sub(x[0], self.pad_center_ne_m[:, 0], out=b1)
        mul(b1, b1, out=b1)
        on = self._on
        dy = x[1] - self.pad_center_ne_m[:, 1]
        add(b1, dy * dy, out=b1)
        np.less_equal(b1, p.pad_radius_m**2, out=on)
        delta = self._delta
        add(off[2], x[2], out=delta)
        sub(delta, pad_z_ned_m, out=delta)
        act = self._act
        np.greater(delta, 0.0, out=act)
        np.logical_and(act, on, out=act)
        n = self._u4
        mul(delta, self.stiffness_n_m, out=n)
        mul(vf[2], self.damping_n_s_m, out=t4)
        add(n, t4, out=n)
        np.maximum(n, 0.0, out=n)
        mul(n, act, out=n)
        # friction
        f = self._f
        if self.stick is not None:  # the ship's stick-slip state (sitl_bridge.ship_gear)
            self.stick.friction_into_pair(n, vf[0:2], act, f[0:2])
            return self._sum_cm(f, n, off, r33, delta, on, force_out, moment_out)
        mul(vf[0], vf[0], out=t4)
        mul(vf[1], vf[1], out=f[2])
        add(t4, f[2], out=t4)
        add(t4, p.friction_slip_speed_m_s**2, out=t4)
        np.sqrt(t4, out=t4)
        np.divide(n, t4, out=t4)
        mul(t4, -p.friction_coefficient, out=t4)
        mul(t4, vf[0], out=f[0])
        mul(t4, vf[1], out=f[1])
        return self._sum_cm(f, n, off, r33, delta, on, force_out, moment_out)

    def _sum_cm(self, f: Array, n: Array, off: Array, r33: Array, delta: Array, on: NDArray[np.bool_],
                force_out: Array, moment_out: Array) -> tuple[NDArray[np.bool_], Array]:
        """The end of :meth:`forces_cm`: the feet's forces summed, their moment in body axes."""
        mul, sub, add = np.multiply, np.subtract, np.add
        t4, act = self._t4, self._act
        np.negative(n, out=f[2])
        add.reduce(f, axis=1, out=force_out)
        # moment about the centre of mass: off x F (NED), then into FRD: R^T m
        mf = self._mf
        for i, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
            mul(off[j], f[k], out=mf[i])
            mul(off[k], f[j], out=t4)
            sub(mf[i], t4, out=mf[i])
        add.reduce(mf, axis=1, out=self._mn)
        mul(r33, self._mn[:, None, :], out=self._r33w)
        add.reduce(self._r33w, axis=0, out=moment_out)
        pen = np.where(on, delta.max(axis=0), -np.inf)
        return cast(NDArray[np.bool_], act.any(axis=0)), pen

    def _build_scalar(self) -> ScalarForces:
        """Generate the one-vehicle (Python floats) form of :meth:`forces_cm` (same law)."""
        p = self.params
        pairs = [(i, j) for i in range(4) for j in range(i, 4)]
        L = ["def _forces(xs, pz, pvx, pvy, pvz):",
             "    px, py, pzv, vx, vy, vz, q0, q1, q2, q3, w0, w1, w2 = xs[0:13]"]
        for k, (i, j) in enumerate(pairs):
            L.append(f"    p{k} = q{i} * q{j}")
        names = tuple(f"p{k}" for k in range(len(pairs)))
        for r in range(9):
            L.append(f"    R{r} = {_linear_expr(self._cmat[r], names)}")
        L.append("    wx = R0 * w0 + R1 * w1 + R2 * w2")
        L.append("    wy = R3 * w0 + R4 * w1 + R5 * w2")
        L.append("    wz = R6 * w0 + R7 * w1 + R8 * w2")
        cx, cy = (float(v) for v in self.pad_center_ne_m[0])
        L.append(f"    dx = px - {cx!r}")
        L.append(f"    dy = py - {cy!r}")
        L.append(f"    on = dx * dx + dy * dy <= {p.pad_radius_m**2!r}")
        L.append("    fx = fy = fz = mx = my = mz = 0.0")
        L.append("    pen = -1e300")
        L.append("    touching = False")
        L.append("    if not on:")
        L.append("        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, float('-inf')")
        k_, c_, mu, vs2 = self.stiffness_n_m, self.damping_n_s_m, p.friction_coefficient, p.friction_slip_speed_m_s**2
        for f in range(4):
            rx, ry, rz = (float(v) for v in self.feet_frd_m[f])
            L.append(f"    ox = R0 * {rx!r} + R1 * {ry!r} + R2 * {rz!r}")
            L.append(f"    oy = R3 * {rx!r} + R4 * {ry!r} + R5 * {rz!r}")
            L.append(f"    oz = R6 * {rx!r} + R7 * {ry!r} + R8 * {rz!r}")
            L.append("    d = (oz + pzv) - pz")
            L.append("    if d > pen:")
            L.append("        pen = d")
            L.append("    if d > 0.0:")
            L.append("        touching = True")
            L.append("        ux = ((wy * oz - wz * oy) + vx) - pvx")
            L.append("        uy = ((wz * ox - wx * oz) + vy) - pvy")
            L.append("        uz = ((wx * oy - wy * ox) + vz) - pvz")
            L.append(f"        n = d * {k_!r} + uz * {c_!r}")
            L.append("        if n > 0.0:")
            L.append(f"            s = (n / ((ux * ux + uy * uy) + {vs2!r}) ** 0.5) * {-mu!r}")
            L.append("            gx = s * ux")
            L.append("            gy = s * uy")
            L.append("            gz = -n")
            L.append("            fx += gx")
            L.append("            fy += gy")
            L.append("            fz += gz")
            L.append("            mx += oy * gz - oz * gy")
            L.append("            my += oz * gx - ox * gz")
            L.append("            mz += ox * gy - oy * gx")
        L.append("    bx = R0 * mx + R3 * my + R6 * mz")
        L.append("    by = R1 * mx + R4 * my + R7 * mz")
        L.append("    bz = R2 * mx + R5 * my + R8 * mz")
        L.append("    return fx, fy, fz, bx, by, bz, touching, pen")
        src = "\n".join(L) + "\n"
        ns: dict[str, Any] = {}
        exec(compile(src, "<sitl_bridge.contact scalar forces>", "exec"), ns)  # noqa: S102
        fn: ScalarForces = ns["_forces"]
        return fn

    def forces_scalar(self, xs: list[float], pad_z_ned_m: float, pad_vel_ned_m_s: tuple[float, float, float]
                      ) -> tuple[float, float, float, float, float, float, bool, float]:
        """One vehicle (member 0) on Python floats: (force NED x3, moment FRD x3, touching,
        deepest penetration). Same law as :meth:`forces_cm`."""
        if self._scalar_forces is None:
            self._scalar_forces = self._build_scalar()
        return self._scalar_forces(xs, pad_z_ned_m, pad_vel_ned_m_s[0], pad_vel_ned_m_s[1], pad_vel_ned_m_s[2])
