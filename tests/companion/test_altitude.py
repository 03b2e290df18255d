"""The altitude law: heave error, virtual control, and the decoupling identity of Section II.C."""

import math

import numpy as np
import pytest

from companion import frames
from companion.constants import GRAVITY_M_S2
from companion.control import altitude

M = 1.25
TMAX = 24.5166
TMIN = 0.78
MIN_COS = math.cos(math.radians(35.0))


def test_heave_error_and_virtual_control():
    e1, e2 = altitude.heave_error(12.0, 0.5, 1.5, 0.8, 10.0, -0.1)
    assert e1 == pytest.approx(0.5) and e2 == pytest.approx(-0.2)
    k = np.array([-22.3, -9.5])
    u = altitude.virtual_control(k, e1, e2, 0.3)
    assert u == pytest.approx(-22.3 * 0.5 + -9.5 * -0.2 + 0.3)


def test_decoupling_identity_at_any_tilt_under_the_limit():
    """eq. 7 with T = m (u + g) / (cos phi cos theta): h_ddot = u + d_w whatever the attitude."""
    rng = np.random.default_rng(1)
    n = 2000
    tilt = rng.uniform(0.0, math.radians(34.9), n)
    az = rng.uniform(-math.pi, math.pi, n)
    roll = np.arcsin(np.sin(tilt) * np.sin(az))
    pitch = np.arctan(np.tan(tilt) * np.cos(az))
    yaw = rng.uniform(-math.pi, math.pi, n)
    q = frames.quat_from_euler(roll, pitch, yaw)
    c = frames.tilt_cosine(q)
    assert np.all(c >= MIN_COS)
    u = rng.uniform(-4.0, 4.0, n)
    d_w = rng.uniform(-0.5, 0.5, n)
    r = altitude.decoupled_thrust(M, u, c, min_tilt_cos=MIN_COS, thrust_min_n=TMIN, thrust_max_n=TMAX)
    assert not r.tilt_limited.any() and not r.thrust_saturated.any()
    # the vertical acceleration the thrust produces, from the full rotation (eq. 2): -R e3 T / m + g e3
    b3 = frames.rotation_frd_to_ned(q)[..., :, 2]
    acc_ned = -b3 * (r.thrust_n / M)[:, None] + np.array([0.0, 0.0, GRAVITY_M_S2])
    h_ddot = -acc_ned[:, 2] + d_w  # eq. 7: plus the wind's vertical acceleration
    np.testing.assert_allclose(h_ddot, u + d_w, atol=1e-9)
    np.testing.assert_allclose(altitude.vertical_acceleration(M, r.thrust_n, c), u, atol=1e-9)


def test_hover_is_mg_over_cos():
    c = math.cos(math.radians(15.0))
    r = altitude.decoupled_thrust(M, 0.0, c, min_tilt_cos=MIN_COS, thrust_min_n=TMIN, thrust_max_n=TMAX)
    assert float(r.thrust_n) == pytest.approx(M * GRAVITY_M_S2 / c)


def test_saturation_high_low_and_tilt_limit_flags():
    u = np.array([20.0, -GRAVITY_M_S2 - 1.0, 0.0, 0.0])
    c = np.array([1.0, 1.0, math.cos(math.radians(50.0)), -0.2])
    r = altitude.decoupled_thrust(M, u, c, min_tilt_cos=MIN_COS, thrust_min_n=TMIN, thrust_max_n=TMAX)
    assert r.thrust_n[0] == TMAX and r.thrust_saturated[0]
    assert r.thrust_n[1] == TMIN and r.thrust_saturated[1]
    assert r.tilt_limited[2] and r.tilt_cos_used[2] == pytest.approx(MIN_COS)
    assert r.thrust_n[2] == pytest.approx(M * GRAVITY_M_S2 / MIN_COS)
    # beyond the limit the vertical acceleration falls short of u: that is why it is flagged
    assert altitude.vertical_acceleration(M, r.thrust_n[2], c[2]) < -1.0
    assert r.tilt_limited[3]
    assert np.count_nonzero(r.thrust_saturated) == 2
