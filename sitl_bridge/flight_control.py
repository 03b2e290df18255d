"""The simulated autopilot's own control loops (the firmware side of the SITL bridge).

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

Outer loops (every control period, :class:`OuterLoops`)
-------------------------------------------------------
What the firmware flies by itself: ``hold_setpoint`` (PX4 AUTO.LOITER / ArduPilot LOITER and the
offboard-loss failsafes: position P -> velocity PI -> acceleration, PX4's MPC_* defaults),
``land_setpoint`` (descend at a fixed speed, default 0.7 m/s = MPC_LAND_SPEED, holding the
horizontal position) and ``climb_rate_setpoint`` (ArduPilot GUIDED_NOGPS with the default
thrust-as-climb-rate, :func:`climb_rate_from_thrust`: attitude as commanded, a vertical-speed PI
loop makes the thrust, with angle boost). An acceleration setpoint ``a`` (NED) becomes the
thrust ``T = m |a - g e3|`` along the body -z axis ``b3 = -(a - g e3) / |a - g e3|`` with the
tilt limited to ``max_tilt_deg`` (vertical thrust first, as PX4's PositionControl) and the
commanded yaw; roll and pitch follow from b3 in the heading frame:
``b' = Rz(psi)^T b3 = (sin(theta) cos(phi), -sin(phi), cos(theta) cos(phi))``.

Layouts: the public methods take and return row-major batches (B, ...). The physics-step kernel
:meth:`AttitudeController.moments_cm` works on component-major (n, B) arrays, which is what
:class:`sitl_bridge.world.World` keeps; :class:`ScalarAttitudeController` is the same law on
Python floats for one vehicle (the server's path, 4x faster than NumPy for B = 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.errors import ShipLandingError
from companion.frames import (
    IDENTITY_QUAT,
    ned_to_frd,
    quat_conjugate,
    quat_from_euler,
    quat_multiply,
    quat_normalize,
)
from companion.params import VehicleParams, param

__all__ = [
    "FlightControlError",
    "InnerSetpoint",
    "AttitudeGains",
    "OuterLoopGains",
    "AttitudeController",
    "ScalarAttitudeController",
    "OuterLoops",
    "climb_rate_from_thrust",
    "attitude_from_acceleration",
    "error_matrix",
]

Array = NDArray[np.float64]


class FlightControlError(ShipLandingError, ValueError):
    """Bad input to the simulated autopilot's loops: the message names the value and its range."""


# ---------------------------------------------------------------------------------------------
# Setpoint
# ---------------------------------------------------------------------------------------------
@dataclass
class InnerSetpoint:
    """What the attitude controller tracks, held over a number of physics steps.

    Attributes:
        q_sp_ned_to_frd: (B, 4) attitude setpoint (w, x, y, z), unit.
        body_rate_ff_frd_rad_s: (B, 3) body-rate feed-forward (rad/s, FRD).
        thrust_n: (B,) total thrust (N) before the angle boost.
        angle_boost: (B,) bool: divide the thrust by the current tilt cosine (ArduPilot).
    """

    q_sp_ned_to_frd: Array
    body_rate_ff_frd_rad_s: Array
    thrust_n: Array
    angle_boost: NDArray[np.bool_]

    @classmethod
    def make(cls, batch: int = 1, q_sp_ned_to_frd: ArrayLike = IDENTITY_QUAT,
             body_rate_ff_frd_rad_s: ArrayLike = (0.0, 0.0, 0.0), thrust_n: ArrayLike = 0.0,
             angle_boost: ArrayLike = False) -> InnerSetpoint:
        """Broadcast the given values to a batch of ``batch`` (copies; validated)."""
        b = int(batch)
        sp = cls(
            np.array(np.broadcast_to(np.asarray(q_sp_ned_to_frd, float), (b, 4))),
            np.array(np.broadcast_to(np.asarray(body_rate_ff_frd_rad_s, float), (b, 3))),
            np.array(np.broadcast_to(np.asarray(thrust_n, float), (b,))),
            np.array(np.broadcast_to(np.asarray(angle_boost, bool), (b,))),
        )
        sp.validate(b)
        return sp

    @classmethod
    def level(cls, batch: int = 1, thrust_n: ArrayLike = 0.0, yaw_rad: ArrayLike = 0.0) -> InnerSetpoint:
        """Level attitude at ``yaw_rad`` with ``thrust_n``, no feed-forward, no boost."""
        y = np.broadcast_to(np.asarray(yaw_rad, float), (int(batch),))
        return cls.make(batch, quat_from_euler(0.0 * y, 0.0 * y, y), thrust_n=thrust_n)

    @property
    def batch(self) -> int:
        return int(self.thrust_n.shape[0])

    def validate(self, batch: int) -> None:
        """Raise :class:`FlightControlError` unless the shapes match ``batch`` and values are finite."""
        shapes = (("q_sp_ned_to_frd", (batch, 4)), ("body_rate_ff_frd_rad_s", (batch, 3)),
                  ("thrust_n", (batch,)), ("angle_boost", (batch,)))
        for name, shp in shapes:
            v = getattr(self, name)
            if not isinstance(v, np.ndarray) or v.shape != shp:
                raise FlightControlError(f"InnerSetpoint.{name} has shape {np.shape(v)}: expected {shp} (a numpy array)")
        q = self.q_sp_ned_to_frd
        total = float(q.sum()) + float(self.body_rate_ff_frd_rad_s.sum()) + float(self.thrust_n.sum())
        if not math.isfinite(total):
            for name, _ in shapes[:3]:
                if not np.all(np.isfinite(getattr(self, name))):
                    raise FlightControlError(f"InnerSetpoint.{name} has non-finite values: expected finite numbers")
        n = np.sqrt(np.einsum("ij,ij->i", q, q))
        if np.any(np.abs(n - 1.0) > 1e-3):
            raise FlightControlError(f"InnerSetpoint.q_sp_ned_to_frd has norm {n.min():.6g}..{n.max():.6g}: expected unit quaternions (within 1e-3)")
        if np.any(self.thrust_n < 0.0):
            raise FlightControlError("InnerSetpoint.thrust_n has negative values: expected thrust >= 0 N")


# ---------------------------------------------------------------------------------------------
# Gains
# ---------------------------------------------------------------------------------------------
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


@dataclass(frozen=True)
class OuterLoopGains:
    """Position / velocity loops of the autopilot's own modes (PX4 MPC_* defaults)."""

    pos_p_1_s: tuple[float, float, float] = param("1/s", default=(0.95, 0.95, 1.0), gt=0.0, length=3,
                                                  doc="MPC_XY_P, MPC_Z_P")
    vel_p_1_s: tuple[float, float, float] = param("1/s", default=(1.8, 1.8, 4.0), gt=0.0, length=3,
                                                  doc="MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC")
    vel_i_1_s2: tuple[float, float, float] = param("1/s^2", default=(0.4, 0.4, 2.0), ge=0.0, length=3,
                                                   doc="MPC_XY_VEL_I_ACC, MPC_Z_VEL_I_ACC")
    vel_integral_limit_m_s2: tuple[float, float, float] = param(
        "m/s^2", default=(6.0, 6.0, 6.0), ge=0.0, length=3, doc="anti-windup clamp of the velocity integral")
    max_speed_xy_m_s: float = param("m/s", default=12.0, gt=0.0, doc="MPC_XY_VEL_MAX")
    max_speed_up_m_s: float = param("m/s", default=3.0, gt=0.0, doc="MPC_Z_VEL_MAX_UP")
    max_speed_down_m_s: float = param("m/s", default=1.5, gt=0.0, doc="MPC_Z_VEL_MAX_DN")
    land_speed_m_s: float = param("m/s", default=0.7, gt=0.0, doc="MPC_LAND_SPEED")
    min_thrust_ratio: float = param("-", default=0.12, ge=0.0, lt=1.0, doc="MPC_THR_MIN of T_max")


# ---------------------------------------------------------------------------------------------
# Attitude controller
# ---------------------------------------------------------------------------------------------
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
        self.integral_n_m = [0.0, 0.0, 0.0]
        self._e = tuple(tuple(float(v) for v in row) for row in np.eye(4))
        self._ff = (0.0, 0.0, 0.0)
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
        """Moments (N m, FRD) for the attitude and body rates; advances the integral."""
        e = self._e
        s = 0.0
        v = [0.0, 0.0, 0.0]
        for i in range(4):
            r = e[i]
            qi = ((r[0] * q0 + r[1] * q1) + r[2] * q2) + r[3] * q3
            if i == 0:
                s = 1.0 if qi > 0.0 else (-1.0 if qi < 0.0 else 0.0)
            else:
                v[i - 1] = qi
        k2, ff, rmax, jkr, jki, lim, ig = self._k2, self._ff, self._rmax, self._jkr, self._jki_dt, self._ilim, self.integral_n_m
        out = [0.0, 0.0, 0.0]
        w = (w0, w1, w2)
        for a in range(3):
            r = s * k2[a] * v[a] + ff[a]
            if r > rmax[a]:
                r = rmax[a]
            elif r < -rmax[a]:
                r = -rmax[a]
            err = r - w[a]
            if not freeze:
                i_new = ig[a] + err * jki[a]
                ig[a] = lim[a] if i_new > lim[a] else (-lim[a] if i_new < -lim[a] else i_new)
            out[a] = err * jkr[a] + ig[a]
        return out[0], out[1], out[2]


# ---------------------------------------------------------------------------------------------
# Outer loops
# ---------------------------------------------------------------------------------------------
def climb_rate_from_thrust(thrust: ArrayLike, speed_up_m_s: float = 2.5, speed_down_m_s: float = 1.5) -> Array:
    """ArduPilot GUIDED_NOGPS default: thrust in [0, 1] as a climb rate (m/s, up positive).

    0.5 holds; above, ``(t - 0.5) * 2 * WPNAV_SPEED_UP``; below, ``-(0.5 - t) * 2 * WPNAV_SPEED_DN``
    (``../shared/docs/flight-stacks.md``; defaults 2.5 and 1.5 m/s)."""
    t = np.clip(np.asarray(thrust, dtype=float), 0.0, 1.0)
    return np.where(t >= 0.5, (t - 0.5) * 2.0 * speed_up_m_s, -(0.5 - t) * 2.0 * speed_down_m_s)


def attitude_from_acceleration(accel_ned_m_s2: ArrayLike, yaw_rad: ArrayLike, params: VehicleParams,
                               min_thrust_ratio: float = 0.12) -> tuple[Array, Array]:
    """(q_sp (B, 4), thrust_n (B,)) that produce the acceleration setpoint (module docstring).

    The specific force ``f = a - g e3`` is kept at least ``min_thrust_ratio`` T_max / m upward,
    its horizontal part limited to ``|f_z| tan(max_tilt)`` and the total to T_max / m (the
    horizontal part is cut first)."""
    a = np.atleast_2d(np.asarray(accel_ned_m_s2, dtype=float))
    yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=float), a.shape[:1])
    m = params.mass_kg
    f_max = params.max_thrust_n / m
    f = a - np.array([0.0, 0.0, GRAVITY_M_S2])
    fz = np.minimum(f[:, 2], -min_thrust_ratio * f_max)  # up (negative z) at least the minimum
    fz = np.maximum(fz, -f_max)
    fxy = f[:, 0:2]
    nxy = np.linalg.norm(fxy, axis=1)
    lim = np.minimum(-fz * math.tan(math.radians(params.max_tilt_deg)), np.sqrt(np.maximum(f_max**2 - fz**2, 0.0)))
    scale = np.where(nxy > lim, lim / np.maximum(nxy, 1e-12), 1.0)
    f = np.concatenate([fxy * scale[:, None], fz[:, None]], axis=1)
    norm = np.linalg.norm(f, axis=1)
    b3 = -f / norm[:, None]
    q_yaw = quat_from_euler(0.0 * yaw, 0.0 * yaw, yaw)
    bh = ned_to_frd(q_yaw, b3)  # body z axis in the heading frame
    roll = np.arctan2(-bh[:, 1], np.hypot(bh[:, 0], bh[:, 2]))
    pitch = np.arctan2(bh[:, 0], bh[:, 2])
    return quat_from_euler(roll, pitch, yaw), m * norm


class OuterLoops:
    """The autopilot's position, velocity and climb-rate loops for a batch (module docstring).

    Stateful (velocity integrals); call one of the ``*_setpoint`` methods every control period
    with that period ``dt_s`` and the autopilot's estimate of position and velocity. Switching
    between the modes keeps the integrals (bumpless for the wind it has learnt); :meth:`reset`
    zeroes them.
    """

    def __init__(self, params: VehicleParams, batch: int = 1, gains: OuterLoopGains | None = None) -> None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise FlightControlError(f"batch={batch!r} is out of range: expected an integer >= 1")
        self.params = params
        self.gains = gains or OuterLoopGains()
        self.batch = int(batch)
        self.vel_integral_m_s2 = np.zeros((self.batch, 3))
        self.climb_integral_m_s2 = np.zeros(self.batch)

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Zero the integrals (all, or where ``mask``)."""
        if mask is None:
            self.vel_integral_m_s2[:] = 0.0
            self.climb_integral_m_s2[:] = 0.0
        else:
            mk = np.asarray(mask, bool)
            self.vel_integral_m_s2[mk] = 0.0
            self.climb_integral_m_s2[mk] = 0.0

    def _b3(self, v: ArrayLike, name: str) -> Array:
        a = np.asarray(v, dtype=float)
        try:
            a = np.broadcast_to(a, (self.batch, 3))
        except ValueError:
            raise FlightControlError(f"{name} has shape {a.shape}: expected (3,) or ({self.batch}, 3)") from None
        if not np.all(np.isfinite(a)):
            raise FlightControlError(f"{name} has non-finite values: expected finite numbers")
        return a

    def _b1(self, v: ArrayLike, name: str) -> Array:
        a = np.asarray(v, dtype=float)
        try:
            a = np.broadcast_to(a, (self.batch,))
        except ValueError:
            raise FlightControlError(f"{name} has shape {a.shape}: expected () or ({self.batch},)") from None
        if not np.all(np.isfinite(a)):
            raise FlightControlError(f"{name} has non-finite values: expected finite numbers")
        return a

    @staticmethod
    def _dt(dt_s: float) -> float:
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
            raise FlightControlError(f"dt_s={dt_s!r} is out of range: expected 0 < dt_s <= 1 s")
        return float(dt_s)

    def _velocity_loop(self, vel_sp: Array, vel: Array, dt: float) -> Array:
        g = self.gains
        err = vel_sp - vel
        lim = np.array(g.vel_integral_limit_m_s2)
        self.vel_integral_m_s2 = np.clip(self.vel_integral_m_s2 + np.array(g.vel_i_1_s2) * err * dt, -lim, lim)
        return np.array(g.vel_p_1_s) * err + self.vel_integral_m_s2

    def _limit_velocity(self, vel_sp: Array) -> Array:
        g = self.gains
        vxy = vel_sp[:, 0:2]
        n = np.linalg.norm(vxy, axis=1)
        s = np.where(n > g.max_speed_xy_m_s, g.max_speed_xy_m_s / np.maximum(n, 1e-12), 1.0)
        vz = np.clip(vel_sp[:, 2], -g.max_speed_up_m_s, g.max_speed_down_m_s)
        return np.concatenate([vxy * s[:, None], vz[:, None]], axis=1)

    def _to_setpoint(self, acc: Array, yaw: Array) -> InnerSetpoint:
        q, t = attitude_from_acceleration(acc, yaw, self.params, self.gains.min_thrust_ratio)
        return InnerSetpoint(q, np.zeros((self.batch, 3)), t, np.zeros(self.batch, dtype=bool))

    def hold_setpoint(self, pos_ned_m: ArrayLike, vel_ned_m_s: ArrayLike, target_pos_ned_m: ArrayLike,
                      yaw_rad: ArrayLike, dt_s: float,
                      target_vel_ned_m_s: ArrayLike = (0.0, 0.0, 0.0)) -> InnerSetpoint:
        """Position and altitude hold at ``target_pos_ned_m`` (B, 3) with heading ``yaw_rad`` (B,),
        the target moving at ``target_vel_ned_m_s`` (B, 3) (a trajectory; zero for a hold).

        ``vel_sp = K_pos (target - pos) + v_target`` (speed-limited), ``a = K_vel (vel_sp - vel) + I``."""
        dt = self._dt(dt_s)
        pos, vel = self._b3(pos_ned_m, "pos_ned_m"), self._b3(vel_ned_m_s, "vel_ned_m_s")
        tgt = self._b3(target_pos_ned_m, "target_pos_ned_m")
        tgt_vel = self._b3(target_vel_ned_m_s, "target_vel_ned_m_s")
        yaw = self._b1(yaw_rad, "yaw_rad")
        vel_sp = self._limit_velocity(np.array(self.gains.pos_p_1_s) * (tgt - pos) + tgt_vel)
        return self._to_setpoint(self._velocity_loop(vel_sp, vel, dt), yaw)

    def land_setpoint(self, pos_ned_m: ArrayLike, vel_ned_m_s: ArrayLike, hold_pos_ned_m: ArrayLike,
                      yaw_rad: ArrayLike, dt_s: float, descent_speed_m_s: float | None = None) -> InnerSetpoint:
        """Descend at ``descent_speed_m_s`` (default MPC_LAND_SPEED 0.7 m/s) holding the
        horizontal position of ``hold_pos_ned_m`` (its z is ignored)."""
        dt = self._dt(dt_s)
        pos, vel = self._b3(pos_ned_m, "pos_ned_m"), self._b3(vel_ned_m_s, "vel_ned_m_s")
        tgt = self._b3(hold_pos_ned_m, "hold_pos_ned_m")
        yaw = self._b1(yaw_rad, "yaw_rad")
        speed = self.gains.land_speed_m_s if descent_speed_m_s is None else float(descent_speed_m_s)
        if not (math.isfinite(speed) and 0.0 < speed <= 10.0):
            raise FlightControlError(f"descent_speed_m_s={descent_speed_m_s!r} is out of range: expected 0 < speed <= 10 m/s")
        vel_sp = np.array(self.gains.pos_p_1_s) * (tgt - pos)
        vel_sp[:, 2] = speed
        vel_sp = self._limit_velocity(vel_sp)
        vel_sp[:, 2] = speed
        return self._to_setpoint(self._velocity_loop(vel_sp, vel, dt), yaw)

    def climb_rate_setpoint(self, q_sp_ned_to_frd: ArrayLike, climb_rate_m_s: ArrayLike,
                            vel_ned_m_s: ArrayLike, dt_s: float,
                            body_rate_ff_frd_rad_s: ArrayLike = (0.0, 0.0, 0.0)) -> InnerSetpoint:
        """ArduPilot's attitude + climb rate (``climb_rate_m_s`` up positive, see
        :func:`climb_rate_from_thrust`): the commanded attitude, and the thrust of a vertical-speed
        PI loop ``m (g + K (c - h') + I)`` with angle boost on."""
        dt = self._dt(dt_s)
        q = np.asarray(q_sp_ned_to_frd, dtype=float)
        q = quat_normalize(np.broadcast_to(q, (self.batch, 4)))
        c = self._b1(climb_rate_m_s, "climb_rate_m_s")
        vel = self._b3(vel_ned_m_s, "vel_ned_m_s")
        g = self.gains
        err = c - (-vel[:, 2])
        lim = g.vel_integral_limit_m_s2[2]
        self.climb_integral_m_s2 = np.clip(self.climb_integral_m_s2 + g.vel_i_1_s2[2] * err * dt, -lim, lim)
        a_up = g.vel_p_1_s[2] * err + self.climb_integral_m_s2
        t = np.clip(self.params.mass_kg * (GRAVITY_M_S2 + a_up), 0.0, self.params.max_thrust_n)
        ff = np.array(np.broadcast_to(np.asarray(body_rate_ff_frd_rad_s, float), (self.batch, 3)))
        return InnerSetpoint(np.array(q), ff, t, np.ones(self.batch, dtype=bool))
