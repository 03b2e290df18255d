"""The pad sensor's fusion in the relative-state estimator (companion/control/estimator.py PadBias):
against a Kalman filter written another way (matrix form, the three axes as one state), the
closed-form steady state of the scalar random-walk filter, and the whole estimator removing the
autopilot's position bias (both paths, batch and floats, bit-equal)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.contract import Measurement
from companion.control.estimator import EstimatorParams, PadBias, PadSensorParams, RelativeEstimator
from companion.profile import load_profile

PROFILE = load_profile("companion/data/profile_beyond_pad.yaml")
PARAMS = PadSensorParams.from_profile(PROFILE)
DT = 0.02


def _textbook(ms, rs, q_diag, dt):
    """A matrix Kalman filter of x = c (3,), F = I, Q = diag(q) dt, H = I: x, P after each fix."""
    x, p = None, None
    out = []
    for m, r in zip(ms, rs, strict=True):
        rr = np.diag(r)
        if x is None:
            x, p = m.copy(), rr.copy()
        else:
            p = p + np.diag(q_diag) * dt
            s = p + rr
            k = p @ np.linalg.inv(s)
            x = x + k @ (m - x)
            p = (np.eye(3) - k) @ p
        out.append((x.copy(), np.diag(p).copy()))
    return out


def test_pad_bias_matches_a_textbook_kalman_filter():
    rng = np.random.default_rng(0)
    pb = PadBias(PARAMS)
    c_true = np.array([0.3, -0.2, 0.15])
    ms, rs = [], []
    pad = np.array([0.0, 0.0, -1.0])  # the live pad (deck data)
    for k in range(400):
        t = k * DT
        pb.clock(t)
        p_hat = np.array([1.0, 2.0, -5.0]) + 0.01 * k  # the estimator's position (reported frame), moving
        rel = pad - (p_hat - c_true) + rng.normal(0.0, 0.01, 3)  # the camera: pad - true vehicle
        r = PARAMS.variance(float(np.linalg.norm(rel)))
        pb.add_fix(t, rel, pad, r)
        pb.step(*p_hat)
        ms.append(p_hat - pad + rel)
        rs.append(r)
    q = np.array([PARAMS.bias_psd_m2_s[0]] * 2 + [PARAMS.bias_psd_m2_s[1]])
    ref = _textbook(ms, rs, q, DT)
    np.testing.assert_allclose(pb.c, ref[-1][0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(pb.p, ref[-1][1], rtol=1e-10)
    assert pb.counts["fused"] == 400
    assert np.all(np.abs(pb.c - c_true) <= 4 * np.sqrt(pb.p))


def test_steady_state_variance_is_the_scalar_riccati_root():
    pb = PadBias(PARAMS)
    r = np.array([1e-3, 1e-3, 4e-3])
    for k in range(3000):
        pb.clock(k * DT)
        pb.add_fix(k * DT, np.zeros(3), np.zeros(3), r)
        pb.step(0.0, 0.0, 0.0)
    for i, q in enumerate([PARAMS.bias_psd_m2_s[0]] * 2 + [PARAMS.bias_psd_m2_s[1]]):
        qd = q * DT  # prior P- solves P- = P- R / (P- + R) + qd
        prior = 0.5 * (qd + math.sqrt(qd * qd + 4.0 * qd * r[i]))
        assert pb.p[i] == pytest.approx(prior * r[i] / (prior + r[i]), rel=1e-9)


def test_fix_is_taken_at_its_capture_time_and_gated_or_stale_fixes_are_refused():
    pb = PadBias(PARAMS)
    for k in range(10):
        pb.clock(k * DT)
        pb.step(k * 0.1, 0.0, 0.0)  # p_hat moves 5 m/s north
    pb.clock(10 * DT)
    pb.add_fix(8.5 * DT, np.zeros(3), np.zeros(3), np.full(3, 1e-4))  # p_hat(8.5 T) = 0.85 m north
    pb.add_fix(-1.0, np.zeros(3), np.zeros(3), np.full(3, 1e-4))  # before the history: stale
    pb.step(1.0, 0.0, 0.0)
    np.testing.assert_allclose(pb.c, [0.85, 0.0, 0.0], atol=1e-12)
    assert pb.counts == {"fused": 1, "gated": 0, "stale": 1}
    pb.clock(11 * DT)
    pb.add_fix(11 * DT, np.array([5.0, 0.0, 0.0]), np.zeros(3), np.full(3, 1e-4))  # 5 m off: gated
    pb.step(1.1, 0.0, 0.0)
    assert pb.counts["gated"] == 1


def _meas(pos, pad):
    return Measurement(np.asarray(pos, float), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.asarray(pad, float),
                       np.zeros(3))


@pytest.mark.parametrize("path", ["batch", "floats"])
def test_estimator_flies_on_the_true_relative_position(path):
    rng = np.random.default_rng(1)
    est = RelativeEstimator(EstimatorParams.from_profile(PROFILE), DT)
    est.enable_pad_sensor(PARAMS)
    true = np.array([0.5, -0.4, -4.0])
    bias = np.array([0.35, -0.25, 0.12])  # the autopilot's error: reported - true
    pad = np.array([0.0, 0.0, -1.0])
    out = None
    for k in range(500):
        t = k * DT
        est.pad.clock(t)  # type: ignore[union-attr]
        if k % 2 == 0 and k > 0:  # a 25 Hz camera, captured one tick ago
            rel = pad - true + rng.normal(0.0, 0.005, 3)
            est.pad.add_fix(t - DT, rel, pad, PARAMS.variance(3.0))  # type: ignore[union-attr]
        rep = true + bias + rng.normal(0.0, 0.02, 3)
        dt = 0.0 if k == 0 else DT
        if path == "batch":
            m = est.filter(dt, _meas(rep, pad))
            out = np.asarray(m.pos_ned_m)
        else:
            r = est.filter_one(dt, *rep, 0.0, 0.0, 0.0, pad[2], 0.0)
            out = np.array(r[:3])
    np.testing.assert_allclose(out, true, atol=0.03)
    assert np.linalg.norm(out[:2] - true[:2]) < 0.03 < np.linalg.norm(bias[:2])


def test_the_two_paths_are_bit_equal_with_the_pad_sensor():
    rng = np.random.default_rng(2)
    a = RelativeEstimator(EstimatorParams.from_profile(PROFILE), DT)
    b = RelativeEstimator(EstimatorParams.from_profile(PROFILE), DT)
    a.enable_pad_sensor(PARAMS)
    b.enable_pad_sensor(PARAMS)
    for k in range(60):
        t = k * DT
        rep = np.array([0.3, 0.2, -3.0]) + rng.normal(0, 0.02, 3)
        fix = rng.normal(0, 0.01, 3) + np.array([-0.1, -0.1, 2.0])
        for e in (a, b):
            e.pad.clock(t)  # type: ignore[union-attr]
            if k % 3 == 1:
                e.pad.add_fix(t - 0.01, fix, np.array([0.0, 0.0, -1.0]), PARAMS.variance(2.0))  # type: ignore[union-attr]
        ma = a.filter(DT if k else 0.0, _meas(rep, [0.0, 0.0, -1.0]))
        rb = b.filter_one(DT if k else 0.0, *rep, 0.0, 0.0, 0.0, -1.0, 0.0)
        assert np.asarray(ma.pos_ned_m).tolist() == list(rb[:3])


def test_without_fixes_nothing_changes():
    a = RelativeEstimator(EstimatorParams.from_profile(PROFILE), DT)
    b = RelativeEstimator(EstimatorParams.from_profile(PROFILE), DT)
    b.enable_pad_sensor(PARAMS)
    for k in range(20):
        b.pad.clock(k * DT)  # type: ignore[union-attr]
        ra = a.filter_one(DT, 0.1 * k, 0.0, -3.0, 0.1, 0.0, 0.0, -1.0, 0.0)
        rb = b.filter_one(DT, 0.1 * k, 0.0, -3.0, 0.1, 0.0, 0.0, -1.0, 0.0)
        assert ra == rb
