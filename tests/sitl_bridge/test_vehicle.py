"""The 6-DOF quadrotor (sitl_bridge.vehicle) against oracles: hover, free fall, mixer signs,
plain RK4 of eqs. 1-4, a tight-tolerance ODE solution, the quaternion norm, batch = single."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from companion.constants import GRAVITY_M_S2
from companion.frames import quat_derivative, rotation_frd_to_ned
from companion.params import load_vehicle
from sitl_bridge import vehicle as V

P = load_vehicle()
DT = 1e-3


def _random_states(rng, b):
    x = V.hover_state(P, batch=b)
    x[:, 0:6] = rng.normal(size=(b, 6))
    q = rng.normal(size=(b, 4))
    x[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    x[:, 10:13] = rng.normal(size=(b, 3))
    x[:, 13:17] = rng.uniform(80.0, 320.0, size=(b, 4))
    return x


def _run(x, cmd, n, force=None, moment=None):
    for _ in range(n):
        x = V.step(x, cmd, force, P, DT, moment)
    return x


def test_hover_speed_holds_height():
    x0 = V.hover_state(P, (0.0, 0.0, -10.0))
    cmd = np.full(4, P.hover_rotor_speed_rad_s)
    s = V.RigidBodyStepper(P, 1, DT)
    s.x[:] = x0[:, None]
    s.rotor_cmd[:] = cmd[:, None]
    for _ in range(3000):
        s.advance()
    x = s.x[:, 0]
    assert abs(x[2] + 10.0) < 1e-9
    assert np.abs(x[3:6]).max() < 1e-9
    assert np.abs(x[10:13]).max() < 1e-9
    # the thrust at the hover speed is the weight
    t, m = V.Mixer(P).unmix(x[13:17])
    assert t == pytest.approx(P.weight_n, rel=1e-12)
    assert np.abs(m).max() < 1e-12


def test_free_fall_accelerates_at_g():
    x = V.hover_state(P, (0.0, 0.0, -100.0))
    x[13:17] = 0.0
    x = _run(x, np.zeros(4), 1000)  # 1 s
    assert x[5] == pytest.approx(GRAVITY_M_S2, rel=1e-10)
    assert x[2] == pytest.approx(-100.0 + 0.5 * GRAVITY_M_S2, rel=1e-10)
    assert np.abs(x[[0, 1, 3, 4]]).max() < 1e-12


def test_wind_force_accelerates_as_f_over_m():
    x = V.hover_state(P, (0.0, 0.0, -10.0))
    f = np.array([3.0, -1.0, 0.0])
    x = _run(x, np.full(4, P.hover_rotor_speed_rad_s), 500, force=f)
    np.testing.assert_allclose(x[3:6], f / P.mass_kg * 0.5, rtol=1e-9, atol=1e-12)


def test_mixer_geometry_px4_quad_x():
    mix = V.Mixer(P)
    # motor 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW
    pos = mix.positions_frd_m
    assert pos[0, 0] > 0 and pos[0, 1] > 0
    assert pos[1, 0] < 0 and pos[1, 1] < 0
    assert pos[2, 0] > 0 and pos[2, 1] < 0
    assert pos[3, 0] < 0 and pos[3, 1] > 0
    np.testing.assert_allclose(np.linalg.norm(pos, axis=1), P.arm_length_m)
    np.testing.assert_array_equal(mix.spin_ccw, [1, 1, -1, -1])
    # PX4's quad-X mixer signs: roll (-, +, +, -), pitch (+, -, +, -), yaw (+, +, -, -)
    np.testing.assert_array_equal(np.sign(mix.allocation[1]), [-1, 1, 1, -1])
    np.testing.assert_array_equal(np.sign(mix.allocation[2]), [1, -1, 1, -1])
    np.testing.assert_array_equal(np.sign(mix.allocation[3]), [1, 1, -1, -1])


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_mixer_moments_have_the_right_sign(axis):
    mix = V.Mixer(P)
    m = np.zeros(3)
    m[axis] = 0.05
    w = mix.mix(P.weight_n, m)
    t, got = mix.unmix(w)
    assert t == pytest.approx(P.weight_n, rel=1e-12)
    np.testing.assert_allclose(got, m, atol=1e-12)
    hover = P.hover_rotor_speed_rad_s
    faster = w > hover
    if axis == 0:  # roll right: the left rotors (2 rear-left, 3 front-left) speed up
        np.testing.assert_array_equal(faster, [False, True, True, False])
    elif axis == 1:  # pitch up: the front rotors (1, 3)
        np.testing.assert_array_equal(faster, [True, False, True, False])
    else:  # yaw right: the CCW rotors (1, 2), whose reaction torque is along +z FRD
        np.testing.assert_array_equal(faster, [True, True, False, False])
    # and the body really turns that way
    x = V.hover_state(P)
    x[13:17] = w
    x1 = V.step(x, w, None, P, DT)
    assert x1[10 + axis] > 0.0
    assert np.abs(np.delete(x1[10:13], axis)).max() < 1e-12


def test_mix_unmix_is_identity():
    mix = V.Mixer(P)
    rng = np.random.default_rng(3)
    w = rng.uniform(P.rotor_speed_min_rad_s + 1.0, P.rotor_speed_max_rad_s - 1.0, size=(200, 4))
    t, m = mix.unmix(w)
    np.testing.assert_allclose(mix.mix(t, m), w, rtol=1e-12)
    t2, m2 = mix.unmix(mix.mix(t, m))
    np.testing.assert_allclose(t2, t, rtol=1e-12)
    np.testing.assert_allclose(m2, m, atol=1e-12)


def test_mixer_limits_and_desaturation():
    mix = V.Mixer(P)
    w = mix.mix(0.0, np.zeros(3))
    np.testing.assert_allclose(w, P.rotor_speed_min_rad_s)
    np.testing.assert_allclose(mix.mix(0.0, np.zeros(3), armed=False), 0.0)
    # at full thrust a roll moment is kept by giving up thrust
    w = mix.mix(P.max_thrust_n, np.array([0.5, 0.0, 0.0]))
    assert w.max() <= P.rotor_speed_max_rad_s * (1 + 1e-12)
    t, m = mix.unmix(w)
    assert m[0] == pytest.approx(0.5, rel=1e-9)
    assert t < P.max_thrust_n


def test_plus_configuration_signs():
    import dataclasses

    p = dataclasses.replace(P, rotor_configuration="plus")
    mix = V.Mixer(p)
    np.testing.assert_allclose(mix.positions_frd_m[:, 0:2],
                               [[0, 0.5], [0, -0.5], [0.5, 0], [-0.5, 0]], atol=1e-15)
    np.testing.assert_array_equal(np.sign(mix.allocation[1]), [-1, 1, 0, 0])
    np.testing.assert_array_equal(np.sign(mix.allocation[2]), [0, 0, 1, -1])
    w = np.random.default_rng(0).uniform(100, 300, (5, 4))
    np.testing.assert_allclose(mix.mix(*mix.unmix(w)), w, rtol=1e-12)


def test_tables_reproduce_companion_frames():
    rng = np.random.default_rng(7)
    a = V.quat_rate_table()
    c = V.quadratic_form_table()
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w = rng.normal(size=3)
        np.testing.assert_allclose(np.einsum("ijk,j,k->i", a, q, w), quat_derivative(q, w), atol=1e-14)
        np.testing.assert_allclose(np.einsum("abij,i,j->ab", c, q, q), rotation_frd_to_ned(q), atol=1e-14)


def test_step_equals_plain_rk4_of_the_equations():
    rng = np.random.default_rng(0)
    b = 6
    x = _random_states(rng, b)
    cmd = rng.uniform(60.0, 330.0, size=(b, 4))
    f = rng.normal(size=(b, 3))
    m = 0.1 * rng.normal(size=(b, 3))

    def deriv(y):
        return V.derivative(y, cmd, f, P, m)

    k1 = deriv(x)
    k2 = deriv(x + DT / 2 * k1)
    k3 = deriv(x + DT / 2 * k2)
    k4 = deriv(x + DT * k3)
    ref = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    ref[:, 6:10] /= np.linalg.norm(ref[:, 6:10], axis=1, keepdims=True)
    got = V.step(x, cmd, f, P, DT, m)
    # the rotor lag is solved exactly in step(): RK4 differs from it by O((h / tau)^5)
    np.testing.assert_allclose(got[:, 0:13], ref[:, 0:13], atol=1e-7)
    np.testing.assert_allclose(got[:, 13:17], ref[:, 13:17], atol=1e-6)
    tau = P.motor_time_constant_s
    np.testing.assert_allclose(got[:, 13:17], cmd + (x[:, 13:17] - cmd) * math.exp(-DT / tau), rtol=1e-12)


def test_step_matches_a_tight_ode_solution():
    rng = np.random.default_rng(11)
    x0 = _random_states(rng, 1)[0]
    x0[10:13] *= 2.0
    cmd = rng.uniform(150.0, 320.0, size=4)
    f = np.array([2.0, -1.0, 0.5])

    def rhs(_t, y):
        return V.derivative(y, cmd, f, P)

    sol = solve_ivp(rhs, (0.0, 0.2), x0, rtol=1e-12, atol=1e-12, method="DOP853")
    ref = sol.y[:, -1]
    got = _run(x0, cmd, 200, force=f)
    np.testing.assert_allclose(got[0:6], ref[0:6], atol=1e-8)
    assert abs(abs(np.dot(got[6:10], ref[6:10]) / np.linalg.norm(ref[6:10])) - 1.0) < 1e-12
    np.testing.assert_allclose(got[10:17], ref[10:17], atol=1e-6)


def test_quaternion_norm_stays_one_while_tumbling():
    s = V.RigidBodyStepper(P, 2, DT)
    x0 = _random_states(np.random.default_rng(2), 2)
    x0[:, 10:13] = [[8.0, -5.0, 3.0], [0.5, 6.0, -9.0]]
    s.x[:] = x0.T
    s.rotor_cmd[:] = np.array([[300.0, 100.0, 250.0, 90.0], [120.0, 330.0, 80.0, 200.0]]).T
    worst = 0.0
    for _ in range(3000):
        s.advance()
        worst = max(worst, float(np.abs(np.linalg.norm(s.x[6:10], axis=0) - 1.0).max()))
    assert worst < 1e-13


def test_batch_equals_single_runs():
    rng = np.random.default_rng(5)
    x = _random_states(rng, 4)
    cmd = rng.uniform(60.0, 330.0, size=(4, 4))
    f = rng.normal(size=(4, 3))
    xb = x.copy()
    for _ in range(50):
        xb = V.step(xb, cmd, f, P, DT)
    for i in range(4):
        xi = x[i].copy()
        for _ in range(50):
            xi = V.step(xi, cmd[i], f[i], P, DT)
        np.testing.assert_allclose(xb[i], xi, rtol=0, atol=1e-13)


def test_scalar_step_equals_batched_step():
    rng = np.random.default_rng(9)
    x = _random_states(rng, 1)[0]
    f = V.scalar_stepper(P, DT)
    s = V.RigidBodyStepper(P, 1, DT)
    s.x[:, 0] = x
    xs = x.tolist()
    j = np.array(P.inertia_kg_m2)
    for _ in range(500):
        cmd = rng.uniform(60.0, 330.0, size=4)
        acc = rng.normal(size=3)
        ang = rng.normal(size=3) / j * 0.01
        s.rotor_cmd[:, 0] = cmd
        s.ext_ang_accel[:, 0] = ang
        s.advance(True, acc[:, None])
        xs = f(xs, tuple(cmd.tolist()), tuple(acc.tolist()), tuple(ang.tolist()))
    np.testing.assert_allclose(np.array(xs), s.x[:, 0], rtol=0, atol=1e-10)


def test_bad_input_is_a_typed_one_line_error():
    with pytest.raises(V.VehicleModelError, match="state has shape"):
        V.step(np.zeros(16), np.zeros(4), None, P, DT)
    with pytest.raises(V.VehicleModelError, match="dt_s"):
        V.step(V.hover_state(P), np.zeros(4), None, P, 0.5)
    with pytest.raises(V.VehicleModelError, match="wind_force_ned_n"):
        V.step(V.hover_state(P), np.zeros(4), np.zeros(5), P, DT)
    x = V.hover_state(P)
    x0 = x.copy()
    V.step(x, np.zeros(4), None, P, DT)
    np.testing.assert_array_equal(x, x0)  # pure: the input is not modified
