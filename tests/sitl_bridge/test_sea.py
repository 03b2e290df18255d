"""Sea states and the modified Pierson-Moskowitz spectrum (eq. 31) against oracles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from companion.constants import KNOT_M_S
from sitl_bridge.sea import (
    SEA_STATE_TABLE,
    SeaModelError,
    SeaState,
    band_moment,
    default_band_rad_s,
    fully_developed_sea,
    paper_sea,
    pm_cumulative_m2,
    pm_spectrum,
    sea_state,
    spectral_moments,
    validate_band,
    wmo_code,
)

SEAS = [sea_state(c) for c in range(1, 9)] + [paper_sea(), SeaState(2.0, 4.0, 0.0)]


@pytest.mark.parametrize("sea", SEAS, ids=lambda s: f"Hs{s.hs_m:.2f}_T{s.t1_s:.2f}")
def test_spectrum_area_is_hs_squared_over_16(sea: SeaState) -> None:
    """Oracle: int_0^inf S(w) dw = H^2/16 (the constants 0.11 and 0.44), within 0.5 %."""
    wp = sea.peak_rad_s
    w = np.linspace(0.0, 40.0 * wp, 400_001)
    area = np.trapezoid(pm_spectrum(w, sea.hs_m, sea.t1_s), w)
    assert area == pytest.approx(sea.hs_m**2 / 16.0, rel=5e-3)
    # and the tail above 40 w_p is below the tolerance, so the check is of the whole axis
    assert float(pm_cumulative_m2(40.0 * wp, sea.hs_m, sea.t1_s)) == pytest.approx(
        sea.hs_m**2 / 16.0, rel=1e-5
    )


def test_spectrum_formula_pointwise() -> None:
    """Eq. 31 written out by hand at a few frequencies."""
    hs, t1 = 3.0, 7.0
    for w in (0.3, 0.8, 1.7):
        x = w * t1 / (2 * math.pi)
        expect = hs**2 * t1 * 0.11 / (2 * math.pi) * x**-5 * math.exp(-0.44 * x**-4)
        assert float(pm_spectrum(w, hs, t1)) == pytest.approx(expect, rel=1e-13)
    assert float(pm_spectrum(0.0, hs, t1)) == 0.0
    assert pm_spectrum(np.ones((2, 3)), hs, t1).shape == (2, 3)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4])
def test_band_moments_closed_form_against_quadrature(n: int) -> None:
    sea = paper_sea()
    for band in [(0.2, 2.5), (0.4, 0.7), (0.0, 6.0), default_band_rad_s(sea)]:
        ref, _ = integrate.quad(
            lambda w: w**n * float(pm_spectrum(w, sea.hs_m, sea.t1_s)),
            *band,
            limit=400,
            epsabs=0,
            epsrel=1e-11,
        )
        assert band_moment(n, sea.hs_m, sea.t1_s, band) == pytest.approx(ref, rel=1e-8)


def test_whole_axis_moments_and_periods() -> None:
    """m0 = H^2/16; T1 = 1.002 * 2 pi m0/m1; Tz = 2 pi sqrt(m0/m2) with T1 = 1.084 Tz; m4 = inf."""
    sea = SeaState(4.0, 9.0, 0.0)
    m = spectral_moments(sea.hs_m, sea.t1_s, (0.0, np.inf))
    assert m["m0"] == pytest.approx(16.0 / 16.0, rel=1e-12)
    assert 2 * math.pi * m["m0"] / m["m1"] == pytest.approx(
        sea.t1_s / (math.gamma(0.75) * 0.44**0.25), rel=1e-12
    )
    assert 2 * math.pi * m["m0"] / m["m1"] == pytest.approx(sea.t1_s, rel=3e-3)
    tz = 2 * math.pi * math.sqrt(m["m0"] / m["m2"])
    assert sea.t1_s / tz == pytest.approx(1.087, rel=5e-3)  # science.md: T1 = 1.087 Tz
    assert math.isinf(m["m4"])


def test_peak_and_modal_period() -> None:
    sea = paper_sea()
    w = np.linspace(0.05, 3.0, 300_001)
    w_star = w[np.argmax(pm_spectrum(w, sea.hs_m, sea.t1_s))]
    assert w_star == pytest.approx(sea.peak_rad_s, rel=1e-4)
    assert sea.t1_s / sea.t0_s == pytest.approx(0.772, rel=3e-3)  # science.md: T1 = 0.772 T0


def test_default_band_moments_of_the_paper_sea() -> None:
    """science.md: heave RMS 1.27 m, rate RMS 0.97 m/s, accel RMS within 0.9-1.2 m/s^2."""
    sea = paper_sea()
    m = spectral_moments(sea.hs_m, sea.t1_s)
    assert math.sqrt(m["m0"]) == pytest.approx(1.27, abs=0.005)
    assert math.sqrt(m["m2"]) == pytest.approx(0.97, abs=0.01)
    assert 0.9 <= math.sqrt(m["m4"]) <= 1.2
    assert m["m0"] >= 0.997 * sea.hs_m**2 / 16.0  # the band keeps 99.8 % of the energy
    lo, hi = default_band_rad_s(sea)
    assert (lo, hi) == pytest.approx((0.5 * sea.peak_rad_s, 5.0 * sea.peak_rad_s))


def test_fully_developed_sea_and_paper_sea() -> None:
    """science.md: 30 kt -> Hs 5.08 m, T0 11.3 s, T1 8.70 s, sea state 6."""
    s = fully_developed_sea(30 * KNOT_M_S)
    assert s.hs_m == pytest.approx(5.08, abs=0.005)
    assert s.t1_s == pytest.approx(8.70, abs=0.005)
    assert s.t0_s == pytest.approx(11.3, abs=0.05)
    assert s.code == 6
    assert paper_sea() == s
    assert s.wind_kt == pytest.approx(30.0)
    # Hs scales as U^2, T1 as U
    s2 = fully_developed_sea(2 * 30 * KNOT_M_S)
    assert s2.hs_m == pytest.approx(4 * s.hs_m) and s2.t1_s == pytest.approx(2 * s.t1_s)
    assert s2.code is None  # 20 m is beyond sea state 8


def test_sea_state_table() -> None:
    stanag = {
        3: (0.88, 5.8, 13.5),
        4: (1.88, 6.8, 19.0),
        5: (3.25, 7.5, 24.5),
        6: (5.0, 9.6, 37.5),
        7: (7.5, 11.6, 51.5),
    }
    for code, (hs, t1, kt) in stanag.items():
        s = sea_state(code)
        assert (s.hs_m, s.t1_s, s.code) == (hs, t1, code)
        assert s.wind_m_s == pytest.approx(kt * KNOT_M_S)
    hs = [sea_state(c).hs_m for c in range(9)]
    assert hs == sorted(hs) and hs[0] == 0.0
    for row in SEA_STATE_TABLE:
        lo, hi = row.hs_range_m
        assert lo <= row.hs_m <= hi
        assert wmo_code(row.hs_m) == row.code
    assert wmo_code(4.0) == 5 and wmo_code(4.01) == 6 and wmo_code(14.0) == 8


@pytest.mark.parametrize("code", [9, -1, 3.5, True, "6", None])
def test_bad_sea_state_code(code: object) -> None:
    with pytest.raises(SeaModelError, match=r"expected an integer 0-8"):
        sea_state(code)  # type: ignore[arg-type]


def test_bad_inputs_raise_typed_errors_naming_value_and_range() -> None:
    with pytest.raises(SeaModelError, match=r"hs_m=-1\.0 m .*>= 0 m"):
        SeaState(-1.0, 8.0, 10.0)
    with pytest.raises(SeaModelError, match=r"t1_s=0\.0 s .*> 0 s"):
        SeaState(1.0, 0.0, 10.0)
    with pytest.raises(SeaModelError, match=r"t1_s=-3\.0"):
        pm_spectrum(1.0, 1.0, -3.0)
    with pytest.raises(SeaModelError, match=r"hs_m=-0\.5"):
        pm_spectrum(1.0, -0.5, 8.0)
    with pytest.raises(SeaModelError, match=r"omega_rad_s=-1\.0"):
        pm_spectrum([1.0, -1.0], 1.0, 8.0)
    with pytest.raises(SeaModelError, match=r"empty"):
        validate_band((1.0, 1.0))
    with pytest.raises(SeaModelError, match=r"empty"):
        spectral_moments(1.0, 8.0, (2.0, 1.0))
    with pytest.raises(SeaModelError, match=r"0 <= lo < hi"):
        validate_band((-0.1, 1.0))
    with pytest.raises(SeaModelError, match=r"not a pair"):
        validate_band(3.0)
    with pytest.raises(SeaModelError, match=r"n=5 .*0-4"):
        band_moment(5, 1.0, 8.0, (0.1, 1.0))
    with pytest.raises(SeaModelError, match=r"wind_m_s=0\.0 m/s .*> 0"):
        fully_developed_sea(0.0)
    with pytest.raises(SeaModelError, match=r"0-14 m"):
        wmo_code(15.0)
    assert issubclass(SeaModelError, ValueError)
    # one-line messages
    try:
        SeaState(float("nan"), 8.0, 1.0)
    except SeaModelError as err:
        assert "\n" not in str(err) and "nan" in str(err)


def test_zero_height_sea_is_silent() -> None:
    s = sea_state(0)
    assert np.all(pm_spectrum(np.linspace(0, 10, 11), s.hs_m, s.t1_s) == 0.0)
    assert spectral_moments(s.hs_m, s.t1_s)["m4"] == 0.0
