"""One landing's control tick in plain Python floats: the daemon's path.

:meth:`companion.control.law.LandingController.update` with batch shape ``()`` (the
``companion`` daemon's) runs :func:`update_one`; numpy's per-call overhead (some 1-2 us an
operation on a 0-d array or a numpy scalar) was most of that tick's time. The batched numpy code
(:mod:`~companion.control.altitude`, :mod:`~companion.control.lateral`,
:mod:`~companion.control.thrust`, :mod:`~companion.control.monitor`, the campaign's) stays the
reference: this module does the same operations in the same order on floats (``x * x`` where
numpy squares, :func:`math.atan2` / :func:`math.sin` / ... which give numpy's float64 results
bit for bit, NaN propagated as :func:`numpy.maximum` / :func:`numpy.minimum` do), and
``tests/companion/test_single_path.py`` holds the two bit-equal over seeded random ticks with
NaN, idle and saturated inputs.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from companion.constants import GRAVITY_M_S2
from companion.control.contract import Command, ControllerState, Measurement, Reference

if TYPE_CHECKING:
    from companion.control.altitude import IntegralAction
    from companion.control.estimator import RelativeEstimator
    from companion.control.lateral import LateralGains
    from companion.control.monitor import EllipsoidMonitor
    from companion.control.thrust import ThrustMapping


class OneVehicleController(Protocol):
    """What :func:`update_one` reads of :class:`companion.control.law.LandingController` (a
    Protocol, so that this module never imports the law back)."""

    state: ControllerState
    k: NDArray[np.float64]
    mass_kg: float
    pad_above_deck_m: float
    max_dt_s: float
    force_filter_s: float
    lateral_gains: LateralGains
    min_tilt_cos: float
    thrust_map: ThrustMapping
    thrust_min_n: float
    thrust_max_n: float
    monitor: EllipsoidMonitor
    _max_tilt_tan: float
    _wind_limit: float
    estimator: RelativeEstimator | None
    integral: IntegralAction | None

_PI = float(np.pi)
_TWO_PI = 2.0 * float(np.pi)
_isnan = math.isnan
_isfinite = math.isfinite
_FMAX = float(np.finfo(float).max)


def _max(a: float, b: float) -> float:
    """``np.maximum`` of two floats (NaN from either side)."""
    return a if (a != a or a >= b) else b


def _min(a: float, b: float) -> float:
    """``np.minimum`` of two floats (NaN from either side)."""
    return a if (a != a or a <= b) else b


def _quat_from_euler(phi: float, th: float, psi: float) -> tuple[float, float, float, float]:
    """:func:`companion.frames.quat_from_euler` on floats."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * th), math.sin(0.5 * th)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _nan_to_num(x: float) -> float:
    if x != x:
        return 0.0
    if x == math.inf:
        return _FMAX
    if x == -math.inf:
        return -_FMAX
    return x


def _pair(x: Any) -> tuple[float, float]:
    """A (2,) array (or a scalar, broadcast) as two floats."""
    if type(x) is np.ndarray and x.ndim:
        a, b = x.tolist()
        return float(a), float(b)
    v = float(x)
    return v, v


def update_one(ctl: OneVehicleController, t_s: Any, meas: Measurement, ref: Reference) -> Command | None:
    """:meth:`LandingController.update` for batch shape ``()`` (see the module notes); None for
    an infinite heading to hold (``math.cos`` raises where numpy gives NaN: the caller runs the
    reference instead; nothing has changed)."""
    from companion.autopilot import AutopilotKind

    yaw_ref = float(ref.yaw_rad)
    if yaw_ref == math.inf or yaw_ref == -math.inf:
        return None
    st = ctl.state
    t = float(t_s)
    if st.t_prev_s is None:
        dt = 0.0
    else:
        dt = _min(_max(t - float(st.t_prev_s), 0.0), ctl.max_dt_s)

    px, py, pz = np.asarray(meas.pos_ned_m, dtype=float).tolist()
    vx, vy, vz = np.asarray(meas.vel_ned_m_s, dtype=float).tolist()
    qw, qx, qy, qz = np.asarray(meas.q_ned_to_frd, dtype=float).tolist()
    dx, dy, dz = np.asarray(meas.pad_pos_ned_m, dtype=float).tolist()
    dvx, dvy, dvz = np.asarray(meas.pad_vel_ned_m_s, dtype=float).tolist()
    est = ctl.estimator
    if est is not None:  # estimator.RelativeEstimator.filter on floats
        px, py, pz, vx, vy, vz, dz, dvz = est.filter_one(dt, px, py, pz, vx, vy, vz, dz, dvz)

    # --- altitude (eqs. 8-11) and decoupling: altitude.heave_error, virtual_control
    deck = -dz - ctl.pad_above_deck_m
    href = float(ref.height_m)
    e1 = -pz - deck - href
    e2 = -vz - -dvz - float(ref.height_rate_m_s)
    k0, k1 = ctl.k.tolist()
    u = k0 * e1 + k1 * e2 + float(ref.height_accel_m_s2)
    ia = ctl.integral
    if ia is not None:
        u = u + float(st.heave_integral_m_s2)
    # lateral.tilt_vector (frames.body_z_axis_and_yaw)
    b3x = 2 * (qx * qz + qw * qy)
    b3y = 2 * (qy * qz - qw * qx)
    b3z = 1 - 2 * (qx * qx + qy * qy)
    yaw_meas = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    safe = _max(b3z, 1e-6)
    tmx, tmy = -b3x / safe, -b3y / safe
    # altitude.decoupled_thrust
    tilt_limited = b3z < ctl.min_tilt_cos
    c_used = _max(b3z, ctl.min_tilt_cos)
    t_raw = ctl.mass_kg * (u + GRAVITY_M_S2) / c_used
    t_lo, t_hi = ctl.thrust_min_n, ctl.thrust_max_n
    thrust_n = _min(_max(t_raw, t_lo), t_hi)
    thrust_saturated = (t_raw > t_hi) | (t_raw < t_lo)
    # thrust.thrust_command
    tm = ctl.thrust_map
    scale = tm.hover_thrust / (tm.mass_kg * GRAVITY_M_S2)
    if tm.kind is AutopilotKind.PX4:
        raw = thrust_n * scale
    elif tm.kind is AutopilotKind.ARDUPILOT:
        raw = thrust_n * c_used * scale
    else:  # pragma: no cover - enum exhausted
        raise ValueError(f"unknown autopilot kind {tm.kind!r}")
    thrust = _min(_max(raw, 0.0), 1.0)
    clipped = (raw > 1.0) | (raw < 0.0)
    if est is not None:
        est.set_input_one(thrust_n, b3z, tmx, tmy, ctl.mass_kg)

    # --- lateral (Remark 1): lateral.lateral_law
    ox, oy = _pair(ref.lateral_offset_ned_m)
    orx, ory = _pair(ref.lateral_offset_rate_m_s)
    arx, ary = _pair(ref.lateral_offset_accel_m_s2)
    if meas.pad_accel_ned_m_s2 is not None:  # law.py: the pad's acceleration fed forward (issue 13)
        pan, pae = np.asarray(meas.pad_accel_ned_m_s2, dtype=float).tolist()[:2]
        arx, ary = arx + pan, ary + pae
    x1n = px - dx - ox
    x1e = py - dy - oy
    x2n = vx - dvx - orx
    x2e = vy - dvy - ory
    dhn, dhe = st.wind_estimate_ned_m_s2.tolist()
    g = float(st.specific_force_m_s2)
    gains = ctl.lateral_gains
    gamma = gains.gamma_1_s2

    def axis(i: int, p: float, v: float, ar: float, dh: float, tmi: float) -> tuple[float, float, float]:
        k1_, c1, c2, k3 = gains.k1_f[i], gains.c1_f[i], gains.c2_f[i], gains.k3_f[i]
        am = g * tmi
        z2 = v + k1_ * p
        alpha2 = ar - c1 * p - c2 * v - dh
        alpha2_dot = -c1 * v - c2 * (am + dh - ar) - gamma * z2
        jerk = alpha2_dot - z2 - k3 * (am - alpha2)
        return alpha2 / g, jerk / g, gamma * z2

    tx, dtx, rx = axis(0, x1n, x2n, arx, dhn, tmx)
    ty, dty, ry = axis(1, x1e, x2e, ary, dhe, tmy)
    norm = math.sqrt(tx * tx + ty * ty)
    tmax = ctl._max_tilt_tan
    lat_limited = norm > tmax
    if lat_limited:
        sc = tmax / norm
        tx, ty, dtx, dty = tx * sc, ty * sc, dtx * sc, dty * sc
        rx = ry = 0.0
    psi_dot = -gains.k3_f[2] * ((yaw_meas - yaw_ref + _PI) % _TWO_PI - _PI)
    # lateral.attitude_from_tilt
    psi = yaw_ref
    cpsi, spsi = math.cos(psi), math.sin(psi)
    tf = cpsi * tx + spsi * ty
    tr = -spsi * tx + cpsi * ty
    dtf = cpsi * dtx + spsi * dty
    dtr = -spsi * dtx + cpsi * dty
    theta = -math.atan(tf)
    cth, sth = math.cos(theta), math.sin(theta)
    theta_dot = -dtf / (1.0 + tf * tf)
    w = tr * cth
    phi = math.atan(w)
    phi_dot = (dtr * cth - tr * sth * theta_dot) / (1.0 + w * w)
    q0, q1, q2, q3 = _quat_from_euler(phi, theta, psi)
    # frames.body_rates_from_euler_rates
    sphi, cphi, sth2, cth2 = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    r0 = phi_dot - sth2 * psi_dot
    r1 = cphi * theta_dot + sphi * cth2 * psi_dot
    r2 = -sphi * theta_dot + cphi * cth2 * psi_dot

    # --- monitor (eq. 13)
    qn, qz_ = ctl.monitor._qn, ctl.monitor._qz
    v_nominal = qn[0] * e1 * e1 + qn[1] * e1 * e2 + qn[2] * e2 * e2
    v_noise = qz_[0] * e1 * e1 + qz_[1] * e1 * e2 + qz_[2] * e2 * e2

    idle = bool(ref.idle)
    if idle:
        q0, q1, q2, q3 = _quat_from_euler(0.0, 0.0, yaw_ref)
        r0 = r1 = r2 = 0.0
        thrust = 0.0
    finite = _isfinite((q0 + q1 + q2 + q3) + (r0 + r1 + r2) + thrust)
    if not finite:
        q0, q1, q2, q3 = _quat_from_euler(0.0, 0.0, _nan_to_num(yaw_ref))
        r0 = r1 = r2 = 0.0
        thrust = ctl.thrust_map.hover_command

    # --- state update: lateral.step_wind_estimate, only where finite and not idle
    if (not finite or idle) and not (finite and not idle and _isfinite(rx) and _isfinite(ry)):
        rx = ry = 0.0
    dn = dhn + rx * dt
    de = dhe + ry * dt
    n = math.sqrt(dn * dn + de * de)
    lim = ctl._wind_limit
    if n > lim:
        s = lim / n
        dn, de = dn * s, de * s
    d_new = np.array([dn, de])
    st.wind_estimate_ned_m_s2 = d_new
    if ia is not None:  # altitude.IntegralAction.step on floats
        st.heave_integral_m_s2 = np.float64(ia.step_one(
            float(st.heave_integral_m_s2), e1, dt, thrust_saturated or clipped or tilt_limited or idle or not finite))
    f_target = _min(_max(u + GRAVITY_M_S2, 0.3 * GRAVITY_M_S2), 2.0 * GRAVITY_M_S2)
    if not finite and not _isfinite(f_target):
        f_target = GRAVITY_M_S2
    if ctl.force_filter_s > 0.0:
        k_f = _min(dt / ctl.force_filter_s, 1.0)
        sf = float(st.specific_force_m_s2)
        st.specific_force_m_s2 = np.float64(sf + k_f * (f_target - sf))
    st.t_prev_s = np.float64(t)
    c = st.counters
    c.ticks += 1
    if not idle:  # an idle tick's law output is not flown: its saturations are not counted
        c.tilt_limited += tilt_limited
        c.thrust_saturated += thrust_saturated
        c.thrust_clipped += clipped
        c.lateral_tilt_limited += lat_limited
    if not finite:
        c.non_finite += 1

    f64 = np.float64
    b_: Any = np.bool_  # a numpy bool stands for the 0-d array of batch shape ()
    return Command(
        q_ned_to_frd=np.array([q0, q1, q2, q3]),
        body_rates_frd_rad_s=np.array([r0, r1, r2]),
        thrust=f64(thrust),
        thrust_n=f64(thrust_n),
        u_m_s2=f64(u),
        e1_m=f64(e1),
        e2_m_s=f64(e2),
        v_nominal=f64(v_nominal),
        v_noise=f64(v_noise),
        deck_m=f64(deck),
        tilt_cos=f64(b3z),
        roll_sp_rad=f64(phi),
        pitch_sp_rad=f64(theta),
        wind_estimate_ned_m_s2=d_new,
        lateral_error_ned_m=np.array([x1n, x1e]),
        tilt_limited=b_(tilt_limited),
        thrust_saturated=b_(thrust_saturated),
        thrust_clipped=b_(clipped),
        lateral_tilt_limited=b_(lat_limited),
        finite=b_(finite),
    )


__all__ = ["update_one"]
