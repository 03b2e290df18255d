"""The relative-state estimator (companion/control/estimator.py) against oracles.

* its steady-state gain against the time-varying Kalman filter's covariance recursion;
* its estimates against a textbook Kalman filter (covariance form) on data of the linear model;
* the reported velocity's bias estimated (PX4's vz bias with a still z);
* the daemon's float path equal bit for bit to the batch code, inside the controller;
* the closed loop with the estimator inside: the worst-case bounded noise and disturbance
  (the l1 norms of its impulse responses, and a simulation of the input that attains them)
  against the certified ellipsoid (docs/control.md, "Relative-state estimation").
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from companion import frames
from companion.autopilot import AutopilotKind
from companion.constants import GRAVITY_M_S2
from companion.control.estimator import (
    EstimatorParams,
    RelativeEstimator,
    channel_model,
    deck_model,
)
from companion.control.law import LandingController, Measurement, Reference
from companion.control.thrust import ThrustMapping
from companion.gainfile import default_gain_file_path, load_gain_file
from companion.params import load_vehicle
from companion.profile import load_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from companion_fakes import paper_gains  # noqa: E402

PROF = dataclasses.replace(load_profile(), relative_estimator=True)
PARAMS = EstimatorParams.from_profile(PROF)
T = PROF.control_period_s


def _kalman_recursion(a, c, q, r, n=8000):
    p = np.eye(a.shape[0]) * 10.0
    for _ in range(n):
        s = c @ p @ c.T + r
        k = p @ c.T @ np.linalg.inv(s)
        p_post = (np.eye(a.shape[0]) - k @ c) @ p
        p = a @ p_post @ a.T + q
    return k, p


@pytest.mark.parametrize("which", ["vertical", "lateral", "deck"])
def test_steady_gain_is_the_converged_kalman_gain(which):
    est = RelativeEstimator(PARAMS, T)
    if which == "deck":
        model = deck_model(PARAMS.deck_sigma, PARAMS.deck_jerk_psd_m2_s5, T)
        gain = est.gain_deck
    else:
        model = channel_model(getattr(PARAMS, which), T)
        gain = est.gain_vertical if which == "vertical" else est.gain_lateral
    k, _ = _kalman_recursion(*model)
    np.testing.assert_allclose(gain, k, rtol=1e-6, atol=1e-9)


def test_estimates_equal_a_textbook_kalman_filter_on_the_linear_model():
    """The vertical channel driven by an input, with process and measurement noise of the model:
    the estimator equals the covariance-form filter (started at the same state and covariance)."""
    rng = np.random.default_rng(4)
    a, c, q, r = channel_model(PARAMS.vertical, T)
    b = np.array([0.5 * T * T, T, 0.0, 0.0])
    est = RelativeEstimator(PARAMS, T)
    _, p = _kalman_recursion(a, c, q, r, 5000)
    x_true = np.array([10.0, 0.0, 0.19, 0.3])
    x_kf = np.array([10.0, 0.0, 0.0, 0.0])
    est.x[:] = 0.0
    est.x[0:4] = x_kf
    lq = np.linalg.cholesky(q + 1e-18 * np.eye(4))
    for k in range(3000):
        u = 0.5 * math.sin(0.3 * k * T)
        x_true = a @ x_true + b * u + lq @ rng.standard_normal(4)
        y = c @ x_true + np.sqrt(np.diag(r)) * rng.standard_normal(2)
        # textbook: predict, gain from the covariance, correct
        xp = a @ x_kf + b * u
        s = c @ p @ c.T + r
        kg = p @ c.T @ np.linalg.inv(s)
        x_kf = xp + kg @ (y - c @ xp)
        p = a @ ((np.eye(4) - kg @ c) @ p) @ a.T + q
        est.set_input_one(u + GRAVITY_M_S2, 1.0, 0.0, 0.0, 1.0)
        est.filter_one(T, 0.0, 0.0, -y[0], 0.0, 0.0, -y[1], -1.0, 0.0)
        if k % 500 == 0 or k == 2999:
            np.testing.assert_allclose(est.x[0:4], x_kf, rtol=1e-8, atol=1e-9)


def test_velocity_bias_of_a_still_vehicle_is_estimated():
    """PX4 SITL: vz averaged -0.19 m/s while z stood still. The filter finds the bias and flies
    the true velocity (0), where the raw law would see 0.19 m/s."""
    est = RelativeEstimator(PARAMS, T)
    for k in range(int(120 / T)):
        est.set_input_one(GRAVITY_M_S2, 1.0, 0.0, 0.0, 1.0)  # hover: the input explains no motion
        out = est.filter_one(T if k else 0.0, 0.0, 0.0, -10.0, 0.0, 0.0, 0.19, -1.0, 0.0)
    assert est.velocity_bias_up_m_s == pytest.approx(-0.19, abs=2e-3)
    assert abs(out[5]) < 2e-3  # the estimated vz


def _tick(rng, i):
    q = frames.quat_from_euler(rng.normal() * 0.1, rng.normal() * 0.1, rng.uniform(-3, 3))
    pos = rng.normal(size=3) * 0.3 + [0, 0, -10]
    pad = rng.normal(size=3) * 0.05 + [0, 0, -1]
    if rng.random() < 0.03:
        pos[rng.integers(3)] = np.nan
    if rng.random() < 0.03:
        pad[2] = pad[2] + 3.0  # a jump: the deck filter restarts
    meas = Measurement(pos, rng.normal(size=3) * 0.3, q, pad, rng.normal(size=3) * 0.3)
    ref = Reference(np.float64(9.0), np.float64(0.0), np.float64(0.0), np.float64(0.2), 0.0, 0.0, 0.0,
                    bool(rng.random() < 0.05))
    return 0.02 * i + (0.05 if rng.random() < 0.05 else 0.0), meas, ref


def test_float_path_equals_the_batch_code_with_the_estimator_on():
    veh = load_vehicle()
    tm = ThrustMapping(AutopilotKind.PX4, veh.mass_kg, 0.5)
    ctl = [LandingController(paper_gains(), veh, PROF, tm) for _ in range(2)]
    ctl[1].single_path = False
    assert ctl[0].estimator is not None
    rng = np.random.default_rng(7)
    for i in range(400):
        t, meas, ref = _tick(rng, i)
        a, b = ctl[0].update(t, meas, ref), ctl[1].update(t, meas, ref)
        for f in ("thrust", "u_m_s2", "e1_m", "e2_m_s", "q_ned_to_frd", "lateral_error_ned_m"):
            assert np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), equal_nan=True), (i, f)
        assert np.array_equal(ctl[0].estimator.x, ctl[1].estimator.x, equal_nan=True), i


def test_estimator_off_keeps_the_paper_law():
    veh = load_vehicle()
    tm = ThrustMapping(AutopilotKind.PX4, veh.mass_kg, 0.5)
    assert LandingController(paper_gains(), veh, load_profile(), tm).estimator is None


# -- the certificate ------------------------------------------------------------------------------

def _impulse_responses(k, prof, use_est, n):
    """(4, n, 2): the true heave error e after a unit impulse of each bounded input (deck heave
    acceleration, vehicle acceleration, deck height noise, deck rate noise), the closed loop in
    the control period's ZOH discretisation with the estimator (or the raw data) inside."""
    out = np.zeros((4, n, 2))
    for m in range(4):
        est = RelativeEstimator(EstimatorParams.from_profile(prof), T) if use_est else None
        if est is not None:
            est.x[:] = 0.0
        d = r = h = v = 0.0
        for i in range(n):
            w = 1.0 if i == 0 else 0.0
            out[m, i] = (h - d, v - r)
            u, _ = _law(k, est, h, v, d + (w if m == 2 else 0.0), r + (w if m == 3 else 0.0), i)
            d, r = d + r * T + 0.5 * (w if m == 0 else 0.0) * T * T, r + (w if m == 0 else 0.0) * T
            wd = w if m == 1 else 0.0
            h, v = h + v * T + 0.5 * (u + wd) * T * T, v + (u + wd) * T
    return out


def _law(k, est, h, v, d_meas, r_meas, i):
    """u = K e_hat (eq. 11, H constant) on the estimates (or the raw data)."""
    if est is None:
        return k[0] * (h - d_meas) + k[1] * (v - r_meas), None
    o = est.filter_one(T if i else 0.0, 0.0, 0.0, -h, 0.0, 0.0, -v, -d_meas, -r_meas)
    u = k[0] * (-o[2] + o[6]) + k[1] * (-o[5] + o[7])
    est.set_input_one(u + GRAVITY_M_S2, 1.0, 0.0, 0.0, 1.0)
    return u, o


def _worst_ratio(resp, bounds, p):
    """max over directions c of sup c'e (the l1 bound) / sqrt(c' P c) (the ellipsoid's support)."""
    ratios = []
    for th in np.linspace(0.0, math.pi, 361):
        c = np.array([math.cos(th), math.sin(th)])
        s = sum(bw * np.abs(resp[m] @ c).sum() for m, bw in enumerate(bounds))
        ratios.append(s / math.sqrt(c @ p @ c))
    j = int(np.argmax(ratios))
    return ratios[j], np.linspace(0.0, math.pi, 361)[j]


def test_worst_case_closed_loop_with_the_estimator_inside_the_certified_ellipsoid():
    g = load_gain_file(default_gain_file_path())
    k = (float(g.k[0]), float(g.k[1]))
    bounds = (g.delta_ship_m_s2, g.delta_wind_m_s2, g.noise_bound[0], g.noise_bound[1])
    p = np.asarray(g.p_noise)
    n = 2500
    raw, _ = _worst_ratio(_impulse_responses(k, PROF, False, n), bounds, p)
    assert raw <= 1.0  # the paper's loop: inside P_noise (the certificate, here in discrete time)
    # the certified configuration: the deck's rate trusted less, a fast deck model
    cert = dataclasses.replace(PROF, estimator_deck=(0.047, 0.3, 100.0))
    resp = _impulse_responses(k, cert, True, n)
    ratio, th = _worst_ratio(resp, bounds, p)
    assert ratio <= 1.0
    # the default (quieter) configuration: outside P_noise in the worst case, inside the
    # wave-off level V <= 1 + wave_off_v_margin
    dflt, _ = _worst_ratio(_impulse_responses(k, PROF, True, n), bounds, p)
    assert 1.0 < dflt and dflt * dflt <= 1.0 + PROF.wave_off_v_margin
    # the input that attains the bound in direction c at step n - 1: w_m(i) = W_m sign(c' g_m(n-1-i))
    c = np.array([math.cos(th), math.sin(th)])
    sig = [np.sign(resp[m, ::-1] @ c) * bw for m, bw in enumerate(bounds)]
    est = RelativeEstimator(EstimatorParams.from_profile(cert), T)
    est.x[:] = 0.0
    d = r = h = v = 0.0
    pinv = np.linalg.inv(p)
    vmax = 0.0
    for i in range(n):
        u, _ = _law(k, est, h, v, d + sig[2][i], r + sig[3][i], i)
        e = np.array([h - d, v - r])  # e at step i (before this step's inputs act)
        vmax = max(vmax, float(e @ pinv @ e))
        d, r = d + r * T + 0.5 * sig[0][i] * T * T, r + sig[0][i] * T
        h, v = h + v * T + 0.5 * (u + sig[1][i]) * T * T, v + (u + sig[1][i]) * T
    support = math.sqrt(c @ p @ c) * ratio
    assert c @ e == pytest.approx(support, rel=1e-6)  # at step n - 1 the simulation attains the l1 bound
    assert vmax <= 1.0 + 1e-9  # and the error stays in the ellipsoid all along
