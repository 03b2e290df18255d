"""The lateral law (paper Remark 1): backstepping on the jerk dynamics, with a wind estimate.

Derivation in ``docs/control.md``; summary. With the heave channel decoupled (the thrust
magnitude makes the vertical specific force ``u + g``, :mod:`companion.control.altitude`),
the horizontal motion in NED, per axis, is the strict-feedback chain ("the jerk dynamics")::

    p_dot = v,   v_dot = a + d,   a_dot = j(omega),   omega_dot = J^-1 (M - omega x J omega)

where ``a = g tau`` is the horizontal thrust acceleration of the tilt vector
``tau = -b3_h / b3_z`` (``b3`` the body z axis in NED; ``|tau| = tan(tilt)``), ``d`` the wind
acceleration ``-K_w V / m`` of eq. 34 (constant plus a bounded random part), the jerk ``j`` is
set by the body rates (``b3_dot = omega_y b1 - omega_x b2``) and the rate by the moments.
With the pad's lateral position ``p_r`` (and ``v_r``, ``a_r``) as reference, the errors
``x1 = p - p_r``, ``x2 = v - v_r`` and the paper's gains ``K1 = K2 = diag(1, 1)``,
``K3 = K4 = diag(3, 3, 3)`` (Section IV.B), the backstepping steps are:

1. ``z1 = x1``, virtual velocity ``alpha1 = v_r - K1 z1``;
2. ``z2 = x2 + K1 x1``, virtual acceleration (adaptive backstepping, ``d_hat`` the wind estimate)::

       alpha2 = a_r - (I + K1 K2) x1 - (K1 + K2) x2 - d_hat,      d_hat_dot = gamma z2

   With ``a = alpha2`` and ``V2 = |z1|^2 / 2 + |z2|^2 / 2 + |d - d_hat|^2 / (2 gamma)``:
   ``V2_dot = -z1' K1 z1 - z2' K2 z2`` for a constant wind, so ``x1 -> 0`` with no offset
   (pure backstepping, ``gamma = 0``, leaves ``x1 = -d / (1 + K1 K2)``, 1.3 m in the paper's
   15.4 m/s wind: the estimate is needed);
3. ``z3 = a - alpha2`` (``a`` from the measured attitude), desired jerk
   ``j_d = alpha2_dot - z2 - K3 z3`` with
   ``alpha2_dot = -(I + K1 K2) x2 - (K1 + K2)(a + d_hat - a_r) - gamma z2``;
4. ``z4 = omega - omega_d``, moments ``M = J (omega_d_dot - (...) - K4 z4) + omega x J omega``:
   this step is the autopilot's rate loop, which MAVLink does not let a companion replace.

The companion therefore sends the attitude whose tilt vector is ``alpha2 / g`` at the held
heading (the autopilot's attitude loop closes step 3 on it), and as body-rate feed-forward
the rates of step 3, ``tau_dot = j_d / g`` (the yaw rate, ``-K3[2]`` times the heading error).
An autopilot that uses the feed-forward (ArduPilot with ``type_mask`` 0, the simulator) gets
the full step 3; one that ignores roll and pitch rates in attitude mode (PX4) closes it with
its own attitude gain.

Attitude from the tilt vector at heading ``psi`` (Z-Y-X, eq. 3): in the heading frame
``(tau_f, tau_r) = Rz(psi)^T tau`` and ``b3 = (cos phi sin theta, -sin phi, cos phi cos theta)``,
so ``theta = -atan(tau_f)`` and ``phi = atan(tau_r cos theta)``; their rates follow by
differentiation and become body rates through the inverse of eq. 3.

All functions accept leading batch dimensions (vectors ``(..., 2)``, quaternions ``(..., 4)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion import frames
from companion.constants import GRAVITY_M_S2
from companion.control._num import arr, stack_last

if TYPE_CHECKING:
    from companion.profile import LandingProfile

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class LateralGains:
    """Gains of the lateral law. ``k1``, ``k2``: planar diagonals (1/s); ``k3``, ``k4``: diagonals
    (north, east, yaw) (1/s); ``gamma``: wind-estimate adaptation (1/s^2); ``max_tilt_rad``."""

    k1: Array
    k2: Array
    k3: Array
    k4: Array
    gamma_1_s2: float
    max_tilt_rad: float
    if TYPE_CHECKING:  # python floats of the diagonals, set by __post_init__; not fields at run time
        k1_f: tuple[float, ...] = field(init=False)
        k3_f: tuple[float, ...] = field(init=False)
        c1_f: tuple[float, ...] = field(init=False)
        c2_f: tuple[float, ...] = field(init=False)

    @classmethod
    def from_profile(cls, profile: LandingProfile) -> LateralGains:
        return cls(
            k1=arr(profile.lateral_k1),
            k2=arr(profile.lateral_k2),
            k3=arr(profile.lateral_k3),
            k4=arr(profile.lateral_k4),
            gamma_1_s2=float(profile.lateral_adaptation_1_s2),
            max_tilt_rad=float(profile.max_tilt_rad),
        )

    @property
    def max_tilt_tan(self) -> float:
        return float(np.tan(self.max_tilt_rad))

    def __post_init__(self) -> None:
        # python floats of the diagonals, for the per-axis arithmetic of lateral_law
        object.__setattr__(self, "k1_f", tuple(float(v) for v in self.k1))
        object.__setattr__(self, "k3_f", tuple(float(v) for v in self.k3))
        object.__setattr__(self, "c1_f", tuple(float(v) for v in self.c1))
        object.__setattr__(self, "c2_f", tuple(float(v) for v in self.c2))

    @property
    def c1(self) -> Array:
        """``I + K1 K2`` (diagonal): the position gain of ``alpha2``."""
        return 1.0 + self.k1 * self.k2

    @property
    def c2(self) -> Array:
        """``K1 + K2`` (diagonal): the velocity gain of ``alpha2``."""
        return self.k1 + self.k2


@dataclass(slots=True)
class LateralOutput:
    """One evaluation of the lateral law (arrays of the batch shape)."""

    q_ned_to_frd: Array
    """Attitude setpoint (..., 4)."""
    body_rates_frd_rad_s: Array
    """Body-rate feed-forward (..., 3)."""
    roll_rad: Array
    pitch_rad: Array
    accel_cmd_ned_m_s2: Array
    """``alpha2``, the horizontal thrust acceleration commanded, after the tilt limit (..., 2)."""
    jerk_cmd_ned_m_s3: Array
    """``j_d`` of step 3 (..., 2)."""
    d_hat_rate_m_s3: Array
    """``gamma z2``: the wind estimate's derivative (..., 2); zero where the tilt is limited."""
    tilt_limited: BoolArray
    """True where ``|alpha2| / g`` exceeded ``tan(max tilt)``."""


def tilt_vector(q_ned_to_frd: ArrayLike) -> tuple[Array, Array, Array]:
    """``(tau, b3_z, yaw)`` of an attitude: the tilt vector ``-b3_h / b3_z`` (..., 2), the
    vertical component of the body z axis ``cos(phi) cos(theta)`` (...) and the heading (rad),
    from the body z axis ``b3 = R e3`` (:func:`companion.frames.body_z_axis_and_yaw`)."""
    b3, yaw = frames.body_z_axis_and_yaw(q_ned_to_frd)
    b3z = b3[..., 2][()]
    safe = np.maximum(b3z, 1e-6)
    tau = stack_last(-b3[..., 0][()] / safe, -b3[..., 1][()] / safe)
    return tau, b3z, yaw


def hold_wind_estimate(q_ned_to_frd: ArrayLike) -> Array:
    """Wind estimate of a vehicle holding still: ``d_hat = -g tau`` (the thrust balances the wind).

    Used to start the law without a bump when it takes over from the autopilot's hold mode.
    """
    tau = tilt_vector(q_ned_to_frd)[0]
    return -GRAVITY_M_S2 * tau


def wrap_angle(a: ArrayLike) -> Array:
    """Angle wrapped into [-pi, pi) (rad)."""
    return (arr(a) + np.pi) % (2.0 * np.pi) - np.pi


def lateral_law(
    gains: LateralGains,
    pos_err_ned_m: ArrayLike,
    vel_err_ned_m_s: ArrayLike,
    ref_accel_ned_m_s2: ArrayLike,
    d_hat_ned_m_s2: ArrayLike,
    tilt_meas: ArrayLike,
    yaw_meas_rad: ArrayLike,
    yaw_hold_rad: ArrayLike,
    specific_force_m_s2: ArrayLike = GRAVITY_M_S2,
) -> LateralOutput:
    """Evaluate steps 1-3 of the lateral backstepping law (see the module docstring).

    ``pos_err`` = ``p - p_r``, ``vel_err`` = ``v - v_r`` (horizontal NED, (..., 2)); the
    reference acceleration ``a_r`` (..., 2); the wind estimate ``d_hat`` (..., 2); the measured
    tilt vector (..., 2) (:func:`tilt_vector`) and heading (...); the heading to hold (...);
    the vertical specific force ``f = u + g`` the heave law makes the thrust produce (m/s^2,
    low-passed by the caller; default ``g``): the horizontal thrust acceleration of a tilt
    vector is ``f tau``, so ``tau = alpha2 / f`` keeps the lateral channel decoupled from the
    heave's accelerations. Returns the attitude setpoint and body-rate feed-forward; the caller
    integrates ``d_hat`` with :func:`step_wind_estimate`.
    """
    x1 = arr(pos_err_ned_m)
    x2 = arr(vel_err_ned_m_s)
    a_r = arr(ref_accel_ned_m_s2)
    d_hat = arr(d_hat_ned_m_s2)
    tm = arr(tilt_meas)
    gamma = gains.gamma_1_s2
    g = arr(specific_force_m_s2)

    def axis(i: int) -> tuple[Array, Array, Array]:
        # per axis (north i = 0, east i = 1) on component arrays: cheaper than (..., 2) arrays
        k1, c1, c2, k3 = gains.k1_f[i], gains.c1_f[i], gains.c2_f[i], gains.k3_f[i]
        # [()] turns a 0-d array into a numpy scalar (5-10x faster arithmetic), a no-op on batches
        p, v, ar, dh = x1[..., i][()], x2[..., i][()], a_r[..., i][()], d_hat[..., i][()]
        am = g * tm[..., i][()]
        z2 = v + k1 * p                                    # step 2 error
        alpha2 = ar - c1 * p - c2 * v - dh                 # virtual acceleration
        alpha2_dot = -c1 * v - c2 * (am + dh - ar) - gamma * z2
        jerk = alpha2_dot - z2 - k3 * (am - alpha2)        # step 3: desired jerk
        return alpha2 / g, jerk / g, gamma * z2

    tx, dtx, rx = axis(0)
    ty, dty, ry = axis(1)

    # tilt limit on the commanded tilt vector tau = alpha2 / g
    norm = np.sqrt(tx * tx + ty * ty)
    tmax = gains.max_tilt_tan
    limited = norm > tmax
    if limited.any():
        scale = np.where(limited, tmax / np.where(limited, norm, 1.0), 1.0)
        tx, ty, dtx, dty = tx * scale, ty * scale, dtx * scale, dty * scale
        rx = np.where(limited, 0.0, rx)
        ry = np.where(limited, 0.0, ry)

    psi_dot = -gains.k3_f[2] * wrap_angle(arr(yaw_meas_rad) - arr(yaw_hold_rad))
    q_sp, rates, phi, theta = attitude_from_tilt(tx, ty, dtx, dty, yaw_hold_rad, psi_dot)
    return LateralOutput(
        q_ned_to_frd=q_sp,
        body_rates_frd_rad_s=rates,
        roll_rad=phi,
        pitch_rad=theta,
        accel_cmd_ned_m_s2=stack_last(g * tx, g * ty),
        jerk_cmd_ned_m_s3=stack_last(g * dtx, g * dty),
        d_hat_rate_m_s3=stack_last(rx, ry),
        tilt_limited=limited,
    )


def attitude_from_tilt(tau_n: ArrayLike, tau_e: ArrayLike, tau_n_dot: ArrayLike, tau_e_dot: ArrayLike,
                       yaw_rad: ArrayLike, yaw_rate_rad_s: ArrayLike = 0.0) -> tuple[Array, Array, Array, Array]:
    """The attitude whose tilt vector is ``tau`` at heading ``psi``, and its body rates.

    In the heading frame ``(tau_f, tau_r) = Rz(psi)^T tau``; Z-Y-X Euler angles (eq. 3) give
    ``b3 = (cos phi sin theta, -sin phi, cos phi cos theta)``, so ``tau_f = -tan theta`` and
    ``tau_r = tan phi / cos theta``::

        theta = -atan(tau_f),                 theta_dot = -tau_f_dot / (1 + tau_f^2)
        phi   = atan(tau_r cos theta),        phi_dot = (tau_r_dot cos theta - tau_r sin theta theta_dot)
                                                        / (1 + tau_r^2 cos^2 theta)

    (the heading frame turns with ``psi_dot``; the term it adds to ``tau_dot`` is neglected, the
    yaw rate being the small heading-hold correction). Body rates from the Euler rates by the
    inverse of eq. 3 (:func:`companion.frames.body_rates_from_euler_rates`).
    Returns ``(q_ned_to_frd, body_rates_frd, phi, theta)``.
    """
    psi = arr(yaw_rad)
    cpsi, spsi = np.cos(psi), np.sin(psi)
    tx, ty, dtx, dty = arr(tau_n), arr(tau_e), arr(tau_n_dot), arr(tau_e_dot)
    tf = cpsi * tx + spsi * ty
    tr = -spsi * tx + cpsi * ty
    dtf = cpsi * dtx + spsi * dty
    dtr = -spsi * dtx + cpsi * dty
    theta = -np.arctan(tf)
    cth, sth = np.cos(theta), np.sin(theta)
    theta_dot = -dtf / (1.0 + tf * tf)
    w = tr * cth
    phi = np.arctan(w)
    phi_dot = (dtr * cth - tr * sth * theta_dot) / (1.0 + w * w)
    q, rates = frames.quat_and_body_rates_from_euler(phi, theta, psi, phi_dot, theta_dot, yaw_rate_rad_s)
    return q, rates, phi, theta


def step_wind_estimate(d_hat_ned_m_s2: ArrayLike, d_hat_rate_m_s3: ArrayLike, dt_s: ArrayLike,
                       max_tilt_rad: float) -> Array:
    """Euler step of ``d_hat_dot = gamma z2``, bounded to what the tilt limit can balance."""
    dt = arr(dt_s)
    d = arr(d_hat_ned_m_s2) + arr(d_hat_rate_m_s3) * (dt[..., None] if np.ndim(dt) else dt)
    lim = GRAVITY_M_S2 * np.tan(max_tilt_rad)
    n = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    over = n > lim
    if over.any():
        d = d * np.where(over, lim / np.where(over, n, 1.0), 1.0)[..., None]
    return d
