"""Sensor noise n = E w_n: the bound, the clipped-Gaussian statistics, shapes and seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special

from sitl_bridge.noise import PAPER_NOISE_BOUND, NoiseModelError, SensorNoise


def _clipped_normal_moments(c: float) -> tuple[float, float]:
    """E[X^2], E[X^4] of X = clip(Z, -c, c), Z standard normal (oracle)."""
    phi, cdf_tail = math.exp(-c * c / 2) / math.sqrt(2 * math.pi), special.ndtr(-c)
    inner = 2 * special.ndtr(c) - 1
    m2 = inner - 2 * c * phi + 2 * c * c * cdf_tail
    m4 = 3 * inner - 2 * phi * (c**3 + 3 * c) + 2 * c**4 * cdf_tail
    return m2, m4


def test_noise_never_exceeds_e_and_has_the_clipped_gaussian_variance() -> None:
    n = 400_000
    noise = SensorNoise(np.random.default_rng(1))
    x = noise.sample_vertical(n)
    assert x.shape == (n, 2)
    e = np.array(PAPER_NOISE_BOUND)
    assert np.all(np.abs(x) <= e)
    # 0.27 % of the samples are clipped onto the bound (3 sigma)
    on_bound = np.mean(np.isclose(np.abs(x), e, rtol=0, atol=0), axis=0)
    assert np.allclose(on_bound, 2 * special.ndtr(-3.0), atol=0.0008)
    m2, m4 = _clipped_normal_moments(3.0)
    sigma = e / 3.0
    est = np.mean(x**2, axis=0)
    tol = 4.0 * np.sqrt((m4 - m2**2) / n) * sigma**2
    assert np.all(np.abs(est - m2 * sigma**2) <= tol)
    assert np.all(np.abs(np.mean(x, axis=0)) < 4 * sigma / math.sqrt(n))
    assert abs(np.corrcoef(x.T)[0, 1]) < 4 / math.sqrt(n)  # the two channels are independent


def test_custom_bound_sigma_and_planar() -> None:
    noise = SensorNoise(
        np.random.default_rng(2),
        bound=(0.2, 0.05),
        sigma=0.1,
        planar_sigma_m=0.3,
        planar_vel_sigma_m_s=0.1,
        batch=5,
    )
    x = noise.sample_vertical(100_000)
    assert x.shape == (100_000, 5, 2)
    assert np.max(np.abs(x[..., 0])) <= 0.2 and np.max(np.abs(x[..., 1])) <= 0.05
    assert (
        np.mean(np.abs(x[..., 1]) == 0.05) > 0.5
    )  # sigma 0.1 against a 0.05 bound: mostly clipped
    p = noise.sample_planar(100_000)
    assert p.shape == (100_000, 5, 4)
    assert np.all(np.abs(p) <= noise.planar_bound)
    assert np.std(p[..., 0]) == pytest.approx(0.3, rel=0.02) and np.std(p[..., 3]) == pytest.approx(
        0.1, rel=0.02
    )
    assert noise.sample_vertical().shape == (5, 2) and noise.sample_planar().shape == (5, 4)
    assert SensorNoise(np.random.default_rng(0)).sample_vertical().shape == (2,)


def test_seeds() -> None:
    a = SensorNoise(np.random.default_rng(3)).sample_vertical(1000)
    b = SensorNoise(np.random.default_rng(3)).sample_vertical(1000)
    c = SensorNoise(np.random.default_rng(4)).sample_vertical(1000)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # other users of the parent generator do not change the noise
    parent = np.random.default_rng(3)
    noise = SensorNoise(parent)
    parent.standard_normal(50)
    assert np.array_equal(noise.sample_vertical(1000), a)


def test_bad_inputs() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(NoiseModelError, match=r"bound=.*> 0"):
        SensorNoise(rng, bound=(0.141, -1.0))
    with pytest.raises(NoiseModelError, match=r"sigma=.*> 0"):
        SensorNoise(rng, sigma=0.0)
    with pytest.raises(NoiseModelError, match=r"planar_sigma_m=-1\.0 m"):
        SensorNoise(rng, planar_sigma_m=-1.0)
    with pytest.raises(NoiseModelError, match=r"batch=0"):
        SensorNoise(rng, batch=0)
    with pytest.raises(NoiseModelError, match=r"n=-1"):
        SensorNoise(rng).sample_vertical(-1)
    with pytest.raises(NoiseModelError, match=r"Generator"):
        SensorNoise(None)  # type: ignore[arg-type]
    assert issubclass(NoiseModelError, ValueError)
