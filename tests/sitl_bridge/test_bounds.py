"""Design disturbance bounds Delta_1 and Delta_2."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from sitl_bridge.bounds import (
    deck_accel_bound_m_s2,
    design_bounds,
    design_bounds_report,
    realisation_max_accel_m_s2,
    wind_accel_bound_m_s2,
)
from sitl_bridge.deck import DeckHeave, StochasticDeck
from sitl_bridge.sea import SeaModelError, default_band_rad_s, paper_sea, pm_spectrum, sea_state
from sitl_bridge.wind import Wind, WindModelError, k_w_from_lean

SEA = paper_sea()


def test_delta_1_is_k_sigma_of_m4_over_the_band() -> None:
    band = default_band_rad_s(SEA)
    m4, _ = integrate.quad(
        lambda w: w**4 * float(pm_spectrum(w, SEA.hs_m, SEA.t1_s)), *band, limit=400, epsrel=1e-11
    )
    assert deck_accel_bound_m_s2(SEA) == pytest.approx(3.0 * math.sqrt(m4), rel=1e-8)
    assert deck_accel_bound_m_s2(SEA, 2.0) == pytest.approx(2.0 * math.sqrt(m4), rel=1e-8)
    # science.md: a 3-sigma bound of the paper's sea is about 2.7-3.7 m/s^2; ours with the default band
    assert deck_accel_bound_m_s2(SEA) == pytest.approx(3.1316, abs=1e-3)
    # the bound grows with the band's upper edge (m4 ~ ln w_hi)
    wider = (band[0], 2 * band[1])
    assert deck_accel_bound_m_s2(SEA, band_rad_s=wider) > deck_accel_bound_m_s2(SEA)
    assert deck_accel_bound_m_s2(sea_state(3)) < deck_accel_bound_m_s2(sea_state(6))


@pytest.mark.parametrize("k", [0.0, -1.0, float("nan")])
def test_bound_k_must_be_positive(k: float) -> None:
    with pytest.raises(SeaModelError, match=r"k_sigma=.* > 0"):
        deck_accel_bound_m_s2(SEA, k)


def test_bound_band_errors() -> None:
    with pytest.raises(SeaModelError, match=r"finite upper edge"):
        deck_accel_bound_m_s2(SEA, band_rad_s=(0.0, np.inf))
    with pytest.raises(SeaModelError, match=r"empty"):
        deck_accel_bound_m_s2(SEA, band_rad_s=(1.0, 1.0))
    with pytest.raises(SeaModelError, match=r"SeaState"):
        deck_accel_bound_m_s2((5.0, 8.7))  # type: ignore[arg-type]


def test_realisation_maximum() -> None:
    d = DeckHeave.from_sea(SEA, np.random.default_rng(1), batch=4)
    mx = realisation_max_accel_m_s2(d, 130.0, 0.01)
    assert mx.shape == (4,)
    _, _, a = d.evaluate_block(0.0, 0.01, 13001)
    assert np.allclose(mx, np.max(np.abs(a), axis=0))
    assert np.all(mx <= d.hard_accel_bound_m_s2())
    # over 130 s a Gaussian sea of RMS sqrt(m4) peaks at a few sigma: within [1.5, 5] sigma
    sig = deck_accel_bound_m_s2(SEA, 1.0)
    assert np.all((1.5 * sig < mx) & (mx < 5.0 * sig))
    single = realisation_max_accel_m_s2(
        DeckHeave.from_sea(SEA, np.random.default_rng(2)), 10.0, 0.1
    )
    assert isinstance(single, float)
    with pytest.raises(SeaModelError, match=r"horizon_s=0"):
        realisation_max_accel_m_s2(d, 0, 0.1)
    sd = StochasticDeck.from_sea(SEA, np.random.default_rng(3))
    assert realisation_max_accel_m_s2(sd, 50.0, 0.01) == pytest.approx(
        sd.report()["max_abs_accel_m_s2"]
    )


def test_delta_2_from_eqs_34_35() -> None:
    k_w = k_w_from_lean(1.25, 15.4, 15.0)
    d2 = wind_accel_bound_m_s2(k_w, 1.25)
    assert d2 == pytest.approx(k_w * 0.5 / 1.25, rel=1e-12)
    assert d2 == pytest.approx(0.085, abs=0.001)
    # oracle: the simulated wind's vertical acceleration K_w V_z / m never exceeds it
    w = Wind(15.4, 0.3, rng=np.random.default_rng(5), gain=3.0, batch=20)
    f = w.force_block_ned_n(0.0, 0.05, 12_000, k_w)
    assert np.max(np.abs(f[..., 2])) / 1.25 < d2
    assert np.max(np.abs(f[..., 2])) / 1.25 > 0.7 * d2  # and the bound is not loose
    with pytest.raises(WindModelError, match=r"mass_kg=0\.0 kg"):
        wind_accel_bound_m_s2(k_w, 0.0)
    with pytest.raises(WindModelError, match=r"rand_bound_m_s=-0\.5"):
        wind_accel_bound_m_s2(k_w, 1.25, -0.5)


def test_design_bounds_for_the_gain_synthesis() -> None:
    k_w = k_w_from_lean(1.25, 15.4, 15.0)
    b = design_bounds(SEA, k_w, 1.25)
    assert set(b) == {"delta_ship_m_s2", "delta_wind_m_s2"}
    assert b["delta_ship_m_s2"] == pytest.approx(deck_accel_bound_m_s2(SEA))
    assert b["delta_wind_m_s2"] == pytest.approx(wind_accel_bound_m_s2(k_w, 1.25))
    rep = design_bounds_report(SEA, k_w, 1.25)
    assert rep["delta_ship_m_s2"] == pytest.approx(3.0 * rep["accel_rms_m_s2"])
    assert rep["heave_rms_m"] == pytest.approx(1.27, abs=0.005)
    assert rep["band_rad_s"] == pytest.approx(default_band_rad_s(SEA))
    with pytest.raises(SeaModelError):
        design_bounds(SEA, k_w, 1.25, k_sigma=0.0)
