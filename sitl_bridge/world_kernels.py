"""The world's physics-step loops: per step, the contact forces (while some member may touch),
the attitude / rate loop, the mixer with desaturation, and the rigid-body RK4 step.

Two forms of the same arithmetic in the same order: NumPy over the batch in the component-major
layout (:meth:`StepKernels._run_numpy`) and Python floats for one vehicle
(:meth:`StepKernels._run_scalar`, about 4x faster for B = 1). :class:`StepKernels` is a base of
:class:`sitl_bridge.world.World`, whose constructor builds every buffer named below.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companion.params import VehicleParams
from sitl_bridge.attitude_control import AttitudeController, ScalarAttitudeController
from sitl_bridge.contact import PadContact
from sitl_bridge.inner_setpoint import InnerSetpoint
from sitl_bridge.ship_pad import ShipContact
from sitl_bridge.vehicle import RigidBodyStepper
from sitl_bridge.vehicle_scalar import ScalarStep

__all__ = ["StepKernels"]

Array = NDArray[np.float64]


def setpoint_key(sp: InnerSetpoint) -> tuple[object, ...] | None:
    """What an :class:`InnerSetpoint`'s validation and the scalar controller's ``prepare`` read:
    the four arrays' types, shapes, dtypes and bytes (None if one is not an array). Equal keys
    mean equal values, so a check or a preparation done for one holds for the other."""
    q, f, t, a = sp.q_sp_ned_to_frd, sp.body_rate_ff_frd_rad_s, sp.thrust_n, sp.angle_boost
    if not (isinstance(q, np.ndarray) and isinstance(f, np.ndarray) and isinstance(t, np.ndarray)
            and isinstance(a, np.ndarray)):
        return None
    return (type(q), type(f), type(t), type(a), q.shape, f.shape, t.shape, a.shape, q.dtype,
            f.dtype, t.dtype, a.dtype, q.tobytes(), f.tobytes(), t.tobytes(), a.tobytes())


class StepKernels:
    """The physics-step loops of :class:`sitl_bridge.world.World` (module docstring)."""

    # the setpoint last validated and last prepared by the scalar controller (setpoint_key)
    _sp_valid_key: tuple[object, ...] | None = None
    _sp_prep_key: tuple[object, ...] | None = None
    _sp_step: tuple[InnerSetpoint, tuple[object, ...] | None] | None = None  # (sp, key) of step
    _inv_j_t: tuple[Array, float, float, float] | None = None  # (_inv_j, its entries as floats)
    _ship_contact: ShipContact | None = None  # the ship underway's contact (None: the level pad)

    # built by World.__init__
    vehicle: VehicleParams
    dt_s: float
    contact: PadContact
    _stepper: RigidBodyStepper
    _ctrl: AttitudeController
    _sstep: ScalarStep | None
    _sctrl: ScalarAttitudeController | None
    _armed: NDArray[np.bool_]
    _u: Array
    _w2: Array
    _mx: Array
    _ext: Array
    _ainv: Array
    _ainv_t: tuple[tuple[float, ...], ...]
    _w2_top: float
    _w2_lo: float
    _inv_j: Array
    _inv_j_col: Array
    _fbuf: Array
    _mbuf: Array
    _accel: Array
    batch: int

    def _validate_setpoint(self, sp: InnerSetpoint) -> None:
        """``sp.validate(batch)``, skipped when ``sp`` holds the values last validated (a held
        setpoint is handed in again at every event)."""
        key = setpoint_key(sp)
        self._sp_step = (sp, key)
        if key is not None and key == self._sp_valid_key:
            return
        sp.validate(self.batch)
        self._sp_valid_key = key

    def _run_numpy(self, sp: InnerSetpoint, n: int, t0: float, wind_acc: Array, pad_z: Array | None,
                   pad_v: Array | None, active: bool) -> None:
        st, ctrl, contact = self._stepper, self._ctrl, self.contact
        ctrl.prepare(sp)
        x = st.x
        q, om = x[6:10], x[10:13]
        u, w2, mx, cmd = self._u, self._w2, self._mx, st.rotor_cmd
        ainv, top, lo = self._ainv, self._w2_top, self._w2_lo
        all_armed = bool(self._armed.all())
        armed_f = self._armed.astype(float)
        acc_blk = wind_acc
        ext = self._ext
        m = self.vehicle.mass_kg
        v_before = x[3:6].copy()
        fbuf, mbuf = self._fbuf, self._mbuf
        inv_m = 1.0 / m
        inv_j = self._inv_j_col
        ship = self._ship_contact
        padv_cm = pad_z_ = None
        if ship is None:  # the level pad: its height and velocity at each step
            assert pad_z is not None and pad_v is not None
            padv_cm, pad_z_ = np.ascontiguousarray(pad_v.transpose(0, 2, 1)), pad_z
        t0k = t0
        for k in range(n):
            freeze = None
            if active:
                if padv_cm is not None and pad_z_ is not None:
                    pv = padv_cm[k]
                    touching, pen = contact.forces_cm(x, pad_z_[k], pv, fbuf, mbuf)
                    contact.update_events(t0k + k * self.dt_s, x[5] - pv[2], touching, pen)
                else:  # the tilted, moving pad of a ship underway, in the pad's frame
                    assert ship is not None
                    touching, pen, vrel = ship.forces_cm(x, k, fbuf, mbuf)
                    contact.update_events(t0k + k * self.dt_s, vrel, touching, pen)
                np.multiply(fbuf, inv_m, out=ext)
                np.add(ext, acc_blk[k], out=ext)
                np.multiply(mbuf, inv_j, out=st.ext_ang_accel)
                freeze = touching
            ctrl.thrust_cm(q, u)
            ctrl.moments_cm(q, om, u, freeze)
            np.matmul(ainv, u, out=w2)
            np.maximum.reduce(w2, axis=0, out=mx)
            np.subtract(mx, top, out=mx)
            np.maximum(mx, 0.0, out=mx)
            np.subtract(w2, mx, out=w2)
            np.minimum(w2, top, out=w2)
            np.maximum(w2, lo, out=w2)
            np.sqrt(w2, out=cmd)
            if not all_armed:
                np.multiply(cmd, armed_f, out=cmd)
            if k == n - 1:
                v_before = x[3:6].copy()
            if active:
                st.advance(True, ext)
            else:
                st.advance(False, acc_blk[k])
        self._accel = ((x[3:6] - v_before) / self.dt_s).T

    def _run_scalar(self, sp: InnerSetpoint, n: int, t0: float, wind_acc: Array, pad_z: Array | None,
                    pad_v: Array | None, active: bool) -> None:
        ctrl, f, contact = self._sctrl, self._sstep, self.contact
        assert ctrl is not None and f is not None
        held = self._sp_step  # the key World.step has just taken of this setpoint (once)
        self._sp_step = None
        key = held[1] if held is not None and held[0] is sp else setpoint_key(sp)
        if key is None or key != self._sp_prep_key:  # prepare is a function of sp alone
            ctrl.prepare(sp, 0)
            self._sp_prep_key = key
        x = self._stepper.x
        xs = x[:, 0].tolist()
        acc = wind_acc[:, :, 0].tolist()
        (a00, a01, a02, a03), (a10, a11, a12, a13), (a20, a21, a22, a23), (a30, a31, a32, a33) = self._ainv_t
        top, lo = self._w2_top, self._w2_lo
        armed = bool(self._armed[0])
        m = self.vehicle.mass_kg
        ij = self._inv_j
        zero3 = (0.0, 0.0, 0.0)
        thrust, moments = ctrl.thrust, ctrl.moments
        v_before = xs[3:6]
        forces, events = contact.forces_scalar, contact.update_events_scalar
        inv_m, dt = 1.0 / m, self.dt_s
        ijt = self._inv_j_t
        if ijt is None or ijt[0] is not ij:
            ijt = self._inv_j_t = (ij, float(ij[0]), float(ij[1]), float(ij[2]))
        _, ij0, ij1, ij2 = ijt
        ship = self._ship_contact
        one = None
        if active and ship is None:
            assert pad_z is not None and pad_v is not None
            pz_l = pad_z[:, 0].tolist()
            pv_l = [tuple(r) for r in pad_v[:, 0, :].tolist()]
        elif active and ship is not None:
            one = ship.one_source()  # the generated one-vehicle contact and the chunk's motions
        if one is not None:  # (unpacked once per chunk, not at each step)
            fn, t0s, dts, vl, dl, sst = one
        for k in range(n):
            freeze = False
            ang = zero3
            ak = acc[k]
            if active:
                if ship is None:
                    pzk, pvk = pz_l[k], pv_l[k]
                    fx, fy, fz, bx, by, bz, touching, pen = forces(xs, pzk, pvk)
                    events(t0 + k * dt, xs[5] - pvk[2], touching, pen)
                elif one is not None:  # the ship's pad, one generated function (ship_gear)
                    fx, fy, fz, bx, by, bz, touching, pen, vrel = fn(xs, t0s + dts * k, vl[k], dl[k], sst)
                    events(t0 + k * dt, vrel, touching, pen)
                else:  # the tilted, moving pad of a ship underway, in the pad's frame
                    assert ship is not None
                    fx, fy, fz, bx, by, bz, touching, pen, vrel = ship.forces_scalar(xs, k)
                    events(t0 + k * dt, vrel, touching, pen)
                ak = (ak[0] + fx * inv_m, ak[1] + fy * inv_m, ak[2] + fz * inv_m)
                ang = (bx * ij0, by * ij1, bz * ij2)
                freeze = touching
            q0, q1, q2, q3, w0, w1, w2 = xs[6:13]
            t = thrust(q1, q2)
            mx_, my_, mz_ = moments(q0, q1, q2, q3, w0, w1, w2, freeze)
            if armed:
                s0 = ((a00 * t + a01 * mx_) + a02 * my_) + a03 * mz_
                s1 = ((a10 * t + a11 * mx_) + a12 * my_) + a13 * mz_
                s2 = ((a20 * t + a21 * mx_) + a22 * my_) + a23 * mz_
                s3 = ((a30 * t + a31 * mx_) + a32 * my_) + a33 * mz_
                mx = max(s0, s1, s2, s3) - top
                if mx > 0.0:
                    s0 -= mx
                    s1 -= mx
                    s2 -= mx
                    s3 -= mx
                c0 = math.sqrt(lo if s0 < lo else (top if s0 > top else s0))
                c1 = math.sqrt(lo if s1 < lo else (top if s1 > top else s1))
                c2 = math.sqrt(lo if s2 < lo else (top if s2 > top else s2))
                c3 = math.sqrt(lo if s3 < lo else (top if s3 > top else s3))
                cmd = (c0, c1, c2, c3)
            else:
                cmd = (0.0, 0.0, 0.0, 0.0)
            if k == n - 1:
                v_before = xs[3:6]
            xs = f(xs, cmd, ak, ang)
        x[:, 0] = xs
        # (v - v_before) / dt per component: the same IEEE operations as on arrays
        self._accel = np.array([[(xs[3] - v_before[0]) / dt, (xs[4] - v_before[1]) / dt,
                                 (xs[5] - v_before[2]) / dt]])
