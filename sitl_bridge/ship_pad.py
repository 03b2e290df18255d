"""The pad on a moving, rolling, pitching ship: its pose and motion, and the gear's contact with it.

Pose (:func:`pad_pose`). The ship's attitude is ``R = Rz(psi) Ry(theta) Rx(phi)`` (ship FRD to
NED, Z-Y-X as :mod:`companion.frames`) with ``phi`` = roll, ``theta`` = pitch and
``psi = psi_track + yaw``; its body rates follow from the Euler rates
(``p = phi' - psi' sin theta``, ``q = theta' cos phi + psi' sin phi cos theta``,
``r = -theta' sin phi + psi' cos phi cos theta``) and so does their derivative. The centre of
motion is at ``P = (p_track + Rz(psi_track) (surge, sway), -z_G - heave)``; the pad at the lever
arm ``l`` (ship FRD) from it::

    P_pad = P + R l,   V_pad = P' + w x (R l),   A_pad = P'' + a x (R l) + w x (w x (R l))

with ``w = R (p, q, r)`` and ``a = R (p, q, r)'`` in NED. ``tests/sitl_bridge/test_ship_pad.py``
checks V_pad and A_pad against finite differences of P_pad.

Contact (:class:`ShipContact`). The gear's force law (:class:`sitl_bridge.gear.GearContact`) is
that of a level pad at rest; on the ship it is evaluated in the pad's frame: the vehicle's
position, velocity, attitude and body rates relative to the pad (``R^T (x - P_pad)``,
``R^T (v - V_pad - w x (x - P_pad))``, the attitude ``R^T R_b``, ``omega - R_b^T w``), so that each foot's
penetration is its depth below the tilted pad plane and its sliding speed is relative to the
deck point under it; the lowest foot touches first. The force comes back to NED as ``R F``; the
moment is in the vehicle's body axes either way. On a ship the friction is the stick-slip state
of :mod:`sitl_bridge.ship_gear` (``stick_dt_s``; without it the gear's regularised law). For one
vehicle the world runs the whole contact as one generated function
(:func:`sitl_bridge.ship_gear.build_one_contact`, :meth:`ShipContact.set_one`), held to
:meth:`ShipContact.forces_cm` at 1e-9; :func:`pad_contact_rows_one` stays the float reference of
the pad's rows (the tests hold :func:`pad_pose` to it at 1e-12), and the pose is made only when
the contact is evaluated (:meth:`ShipContact.set_source`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.frames import quat_from_euler
from companion.params import VehicleParams
from sitl_bridge.gear import ContactParams, GearContact
from sitl_bridge.ship import ShipTrack
from sitl_bridge.ship_gear import OneContact, StickSlip
from sitl_bridge.ship_kernel import FusedShipContact

__all__ = ["PadPose", "ShipContact", "pad_contact_rows_one", "pad_pose", "pad_pose_one"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PadPose:
    """The pad over K instants for B ships, component-major: vectors (K, 3, B), the rotation
    ship-to-NED (K, 3, 3, B), the quaternion NED-to-deck (K, 4, B), scalars (K, B)."""

    pos_ned_m: Array
    vel_ned_m_s: Array
    accel_ned_m_s2: Array
    rot_deck_to_ned: Array
    q_ned_to_deck: Array
    omega_ned_rad_s: Array
    omega_frd_rad_s: Array
    euler_rad: Array
    ship_pos_ned_m: Array
    ship_vel_ned_m_s: Array
    eta_m: Array
    lever_frd_m: Array | None = None  # the pad's lever arm (3,): the batch contact's frame (ship_kernel)

    def top_z_ned_m(self, radius_m: float) -> Array:
        """(K, B) the highest point of the pad disc (its NED z minimum)."""
        r = self.rot_deck_to_ned
        out: Array = self.pos_ned_m[:, 2] - radius_m * np.sqrt(r[:, 2, 0] ** 2 + r[:, 2, 1] ** 2)
        return out


def _cross(a: Array, b: Array) -> Array:
    """a x b on axis 1 of (K, 3, B) arrays (or axis 0 of (3, B)), by components."""
    if a.ndim == 3:
        a0, a1, a2, b0, b1, b2 = a[:, 0], a[:, 1], a[:, 2], b[:, 0], b[:, 1], b[:, 2]
        ax = 1
    else:
        a0, a1, a2, b0, b1, b2 = a[0], a[1], a[2], b[0], b[1], b[2]
        ax = 0
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=ax)


def pad_pose(track: ShipTrack, t_s: Array, motion: tuple[Array, Array, Array], lever_frd_m: Array,
             z_g_m: float, accelerations: bool = True) -> PadPose:
    """The pad's pose at times ``t_s`` (K,) from the wave motions (values, rates, accelerations,
    each (K, 7, B): surge, sway, heave up, roll, pitch, yaw, eta) (module docstring). Without
    ``accelerations`` (the contact's pose) neither the pad's acceleration nor the deck's
    quaternion is computed (both NaN: :meth:`ShipContact.forces_cm` reads the rotation) and the
    lever arm's rotation is a sum of three columns (within 1e-15 of the full pose's product);
    every other field is the full pose's, bit for bit."""
    val, der, dd = motion
    pos2, vel2, acc2, psi0 = track.mean(t_s)
    r_turn = track.turn_rate_rad_s
    su, sw, hv, ph, th, yw = (val[:, i] for i in range(6))
    sud, swd, hvd, phd, thd, ywd = (der[:, i] for i in range(6))
    sudd, swdd, hvdd, phdd, thdd, ywdd = (dd[:, i] for i in range(6))
    c0, s0 = np.cos(psi0)[:, None], np.sin(psi0)[:, None]
    ps = psi0[:, None] + yw
    psd, psdd = r_turn + ywd, ywdd
    cf, sf, ct, st, cp, sp = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    rot = np.empty(val.shape[:1] + (3, 3) + val.shape[2:])
    rot[:, 0, 0] = cp * ct
    rot[:, 0, 1] = cp * st * sf - sp * cf
    rot[:, 0, 2] = cp * st * cf + sp * sf
    rot[:, 1, 0] = sp * ct
    rot[:, 1, 1] = sp * st * sf + cp * cf
    rot[:, 1, 2] = sp * st * cf - cp * sf
    rot[:, 2, 0] = -st
    rot[:, 2, 1] = ct * sf
    rot[:, 2, 2] = ct * cf
    wb = np.stack([phd - psd * st, thd * cf + psd * sf * ct, -thd * sf + psd * cf * ct], axis=1)
    w_ned = np.einsum("kijb,kjb->kib", rot, wb)
    ix, iy = sud - r_turn * sw, swd + r_turn * su
    p = np.stack([pos2[:, 0:1] + c0 * su - s0 * sw, pos2[:, 1:2] + s0 * su + c0 * sw, -z_g_m - hv], axis=1)
    v = np.stack([vel2[:, 0:1] + c0 * ix - s0 * iy, vel2[:, 1:2] + s0 * ix + c0 * iy, -hvd], axis=1)
    lev = np.asarray(lever_frd_m, dtype=float)
    if not accelerations:
        rho_c = rot[:, :, 0] * lev[0] + rot[:, :, 1] * lev[1] + rot[:, :, 2] * lev[2]
        nan = np.full(p.shape, np.nan)
        return PadPose(
            pos_ned_m=p + rho_c, vel_ned_m_s=v + _cross(w_ned, rho_c), accel_ned_m_s2=nan,
            rot_deck_to_ned=rot, q_ned_to_deck=np.full((p.shape[0], 4) + p.shape[2:], np.nan),
            omega_ned_rad_s=w_ned, omega_frd_rad_s=wb, euler_rad=np.stack([ph, th, ps], axis=1),
            ship_pos_ned_m=p, ship_vel_ned_m_s=v, eta_m=val[:, 6], lever_frd_m=lev,
        )
    rho = np.einsum("kijb,j->kib", rot, lev)
    wxr = _cross(w_ned, rho)
    q = quat_from_euler(ph, th, ps)  # (K, B, 4)
    wbd = np.stack([
        phdd - psdd * st - psd * thd * ct,
        thdd * cf - thd * phd * sf + psdd * sf * ct + psd * phd * cf * ct - psd * thd * sf * st,
        -thdd * sf - thd * phd * cf + psdd * cf * ct - psd * phd * sf * ct - psd * thd * cf * st,
    ], axis=1)
    a_ned = np.einsum("kijb,kjb->kib", rot, wbd)
    # the centre of motion: mean track + surge/sway in the track's axes + heave (p, v above)
    jx = sudd - 2 * r_turn * swd - r_turn**2 * su
    jy = swdd + 2 * r_turn * sud - r_turn**2 * sw
    a = np.stack([acc2[:, 0:1] + c0 * jx - s0 * jy, acc2[:, 1:2] + s0 * jx + c0 * jy, -hvdd], axis=1)
    return PadPose(
        pos_ned_m=p + rho, vel_ned_m_s=v + wxr,
        accel_ned_m_s2=a + _cross(a_ned, rho) + _cross(w_ned, wxr),
        rot_deck_to_ned=rot, q_ned_to_deck=np.ascontiguousarray(np.moveaxis(q, -1, 1)),
        omega_ned_rad_s=w_ned, omega_frd_rad_s=wb, euler_rad=np.stack([ph, th, ps], axis=1),
        ship_pos_ned_m=p, ship_vel_ned_m_s=v, eta_m=val[:, 6], lever_frd_m=lev,
    )


class ShipContact:
    """The gear's contact with the moving, tilted pad of B ships (module docstring)."""

    def __init__(self, vehicle: VehicleParams, params: ContactParams, batch: int,
                 stick_dt_s: float | None = None) -> None:
        # stick_dt_s: the physics step of the stick-slip friction (sitl_bridge.ship_gear), which
        # then replaces the regularised law (the gear keeps its normal law, without friction)
        self.gear = GearContact(vehicle, params, batch, (0.0, 0.0))
        self.stick: StickSlip | None = None
        if stick_dt_s is not None:
            self.stick = self.gear.stick = StickSlip(vehicle, params, batch, stick_dt_s)
        self.batch = batch
        self.one_state = [0.0] * 12  # the stick-slip state of one vehicle (ship_gear.OneContact)
        self._one: tuple[OneContact, float, float, Array, Array] | None = None
        self._one_rows: tuple[list[list[float]], list[list[float]]] | None = None
        self._pose: PadPose | None = None
        self._xr = np.zeros((17, batch))  # the vehicle in the pad's frame (its quaternion unused)
        self._rb9 = np.empty((9, batch))  # the vehicle's rotation body-to-NED, row-major
        self._dv = np.empty((3, 2, batch))
        self._fd = np.zeros((3, batch))
        self._zero_z = np.zeros(batch)
        self._zero_v = np.zeros((3, batch))
        self._rows: list[tuple[float, ...]] | None = None
        self._make_pose: Callable[[], PadPose] | None = None
        self._make_rows: Callable[[], list[tuple[float, ...]]] | None = None
        self._fused: FusedShipContact | None = None  # forces_cm's kernel, made at its first call

    def set_pose(self, pose: PadPose) -> None:
        """The pad's pose at the physics steps of the chunk about to run (index k = 0..n)."""
        self._pose, self._rows, self._make_pose, self._make_rows = pose, None, None, None

    def set_source(self, make_pose: Callable[[], PadPose],
                   make_rows: Callable[[], list[tuple[float, ...]]] | None = None) -> None:
        """The chunk's pad, made when first needed: the pose (:meth:`forces_cm`) and, for one
        vehicle, its rows on floats (:meth:`forces_scalar`; :func:`pad_contact_rows_one`, the
        B = 1 reference; without ``make_rows`` they come from the pose)."""
        self._pose, self._rows, self._make_pose, self._make_rows = None, None, make_pose, make_rows
        self._one = self._one_rows = None

    def set_one(self, fn: OneContact, t0_s: float, dt_s: float, val: Array, der: Array) -> None:
        """For one vehicle with the stick-slip friction: the chunk's motions (values and rates of
        the 7 channels at steps 0..n - 1, (n, 7)) for :meth:`forces_scalar`, through the generated
        contact ``fn`` (:func:`sitl_bridge.ship_gear.build_one_contact`)."""
        self._one, self._one_rows = (fn, t0_s, dt_s, val, der), None

    def _pose_now(self) -> PadPose:
        if self._pose is None:
            assert self._make_pose is not None, "set_pose or set_source before forces"
            self._pose = self._make_pose()
        return self._pose

    def _rows_now(self) -> list[tuple[float, ...]]:
        if self._rows is None:
            if self._make_rows is not None:
                self._rows = self._make_rows()
            else:  # each step's pose as one tuple of floats
                pose = self._pose_now()
                k = pose.pos_ned_m.shape[0]
                flat = np.concatenate([pose.pos_ned_m.reshape(k, 3), pose.vel_ned_m_s.reshape(k, 3),
                                       pose.rot_deck_to_ned.reshape(k, 9), pose.q_ned_to_deck.reshape(k, 4),
                                       pose.omega_ned_rad_s.reshape(k, 3)], axis=1)
                self._rows = [tuple(r) for r in flat.tolist()]
        return self._rows

    def forces_cm(self, x: Array, k: int, force_out: Array, moment_out: Array
                  ) -> tuple[NDArray[np.bool_], Array, Array]:
        """Force (3, B) NED and moment (3, B) FRD of the pad at step k of the chunk on the
        vehicles ``x`` (17, B); returns (touching, deepest penetration, closing speed (B,)).
        With the stick-slip friction and a pose with its lever arm: the fused kernel
        (:mod:`sitl_bridge.ship_kernel`, on the centre of motion's frame), held to
        :meth:`forces_cm_reference` at 1e-9; otherwise the reference."""
        pose = self._pose if self._pose is not None else self._pose_now()
        if self.stick is None or pose.lever_frd_m is None:
            return self.forces_cm_reference(x, k, force_out, moment_out)
        if self._fused is None:
            self._fused = FusedShipContact(self.gear, self.stick, self.batch)
        return self._fused.forces(x, pose.rot_deck_to_ned[k], pose.ship_pos_ned_m[k], pose.ship_vel_ned_m_s[k],
                                  pose.omega_frd_rad_s[k], pose.lever_frd_m, force_out, moment_out)

    def forces_cm_reference(self, x: Array, k: int, force_out: Array, moment_out: Array
                            ) -> tuple[NDArray[np.bool_], Array, Array]:
        """:meth:`forces_cm` in three stages (the vehicle into the pad's frame, the gear's
        :meth:`sitl_bridge.gear.GearContact.forces_cm`, the force back to NED): the reference."""
        pose = self._pose if self._pose is not None else self._pose_now()
        r = pose.rot_deck_to_ned[k]  # (3, 3, B)
        dv = self._dv  # (3, 2, B): the position and velocity relative to the pad, NED
        d, vv = dv[:, 0], dv[:, 1]
        np.subtract(x[0:3], pose.pos_ned_m[k], out=d)
        np.subtract(x[3:6], pose.vel_ned_m_s[k], out=vv)
        vv -= _cross(pose.omega_ned_rad_s[k], d)
        xr = self._xr
        xr[0:6].reshape(2, 3, -1).transpose(1, 0, 2)[...] = np.einsum("ijb,icb->jcb", r, dv)
        # the attitude relative to the deck as the matrix R_rel = R^T R_b (R_b from the vehicle's
        # quaternion by the gear's quadratic-form table), made here for the gear too (its
        # rotation_ready); omega - R_b^T w = omega - R_rel^T w_b with w_b the deck's body rates
        g = self.gear
        x[6:10].take(g._qq_idx, 0, g._qq2, "clip")
        np.multiply(g._qq2[:10], g._qq2[10:], out=g._qq)
        np.matmul(g._cmat, g._qq, out=self._rb9)
        r_rel = g._r9.reshape(3, 3, -1)
        np.einsum("mib,mjb->ijb", r, self._rb9.reshape(3, 3, -1), out=r_rel)
        xr[10:13] = x[10:13] - (r_rel * pose.omega_frd_rad_s[k][:, None, :]).sum(axis=0)
        touching, pen = self.gear.forces_cm(xr, self._zero_z, self._zero_v, self._fd, moment_out,
                                            rotation_ready=True)
        force_out[:] = np.einsum("ijb,jb->ib", r, self._fd)
        return touching, pen, xr[5].copy()

    def one_source(self) -> tuple[OneContact, float, float, list[list[float]], list[list[float]], list[float]] | None:
        """(function, t0, dt, values, rates, state) of :meth:`set_one` for the world's hot loop
        (what :meth:`forces_scalar` calls at step k: ``fn(xs, t0 + dt k, val[k], der[k], state)``),
        or None without it."""
        if self._one is None:
            return None
        fn, t0, dt, val, der = self._one
        if self._one_rows is None:
            self._one_rows = (val.tolist(), der.tolist())
        return fn, t0, dt, self._one_rows[0], self._one_rows[1], self.one_state

    def forces_scalar(self, xs: list[float], k: int
                      ) -> tuple[float, float, float, float, float, float, bool, float, float]:
        """:meth:`forces_cm` for one vehicle on Python floats (the same transform, then the gear's
        generated one-vehicle law): (force NED x3, moment FRD x3, touching, deepest penetration,
        closing speed)."""
        if self._one is not None:  # the generated one-vehicle contact with the stick-slip friction
            fn, t0, dt, val, der = self._one
            if self._one_rows is None:
                self._one_rows = (val.tolist(), der.tolist())
            vl, dl = self._one_rows
            return fn(xs, t0 + dt * k, vl[k], dl[k], self.one_state)
        rows = self._rows if self._rows is not None else self._rows_now()
        (p0, p1, p2, u0, u1, u2, r00, r01, r02, r10, r11, r12, r20, r21, r22, a0, a1, a2, a3,
         w0, w1, w2) = rows[k]
        d0, d1, d2 = xs[0] - p0, xs[1] - p1, xs[2] - p2
        v0 = xs[3] - u0 - (w1 * d2 - w2 * d1)
        v1 = xs[4] - u1 - (w2 * d0 - w0 * d2)
        v2 = xs[5] - u2 - (w0 * d1 - w1 * d0)
        qw, qx, qy, qz = xs[6], xs[7], xs[8], xs[9]
        # conj(q_deck) (x) q: the vehicle's attitude relative to the deck
        bw, bx, by, bz = a0, -a1, -a2, -a3
        rw = bw * qw - bx * qx - by * qy - bz * qz
        rx = bw * qx + bx * qw + by * qz - bz * qy
        ry = bw * qy - bx * qz + by * qw + bz * qx
        rz = bw * qz + bx * qy - by * qx + bz * qw
        # the deck's NED rate in the vehicle's body axes: R(q)^T w
        c00 = 1 - 2 * (qy * qy + qz * qz)
        c01 = 2 * (qx * qy - qw * qz)
        c02 = 2 * (qx * qz + qw * qy)
        c10 = 2 * (qx * qy + qw * qz)
        c11 = 1 - 2 * (qx * qx + qz * qz)
        c12 = 2 * (qy * qz - qw * qx)
        c20 = 2 * (qx * qz - qw * qy)
        c21 = 2 * (qy * qz + qw * qx)
        c22 = 1 - 2 * (qx * qx + qy * qy)
        xr = [r00 * d0 + r10 * d1 + r20 * d2, r01 * d0 + r11 * d1 + r21 * d2, r02 * d0 + r12 * d1 + r22 * d2,
              r00 * v0 + r10 * v1 + r20 * v2, r01 * v0 + r11 * v1 + r21 * v2, r02 * v0 + r12 * v1 + r22 * v2,
              rw, rx, ry, rz,
              xs[10] - (c00 * w0 + c10 * w1 + c20 * w2), xs[11] - (c01 * w0 + c11 * w1 + c21 * w2),
              xs[12] - (c02 * w0 + c12 * w1 + c22 * w2)]
        fx, fy, fz, bx_, by_, bz_, touching, pen = self.gear.forces_scalar(xr, 0.0, (0.0, 0.0, 0.0))
        return (r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz, r20 * fx + r21 * fy + r22 * fz,
                bx_, by_, bz_, touching, pen, xr[5])


def pad_pose_one(track: ShipTrack, t_s: float, val: list[float], der: list[float], dd: list[float],
                 lever_frd_m: tuple[float, float, float], z_g_m: float) -> PadPose:
    """:func:`pad_pose` for one ship at one time on Python floats (the same formulas; the
    world's B = 1 chunk end). ``val``, ``der``, ``dd``: the 7 channels' values and derivatives."""
    u, r_turn, psi00 = track.speed_m_s, track.turn_rate_rad_s, track.course_rad
    psi0 = psi00 + r_turn * t_s
    c0, s0 = math.cos(psi0), math.sin(psi0)
    if r_turn == 0.0:
        pn = track.start_ne_m[0] + u * t_s * math.cos(psi00)
        pe = track.start_ne_m[1] + u * t_s * math.sin(psi00)
        an = ae = 0.0
    else:
        rad = u / r_turn
        pn = track.start_ne_m[0] + rad * (s0 - math.sin(psi00))
        pe = track.start_ne_m[1] + rad * (math.cos(psi00) - c0)
        an, ae = -u * r_turn * s0, u * r_turn * c0
    vn, ve = u * c0, u * s0
    su, sw, hv, ph, th, yw = val[:6]
    sud, swd, hvd, phd, thd, ywd = der[:6]
    sudd, swdd, hvdd, phdd, thdd, ywdd = dd[:6]
    ps = psi0 + yw
    psd, psdd = r_turn + ywd, ywdd
    cf, sf, ct, st, cp, sp = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th), math.cos(ps), math.sin(ps)
    rot = ((cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
           (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
           (-st, ct * sf, ct * cf))
    wb = (phd - psd * st, thd * cf + psd * sf * ct, -thd * sf + psd * cf * ct)
    wbd = (phdd - psdd * st - psd * thd * ct,
           thdd * cf - thd * phd * sf + psdd * sf * ct + psd * phd * cf * ct - psd * thd * sf * st,
           -thdd * sf - thd * phd * cf + psdd * cf * ct - psd * phd * sf * ct - psd * thd * cf * st)

    def mul(m: tuple[tuple[float, float, float], ...], x: tuple[float, ...]) -> tuple[float, float, float]:
        return (m[0][0] * x[0] + m[0][1] * x[1] + m[0][2] * x[2],
                m[1][0] * x[0] + m[1][1] * x[1] + m[1][2] * x[2],
                m[2][0] * x[0] + m[2][1] * x[1] + m[2][2] * x[2])

    def cross(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float]:
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

    w_ned, a_ned = mul(rot, wb), mul(rot, wbd)
    ix, iy = sud - r_turn * sw, swd + r_turn * su
    jx = sudd - 2 * r_turn * swd - r_turn**2 * su
    jy = swdd + 2 * r_turn * sud - r_turn**2 * sw
    p = (pn + c0 * su - s0 * sw, pe + s0 * su + c0 * sw, -z_g_m - hv)
    v = (vn + c0 * ix - s0 * iy, ve + s0 * ix + c0 * iy, -hvd)
    a = (an + c0 * jx - s0 * jy, ae + s0 * jx + c0 * jy, -hvdd)
    rho = mul(rot, lever_frd_m)
    wxr = cross(w_ned, rho)
    awr, wwr = cross(a_ned, rho), cross(w_ned, wxr)
    q = quat_from_euler(ph, th, ps)

    def col(x: tuple[float, ...]) -> Array:
        return np.array(x, dtype=float).reshape(1, len(x), 1)

    return PadPose(
        pos_ned_m=col(tuple(p[i] + rho[i] for i in range(3))),
        vel_ned_m_s=col(tuple(v[i] + wxr[i] for i in range(3))),
        accel_ned_m_s2=col(tuple(a[i] + awr[i] + wwr[i] for i in range(3))),
        rot_deck_to_ned=np.array(rot).reshape(1, 3, 3, 1), q_ned_to_deck=col(tuple(q.tolist())),
        omega_ned_rad_s=col(w_ned), omega_frd_rad_s=col(wb), euler_rad=col((ph, th, ps)),
        ship_pos_ned_m=col(p), ship_vel_ned_m_s=col(v), eta_m=np.array([[val[6]]]),
        lever_frd_m=np.array(lever_frd_m, dtype=float),
    )


def pad_contact_rows_one(track: ShipTrack, t0_s: float, dt_s: float, val: list[list[float]],
                         der: list[list[float]],
                         lever_frd_m: tuple[float, float, float], z_g_m: float) -> list[tuple[float, ...]]:
    """What the contact needs of the pad at ``t0 + k dt`` for one ship, k = 0..len(val) - 1, on
    Python floats: per step (position NED x3, velocity NED x3, the rotation deck-to-NED row-major
    x9, ``q_ned_to_deck`` x4, the deck's rate NED x3). The formulas of :func:`pad_pose` without
    the accelerations (and the quaternion by the formula of :func:`companion.frames.quat_from_euler`,
    on floats); ``val``/``der`` the 7 channels' values and rates per step. THE reference for
    B = 1 (the world's one-vehicle path); ``tests/sitl_bridge/test_ship_pad.py`` holds
    :func:`pad_pose` to it at 1e-12."""
    u, r_turn, psi00 = track.speed_m_s, track.turn_rate_rad_s, track.course_rad
    n0, e0 = track.start_ne_m
    cos00, sin00 = math.cos(psi00), math.sin(psi00)
    lx, ly, lz = lever_frd_m
    cos, sin = math.cos, math.sin
    rows: list[tuple[float, ...]] = []
    straight = r_turn == 0.0
    psi0, c0, s0 = psi00, cos00, sin00  # straight: psi00 + 0 t is psi00 exactly
    for k in range(len(val)):
        t = t0_s + dt_s * k
        if straight:
            pn, pe = n0 + u * t * cos00, e0 + u * t * sin00
        else:
            psi0 = psi00 + r_turn * t
            c0, s0 = cos(psi0), sin(psi0)
            rad = u / r_turn
            pn, pe = n0 + rad * (s0 - sin00), e0 + rad * (cos00 - c0)
        vn, ve = u * c0, u * s0
        su, sw, hv, ph, th, yw = val[k][:6]
        sud, swd, hvd, phd, thd, ywd = der[k][:6]
        ps = psi0 + yw
        psd = r_turn + ywd
        cf, sf, ct, st, cp, sp = cos(ph), sin(ph), cos(th), sin(th), cos(ps), sin(ps)
        r00, r01, r02 = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
        r10, r11, r12 = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
        r20, r21, r22 = -st, ct * sf, ct * cf
        b0, b1, b2 = phd - psd * st, thd * cf + psd * sf * ct, -thd * sf + psd * cf * ct
        w0 = r00 * b0 + r01 * b1 + r02 * b2
        w1 = r10 * b0 + r11 * b1 + r12 * b2
        w2 = r20 * b0 + r21 * b1 + r22 * b2
        ix, iy = sud - r_turn * sw, swd + r_turn * su
        h0 = r00 * lx + r01 * ly + r02 * lz
        h1 = r10 * lx + r11 * ly + r12 * lz
        h2 = r20 * lx + r21 * ly + r22 * lz
        cr, sr, cq, sq, cy, sy = cos(0.5 * ph), sin(0.5 * ph), cos(0.5 * th), sin(0.5 * th), cos(0.5 * ps), sin(0.5 * ps)
        rows.append((pn + c0 * su - s0 * sw + h0, pe + s0 * su + c0 * sw + h1, -z_g_m - hv + h2,
                     vn + c0 * ix - s0 * iy + (w1 * h2 - w2 * h1), ve + s0 * ix + c0 * iy + (w2 * h0 - w0 * h2),
                     -hvd + (w0 * h1 - w1 * h0),
                     r00, r01, r02, r10, r11, r12, r20, r21, r22,
                     cr * cq * cy + sr * sq * sy, sr * cq * cy - cr * sq * sy,
                     cr * sq * cy + sr * cq * sy, cr * cq * sy - sr * sq * cy, w0, w1, w2))
    return rows
