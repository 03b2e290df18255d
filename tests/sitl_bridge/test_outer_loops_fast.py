"""The outer loops' shortcuts give the reference values bit for bit: the cached heading rotation
in attitude_from_acceleration (against ned_to_frd(quat_from_euler(...)) as before), and the
one-vehicle input path of OuterLoops (arrays taken as they are instead of broadcast), with its
validation errors unchanged."""

import math

import numpy as np
import pytest

from companion.constants import GRAVITY_M_S2
from companion.frames import ned_to_frd, quat_from_euler
from companion.params import load_vehicle
from sitl_bridge import outer_loops as OL
from sitl_bridge.inner_setpoint import FlightControlError

P = load_vehicle()


def _reference_attitude(accel, yaw_rad, params, min_thrust_ratio=0.12):
    """attitude_from_acceleration as it was (heading quaternion and ned_to_frd every call)."""
    a = np.atleast_2d(np.asarray(accel, dtype=float))
    yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=float), a.shape[:1])
    m = params.mass_kg
    f_max = params.max_thrust_n / m
    f = a - np.array([0.0, 0.0, GRAVITY_M_S2])
    fz = np.minimum(f[:, 2], -min_thrust_ratio * f_max)
    fz = np.maximum(fz, -f_max)
    fxy = f[:, 0:2]
    nxy = np.linalg.norm(fxy, axis=1)
    lim = np.minimum(-fz * math.tan(math.radians(params.max_tilt_deg)), np.sqrt(np.maximum(f_max**2 - fz**2, 0.0)))
    scale = np.where(nxy > lim, lim / np.maximum(nxy, 1e-12), 1.0)
    f = np.concatenate([fxy * scale[:, None], fz[:, None]], axis=1)
    norm = np.linalg.norm(f, axis=1)
    b3 = -f / norm[:, None]
    q_yaw = quat_from_euler(0.0 * yaw, 0.0 * yaw, yaw)
    bh = ned_to_frd(q_yaw, b3)
    roll = np.arctan2(-bh[:, 1], np.hypot(bh[:, 0], bh[:, 2]))
    pitch = np.arctan2(bh[:, 0], bh[:, 2])
    return quat_from_euler(roll, pitch, yaw), m * norm


@pytest.mark.parametrize("batch", [1, 4])
def test_attitude_from_acceleration_equals_the_reference(batch):
    rng = np.random.default_rng(2)
    yaws = rng.uniform(-math.pi, math.pi, size=(25, batch))
    for k in range(500):
        acc = rng.normal(size=(batch, 3)) * (1.0 if k % 2 else 15.0)
        yaw = yaws[k % 25] if batch > 1 else float(yaws[k % 25, 0])
        q, t = OL.attitude_from_acceleration(acc, yaw, P)
        q_ref, t_ref = _reference_attitude(acc, yaw, P)
        assert q.tobytes() == q_ref.tobytes() and t.tobytes() == t_ref.tobytes()


def test_hold_and_land_setpoints_equal_with_broadcast_inputs():
    rng = np.random.default_rng(8)
    fast, ref = OL.OuterLoops(P, 1), OL.OuterLoops(P, 1)
    for k in range(300):
        pos, vel = rng.normal(size=(1, 3)) * 3.0, rng.normal(size=(1, 3))
        tgt, tv = rng.normal(size=3), rng.normal(size=3) * 0.5
        yaw = float(rng.uniform(-3.0, 3.0))
        if k % 2:
            a = fast.hold_setpoint(pos, vel, tgt, yaw, 0.02, tv)
            # the reference takes lists: the broadcasting path of before
            b = ref.hold_setpoint(pos.tolist(), vel.tolist(), tgt.tolist(), yaw, 0.02, tv.tolist())
        else:
            a = fast.land_setpoint(pos, vel, tgt, yaw, 0.02)
            b = ref.land_setpoint(pos.tolist(), vel.tolist(), tgt.tolist(), yaw, 0.02)
        for name in ("q_sp_ned_to_frd", "body_rate_ff_frd_rad_s", "thrust_n", "angle_boost"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.shape == y.shape and x.tobytes() == y.tobytes(), name
        assert fast.vel_integral_m_s2.tobytes() == ref.vel_integral_m_s2.tobytes()


@pytest.mark.parametrize("bad", [np.array([[math.nan, 0.0, 0.0]]), np.array([0.0, math.inf, 0.0]),
                                 np.array([[1e308, 1e308, 1.0]])])
def test_one_vehicle_inputs_are_still_validated(bad):
    loops = OL.OuterLoops(P, 1)
    ok = np.zeros((1, 3))
    if np.all(np.isfinite(bad)):  # huge but finite: accepted as before
        assert loops._b3(bad, "pos_ned_m").tobytes() == bad.tobytes()
        return
    with pytest.raises(FlightControlError, match="non-finite"):
        loops.hold_setpoint(bad, ok, ok, 0.0, 0.02)
    with pytest.raises(FlightControlError, match="shape"):
        loops.hold_setpoint(np.zeros((2, 3)), ok, ok, 0.0, 0.02)


def _reference_limit_velocity(g, vel_sp):
    vxy = vel_sp[:, 0:2]
    n = np.linalg.norm(vxy, axis=1)
    s = np.where(n > g.max_speed_xy_m_s, g.max_speed_xy_m_s / np.maximum(n, 1e-12), 1.0)
    vz = np.clip(vel_sp[:, 2], -g.max_speed_up_m_s, g.max_speed_down_m_s)
    return np.concatenate([vxy * s[:, None], vz[:, None]], axis=1)


def test_limit_velocity_of_one_vehicle_equals_the_reference():
    rng = np.random.default_rng(12)
    loops = OL.OuterLoops(P, 1)
    g = loops.gains
    for k in range(5000):
        v = rng.normal(size=(1, 3)) * rng.choice([0.1, 3.0, 10.0, 30.0])
        if k % 50 == 0:
            v[0, 0:2] = 0.0  # zero norm
        if k % 51 == 0:
            v[0, 0:2] = (g.max_speed_xy_m_s, 0.0)  # on the limit
        assert loops._limit_velocity(v).tobytes() == _reference_limit_velocity(g, v).tobytes()
