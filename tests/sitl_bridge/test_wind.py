"""Wind of eqs. 34-35: bound, smoothness, conventions, K_w."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.constants import GRAVITY_M_S2
from sitl_bridge.wind import Wind, WindModelError, k_w_from_lean


def _wind(seed: int = 1, **kw: object) -> Wind:
    kw.setdefault("rng", np.random.default_rng(seed))
    return Wind(15.4, 0.0, **kw)  # type: ignore[arg-type]


def test_random_part_never_exceeds_its_bound() -> None:
    w = _wind(3, batch=50, gain=3.0)  # a large gain pushes the wind hard against the bound
    t = np.arange(0.0, 600.0, 0.05)
    v = w.random_ned_m_s(t)
    norm = np.linalg.norm(v, axis=-1)
    assert v.shape == (t.size, 50, 3)
    assert np.max(norm) < 0.5
    assert np.max(norm) > 0.45  # and it does use the range
    default = _wind(4).random_ned_m_s(t)
    assert np.max(np.linalg.norm(default, axis=-1)) < 0.5
    assert 0.25 < np.sqrt(np.mean(np.sum(default**2, axis=-1))) < 0.5


def test_velocity_is_constant_plus_random_with_the_from_convention() -> None:
    """Wind FROM the north moves the air south: V_const = (-U, 0, 0). From the east: (0, -U, 0)."""
    t = np.arange(0.0, 3600.0, 0.5)
    north = _wind(2)
    assert np.allclose(north.const_ned_m_s, [-15.4, 0.0, 0.0])
    v = north.velocity_ned_m_s(t)
    assert np.allclose(v - north.random_ned_m_s(t), north.const_ned_m_s)
    assert np.allclose(v.mean(axis=0), [-15.4, 0.0, 0.0], atol=0.2)
    east = Wind(10.0, math.pi / 2, rng=np.random.default_rng(0))
    assert np.allclose(east.const_ned_m_s, [0.0, -10.0, 0.0], atol=1e-12)


def test_random_part_is_smooth_and_band_limited() -> None:
    w = _wind(5, bandwidth_hz=0.5)
    dt = 0.02
    t = np.arange(0.0, 2000.0, dt)
    v = w.random_ned_m_s(t)
    # band-limited: almost all the power below twice the band edge
    spec = np.abs(np.fft.rfft(v - v.mean(axis=0), axis=0)) ** 2
    f = np.fft.rfftfreq(t.size, dt)
    frac_above = spec[f > 1.0].sum() / spec.sum()
    assert frac_above < 0.01
    # smooth: first differences are small, and the derivative is bounded by bound * w_max * (const)
    dv = np.diff(v, axis=0) / dt
    assert np.max(np.abs(dv)) < 0.5 * 2 * math.pi * 0.5 * 3.0
    assert np.all(w.frequencies_hz <= 0.5) and np.all(w.frequencies_hz > 0.0)


def test_force_is_plus_k_w_times_air_velocity() -> None:
    w = _wind(6)
    t = np.linspace(0.0, 10.0, 11)
    k = 0.21
    assert np.allclose(w.force_ned_n(t, k), k * w.velocity_ned_m_s(t))
    vel = np.array([1.0, 2.0, 0.5])
    assert np.allclose(w.force_ned_n(t, k, vel), k * (w.velocity_ned_m_s(t) - vel))
    assert w.force_ned_n(t, k)[0, 0] < 0.0  # from the north: pushes south
    assert np.allclose(
        w.force_block_ned_n(2.0, 0.5, 5, k), k * w.velocity_ned_m_s(2.0 + 0.5 * np.arange(5))
    )


def test_k_w_from_lean_matches_the_paper() -> None:
    """science.md: K_w = m g tan(15 deg) / 15.4 = 0.21 N s/m."""
    k = k_w_from_lean(1.25, 15.4, 15.0)
    assert k == pytest.approx(1.25 * GRAVITY_M_S2 * math.tan(math.radians(15.0)) / 15.4, rel=1e-12)
    assert k == pytest.approx(0.21, abs=0.005)
    # oracle: the hover equilibrium with that K_w leans by exactly 15 deg
    thrust_h, thrust_v = k * 15.4, 1.25 * GRAVITY_M_S2
    assert math.degrees(math.atan2(thrust_h, thrust_v)) == pytest.approx(15.0, rel=1e-12)


def test_seeds_batch_and_block() -> None:
    t = np.linspace(0.0, 100.0, 1001)
    a, b, c = _wind(7), _wind(7), _wind(8)
    assert np.array_equal(a.velocity_ned_m_s(t), b.velocity_ned_m_s(t))
    assert np.max(np.abs(a.velocity_ned_m_s(t) - c.velocity_ned_m_s(t))) > 0.1
    wb = _wind(9, batch=3)
    vb = wb.velocity_ned_m_s(t)
    assert vb.shape == (t.size, 3, 3)
    assert np.max(np.abs(vb[:, 0] - vb[:, 1])) > 0.1
    assert wb.velocity_ned_m_s(1.0).shape == (3, 3) and a.velocity_ned_m_s(1.0).shape == (3,)
    blk = wb.velocity_block_ned_m_s(5.0, 0.001, 2000)
    assert blk.shape == (2000, 3, 3)
    assert np.allclose(blk, wb.velocity_ned_m_s(5.0 + 0.001 * np.arange(2000)), atol=1e-13)
    flat = _wind(10, vertical=False).random_ned_m_s(t)
    assert np.all(flat[:, 2] == 0.0) and np.std(flat[:, 0]) > 0.05


def test_bad_inputs() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(WindModelError, match=r"rand_bound_m_s=0\.0 m/s .*> 0"):
        Wind(15.4, 0.0, 0.0, rng)
    with pytest.raises(WindModelError, match=r"mean_speed_m_s=-1\.0"):
        Wind(-1.0, 0.0, rng=rng)
    with pytest.raises(WindModelError, match=r"Generator"):
        Wind(15.4, 0.0)
    with pytest.raises(WindModelError, match=r"bandwidth_hz=0\.0"):
        Wind(15.4, 0.0, rng=rng, bandwidth_hz=0.0)
    with pytest.raises(WindModelError, match=r"n_modes=0"):
        Wind(15.4, 0.0, rng=rng, n_modes=0)
    with pytest.raises(WindModelError, match=r"lean_deg=90\.0 deg .*< 90"):
        k_w_from_lean(1.25, 15.4, 90.0)
    with pytest.raises(WindModelError, match=r"mass_kg=0\.0 kg .*> 0"):
        k_w_from_lean(0.0, 15.4)
    with pytest.raises(WindModelError, match=r"k_w_n_s_m=-0\.1"):
        Wind(15.4, 0.0, rng=rng).force_ned_n(0.0, -0.1)
    assert issubclass(WindModelError, ValueError)
