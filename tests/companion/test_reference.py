"""The eq. 33 sigmoid, its exact derivatives, and the smooth climb."""

import math

import numpy as np
import pytest

from companion.control import reference as refs

H0, HF, T0, DT = 10.0, 1.0, 50.0, 30.0


def eq33(t):
    """Eq. 33 written exactly as printed (oracle)."""
    return H0 + (HF - H0) / (1.0 + math.exp(-6.0 * (2.0 * (t - T0) - DT) / DT))


@pytest.mark.parametrize("t", [0.0, 20.0, 49.0, 50.0, 57.3, 65.0, 72.0, 80.0, 95.0])
def test_sigmoid_matches_eq33(t):
    r = refs.sigmoid_descent(t, H0, HF, T0, DT)
    assert float(r.height_m) == pytest.approx(eq33(t), abs=1e-12)


def test_sigmoid_landmarks():
    mid = refs.sigmoid_descent(T0 + DT / 2, H0, HF, T0, DT)
    assert float(mid.height_m) == pytest.approx(0.5 * (H0 + HF))
    assert float(mid.accel_m_s2) == pytest.approx(0.0, abs=1e-12)  # inflection point
    assert float(mid.rate_m_s) == pytest.approx((HF - H0) * 12.0 / DT / 4.0)  # steepest: dH kappa / 4
    start = refs.sigmoid_descent(0.0, H0, HF, T0, DT)
    assert abs(float(start.height_m) - H0) < 1e-9  # tracking and descent are one reference
    end = refs.sigmoid_descent(1e4, H0, HF, T0, DT)
    assert float(end.height_m) == pytest.approx(HF) and np.isfinite(end.rate_m_s)


def test_sigmoid_derivatives_against_finite_differences():
    t = np.linspace(40.0, 90.0, 501)
    h = 1e-4
    r = refs.sigmoid_descent(t, H0, HF, T0, DT)
    hp = refs.sigmoid_descent(t + h, H0, HF, T0, DT)
    hm = refs.sigmoid_descent(t - h, H0, HF, T0, DT)
    np.testing.assert_allclose(r.rate_m_s, (hp.height_m - hm.height_m) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(r.accel_m_s2, (hp.rate_m_s - hm.rate_m_s) / (2 * h), atol=1e-7)


def test_sigmoid_batch_parameters_and_no_overflow():
    t = np.array([[0.0, 60.0], [65.0, 1e6]])
    r = refs.sigmoid_descent(t, np.array([10.0, 8.0]), 1.0, np.array([50.0, 40.0]), 30.0)
    assert r.height_m.shape == (2, 2)
    assert np.all(np.isfinite(r.height_m)) and np.all(np.isfinite(r.accel_m_s2))
    assert r.height_m[1, 1] == pytest.approx(1.0)


def test_quintic_boundary_conditions():
    T, p0, v0, a0, p1 = 4.0, 2.0, -0.7, 0.3, 10.0
    p, v, a = refs.quintic(np.array([0.0, T, T + 5.0, -1.0]), T, p0, v0, a0, p1)
    assert p[0] == pytest.approx(p0) and v[0] == pytest.approx(v0) and a[0] == pytest.approx(a0)
    assert p[1] == pytest.approx(p1) and v[1] == pytest.approx(0.0, abs=1e-12) and a[1] == pytest.approx(0.0, abs=1e-12)
    assert p[2] == p1 and v[2] == 0.0 and a[2] == 0.0
    assert p[3] == pytest.approx(p0)


def test_quintic_derivatives_and_vectors():
    t = np.linspace(0.1, 3.9, 50)[:, None]
    p0 = np.array([1.0, -2.0])
    p, v, a = refs.quintic(t, 4.0, p0, np.zeros(2), np.zeros(2), np.zeros(2))
    assert p.shape == (50, 2)
    h = 1e-5
    pp = refs.quintic(t + h, 4.0, p0, np.zeros(2), np.zeros(2), np.zeros(2))[0]
    pm = refs.quintic(t - h, 4.0, p0, np.zeros(2), np.zeros(2), np.zeros(2))[0]
    np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=1e-6)


def test_smooth_climb_and_duration():
    d = refs.climb_duration_s(7.0, 10.0, 1.0, 2.0)
    assert float(d) == pytest.approx(3.0)
    assert float(refs.climb_duration_s(9.9, 10.0, 1.0, 2.0)) == pytest.approx(2.0)
    r = refs.smooth_climb(np.array([0.0, 1.5, 3.0]), 3.0, 7.0, 0.5, 10.0)
    assert r.height_m[0] == pytest.approx(7.0) and r.rate_m_s[0] == pytest.approx(0.5)
    assert r.height_m[2] == pytest.approx(10.0) and r.rate_m_s[2] == pytest.approx(0.0, abs=1e-12)
    hold = refs.hold(np.array([3.0, 4.0]))
    assert np.all(hold.rate_m_s == 0) and np.all(hold.accel_m_s2 == 0)


def test_landing_descent_is_eq33_then_a_steady_sink():
    ld = refs.LandingDescent(H0, HF, T0, DT, 1.25, 0.15, 0.5)
    tc = float(ld.sink_start_s)
    assert tc == pytest.approx(float(refs.sigmoid_time_at(1.25, H0, HF, T0, DT)))
    assert eq33(tc) == pytest.approx(1.25, abs=1e-9)
    t = np.linspace(40.0, 100.0, 6001)
    r = ld(t)
    before = t <= tc
    np.testing.assert_allclose(r.height_m[before], [eq33(x) for x in t[before]], atol=1e-12)
    assert r.rate_m_s[-1] == pytest.approx(-0.15) and r.accel_m_s2[-1] == 0.0
    assert np.all(np.diff(r.height_m[t > tc]) < 0)  # keeps descending through the pad
    h = 1e-5
    np.testing.assert_allclose(r.rate_m_s, (ld(t + h).height_m - ld(t - h).height_m) / (2 * h), atol=1e-6)
    # scalar calls (the daemon's) equal the batch
    for x in (60.0, tc - 1e-3, tc + 0.05, 90.0):
        s = ld(np.float64(x))
        b = ld(np.array([x]))
        assert float(s.height_m) == pytest.approx(float(b.height_m[0]), abs=1e-12)
    # a sink below Hf keeps the pure sigmoid
    pure = refs.landing_descent(t, H0, HF, T0, DT, 0.5, 0.15, 0.5)
    np.testing.assert_allclose(pure.height_m, refs.sigmoid_descent(t, H0, HF, T0, DT).height_m)
    # batch parameters (one descent per landing)
    bt = refs.LandingDescent(np.array([10.0, 8.0]), 1.0, np.array([50.0, 20.0]), 30.0, 1.25, 0.15, 0.5)
    out = bt(np.array([80.0, 80.0]))
    assert out.height_m.shape == (2,) and np.all(out.rate_m_s <= 0)
