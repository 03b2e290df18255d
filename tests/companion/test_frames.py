"""Property and oracle tests of companion.frames (NED / FRD, Hamilton scalar-first)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion import frames as F

angle = st.floats(-math.pi, math.pi, allow_nan=False)
pitch = st.floats(-1.5, 1.5, allow_nan=False)
vec = st.lists(st.floats(-100, 100, allow_nan=False), min_size=3, max_size=3)
quat = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


@settings(max_examples=200, deadline=None)
@given(angle, pitch, angle)
def test_euler_round_trip(roll, pitch_, yaw):
    q = F.quat_from_euler(roll, pitch_, yaw)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    r2, p2, y2 = F.euler_from_quat(q)
    q2 = F.quat_from_euler(r2, p2, y2)
    # same rotation (q and -q are the same rotation)
    assert min(np.abs(q - q2).max(), np.abs(q + q2).max()) < 1e-9


@settings(max_examples=200, deadline=None)
@given(quat)
def test_rotation_matrix_round_trip_and_orthonormal(qraw):
    q = F.quat_normalize(qraw)
    r = F.rotation_frd_to_ned(q)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)
    q2 = F.quat_from_rotation(r)
    # the same rotation: q and -q (they differ only when w = 0 exactly)
    assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9
    assert q2[0] >= 0.0


@settings(max_examples=100, deadline=None)
@given(quat, vec)
def test_ned_frd_round_trip_and_norm(qraw, v):
    q = F.quat_normalize(qraw)
    v = np.array(v)
    assert np.allclose(F.frd_to_ned(q, F.ned_to_frd(q, v)), v, atol=1e-9)
    assert np.linalg.norm(F.ned_to_frd(q, v)) == pytest.approx(np.linalg.norm(v), abs=1e-9)


def test_matrix_is_zyx_product():
    roll, pitch_, yaw = 0.3, -0.2, 1.1
    cx, sx = math.cos(roll), math.sin(roll)
    cy, sy = math.cos(pitch_), math.sin(pitch_)
    cz, sz = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    assert np.allclose(F.rotation_frd_to_ned(F.quat_from_euler(roll, pitch_, yaw)), rz @ ry @ rx)


def test_known_rotations():
    # yaw 90 deg: body forward points east
    q = F.quat_from_euler(0.0, 0.0, math.pi / 2)
    assert np.allclose(F.frd_to_ned(q, [1, 0, 0]), [0, 1, 0], atol=1e-12)
    # pitch up 90 deg (nose up): body forward points up (-z NED)
    q = F.quat_from_euler(0.0, math.pi / 2, 0.0)
    assert np.allclose(F.frd_to_ned(q, [1, 0, 0]), [0, 0, -1], atol=1e-12)
    # roll right 90 deg: body right (y) points down
    q = F.quat_from_euler(math.pi / 2, 0.0, 0.0)
    assert np.allclose(F.frd_to_ned(q, [0, 1, 0]), [0, 0, 1], atol=1e-12)


def test_thrust_direction_matches_paper_eq5():
    """Paper eq. 5: thrust in NED = -(s_phi s_psi + c_phi s_theta c_psi,
    -s_phi c_psi + c_phi s_theta s_psi, c_phi c_theta) T."""
    phi, th, psi = 0.2, 0.3, -0.7
    q = F.quat_from_euler(phi, th, psi)
    t_ned = F.frd_to_ned(q, [0, 0, -1.0])
    expect = -np.array([
        math.sin(phi) * math.sin(psi) + math.cos(phi) * math.sin(th) * math.cos(psi),
        -math.sin(phi) * math.cos(psi) + math.cos(phi) * math.sin(th) * math.sin(psi),
        math.cos(phi) * math.cos(th),
    ])
    assert np.allclose(t_ned, expect, atol=1e-12)
    assert F.tilt_cosine(q) == pytest.approx(math.cos(phi) * math.cos(th), abs=1e-12)


def test_mavlink_attitude_quaternion_convention():
    """MAVLink ATTITUDE_QUATERNION: q1..q4 = w, x, y, z, (1, 0, 0, 0) is level and north.
    A 30 deg yaw reads (cos 15, 0, 0, sin 15) and ATTITUDE.yaw = +30 deg (clockwise from north)."""
    q = F.quat_from_euler(0.0, 0.0, math.radians(30))
    assert np.allclose(q, [math.cos(math.radians(15)), 0, 0, math.sin(math.radians(15))])
    roll, pitch_, yaw = F.euler_from_quat(q)
    assert math.degrees(yaw) == pytest.approx(30.0)
    assert np.allclose(F.quat_from_euler(0, 0, 0), F.IDENTITY_QUAT)


@settings(max_examples=100, deadline=None)
@given(quat, quat)
def test_multiply_is_composition(a, b):
    qa, qb = F.quat_normalize(a), F.quat_normalize(b)
    ra, rb = F.rotation_frd_to_ned(qa), F.rotation_frd_to_ned(qb)
    assert np.allclose(F.rotation_frd_to_ned(F.quat_multiply(qa, qb)), ra @ rb, atol=1e-9)
    assert np.linalg.norm(F.quat_multiply(qa, qb)) == pytest.approx(1.0, abs=1e-9)


def test_rotvec_round_trip_and_error():
    rv = np.array([0.1, -0.4, 0.25])
    assert np.allclose(F.rotvec_from_quat(F.quat_from_rotvec(rv)), rv, atol=1e-12)
    assert np.allclose(F.rotvec_from_quat(F.quat_from_rotvec([0.0, 0.0, 0.0])), 0.0)
    q = F.quat_from_euler(0.1, 0.2, 0.3)
    qsp = F.quat_multiply(q, F.quat_from_rotvec(rv))
    assert np.allclose(F.attitude_error_rotvec(q, qsp), rv, atol=1e-12)


def test_euler_rate_kinematics_eq3_inverse_and_quaternion_derivative():
    roll, pitch_ = 0.3, -0.4
    w = np.array([0.5, -0.2, 0.9])
    e = F.euler_rates_from_body_rates(roll, pitch_, w)
    assert np.allclose(F.body_rates_from_euler_rates(roll, pitch_, e), w)
    # eq. 3 against a finite difference of the quaternion kinematics
    q = F.quat_from_euler(roll, pitch_, 0.2)
    dt = 1e-6
    q2 = F.quat_normalize(q + dt * F.quat_derivative(q, w))
    e1 = np.array(F.euler_from_quat(q))
    e2 = np.array(F.euler_from_quat(q2))
    assert np.allclose((e2 - e1) / dt, e, atol=1e-4)


def test_batch_shapes():
    rng = np.random.default_rng(1)
    q = F.quat_normalize(rng.normal(size=(5, 7, 4)))
    v = rng.normal(size=(5, 7, 3))
    assert F.rotation_frd_to_ned(q).shape == (5, 7, 3, 3)
    assert F.frd_to_ned(q, v).shape == (5, 7, 3)
    out = F.frd_to_ned(q, v)
    assert np.allclose(out[2, 3], F.frd_to_ned(q[2, 3], v[2, 3]))
    assert F.quat_from_rotation(F.rotation_frd_to_ned(q)).shape == (5, 7, 4)
    assert np.allclose(F.quat_from_rotation(F.rotation_frd_to_ned(q)), q, atol=1e-9)
