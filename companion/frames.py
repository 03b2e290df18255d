"""Frames, quaternions, rotation matrices and Euler angles: the only module that converts frames.

Conventions (as MAVLink's ATTITUDE_QUATERNION and SET_ATTITUDE_TARGET):

* World frame: local NED (x north, y east, z down). Height is ``h = -z``.
* Body frame: FRD (x forward, y right, z down).
* Quaternions: Hamilton product, scalar first ``(w, x, y, z)``. The attitude quaternion
  ``q_ned_to_frd`` is the rotation that carries the NED frame onto the body FRD frame. Its
  rotation matrix ``R = rotation_frd_to_ned(q)`` maps body vectors into NED,
  ``v_ned = R @ v_frd``, which is the paper's ``R_bi`` in eq. 5 (the body-to-inertial
  rotation whose third column gives the thrust direction).
* Euler angles: roll ``phi``, pitch ``theta``, yaw ``psi`` in the aerospace Z-Y-X order of the
  paper's eq. 3: ``R = Rz(psi) @ Ry(theta) @ Rx(phi)``.

Every function accepts arrays with leading batch dimensions (quaternions ``(..., 4)``, vectors
``(..., 3)``, matrices ``(..., 3, 3)``) and does not loop in Python.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

IDENTITY_QUAT: Array = np.array([1.0, 0.0, 0.0, 0.0])


def _last_axis_stack(parts: tuple[Array, ...]) -> Array:
    """Stack components on a new last axis; plain floats give a (n,) array without 0-d arithmetic
    (keeps one control tick cheap), arrays broadcast and stack."""
    if not any(isinstance(p, np.ndarray) and p.ndim for p in parts):
        return np.array([float(p) for p in parts])
    return np.stack(np.broadcast_arrays(*parts), axis=-1)



def quat_multiply(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p ⊗ q`` of scalar-first quaternions."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out: Array = np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )
    return out


def quat_conjugate(q: ArrayLike) -> Array:
    """Conjugate (the inverse, for a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    out: Array = q * np.array([1.0, -1.0, -1.0, -1.0])
    return out


def quat_normalize(q: ArrayLike) -> Array:
    """Unit quaternion with a non-negative scalar part (the canonical one of ``±q``)."""
    qa = np.asarray(q, dtype=float)
    n = np.linalg.norm(qa, axis=-1, keepdims=True)
    qn: Array = qa / n
    return np.where(qn[..., :1] < 0.0, -qn, qn)


def quat_from_axis_angle(axis: ArrayLike, angle_rad: ArrayLike) -> Array:
    """Quaternion of a rotation by ``angle_rad`` about the unit vector ``axis``."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle_rad, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def quat_from_rotvec(rotvec: ArrayLike) -> Array:
    """Quaternion of the rotation vector ``rotvec`` (axis times angle, rad); exact near zero."""
    rv = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(rv, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle with its Taylor series near 0
    small = angle < 1e-8
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(half), k * rv], axis=-1)


def rotvec_from_quat(q: ArrayLike) -> Array:
    """Rotation vector (axis times angle in [0, pi], rad) of a quaternion (shortest rotation)."""
    q = quat_normalize(q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    small = s < 1e-8
    k = np.where(small, 2.0 / np.where(q[..., :1] == 0, 1.0, q[..., :1]), angle / np.where(small, 1.0, s))
    return k * v


def rotation_frd_to_ned(q_ned_to_frd: ArrayLike) -> Array:
    """Rotation matrix ``R`` with ``v_ned = R @ v_frd`` for the attitude ``q_ned_to_frd``."""
    q = np.asarray(q_ned_to_frd, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def quat_from_rotation(r_frd_to_ned: ArrayLike) -> Array:
    """Attitude quaternion ``q_ned_to_frd`` of a rotation matrix (inverse of
    :func:`rotation_frd_to_ned`), by Shepperd's method, vectorised."""
    r = np.asarray(r_frd_to_ned, dtype=float)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    trace = m00 + m11 + m22
    cands = np.stack(
        [
            np.stack([1 + trace, r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1),
            np.stack([r[..., 2, 1] - r[..., 1, 2], 1 + m00 - m11 - m22, r[..., 0, 1] + r[..., 1, 0], r[..., 0, 2] + r[..., 2, 0]], -1),
            np.stack([r[..., 0, 2] - r[..., 2, 0], r[..., 0, 1] + r[..., 1, 0], 1 - m00 + m11 - m22, r[..., 1, 2] + r[..., 2, 1]], -1),
            np.stack([r[..., 1, 0] - r[..., 0, 1], r[..., 0, 2] + r[..., 2, 0], r[..., 1, 2] + r[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )
    diag = np.stack([trace, m00, m11, m22], axis=-1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    return quat_normalize(q)


def quat_from_euler(roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike) -> Array:
    """``q_ned_to_frd`` from Z-Y-X Euler angles (paper eq. 3 order)."""
    phi = np.asarray(roll_rad, float)[()]
    th = np.asarray(pitch_rad, float)[()]
    psi = np.asarray(yaw_rad, float)[()]
    cr, sr = np.cos(0.5 * phi), np.sin(0.5 * phi)
    cp, sp = np.cos(0.5 * th), np.sin(0.5 * th)
    cy, sy = np.cos(0.5 * psi), np.sin(0.5 * psi)
    return _last_axis_stack((
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ))


def euler_from_quat(q_ned_to_frd: ArrayLike) -> tuple[Array, Array, Array]:
    """Z-Y-X Euler angles ``(roll, pitch, yaw)`` in rad of an attitude quaternion.

    Pitch is in [-pi/2, pi/2]; at the gimbal lock the split between roll and yaw is arbitrary.
    """
    q = np.asarray(q_ned_to_frd, dtype=float)
    if q.shape == (4,):
        # one attitude (the daemon's tick): the same operations on floats, numpy's results bit for
        # bit (math's atan2 and asin are numpy's on this platform: tests/companion/test_single_path.py)
        w, x, y, z = q.tolist()
        s = 2 * (w * y - z * x)
        s = s if (s != s or s >= -1.0) else -1.0  # np.clip(s, -1, 1), NaN kept
        s = s if (s != s or s <= 1.0) else 1.0
        f64 = np.float64
        return (f64(math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))), f64(math.asin(s)),
                f64(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def frd_to_ned(q_ned_to_frd: ArrayLike, v_frd: ArrayLike) -> Array:
    """Express a body-FRD vector in NED."""
    r = rotation_frd_to_ned(q_ned_to_frd)
    out: Array = np.einsum("...ij,...j->...i", r, np.asarray(v_frd, dtype=float))
    return out


def ned_to_frd(q_ned_to_frd: ArrayLike, v_ned: ArrayLike) -> Array:
    """Express a NED vector in body FRD."""
    r = rotation_frd_to_ned(q_ned_to_frd)
    out: Array = np.einsum("...ji,...j->...i", r, np.asarray(v_ned, dtype=float))
    return out


def quat_derivative(q_ned_to_frd: ArrayLike, omega_frd_rad_s: ArrayLike) -> Array:
    """Time derivative ``q_dot = 0.5 q ⊗ (0, omega)`` for body rates ``omega`` in FRD."""
    omega = np.asarray(omega_frd_rad_s, dtype=float)
    omega_q = np.concatenate([np.zeros(omega.shape[:-1] + (1,)), omega], axis=-1)
    return 0.5 * quat_multiply(q_ned_to_frd, omega_q)


def euler_rates_from_body_rates(roll_rad: ArrayLike, pitch_rad: ArrayLike, omega_frd_rad_s: ArrayLike) -> Array:
    """Paper eq. 3: ``(phi_dot, theta_dot, psi_dot)`` from body rates ``(p, q, r)``."""
    phi = np.asarray(roll_rad, float)
    th = np.asarray(pitch_rad, float)
    w = np.asarray(omega_frd_rad_s, float)
    p, q, r = w[..., 0], w[..., 1], w[..., 2]
    sphi, cphi, tth, cth = np.sin(phi), np.cos(phi), np.tan(th), np.cos(th)
    return np.stack(
        [p + tth * (sphi * q + cphi * r), cphi * q - sphi * r, (sphi * q + cphi * r) / cth], axis=-1
    )


def body_rates_from_euler_rates(roll_rad: ArrayLike, pitch_rad: ArrayLike, euler_rates_rad_s: ArrayLike) -> Array:
    """Inverse of eq. 3: body rates ``(p, q, r)`` from ``(phi_dot, theta_dot, psi_dot)``."""
    phi = np.asarray(roll_rad, float)[()]
    th = np.asarray(pitch_rad, float)[()]
    e = np.asarray(euler_rates_rad_s, float)
    dphi, dth, dpsi = e[..., 0][()], e[..., 1][()], e[..., 2][()]
    sphi, cphi, sth, cth = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th)
    return _last_axis_stack(
        (dphi - sth * dpsi, cphi * dth + sphi * cth * dpsi, -sphi * dth + cphi * cth * dpsi)
    )


def tilt_cosine(q_ned_to_frd: ArrayLike) -> Array:
    """``cos(phi) cos(theta)``: the vertical component of the body z axis (paper eq. 5-6)."""
    q = np.asarray(q_ned_to_frd, dtype=float)
    x, y = q[..., 1], q[..., 2]
    out: Array = 1 - 2 * (x * x + y * y)
    return out


def attitude_error_rotvec(q_ned_to_frd: ArrayLike, q_setpoint_ned_to_frd: ArrayLike) -> Array:
    """Rotation vector, in body FRD, that carries the current attitude onto the setpoint:
    ``q_err = conj(q) ⊗ q_sp`` taken the short way round."""
    q_err = quat_multiply(quat_conjugate(q_ned_to_frd), q_setpoint_ned_to_frd)
    return rotvec_from_quat(q_err)


def yaw_of(q_ned_to_frd: ArrayLike) -> Array:
    """Yaw (heading) of an attitude quaternion, rad."""
    return euler_from_quat(q_ned_to_frd)[2]


def height_m_from_z_ned_m(z_ned_m: ArrayLike) -> Array:
    """Height (up) from the NED z coordinate (down): ``h = -z``."""
    return -np.asarray(z_ned_m, dtype=float)


def body_z_axis_and_yaw(q_ned_to_frd: ArrayLike) -> tuple[Array, Array]:
    """``(b3, yaw)``: the body z axis in NED (third column of :func:`rotation_frd_to_ned`,
    ``b3[..., 2] = cos(phi) cos(theta)``) and the Z-Y-X yaw of :func:`euler_from_quat`, without
    building the whole matrix (the controller's tick needs only these)."""
    q = np.asarray(q_ned_to_frd, dtype=float)
    w, x, y, z = q[..., 0][()], q[..., 1][()], q[..., 2][()], q[..., 3][()]
    b3 = _last_axis_stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return b3, yaw


def quat_and_body_rates_from_euler(roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike,
                                   roll_rate: ArrayLike, pitch_rate: ArrayLike,
                                   yaw_rate: ArrayLike) -> tuple[Array, Array]:
    """:func:`quat_from_euler` and :func:`body_rates_from_euler_rates` in one call:
    ``(q_ned_to_frd (..., 4), omega_frd (..., 3))``."""
    rates = _last_axis_stack((np.asarray(roll_rate, float)[()], np.asarray(pitch_rate, float)[()],
                              np.asarray(yaw_rate, float)[()]))
    return (quat_from_euler(roll_rad, pitch_rad, yaw_rad),
            body_rates_from_euler_rates(roll_rad, pitch_rad, rates))


# -- geodesy: WGS-84 geodetic <-> the local NED frame of an origin (the beacon's and GPS origin's) --
WGS84_A_M: float = 6378137.0
"""WGS-84 semi-major axis (m)."""
WGS84_F: float = 1.0 / 298.257223563
"""WGS-84 flattening."""
_WGS84_E2: float = WGS84_F * (2.0 - WGS84_F)


def ecef_from_geodetic(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike) -> Array:
    """Earth-centred, Earth-fixed coordinates (..., 3) m of WGS-84 latitude, longitude (deg) and
    ellipsoidal height (m)."""
    lat, lon = np.radians(np.asarray(lat_deg, float)), np.radians(np.asarray(lon_deg, float))
    h = np.asarray(alt_m, float)
    n = WGS84_A_M / np.sqrt(1.0 - _WGS84_E2 * np.sin(lat) ** 2)
    return np.stack(np.broadcast_arrays((n + h) * np.cos(lat) * np.cos(lon),
                                        (n + h) * np.cos(lat) * np.sin(lon),
                                        (n * (1.0 - _WGS84_E2) + h) * np.sin(lat)), axis=-1)


def geodetic_from_ecef(ecef_m: ArrayLike) -> tuple[Array, Array, Array]:
    """(latitude deg, longitude deg, height m) of ECEF points (..., 3): the fixed-point
    iteration on the latitude (converged to below 1e-12 rad within a few hundred km of the
    surface in 6 passes)."""
    p3 = np.asarray(ecef_m, float)
    x, y, z = p3[..., 0], p3[..., 1], p3[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    lat = np.arctan2(z, p * (1.0 - _WGS84_E2))
    h = np.zeros_like(p)
    for _ in range(6):
        n = WGS84_A_M / np.sqrt(1.0 - _WGS84_E2 * np.sin(lat) ** 2)
        h = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - _WGS84_E2 * n / (n + h)))
    return np.degrees(lat), np.degrees(lon), h


def _ecef_to_ned_rotation(lat_deg: float, lon_deg: float) -> Array:
    la, lo = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, so, co = math.sin(la), math.cos(la), math.sin(lo), math.cos(lo)
    return np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]])


@functools.lru_cache(maxsize=16)
def _origin_frame(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[Array, Array]:
    """The origin's ECEF position and ECEF-to-NED rotation, read-only: an origin is fixed for a
    run, so each 50 Hz conversion reuses them (the same values as computing them afresh)."""
    ecef = ecef_from_geodetic(lat_deg, lon_deg, alt_m)
    rot = _ecef_to_ned_rotation(lat_deg, lon_deg)
    ecef.setflags(write=False)
    rot.setflags(write=False)
    return ecef, rot


def ned_from_geodetic(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike, origin_lat_deg: float,
                      origin_lon_deg: float, origin_alt_m: float) -> Array:
    """The local NED position (..., 3) m of WGS-84 points relative to an origin (deg, deg, m):
    exact (through ECEF), not a flat-Earth approximation. The inverse of :func:`geodetic_from_ned`."""
    o_ecef, rot = _origin_frame(float(origin_lat_deg), float(origin_lon_deg), float(origin_alt_m))
    d = ecef_from_geodetic(lat_deg, lon_deg, alt_m) - o_ecef
    out: Array = d @ rot.T
    return out


def geodetic_from_ned(pos_ned_m: ArrayLike, origin_lat_deg: float, origin_lon_deg: float,
                      origin_alt_m: float) -> tuple[Array, Array, Array]:
    """(latitude deg, longitude deg, height m) of local NED positions (..., 3) m relative to an
    origin: exact, through ECEF (what the simulator's GLOBAL_POSITION_INT and beacon send)."""
    ned = np.asarray(pos_ned_m, float)
    o_ecef, rot = _origin_frame(float(origin_lat_deg), float(origin_lon_deg), float(origin_alt_m))
    ecef = ned @ rot + o_ecef
    return geodetic_from_ecef(ecef)
