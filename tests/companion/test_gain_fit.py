"""companion.gain_fit against hand-computed cases (fast tier)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.constants import GRAVITY_M_S2
from companion.gain_fit import (
    delay_margin,
    gain_fit,
    heave_plant,
    noise_command,
    sampled_closed_loop,
    spectral_radius,
    thrust_margins,
)
from companion.gainfile import default_gain_file_path, load_gain_file
from companion.params import load_vehicle

G = GRAVITY_M_S2


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def paper():
    return load_gain_file(default_gain_file_path())


def test_thrust_margins_by_hand(vehicle):
    # Table I vehicle: T/W 2, idle 60 rad/s: T_min = 4 * 54.2e-6 * 60^2 = 0.780 N over 1.25 kg
    t_min_over_m = 4 * 54.2e-6 * 3600 / 1.25
    up, down, up_cmd, down_cmd = thrust_margins(vehicle, 0.5)
    assert up == pytest.approx(G)                       # min(2, 1/0.5) g - g
    assert down == pytest.approx(G - t_min_over_m)
    assert up_cmd == pytest.approx(0.5)                 # min(1, 2 * 0.5) - 0.5
    assert down_cmd == pytest.approx(0.5 * (1 - t_min_over_m / G))
    up, _, up_cmd, _ = thrust_margins(vehicle, 0.8)     # the command 1.0 limits: 1/0.8 < T/W
    assert up == pytest.approx(0.25 * G)
    assert up_cmd == pytest.approx(0.2)
    up, _, up_cmd, _ = thrust_margins(vehicle, 0.25)    # the vehicle's T/W limits: 2 < 1/0.25
    assert up == pytest.approx(G)
    assert up_cmd == pytest.approx(0.25)
    with pytest.raises(ValueError):
        thrust_margins(vehicle, 1.0)


def test_noise_command_is_the_norm_of_k_e():
    assert noise_command([-3.0, -4.0], [1.0, 1.0]) == pytest.approx(5.0)
    assert noise_command([-22.0, -9.5], [0.1, 0.2]) == pytest.approx(math.hypot(2.2, 1.9))
    # the largest |K E w| over |w| = 1 sampled densely never exceeds it and reaches it
    k, e = np.array([-22.0, -9.5]), np.array([0.1, 0.2])
    th = np.linspace(0, 2 * np.pi, 20001)
    w = np.stack([np.cos(th), np.sin(th)], axis=1)
    sampled = np.max(np.abs(w @ (k * e)))
    assert sampled <= noise_command(k, e) + 1e-12
    assert sampled == pytest.approx(noise_command(k, e), rel=1e-6)


def test_no_delay_double_integrator_matches_jury():
    a, b, _ = heave_plant(0.0)
    k1, k2, h = -1.0, -10.0, 0.05
    m = sampled_closed_loop(a, b, [k1, k2], h, 0.0)
    assert np.trace(m) == pytest.approx(2 + k1 * h * h / 2 + k2 * h)
    assert np.linalg.det(m) == pytest.approx(1 + k2 * h - k1 * h * h / 2)
    # Jury: stable iff h < -2 / K2 (= 0.2 here) and h < 2 K2 / K1 (= 20) and det > -1
    assert spectral_radius(sampled_closed_loop(a, b, [k1, k2], 0.19, 0.0)) < 1.0
    assert spectral_radius(sampled_closed_loop(a, b, [k1, k2], 0.21, 0.0)) > 1.0


@pytest.mark.parametrize("steps", [1, 2, 3, 5])
def test_integer_delay_scalar_integrator_boundary(steps):
    # x[k+1] = x[k] - k h x[k-l]: stable iff k h < 2 sin(pi / (4 l + 2))
    h = 0.01
    crit = 2 * math.sin(math.pi / (4 * steps + 2)) / h
    a, b = np.zeros((1, 1)), np.ones((1, 1))
    assert spectral_radius(sampled_closed_loop(a, b, [-0.98 * crit], h, steps * h)) < 1.0
    assert spectral_radius(sampled_closed_loop(a, b, [-1.02 * crit], h, steps * h)) > 1.0


def test_one_sample_delay_radius_closed_form():
    # z^2 - z + k h = 0 with k h = 1/2: complex roots of modulus sqrt(k h)
    a, b = np.zeros((1, 1)), np.ones((1, 1))
    assert spectral_radius(sampled_closed_loop(a, b, [-50.0], 0.01, 0.01)) == pytest.approx(math.sqrt(0.5))


def test_fractional_delay_scalar_integrator():
    # 0 < tau < h: x+ = x + (h - tau) u[k] + tau u[k-1], u = -k x: z^2 - (1 - k (h - tau)) z + k tau = 0
    a, b = np.zeros((1, 1)), np.ones((1, 1))
    kk, h, tau = 40.0, 0.02, 0.007
    roots = np.roots([1.0, -(1 - kk * (h - tau)), kk * tau])
    m = sampled_closed_loop(a, b, [-kk], h, tau)
    assert np.sort_complex(np.linalg.eigvals(m)) == pytest.approx(np.sort_complex(roots))


def test_delay_margin_scalar_integrator_against_integer_boundary():
    # k h = 0.1: the integer-delay boundary gives l = 15 stable, 16 unstable (2 sin(pi/(4l+2)) > 0.1)
    a, b = np.zeros((1, 1)), np.ones((1, 1))
    h, kk = 0.01, 10.0
    assert kk * h < 2 * math.sin(math.pi / 62) and kk * h > 2 * math.sin(math.pi / 66)
    dm = delay_margin(a, b, [-kk], h, 0.0)
    assert 15 * h <= dm <= 16 * h
    # and near the continuous pi / (2 k) less half a sample of hold
    assert dm == pytest.approx(math.pi / (2 * kk) - h / 2, abs=2e-3)


def test_gain_fit_paper_file(vehicle, paper):
    fit = gain_fit(paper, vehicle, 0.5, 50.0, 0.02)
    assert fit.ok, fit.failures
    k = np.asarray(paper.k)
    assert fit.noise_command_m_s2 == pytest.approx(0.141 * math.hypot(k[0], k[1]))
    assert fit.noise_command_fraction == pytest.approx(fit.noise_command_m_s2 / fit.margin_down_m_s2)
    assert fit.hover_bias_m_s2 == 0.0
    assert 0.0 < fit.spectral_radius < 1.0
    assert fit.delay_margin_s > 0.02
    # the continuous loop's poles, and a margin below what the continuous loop has:
    # L(s) = -(K2 s + K1) / s^2 crosses over at w^4 = K2^2 w^2 + K1^2; delay margin PM / w
    w = math.sqrt((k[1] ** 2 + math.sqrt(k[1] ** 4 + 4 * k[0] ** 2)) / 2)
    continuous_margin = math.atan2(-k[1] * w, -k[0]) / w
    assert fit.delay_margin_s < continuous_margin - 0.02
    assert sorted(p.real for p in fit.continuous_poles) == pytest.approx(
        sorted(np.linalg.eigvals(np.array([[0, 1], [k[0], k[1]]])).real))
    assert fit.as_dict()["failures"] == []


def test_gain_fit_names_each_failure(vehicle, paper):
    wrong = gain_fit(paper, vehicle, 0.6, 50.0, 0.02)
    assert len(wrong.failures) == 1 and "hover thrust 0.600" in wrong.failures[0]
    assert wrong.hover_bias_m_s2 == pytest.approx(0.2 * G)
    assert wrong.hover_offset_m == pytest.approx(0.2 * G / abs(paper.k[0]))
    high = gain_fit(paper, vehicle, 0.75, 50.0, 0.02)
    assert any("control bound u_max" in f for f in high.failures)
    assert any("noise-driven command" in f for f in high.failures)
    slow = gain_fit(paper, vehicle, 0.5, 10.0, 0.02)
    assert len(slow.failures) == 1 and "10 Hz" in slow.failures[0]
    loose = gain_fit(paper, vehicle, 0.6, 50.0, 0.02, hover_tolerance=0.25)
    assert loose.ok
    with pytest.raises(ValueError):
        gain_fit(paper, vehicle, 0.5, 0.0, 0.02)
