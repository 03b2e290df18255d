"""The lateral backstepping law in closed loop on a point mass whose attitude lags its setpoint.

Model (horizontal NED, heave decoupled so the vertical specific force is g): ``p_dot = v``,
``v_dot = g tau + d`` with the wind acceleration ``d = K_w V / m`` of eq. 34 (15.4 m/s:
2.59 m/s^2, the paper's ~15 deg lean) plus a bounded random part; the autopilot's attitude loop
makes the actual tilt vector follow the setpoint, ``tau_dot = w_a (tau_sp - tau) + f tau_dot_ff``
(``f = 0``: PX4 ignores the roll / pitch rate feed-forward in attitude mode; ``f = 1``: ArduPilot
and the simulator use it), or, with the paper's ``K3``, ``K4`` as the inner loop, a second-order
attitude / rate backstepping.
"""

import math

import numpy as np
import pytest

from companion import frames
from companion.constants import GRAVITY_M_S2
from companion.control import lateral
from companion.profile import load_profile

G = GRAVITY_M_S2
WIND = 0.21 * 15.4 / 1.25  # K_w V / m, m/s^2


def gains(gamma=None):
    g = lateral.LateralGains.from_profile(load_profile())
    if gamma is not None:
        g = lateral.LateralGains(g.k1, g.k2, g.k3, g.k4, gamma, g.max_tilt_rad)
    return g


def simulate(g, *, seconds=40.0, wind=(WIND, 0.0), p0=(1.0, 1.0), inner="first", w_a=6.5, ff=0.0,
             d_hat0=None, random_wind=0.0, rng=None, dt=0.002, ctrl_dt=0.02):
    """Closed loop; returns times, positions (n, 2), tilt vectors (n, 2), wind estimates."""
    p = np.array(p0, dtype=float)
    v = np.zeros(2)
    d = np.array(wind, dtype=float)
    tau = -d / G  # the autopilot held the vehicle still before the law took over
    nu = np.zeros(2)
    d_hat = -G * tau if d_hat0 is None else np.array(d_hat0, dtype=float)
    tau_sp = tau.copy()
    tau_ff = np.zeros(2)
    n_ctrl = int(round(ctrl_dt / dt))
    out_t, out_p, out_tau, out_d = [], [], [], []
    gust = np.zeros(2)
    for i in range(int(seconds / dt)):
        if i % n_ctrl == 0:
            o = lateral.lateral_law(g, p, v, np.zeros(2), d_hat, tau, 0.0, 0.0)
            tau_sp = o.accel_cmd_ned_m_s2 / G
            tau_ff = o.jerk_cmd_ned_m_s3 / G
            d_hat = lateral.step_wind_estimate(d_hat, o.d_hat_rate_m_s3, ctrl_dt, g.max_tilt_rad)
            if rng is not None:
                gust = rng.uniform(-random_wind, random_wind, 2) * 0.21 / 1.25
            out_t.append(i * dt)
            out_p.append(p.copy())
            out_tau.append(tau.copy())
            out_d.append(d_hat.copy())
        if inner == "first":
            tau = tau + dt * (w_a * (tau_sp - tau) + ff * tau_ff)
        else:  # the paper's K3, K4 as an attitude / rate backstepping inner loop
            k3, k4 = g.k3[:2], g.k4[:2]
            w_cmd = ff * tau_ff + k3 * (tau_sp - tau)
            nu = nu + dt * (k4 * (w_cmd - nu))
            tau = tau + dt * nu
        v = v + dt * (G * tau + d + gust)
        p = p + dt * v
    return np.array(out_t), np.array(out_p), np.array(out_tau), np.array(out_d)


@pytest.mark.parametrize("label,kw", [
    ("px4-like, no feed-forward", dict(inner="first", w_a=6.5, ff=0.0)),
    ("ardupilot-like, feed-forward", dict(inner="first", w_a=4.5, ff=1.0)),
    ("K3/K4 inner loop, feed-forward", dict(inner="backstepping", ff=1.0)),
])
def test_converges_from_the_paper_offset_to_the_pad(label, kw):
    t, p, tau, _ = simulate(gains(), wind=(0.0, 0.0), seconds=25.0, **kw)
    assert np.linalg.norm(p[0]) == pytest.approx(math.sqrt(2))
    late = t > 15.0
    assert np.max(np.linalg.norm(p[late], axis=1)) < 0.05, label
    assert np.max(np.linalg.norm(p, axis=1)) < 1.6, label  # no large overshoot
    assert np.max(np.degrees(np.arctan(np.linalg.norm(tau, axis=1)))) < 30.0, label


@pytest.mark.parametrize("ff", [0.0, 1.0])
def test_holds_over_the_pad_in_the_paper_wind(ff):
    t, p, tau, d_hat = simulate(gains(), wind=(WIND, 0.0), seconds=40.0, ff=ff)
    late = t > 25.0
    assert np.max(np.linalg.norm(p[late], axis=1)) < 0.02
    lean = np.degrees(np.arctan(np.linalg.norm(tau[late], axis=1)))
    assert np.mean(lean) == pytest.approx(math.degrees(math.atan(WIND / G)), abs=0.2)  # ~14.8 deg
    assert 14.0 < np.mean(lean) < 16.0
    np.testing.assert_allclose(d_hat[-1], [WIND, 0.0], atol=0.02)  # the estimate found the wind


def test_random_wind_component_stays_small():
    t, p, _, _ = simulate(gains(), wind=(WIND, 0.0), seconds=40.0, random_wind=0.5,
                          rng=np.random.default_rng(3))
    assert np.max(np.linalg.norm(p[t > 20.0], axis=1)) < 0.05


def test_pure_backstepping_leaves_the_predicted_offset():
    """gamma = 0 (no wind estimate, started from zero): x settles at d / (1 + K1 K2) = 1.29 m."""
    t, p, _, _ = simulate(gains(gamma=0.0), wind=(WIND, 0.0), seconds=40.0, d_hat0=(0.0, 0.0), p0=(0.0, 0.0))
    assert p[-1, 0] == pytest.approx(WIND / 2.0, rel=0.01)
    assert abs(p[-1, 1]) < 1e-6


def test_tilt_limit_flags_and_freezes_the_estimate():
    g = gains()
    o = lateral.lateral_law(g, np.array([50.0, 0.0]), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), 0.0, 0.0)
    assert bool(o.tilt_limited)
    assert np.linalg.norm(o.accel_cmd_ned_m_s2) / G == pytest.approx(math.tan(math.radians(35.0)))
    assert np.all(o.d_hat_rate_m_s3 == 0.0)


def test_setpoint_attitude_has_the_commanded_tilt_and_held_heading():
    g = gains()
    rng = np.random.default_rng(5)
    x1 = rng.normal(size=(50, 2))
    x2 = rng.normal(size=(50, 2)) * 0.3
    yaw = rng.uniform(-3, 3, 50)
    o = lateral.lateral_law(g, x1, x2, np.zeros((50, 2)), np.zeros((50, 2)), np.zeros((50, 2)), yaw, yaw)
    tau, b3z, psi = lateral.tilt_vector(o.q_ned_to_frd)
    np.testing.assert_allclose(tau, o.accel_cmd_ned_m_s2 / G, atol=1e-12)
    np.testing.assert_allclose(lateral.wrap_angle(psi - yaw), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(o.q_ned_to_frd, axis=-1), 1.0, atol=1e-12)


def test_body_rates_are_the_derivative_of_the_attitude():
    ts = np.linspace(0.0, 6.0, 601)
    tau = np.stack([0.25 * np.sin(ts), 0.15 * np.cos(2 * ts)], axis=-1)
    dtau = np.stack([0.25 * np.cos(ts), -0.3 * np.sin(2 * ts)], axis=-1)
    psi = 0.7
    q, rates, _, _ = lateral.attitude_from_tilt(tau[:, 0], tau[:, 1], dtau[:, 0], dtau[:, 1], psi, 0.0)
    qdot_num = np.gradient(q, ts, axis=0)
    qdot = frames.quat_derivative(q, rates)
    np.testing.assert_allclose(qdot[5:-5], qdot_num[5:-5], atol=2e-4)


def test_batch_equals_one_by_one():
    g = gains()
    rng = np.random.default_rng(9)
    args = [rng.normal(size=(20, 2)) for _ in range(5)]
    yaw_m, yaw_h = rng.normal(size=20) * 0.1, rng.normal(size=20) * 0.1
    batch = lateral.lateral_law(g, *args, yaw_m, yaw_h)
    for i in range(20):
        one = lateral.lateral_law(g, *[a[i] for a in args], yaw_m[i], yaw_h[i])
        np.testing.assert_allclose(one.q_ned_to_frd, batch.q_ned_to_frd[i], atol=1e-14)
        np.testing.assert_allclose(one.body_rates_frd_rad_s, batch.body_rates_frd_rad_s[i], atol=1e-12)


def test_hold_wind_estimate_balances_the_lean():
    q = frames.quat_from_euler(0.0, -math.radians(14.8), 0.4)  # nose down into a wind from the north
    d = lateral.hold_wind_estimate(q)
    tau, _, _ = lateral.tilt_vector(q)
    np.testing.assert_allclose(d, -G * tau)
    assert np.linalg.norm(d) == pytest.approx(G * math.tan(math.radians(14.8)), rel=1e-9)
