"""The simulated autopilot's attitude and rate loop (every physics step).

Inner loops (every physics step, :class:`AttitudeController`)
--------------------------------------------------------------
The companion's SET_ATTITUDE_TARGET becomes an :class:`InnerSetpoint` (attitude, body-rate
feed-forward, thrust in N, angle boost on/off). The controller is PX4's cascade
(``mc_att_control`` / ``mc_rate_control``) in physical units:

* attitude error ``q_e = conj(q) (x) q_sp`` (body frame), ``e = 2 sign(q_e,w) q_e,xyz`` (equal to
  the rotation vector to second order), rate setpoint
  ``omega_sp = K_att e + omega_ff``, clipped to the rate limits (PX4 MC_ROLLRATE_MAX ...);
* rate loop ``M = J (K_rate (omega_sp - omega) + I)``, ``I' = K_i (omega_sp - omega)`` clipped
  (anti-windup), the integral frozen while the gear touches the pad and reset when disarmed;
* thrust: ``T = thrust_n``, or with ``angle_boost`` (ArduPilot ATC_ANGLE_BOOST)
  ``T = thrust_n / max(cos(phi) cos(theta), cos(max_tilt))`` evaluated at every physics step.

Design (roll and pitch): ``K_att = 5 1/s``, ``K_rate = 20 1/s``, ``K_i = 20 1/s^2``. Without the
integral and the motor lag the loop is ``s^2 + K_rate s + K_att K_rate`` (omega_n = 10 rad/s,
zeta = 1); with them (the linearised loop: attitude P, rate PI, 20 ms first-order lag of the
moment) the closed-loop bandwidth is 7.5 rad/s (-3 dB), the 10-90 % rise time of a small attitude
step 0.30 s, no overshoot: PX4-like (its MC_ROLL_P = 6.5 acts on a slower rate loop). Tested on
the nonlinear model in ``tests/sitl_bridge/test_flight_control.py``. Yaw: ``K_att = 2.8``
(MC_YAW_P), ``K_rate = 8``, ``K_i = 5``.

:class:`AttitudeController` is the batched law, its physics-step kernel
(:meth:`AttitudeController.moments_cm`) on component-major (n, B) arrays;
:class:`ScalarAttitudeController` is the same law on Python floats for one vehicle.
Re-exported by :mod:`sitl_bridge.flight_control`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.frames import quat_conjugate, quat_multiply
from companion.params import VehicleParams, param
from sitl_bridge.inner_setpoint import FlightControlError, InnerSetpoint

__all__ = ["AttitudeGains", "AttitudeController", "ScalarAttitudeController", "error_matrix"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AttitudeGains:
    """Attitude and rate loop gains per body axis (roll, pitch, yaw); see the module docstring."""

    attitude_p_1_s: tuple[float, float, float] = param("1/s", default=(5.0, 5.0, 2.8), gt=0.0, length=3,
                                                       doc="attitude P (roll, pitch, yaw); yaw = PX4 MC_YAW_P")
    rate_p_1_s: tuple[float, float, float] = param("1/s", default=(20.0, 20.0, 8.0), gt=0.0, length=3,
                                                   doc="rate loop: angular acceleration per rate error")
    rate_i_1_s2: tuple[float, float, float] = param("1/s^2", default=(20.0, 20.0, 5.0), ge=0.0, length=3,
                                                    doc="rate loop integral gain")
    rate_integral_limit_rad_s2: tuple[float, float, float] = param(
        "rad/s^2", default=(60.0, 60.0, 5.0), ge=0.0, length=3, doc="anti-windup clamp of J^-1 M_I")
    rate_max_rad_s: tuple[float, float, float] = param(
        "rad/s", default=(math.radians(220.0), math.radians(220.0), math.radians(200.0)), gt=0.0, length=3,
        doc="PX4 MC_ROLLRATE_MAX, MC_PITCHRATE_MAX, MC_YAWRATE_MAX")


_ERR_TENSOR: Array | None = None


def _error_tensor() -> Array:
    """``T (4, 4, 4)``: ``(conj(q) (x) q_sp)_i = sum_jk T[i, j, k] q_j q_sp,k`` (from frames)."""
    global _ERR_TENSOR
    if _ERR_TENSOR is None:
        eye = np.eye(4)
        t = np.zeros((4, 4, 4))
        for j in range(4):
            for k in range(4):
                t[:, j, k] = quat_multiply(quat_conjugate(eye[j]), eye[k])
        _ERR_TENSOR = t
    return _ERR_TENSOR


def error_matrix(q_sp_ned_to_frd: ArrayLike) -> Array:
    """``E (B, 4, 4)`` with ``conj(q) (x) q_sp = E[b] @ q`` (rows: error component, cols: q).

    Built from :func:`companion.frames.quat_multiply` on basis quaternions (conj is linear)."""
    qs = np.asarray(q_sp_ned_to_frd, dtype=float).reshape(-1, 4)
    basis = quat_conjugate(np.eye(4))  # conj(e_j)
    prod = quat_multiply(basis[None, :, :], qs[:, None, :])  # (B, j, i)
    return np.ascontiguousarray(prod.transpose(0, 2, 1))


class AttitudeController:
    """Batched attitude + rate controller (module docstring) with its integrator state.

    Component-major kernel: :meth:`prepare` a setpoint once per hold period, then call
    :meth:`moments_cm` every physics step. :meth:`update` is the row-major convenience form.
    """

    def __init__(self, params: VehicleParams, batch: int, dt_s: float, gains: AttitudeGains | None = None) -> None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise FlightControlError(f"batch={batch!r} is out of range: expected an integer >= 1")
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 0.02):
            raise FlightControlError(f"dt_s={dt_s!r} is out of range: expected 0 < dt_s <= 0.02 s")
        self.params = params
        self.gains = gains or AttitudeGains()
        self.batch = b = int(batch)
        self.dt_s = float(dt_s)
        j = np.array(params.inertia_kg_m2)
        g = self.gains

        def col(v: Any) -> Array:
            return np.ascontiguousarray(np.broadcast_to(np.asarray(v, float)[:, None], (len(v), b)))

        self._k2 = col(2.0 * np.array(g.attitude_p_1_s))
        self._jkr = col(j * np.array(g.rate_p_1_s))
        self._jki_dt = col(j * np.array(g.rate_i_1_s2) * self.dt_s)
        self._ilim = col(j * np.array(g.rate_integral_limit_rad_s2))
        self._nilim = -self._ilim
        self._rmax = col(np.array(g.rate_max_rad_s))
        self._rmin = -self._rmax
        self.cos_tilt_max = math.cos(math.radians(params.max_tilt_deg))
        # state
        self.integral_n_m = np.zeros((3, b))  # J-scaled rate integral (N m)
        # prepared setpoint
        self._emat = np.zeros((4, 4, b))
        self._emat[:, :, :] = np.eye(4)[:, :, None]
        # rows (j, i): E[j, i] = sum_k T[i, j, k] q_sp,k, so that q_e,i = sum_j E[j, i] q_j
        self._err_t16 = np.ascontiguousarray(_error_tensor().transpose(1, 0, 2).reshape(16, 4))
        self._ff = np.zeros((3, b))
        self.thrust_n = np.zeros(b)
        self.boost = np.zeros(b, dtype=bool)
        self.any_boost = False
        # work
        self._m44 = np.empty((4, 4, b))
        self._qe = np.empty((4, b))
        self._sg = np.empty((1, b))
        self._r3 = np.empty((3, b))
        self._e3 = np.empty((3, b))
        self._tc = np.empty((1, b))
        self._t2 = np.empty((2, b))

    def prepare(self, sp: InnerSetpoint) -> None:
        """Take a setpoint (validated) for the following physics steps."""
        sp.validate(self.batch)
        qs = sp.q_sp_ned_to_frd.T / np.sqrt(np.einsum("ij,ij->i", sp.q_sp_ned_to_frd, sp.q_sp_ned_to_frd))
        np.matmul(self._err_t16, qs, out=self._emat.reshape(16, self.batch))  # (j, i, B)
        self._ff[:] = sp.body_rate_ff_frd_rad_s.T
        self.thrust_n[:] = sp.thrust_n
        self.boost[:] = sp.angle_boost
        self.any_boost = bool(self.boost.any())

    def reset(self, mask: NDArray[np.bool_] | None = None) -> None:
        """Zero the rate integral (all, or where ``mask``)."""
        if mask is None:
            self.integral_n_m[:] = 0.0
        else:
            self.integral_n_m[:, np.asarray(mask, bool)] = 0.0

    def thrust_cm(self, q: Array, out: Array) -> None:
        """Write the thrust command (1, B) row ``out`` for attitudes ``q (4, B)`` (angle boost)."""
        if not self.any_boost:
            np.copyto(out[0], self.thrust_n)
            return
        t2 = self._t2
        np.multiply(q[1:3], q[1:3], out=t2)
        tc = self._tc[0]
        np.add(t2[0], t2[1], out=tc)
        np.multiply(tc, -2.0, out=tc)
        np.add(tc, 1.0, out=tc)
        np.maximum(tc, self.cos_tilt_max, out=tc)
        np.divide(self.thrust_n, tc, out=tc)
        np.copyto(out[0], np.where(self.boost, tc, self.thrust_n))

    def moments_cm(self, q: Array, omega: Array, out: Array, freeze: NDArray[np.bool_] | None = None) -> None:
        """Physics-step kernel: ``out[1:4] = M (3, B)`` from ``q (4, B)``, ``omega (3, B)``.

        ``freeze`` (B,) bool holds the integral where true (gear on the pad)."""
        mul, add = np.multiply, np.add
        m44, qe, r3, e3 = self._m44, self._qe, self._r3, self._e3
        mul(self._emat, q[:, None, :], out=m44)
        add.reduce(m44, axis=0, out=qe)
        np.sign(qe[0:1], out=self._sg)
        mul(self._sg, self._k2, out=e3)
        mul(e3, qe[1:4], out=e3)
        add(e3, self._ff, out=r3)
        np.minimum(r3, self._rmax, out=r3)
        np.maximum(r3, self._rmin, out=r3)
        np.subtract(r3, omega, out=r3)  # rate error
        ig = self.integral_n_m
        mul(r3, self._jki_dt, out=e3)
        if freeze is not None:
            e3[:, freeze] = 0.0
        add(ig, e3, out=ig)
        np.minimum(ig, self._ilim, out=ig)
        np.maximum(ig, self._nilim, out=ig)
        m = out[1:4]
        mul(r3, self._jkr, out=m)
        add(m, ig, out=m)

    def update(self, q_ned_to_frd: ArrayLike, omega_frd_rad_s: ArrayLike,
               setpoint: InnerSetpoint | None = None) -> tuple[Array, Array]:
        """Row-major step: (thrust_n (B,), moments_frd_n_m (B, 3)); advances the integral."""
        if setpoint is not None:
            self.prepare(setpoint)
        q = np.ascontiguousarray(np.asarray(q_ned_to_frd, float).reshape(self.batch, 4).T)
        w = np.ascontiguousarray(np.asarray(omega_frd_rad_s, float).reshape(self.batch, 3).T)
        u = np.empty((4, self.batch))
        self.thrust_cm(q, u)
        self.moments_cm(q, w, u)
        return u[0].copy(), np.ascontiguousarray(u[1:4].T)


class ScalarAttitudeController:
    """:class:`AttitudeController`'s law for ONE vehicle on Python floats (same arithmetic)."""

    def __init__(self, params: VehicleParams, dt_s: float, gains: AttitudeGains | None = None) -> None:
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 0.02):
            raise FlightControlError(f"dt_s={dt_s!r} is out of range: expected 0 < dt_s <= 0.02 s")
        self.params = params
        self.gains = g = gains or AttitudeGains()
        self.dt_s = float(dt_s)
        j = params.inertia_kg_m2
        self._k2 = tuple(2.0 * k for k in g.attitude_p_1_s)
        self._jkr = tuple(jj * k for jj, k in zip(j, g.rate_p_1_s, strict=True))
        self._jki_dt = tuple(jj * k * self.dt_s for jj, k in zip(j, g.rate_i_1_s2, strict=True))
        self._ilim = tuple(jj * k for jj, k in zip(j, g.rate_integral_limit_rad_s2, strict=True))
        self._rmax = tuple(float(v) for v in g.rate_max_rad_s)
        self.cos_tilt_max = math.cos(math.radians(params.max_tilt_deg))
        self._axis_consts = self._k2 + self._rmax + self._jkr + self._jki_dt + self._ilim
        self.integral_n_m = [0.0, 0.0, 0.0]
        self._e = tuple(tuple(float(v) for v in row) for row in np.eye(4))
        self._ff: tuple[float, ...] = (0.0, 0.0, 0.0)
        self.thrust_n = 0.0
        self.boost = False

    def prepare(self, sp: InnerSetpoint, index: int = 0) -> None:
        """Take member ``index`` of a setpoint."""
        qs = sp.q_sp_ned_to_frd[index]
        e = (_error_tensor().reshape(16, 4) @ (qs / math.sqrt(float(qs @ qs)))).reshape(4, 4)
        self._e = tuple(tuple(row) for row in e.tolist())
        self._ff = tuple(float(v) for v in sp.body_rate_ff_frd_rad_s[index])
        self.thrust_n = float(sp.thrust_n[index])
        self.boost = bool(sp.angle_boost[index])

    def reset(self) -> None:
        self.integral_n_m = [0.0, 0.0, 0.0]

    def thrust(self, q1: float, q2: float) -> float:
        """Thrust command (N) for the attitude's x, y components (angle boost if set)."""
        if not self.boost:
            return self.thrust_n
        tc = (q1 * q1 + q2 * q2) * -2.0 + 1.0
        if tc < self.cos_tilt_max:
            tc = self.cos_tilt_max
        return self.thrust_n / tc

    def moments(self, q0: float, q1: float, q2: float, q3: float, w0: float, w1: float, w2: float,
                freeze: bool = False) -> tuple[float, float, float]:
        """Moments (N m, FRD) for the attitude and body rates; advances the integral.

        Written out per axis (the same operations, in the same order, as a loop over the axes:
        ``tests/sitl_bridge/test_attitude_fast.py`` holds it bit-equal to that loop)."""
        (e00, e01, e02, e03), (e10, e11, e12, e13), (e20, e21, e22, e23), (e30, e31, e32, e33) = self._e
        f0, f1, f2 = self._ff
        k0, k1, k2, m0, m1, m2, p0, p1, p2, i0, i1, i2, l0, l1, l2 = self._axis_consts
        qs = ((e00 * q0 + e01 * q1) + e02 * q2) + e03 * q3
        s = 1.0 if qs > 0.0 else (-1.0 if qs < 0.0 else 0.0)
        ig = self.integral_n_m
        r = s * k0 * (((e10 * q0 + e11 * q1) + e12 * q2) + e13 * q3) + f0
        r = m0 if r > m0 else (-m0 if r < -m0 else r)
        err0 = r - w0
        r = s * k1 * (((e20 * q0 + e21 * q1) + e22 * q2) + e23 * q3) + f1
        r = m1 if r > m1 else (-m1 if r < -m1 else r)
        err1 = r - w1
        r = s * k2 * (((e30 * q0 + e31 * q1) + e32 * q2) + e33 * q3) + f2
        r = m2 if r > m2 else (-m2 if r < -m2 else r)
        err2 = r - w2
        if not freeze:
            i_new = ig[0] + err0 * i0
            ig[0] = l0 if i_new > l0 else (-l0 if i_new < -l0 else i_new)
            i_new = ig[1] + err1 * i1
            ig[1] = l1 if i_new > l1 else (-l1 if i_new < -l1 else i_new)
            i_new = ig[2] + err2 * i2
            ig[2] = l2 if i_new > l2 else (-l2 if i_new < -l2 else i_new)
        return err0 * p0 + ig[0], err1 * p1 + ig[1], err2 * p2 + ig[2]

