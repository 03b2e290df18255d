"""The simulated autopilot's loops (sitl_bridge.flight_control): attitude bandwidth, the scalar
and batched laws agree, the wind lean of the paper's Section IV.C, ArduPilot's climb rate and
angle boost, the land descent."""

import math

import numpy as np
import pytest

from companion.constants import GRAVITY_M_S2
from companion.frames import euler_from_quat, quat_from_euler
from companion.params import load_vehicle
from sitl_bridge import flight_control as FC
from sitl_bridge import vehicle as V
from sitl_bridge.sea import sea_state
from sitl_bridge.world import World, WorldConfig

P = load_vehicle()
DT = 1e-3
CALM = dict(sea=sea_state(0), wind_mean_m_s=0.0, wind_random_bound_m_s=1e-9)


def _attitude_response(roll_deg, pitch_deg, yaw_deg, seconds=1.5, batch=1):
    """Closed loop of controller + mixer + rigid body (no world) from level hover."""
    st = V.RigidBodyStepper(P, batch, DT)
    st.x[:] = V.hover_state(P, batch=batch).T
    ac = FC.AttitudeController(P, batch, DT)
    q_sp = quat_from_euler(math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
    sp = FC.InnerSetpoint.make(batch, q_sp, thrust_n=P.weight_n)
    ac.prepare(sp)
    mix = V.Mixer(P)
    u = np.zeros((4, batch))
    out = []
    for _ in range(int(seconds / DT)):
        ac.thrust_cm(st.x[6:10], u)
        ac.moments_cm(st.x[6:10], st.x[10:13], u)
        st.rotor_cmd[:] = mix.mix(u[0], u[1:4].T).T
        st.advance()
        out.append(np.degrees(np.array(euler_from_quat(st.x[6:10].T))).T)  # (B, 3)
    return np.arange(1, len(out) + 1) * DT, np.array(out)


def _rise_time(t, y, final):
    t10 = t[np.argmax(y >= 0.1 * final)]
    t90 = t[np.argmax(y >= 0.9 * final)]
    return t90 - t10


@pytest.mark.parametrize("axis", [0, 1])
def test_attitude_step_has_the_designed_bandwidth(axis):
    # design (module docstring): closed-loop bandwidth 7.5 rad/s, 10-90 % rise 0.30 s, no overshoot
    ang = [0.0, 0.0, 0.0]
    ang[axis] = 5.0
    t, y = _attitude_response(*ang)
    resp = y[:, 0, axis]
    tr = _rise_time(t, resp, 5.0)
    assert 0.24 <= tr <= 0.36
    assert resp.max() < 5.0 * 1.05
    assert abs(resp[-1] - 5.0) < 0.1
    other = [i for i in range(3) if i != axis]
    assert np.abs(y[:, 0, other]).max() < 0.05


def test_yaw_step_is_tracked():
    t, y = _attitude_response(0.0, 0.0, 20.0, seconds=3.0)
    assert abs(y[-1, 0, 2] - 20.0) < 0.5
    assert y[:, 0, 2].max() < 22.0


def test_scalar_controller_equals_batched_controller():
    rng = np.random.default_rng(1)
    ac = FC.AttitudeController(P, 1, DT)
    sc = FC.ScalarAttitudeController(P, DT)
    q_sp = quat_from_euler(0.2, -0.1, 0.7)
    sp = FC.InnerSetpoint.make(1, q_sp, (0.1, -0.2, 0.3), thrust_n=13.0, angle_boost=True)
    ac.prepare(sp)
    sc.prepare(sp)
    for _ in range(200):
        q = rng.normal(size=4) * [4, 1, 1, 1]
        q /= np.linalg.norm(q)
        w = rng.normal(size=3)
        t, m = ac.update(q, w)
        ts = sc.thrust(q[1], q[2])
        ms = sc.moments(*q.tolist(), *w.tolist())
        assert ts == pytest.approx(t[0], rel=1e-14)
        np.testing.assert_allclose(ms, m[0], rtol=1e-12, atol=1e-15)


def test_angle_boost_divides_by_the_tilt_cosine_up_to_the_tilt_limit():
    ac = FC.AttitudeController(P, 3, DT)
    sp = FC.InnerSetpoint.make(3, thrust_n=10.0, angle_boost=[True, True, False])
    ac.prepare(sp)
    q = quat_from_euler(np.radians([20.0, 60.0, 20.0]), np.zeros(3), np.zeros(3))
    t, _ = ac.update(q, np.zeros((3, 3)))
    assert t[0] == pytest.approx(10.0 / math.cos(math.radians(20.0)), rel=1e-12)
    assert t[1] == pytest.approx(10.0 / math.cos(math.radians(P.max_tilt_deg)), rel=1e-12)
    assert t[2] == 10.0


@pytest.mark.slow
def test_constant_wind_lean_of_the_paper():
    # Section IV.C: a mean pitch of about 15 deg in a constant 15.4 m/s (30 kt) wind
    w = World(WorldConfig(sea=sea_state(0), wind_mean_m_s=15.4, wind_random_bound_m_s=1e-9), 1)
    ol = FC.OuterLoops(P, 1)
    target = np.array([[1.0, 1.0, -10.0]])
    for _ in range(1250):  # 25 s at 50 Hz
        tr = w.truth()
        w.step(ol.hold_setpoint(tr.pos_ned_m, tr.vel_ned_m_s, target, 0.0, 0.02), 20)
    tr = w.truth()
    roll, pitch, _ = euler_from_quat(tr.q_ned_to_frd[0])
    lean = math.degrees(math.acos(tr.tilt_cos[0]))
    assert 13.0 <= lean <= 17.0
    assert abs(math.degrees(pitch)) == pytest.approx(lean, abs=0.1)  # wind from the north: pitch
    assert np.abs(tr.pos_ned_m - target).max() < 0.05  # held in place (velocity PI)
    # oracle: tan(lean) = K_w U / (m g)
    assert math.tan(math.radians(lean)) == pytest.approx(P.k_w_n_s_m * 15.4 / P.weight_n, rel=0.02)


def test_climb_rate_mapping_of_ardupilot():
    c = FC.climb_rate_from_thrust([0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(c, [-1.5, -0.75, 0.0, 1.25, 2.5])


def test_climb_rate_setpoint_climbs_at_the_rate_while_tilted():
    w = World(WorldConfig(**CALM), 1)
    ol = FC.OuterLoops(P, 1)
    q_sp = quat_from_euler(math.radians(10.0), 0.0, 0.0)
    rate = float(FC.climb_rate_from_thrust(0.7))  # 1.0 m/s up
    for _ in range(200):  # 4 s
        sp = ol.climb_rate_setpoint(q_sp, rate, w.truth().vel_ned_m_s, 0.02)
        assert sp.angle_boost[0]
        w.step(sp, 20)
    vz = w.truth().vel_ned_m_s[0, 2]
    assert -vz == pytest.approx(1.0, abs=0.05)


def test_hold_then_land_descends_at_the_land_speed():
    w = World(WorldConfig(**CALM), 1)
    ol = FC.OuterLoops(P, 1)
    hold = np.array([[1.0, 1.0, -10.0]])
    for _ in range(150):  # 3 s
        tr = w.truth()
        w.step(ol.land_setpoint(tr.pos_ned_m, tr.vel_ned_m_s, hold, 0.0, 0.02), 20)
    tr = w.truth()
    assert tr.vel_ned_m_s[0, 2] == pytest.approx(0.7, abs=0.03)
    assert np.abs(tr.pos_ned_m[0, 0:2] - 1.0).max() < 0.02


def test_attitude_from_acceleration():
    q, t = FC.attitude_from_acceleration(np.zeros((2, 3)), [0.0, 1.0], P)
    np.testing.assert_allclose(t, P.weight_n)
    r, p, y = euler_from_quat(q)
    np.testing.assert_allclose([r, p], 0.0, atol=1e-12)
    np.testing.assert_allclose(y, [0.0, 1.0], atol=1e-12)
    # forward (north) acceleration at zero yaw: nose down, thrust m sqrt(a^2 + g^2)
    q, t = FC.attitude_from_acceleration([[2.0, 0.0, 0.0]], 0.0, P)
    r, p, _ = euler_from_quat(q[0])
    assert math.degrees(p) == pytest.approx(-math.degrees(math.atan2(2.0, GRAVITY_M_S2)), abs=1e-9)
    assert t[0] == pytest.approx(P.mass_kg * math.hypot(2.0, GRAVITY_M_S2))
    # the tilt limit holds for a huge lateral demand
    q, _ = FC.attitude_from_acceleration([[0.0, 50.0, 0.0]], 0.0, P)
    r, p, _ = euler_from_quat(q[0])
    assert math.degrees(r) == pytest.approx(P.max_tilt_deg, abs=1e-6)


def test_inner_setpoint_validation():
    with pytest.raises(FC.FlightControlError, match="norm"):
        FC.InnerSetpoint.make(1, (1.0, 0.1, 0.0, 0.0))
    with pytest.raises(FC.FlightControlError, match="non-finite"):
        FC.InnerSetpoint.make(1, thrust_n=float("nan"))
    with pytest.raises(FC.FlightControlError, match="negative"):
        FC.InnerSetpoint.make(1, thrust_n=-1.0)
    sp = FC.InnerSetpoint.make(2)
    with pytest.raises(FC.FlightControlError, match="shape"):
        sp.validate(3)


def test_hold_setpoint_feeds_the_target_velocity_forward():
    """On a target moving at v, with the vehicle on it at v, the velocity error is zero: the
    demand is the hover thrust, level (no integral yet); without the feed-forward the loop
    would brake the vehicle to a stop."""
    ol = FC.OuterLoops(P, 1)
    v = np.array([0.0, 0.0, -2.0])
    on = ol.hold_setpoint(np.zeros(3), v, np.zeros(3), 0.0, 0.01, target_vel_ned_m_s=v)
    assert on.thrust_n[0] == pytest.approx(P.mass_kg * GRAVITY_M_S2, rel=1e-9)
    ol.reset()
    off = ol.hold_setpoint(np.zeros(3), v, np.zeros(3), 0.0, 0.01)
    assert off.thrust_n[0] < 0.5 * P.mass_kg * GRAVITY_M_S2  # brakes the climb
