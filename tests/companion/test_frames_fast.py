"""The controller's fast paths in companion.frames against the general functions (oracles)."""

import numpy as np

from companion import frames


def test_body_z_axis_and_yaw():
    rng = np.random.default_rng(0)
    q = frames.quat_normalize(rng.normal(size=(200, 4)))
    b3, yaw = frames.body_z_axis_and_yaw(q)
    np.testing.assert_allclose(b3, frames.rotation_frd_to_ned(q)[..., :, 2], atol=1e-12)
    np.testing.assert_allclose(yaw, frames.yaw_of(q), atol=1e-12)
    np.testing.assert_allclose(b3[..., 2], frames.tilt_cosine(q), atol=1e-12)
    b, y = frames.body_z_axis_and_yaw(q[3])
    assert b.shape == (3,) and np.ndim(y) == 0


def test_quat_and_body_rates_from_euler():
    rng = np.random.default_rng(1)
    ang = rng.normal(size=(3, 100)) * 0.6
    rates = rng.normal(size=(3, 100))
    q, om = frames.quat_and_body_rates_from_euler(*ang, *rates)
    np.testing.assert_allclose(q, frames.quat_from_euler(*ang), atol=1e-12)
    np.testing.assert_allclose(om, frames.body_rates_from_euler_rates(ang[0], ang[1], rates.T), atol=1e-12)
    q1, om1 = frames.quat_and_body_rates_from_euler(0.1, -0.2, 0.3, 0.0, 0.0, 0.5)
    assert q1.shape == (4,) and om1.shape == (3,)
    # Euler rates back from the body rates (eq. 3) round-trip
    back = frames.euler_rates_from_body_rates(0.1, -0.2, om1)
    np.testing.assert_allclose(back, [0.0, 0.0, 0.5], atol=1e-12)
