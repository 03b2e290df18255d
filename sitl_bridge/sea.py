"""Sea states and the modified Pierson-Moskowitz wave spectrum (paper Section IV.A, eq. 31).

The wave-height spectrum of eq. 31 (the modified, two-parameter Pierson-Moskowitz or ITTC form)::

    S(w) = H^2 T1 (0.11 / 2 pi) x^-5 exp(-0.44 x^-4),     x = w T1 / (2 pi)        (31)

with H = H_1/3 the significant wave height (m), T1 the mean wave period (s) and w the
circular frequency (rad/s); S is in m^2 s/rad. Its moments ``m_n = int w^n S(w) dw`` over a
band [w_lo, w_hi] have a closed form. With y = 0.44 x^-4 and s = 1 - n/4,

    m_n = 0.11 H^2 (2 pi / T1)^n (1/4) 0.44^-s [Gamma(s, y(w_hi)) - Gamma(s, y(w_lo))],

Gamma(s, y) the upper incomplete gamma function (Gamma(0, y) = E1(y)). Over the whole axis
m0 = H^2/16 (so H = 4 sqrt(m0), the test oracle), T1 = 1.002 * 2 pi m0/m1, the peak is at
x_p = (4 * 0.44 / 5)^(1/4) = 0.770 (T0 = T1 / 0.770), and m4 diverges logarithmically: the
acceleration statistics depend on the band's upper cut-off (see :func:`default_band_rad_s`).

Sea-state table (:data:`SEA_STATE_TABLE`)
-----------------------------------------
Significant-height ranges: WMO sea-state code (WMO No. 306, code table 3700; also Rawson & Tupper,
*Basic Ship Theory*). Most probable H_1/3, modal period T0 and sustained wind (19.5 m) for the
open-ocean North Atlantic: NATO STANAG 4194 / Lee, Bales & Voelker, *Standardized wave and wind
environments for NATO operational areas*, DTNSRDC/SPD-0919-01 (1981), Bales (1983) -- values
quoted from secondary copies (*approx.*), as collected in ``docs/science.md``. T1 = 0.772 T0.

* 3-7: the STANAG pairs of science.md (Hs 0.88/1.88/3.25/5.0/7.5 m, T1 5.8/6.8/7.5/9.6/11.6 s).
* 2: Bales' most probable values Hs 0.3 m, T0 7.5 s (T1 5.8 s), 8.5 kt.
* 8: Bales' most probable values Hs 11.5 m, T0 16.4 s (T1 12.7 s), 59.5 kt.
* 1: Bales lists states 0-1 together (Hs 0.05 m, 3 kt, no period); the period is that of the
  fully developed sea at 3 kt (T1 0.87 s), which also gives Hs 0.05 m.
* 0: calm, glassy: Hs 0 m, wind 0 kt; T1 is a placeholder (that of state 1): no energy.

Fully developed sea (Pierson & Moskowitz 1964)
----------------------------------------------
``S(w) = alpha g^2 w^-5 exp(-beta (g / (U w))^4)``, alpha = 8.1e-3, beta = 0.74, U the wind at
19.5 m. Then Hs = 4 sqrt(alpha / (4 beta)) U^2/g = 0.2092 U^2/g, the peak w_p = 0.877 g/U and
the mean period T1 = 2 pi m0/m1 = 2 pi U / (g Gamma(3/4) beta^(1/4)) = 5.528 U/g (= 0.772 T0).
At 30 kt: Hs = 5.08 m, T0 = 11.27 s, T1 = 8.70 s, sea state 6: the paper's case
(:func:`paper_sea`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import special

from companion.constants import GRAVITY_M_S2, KNOT_M_S
from companion.errors import ShipLandingError

__all__ = [
    "SeaModelError",
    "SeaState",
    "SEA_STATE_TABLE",
    "sea_state",
    "wmo_code",
    "fully_developed_sea",
    "paper_sea",
    "pm_spectrum",
    "pm_cumulative_m2",
    "band_moment",
    "spectral_moments",
    "default_band_rad_s",
    "validate_band",
    "PM_A",
    "PM_B",
    "PEAK_X",
    "BAND_LO_PEAK_RATIO",
    "BAND_HI_PEAK_RATIO",
    "PAPER_WIND_KT",
]

PM_A: float = 0.11
"""The constant 0.11 of eq. 31."""
PM_B: float = 0.44
"""The constant 0.44 of eq. 31."""
PEAK_X: float = (4.0 * PM_B / 5.0) ** 0.25
"""x_p = w_p T1 / (2 pi) = 0.7703 at the peak of eq. 31 (T1 = 0.770 T0)."""

PM_ALPHA: float = 8.1e-3
"""Phillips constant of the original Pierson-Moskowitz spectrum."""
PM_BETA: float = 0.74
"""Shape constant of the original Pierson-Moskowitz spectrum (wind at 19.5 m)."""

BAND_LO_PEAK_RATIO: float = 0.5
"""Default band's lower edge over the peak frequency (energy below: exp(-20) of m0)."""
BAND_HI_PEAK_RATIO: float = 5.0
"""Default band's upper edge over the peak frequency (energy above: 0.20 % of m0)."""

PAPER_WIND_KT: float = 30.0
"""The paper's steady wind (Section IV): 30 kt, sea state 6."""

T1_OVER_T0: float = 0.772
"""Mean over modal period of the Pierson-Moskowitz spectrum (science.md)."""


class SeaModelError(ShipLandingError, ValueError):
    """Bad input to the sea, deck or bound models: the message names the value and its range."""


def _finite(name: str, value: Any, unit: str, kind: str = "value") -> float:
    """``value`` as a finite float; else a one-line :class:`SeaModelError` that names it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SeaModelError(
            f"{name}={value!r} is not a number: expected a finite {kind} in {unit}"
        ) from None
    if not math.isfinite(v):
        raise SeaModelError(f"{name}={v} is out of range: expected a finite {kind} in {unit}")
    return v


def _nonneg(name: str, value: Any, unit: str) -> float:
    v = _finite(name, value, unit)
    if v < 0.0:
        raise SeaModelError(
            f"{name}={v} {unit} is out of range: expected a finite value >= 0 {unit}"
        )
    return v


def _positive(name: str, value: Any, unit: str) -> float:
    v = _finite(name, value, unit)
    if v <= 0.0:
        raise SeaModelError(
            f"{name}={v} {unit} is out of range: expected a finite value > 0 {unit}"
        )
    return v


@dataclass(frozen=True)
class SeaState:
    """A sea: significant wave height, mean period, steady wind, WMO code (validated on creation).

    Attributes:
        hs_m: significant wave height H_1/3 (m), >= 0.
        t1_s: mean wave period T1 of eq. 31 (s), > 0.
        wind_m_s: steady wind speed at 19.5 m (m/s), >= 0.
        code: WMO sea-state code 0-8, or None when unknown.
    """

    hs_m: float
    t1_s: float
    wind_m_s: float
    code: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "hs_m", _nonneg("significant wave height hs_m", self.hs_m, "m"))
        object.__setattr__(self, "t1_s", _positive("mean wave period t1_s", self.t1_s, "s"))
        object.__setattr__(self, "wind_m_s", _nonneg("wind speed wind_m_s", self.wind_m_s, "m/s"))
        if self.code is not None:
            if (
                isinstance(self.code, bool)
                or not isinstance(self.code, (int, np.integer))
                or not 0 <= int(self.code) <= 8
            ):
                raise SeaModelError(
                    f"sea-state code={self.code!r} is out of range: expected an integer 0-8 or None"
                )
            object.__setattr__(self, "code", int(self.code))

    @property
    def peak_rad_s(self) -> float:
        """Peak (modal) frequency of eq. 31: w_p = 2 pi x_p / T1 (rad/s)."""
        return 2.0 * math.pi * PEAK_X / self.t1_s

    @property
    def t0_s(self) -> float:
        """Modal period of eq. 31: T0 = T1 / x_p (s)."""
        return self.t1_s / PEAK_X

    @property
    def heave_rms_m(self) -> float:
        """RMS wave elevation over the whole spectrum: sqrt(m0) = Hs / 4 (m)."""
        return self.hs_m / 4.0

    @property
    def wind_kt(self) -> float:
        """Steady wind speed in knots."""
        return self.wind_m_s / KNOT_M_S


@dataclass(frozen=True)
class _SeaRow:
    code: int
    description: str
    hs_range_m: tuple[float, float]
    hs_m: float
    t1_s: float
    wind_kt: float


def _t1(t0_s: float) -> float:
    return round(T1_OVER_T0 * t0_s, 2)


SEA_STATE_TABLE: tuple[_SeaRow, ...] = (
    _SeaRow(0, "calm (glassy)", (0.0, 0.0), 0.0, 0.87, 0.0),
    _SeaRow(1, "calm (rippled)", (0.0, 0.1), 0.05, 0.87, 3.0),
    _SeaRow(2, "smooth (wavelets)", (0.1, 0.5), 0.3, _t1(7.5), 8.5),
    _SeaRow(3, "slight", (0.5, 1.25), 0.88, 5.8, 13.5),
    _SeaRow(4, "moderate", (1.25, 2.5), 1.88, 6.8, 19.0),
    _SeaRow(5, "rough", (2.5, 4.0), 3.25, 7.5, 24.5),
    _SeaRow(6, "very rough", (4.0, 6.0), 5.0, 9.6, 37.5),
    _SeaRow(7, "high", (6.0, 9.0), 7.5, 11.6, 51.5),
    _SeaRow(8, "very high", (9.0, 14.0), 11.5, _t1(16.4), 59.5),
)
"""Sea states 0-8: WMO height range, most probable Hs, T1 and wind (see the module docstring)."""


def sea_state(code: int) -> SeaState:
    """The most probable open-ocean sea of a WMO sea-state code 0-8 (table in the module doc).

    Raises:
        SeaModelError: code not an integer in 0-8 (e.g. 9, "phenomenal", has no design sea).
    """
    if isinstance(code, bool) or not isinstance(code, (int, np.integer)) or not 0 <= int(code) <= 8:
        raise SeaModelError(f"sea-state code={code!r} is out of range: expected an integer 0-8")
    row = SEA_STATE_TABLE[int(code)]
    return SeaState(hs_m=row.hs_m, t1_s=row.t1_s, wind_m_s=row.wind_kt * KNOT_M_S, code=row.code)


def wmo_code(hs_m: float) -> int:
    """WMO sea-state code of a significant wave height (ranges closed on the right).

    Raises:
        SeaModelError: negative height, or above 14 m (code 9, outside the table 0-8).
    """
    hs = _nonneg("significant wave height hs_m", hs_m, "m")
    if hs == 0.0:
        return 0
    for row in SEA_STATE_TABLE[1:]:
        if hs <= row.hs_range_m[1]:
            return row.code
    raise SeaModelError(
        f"significant wave height hs_m={hs} m is out of range: expected 0-14 m (sea states 0-8)"
    )


def fully_developed_sea(wind_m_s: float) -> SeaState:
    """The fully developed Pierson-Moskowitz sea of a steady wind U (m/s, at 19.5 m).

    Hs = 4 sqrt(alpha/(4 beta)) U^2/g = 0.2092 U^2/g and T1 = 2 pi m0/m1 =
    2 pi U / (g Gamma(3/4) beta^(1/4)) = 5.528 U/g (alpha = 8.1e-3, beta = 0.74). The code is the
    WMO code of Hs (None above 14 m).

    Raises:
        SeaModelError: wind not finite and > 0 m/s.
    """
    u = _positive("wind speed wind_m_s", wind_m_s, "m/s")
    hs = 4.0 * math.sqrt(PM_ALPHA / (4.0 * PM_BETA)) * u * u / GRAVITY_M_S2
    t1 = 2.0 * math.pi * u / (GRAVITY_M_S2 * math.gamma(0.75) * PM_BETA**0.25)
    code = wmo_code(hs) if hs <= 14.0 else None
    return SeaState(hs_m=hs, t1_s=t1, wind_m_s=u, code=code)


def paper_sea() -> SeaState:
    """The paper's "sea state 6 at 30 kt": the fully developed sea of 30 kt (Hs 5.08 m, T1 8.70 s)."""
    return fully_developed_sea(PAPER_WIND_KT * KNOT_M_S)


def pm_spectrum(omega_rad_s: Any, hs_m: float, t1_s: float) -> np.ndarray:
    """Modified Pierson-Moskowitz wave-height spectrum S(w) of eq. 31 (m^2 s/rad).

    Args:
        omega_rad_s: circular frequencies (rad/s), any shape, >= 0 (S(0) = 0, its limit).
        hs_m: significant wave height H_1/3 (m), >= 0.
        t1_s: mean wave period T1 (s), > 0.

    Returns:
        S(w), same shape as ``omega_rad_s``.

    Raises:
        SeaModelError: negative or non-finite frequency, height or period.
    """
    hs = _nonneg("significant wave height hs_m", hs_m, "m")
    t1 = _positive("mean wave period t1_s", t1_s, "s")
    w = np.asarray(omega_rad_s, dtype=float)
    if not np.all(np.isfinite(w)) or np.any(w < 0.0):
        bad = w[~np.isfinite(w) | (w < 0.0)].ravel()[0]
        raise SeaModelError(
            f"frequency omega_rad_s={bad} rad/s is out of range: expected finite values >= 0 rad/s"
        )
    x = w * t1 / (2.0 * math.pi)
    out = np.zeros_like(x)
    pos = x > 0.0
    xp = x[pos]
    xm4 = xp**-4
    out[pos] = hs * hs * t1 * PM_A / (2.0 * math.pi) * xm4 / xp * np.exp(-PM_B * xm4)
    return out


def _y_of(omega: np.ndarray, t1: float) -> np.ndarray:
    """y = 0.44 x^-4 with x = w T1/(2 pi); +inf at w = 0 and 0 at w = inf."""
    x = np.asarray(omega, dtype=float) * t1 / (2.0 * math.pi)
    with np.errstate(divide="ignore", over="ignore"):
        return PM_B / x**4


def pm_cumulative_m2(omega_rad_s: Any, hs_m: float, t1_s: float) -> np.ndarray:
    """Energy below w: F(w) = int_0^w S = (H^2/16) exp(-0.44 x^-4) (m^2); bin energies F(b) - F(a)."""
    hs = _nonneg("significant wave height hs_m", hs_m, "m")
    t1 = _positive("mean wave period t1_s", t1_s, "s")
    w = np.asarray(omega_rad_s, dtype=float)
    if np.any(~(w >= 0.0)):
        raise SeaModelError("frequency omega_rad_s is out of range: expected values >= 0 rad/s")
    return hs * hs / 16.0 * np.exp(-_y_of(w, t1))


def validate_band(band_rad_s: Any) -> tuple[float, float]:
    """Check a frequency band (lo, hi) in rad/s: 0 <= lo < hi (hi may be inf).

    Raises:
        SeaModelError: not a pair, negative, non-finite lower edge, or empty (hi <= lo).
    """
    try:
        lo_raw, hi_raw = band_rad_s
        lo, hi = float(lo_raw), float(hi_raw)
    except (TypeError, ValueError):
        raise SeaModelError(
            f"band_rad_s={band_rad_s!r} is not a pair (lo, hi): expected 0 <= lo < hi rad/s"
        ) from None
    if not math.isfinite(lo) or lo < 0.0 or math.isnan(hi):
        raise SeaModelError(
            f"band_rad_s=({lo}, {hi}) rad/s is out of range: expected 0 <= lo < hi rad/s, lo finite"
        )
    if not hi > lo:
        raise SeaModelError(f"band_rad_s=({lo}, {hi}) rad/s is empty: expected 0 <= lo < hi rad/s")
    return lo, hi


def default_band_rad_s(sea: SeaState) -> tuple[float, float]:
    """The default band of the deck realisation and the design bound: [0.5 w_p, 5 w_p].

    Below 0.5 w_p eq. 31 holds exp(-20) of m0; above 5 w_p it holds 0.20 % of m0 but the
    acceleration moment m4 keeps growing as ln(w_hi): 5 w_p (2.78 rad/s, a 2.3 s wave, for the
    paper's sea) keeps the waves a ship's heave follows (a ship filters shorter waves) and gives
    an acceleration RMS of 1.04 m/s^2 for the paper's sea, inside science.md's 0.9-1.2 m/s^2.
    """
    wp = sea.peak_rad_s
    return BAND_LO_PEAK_RATIO * wp, BAND_HI_PEAK_RATIO * wp


def _upper_gamma(s: float, y: np.ndarray) -> np.ndarray:
    """Upper incomplete gamma Gamma(s, y) for s >= 0, y in [0, inf]."""
    y = np.asarray(y, dtype=float)
    if s == 0.0:
        with np.errstate(divide="ignore"):
            return special.exp1(y)  # E1(0) = inf, E1(inf) = 0
    return special.gamma(s) * special.gammaincc(s, y)


def band_moment(n: int, hs_m: float, t1_s: float, band_rad_s: Any) -> float:
    """Spectral moment m_n = int_band w^n S(w) dw of eq. 31 in closed form (module docstring).

    Args:
        n: order 0-4. Units: m^2 (rad/s)^n.
        hs_m, t1_s: the sea of eq. 31.
        band_rad_s: (lo, hi) rad/s, 0 <= lo < hi, hi may be inf (m4 is then inf).

    Raises:
        SeaModelError: bad order, sea or band.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= int(n) <= 4:
        raise SeaModelError(f"moment order n={n!r} is out of range: expected an integer 0-4")
    hs = _nonneg("significant wave height hs_m", hs_m, "m")
    t1 = _positive("mean wave period t1_s", t1_s, "s")
    lo, hi = validate_band(band_rad_s)
    s = 1.0 - int(n) / 4.0
    y_hi, y_lo = _y_of(np.array(hi), t1), _y_of(np.array(lo), t1)
    if hs == 0.0:
        return 0.0
    g_hi, g_lo = _upper_gamma(s, y_hi), _upper_gamma(s, y_lo)
    val = PM_A * hs * hs * (2.0 * math.pi / t1) ** int(n) * 0.25 * PM_B**-s * (g_hi - g_lo)
    return float(val)


def spectral_moments(hs_m: float, t1_s: float, band_rad_s: Any = None) -> dict[str, float]:
    """Moments m0 (m^2), m1 (m^2/s), m2 (m^2/s^2), m4 (m^2/s^4) of eq. 31 over a band.

    ``band_rad_s=None`` means :func:`default_band_rad_s` of this sea (the deck's default band);
    pass ``(0, np.inf)`` for the whole axis (m0 = Hs^2/16, m4 = inf). Heave, heave-rate and
    heave-acceleration RMS of a unit-RAO deck are sqrt(m0), sqrt(m2), sqrt(m4).

    Raises:
        SeaModelError: bad sea or band.
    """
    if band_rad_s is None:
        band_rad_s = default_band_rad_s(SeaState(hs_m, t1_s, 0.0))
    return {f"m{n}": band_moment(n, hs_m, t1_s, band_rad_s) for n in (0, 1, 2, 4)}
