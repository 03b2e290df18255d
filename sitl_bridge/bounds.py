"""Design disturbance bounds Delta_1 (ship heave acceleration) and Delta_2 (wind), paper eq. 7-8.

The design (Section III) writes the deck's heave acceleration as d_s'' = Delta_1 w_s and the
wind's vertical acceleration as d_w = Delta_2 w_d with ||w_s||_inf = ||w_d||_inf = 1. The paper
does not print either value; the rules used here are:

* **Delta_1 (k-sigma rule)**: ``Delta_1 = k sqrt(m4)``, m4 = int_band w^4 S(w) dw the fourth
  spectral moment of eq. 31 over the deck realisation's band (:func:`sitl_bridge.sea.band_moment`),
  k = 3 by default. Heave acceleration of a (near-)Gaussian sea then stays within Delta_1 99.73 %
  of the time; it exceeds it now and then (Section IV.D: the design tolerates this, the state
  leaves the ellipsoid only briefly). m4 grows as ln(w_hi), so Delta_1 depends on the band: for
  the paper's sea (fully developed, 30 kt) and the default band [0.5, 5] w_p = [0.278, 2.781]
  rad/s, m4 = 1.0896 m^2/s^4, sqrt(m4) = 1.0439 m/s^2 and Delta_1 = 3.1316 m/s^2.
* **Realisation maximum** (comparison): max_t |d''(t)| of a given realisation on a time grid
  (:func:`realisation_max_accel_m_s2`); the strict bound sum_j a_j w_j^2 is ~10x larger and
  useless for design (science.md).
* **Delta_2 (eqs. 34-35)**: the constant wind is horizontal; its vertical random component obeys
  |V_rand,z| <= |V_rand| < bound, so the vertical aerodynamic acceleration obeys
  |d_w| = K_w |V_rand,z| / m < K_w bound / m = Delta_2. Paper values: K_w = 0.21 N s/m,
  bound 0.5 m/s, m = 1.25 kg -> Delta_2 = 0.085 m/s^2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sitl_bridge.sea import (
    SeaModelError,
    SeaState,
    band_moment,
    default_band_rad_s,
    spectral_moments,
    validate_band,
)
from sitl_bridge.wind import WindModelError

__all__ = [
    "deck_accel_bound_m_s2",
    "realisation_max_accel_m_s2",
    "wind_accel_bound_m_s2",
    "design_bounds",
    "design_bounds_report",
]

_CHUNK_STEPS = 65536


def _k(k_sigma: Any) -> float:
    try:
        k = float(k_sigma)
    except (TypeError, ValueError):
        raise SeaModelError(
            f"k_sigma={k_sigma!r} is not a number: expected a finite value > 0"
        ) from None
    if not math.isfinite(k) or k <= 0.0:
        raise SeaModelError(f"k_sigma={k} is out of range: expected a finite value > 0")
    return k


def _band(sea: SeaState, band_rad_s: Any) -> tuple[float, float]:
    if not isinstance(sea, SeaState):
        raise SeaModelError(f"sea={sea!r} is not a SeaState: expected sitl_bridge.sea.SeaState")
    lo, hi = validate_band(default_band_rad_s(sea) if band_rad_s is None else band_rad_s)
    if not math.isfinite(hi):
        raise SeaModelError(
            f"band_rad_s=({lo}, {hi}) rad/s is out of range: expected a finite upper edge (m4 diverges)"
        )
    return lo, hi


def deck_accel_bound_m_s2(sea: SeaState, k_sigma: float = 3.0, band_rad_s: Any = None) -> float:
    """Delta_1 = k sqrt(m4) over the band (m/s^2); band None = the deck's default band.

    Raises:
        SeaModelError: k_sigma <= 0, not a SeaState, empty or unbounded band.
    """
    k = _k(k_sigma)
    band = _band(sea, band_rad_s)
    return k * math.sqrt(band_moment(4, sea.hs_m, sea.t1_s, band))


def realisation_max_accel_m_s2(deck: Any, horizon_s: float, dt_s: float, t0_s: float = 0.0) -> Any:
    """max |d''(t)| over t = t0 + k dt in [t0, t0 + horizon] of a deck (float, or (B,) for a batch).

    Uses ``deck.evaluate_block`` in chunks (a :class:`~sitl_bridge.deck.StochasticDeck` is
    advanced by this). Sampling can miss the continuous maximum by O((w dt)^2) relatively.

    Raises:
        SeaModelError: horizon <= 0 or dt <= 0.
    """
    for name, v in (("horizon_s", horizon_s), ("dt_s", dt_s)):
        if not (
            isinstance(v, (int, float, np.floating, np.integer))
            and math.isfinite(float(v))
            and float(v) > 0.0
        ):
            raise SeaModelError(f"{name}={v!r} s is out of range: expected a finite value > 0 s")
    n_total = int(math.floor(float(horizon_s) / float(dt_s) + 1e-9)) + 1
    best: Any = None
    k0 = 0
    while k0 < n_total:
        n = min(_CHUNK_STEPS, n_total - k0)
        _, _, acc = deck.evaluate_block(float(t0_s) + k0 * float(dt_s), float(dt_s), n)
        m = np.max(np.abs(acc), axis=0)
        best = m if best is None else np.maximum(best, m)
        k0 += n
    return float(best) if np.ndim(best) == 0 else best


def wind_accel_bound_m_s2(k_w_n_s_m: float, mass_kg: float, rand_bound_m_s: float = 0.5) -> float:
    """Delta_2 = K_w * bound / m (m/s^2): the wind's vertical random part over the mass (eq. 34-35).

    Raises:
        WindModelError: K_w < 0, mass <= 0 or bound <= 0.
    """
    vals = {}
    for name, v, unit, strict in (
        ("k_w_n_s_m", k_w_n_s_m, "N s/m", False),
        ("mass_kg", mass_kg, "kg", True),
        ("rand_bound_m_s", rand_bound_m_s, "m/s", True),
    ):
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise WindModelError(
                f"{name}={v!r} is not a number: expected a finite value in {unit}"
            ) from None
        if not math.isfinite(f) or (f <= 0.0 if strict else f < 0.0):
            raise WindModelError(
                f"{name}={f} {unit} is out of range: expected a finite value {'>' if strict else '>='} 0 {unit}"
            )
        vals[name] = f
    return vals["k_w_n_s_m"] * vals["rand_bound_m_s"] / vals["mass_kg"]


def design_bounds(
    sea: SeaState,
    k_w: float,
    mass: float,
    k_sigma: float = 3.0,
    band_rad_s: Any = None,
    rand_bound_m_s: float = 0.5,
) -> dict[str, float]:
    """The two design bounds for ``tools/synth_gains.py``.

    Returns:
        ``{"delta_ship_m_s2": Delta_1, "delta_wind_m_s2": Delta_2}`` (m/s^2); see
        :func:`design_bounds_report` for the numbers behind them.

    Raises:
        SeaModelError / WindModelError: as the two bound functions.
    """
    return {
        "delta_ship_m_s2": deck_accel_bound_m_s2(sea, k_sigma, band_rad_s),
        "delta_wind_m_s2": wind_accel_bound_m_s2(k_w, mass, rand_bound_m_s),
    }


def design_bounds_report(
    sea: SeaState,
    k_w: float,
    mass: float,
    k_sigma: float = 3.0,
    band_rad_s: Any = None,
    rand_bound_m_s: float = 0.5,
) -> dict[str, Any]:
    """:func:`design_bounds` plus the band, k, moments and RMS values (for logs and gain files)."""
    out: dict[str, Any] = dict(design_bounds(sea, k_w, mass, k_sigma, band_rad_s, rand_bound_m_s))
    band = _band(sea, band_rad_s)
    mom = spectral_moments(sea.hs_m, sea.t1_s, band)
    out.update(
        k_sigma=float(k_sigma),
        band_rad_s=band,
        hs_m=sea.hs_m,
        t1_s=sea.t1_s,
        m0_m2=mom["m0"],
        m2_m2_s2=mom["m2"],
        m4_m2_s4=mom["m4"],
        heave_rms_m=math.sqrt(mom["m0"]),
        rate_rms_m_s=math.sqrt(mom["m2"]),
        accel_rms_m_s2=math.sqrt(mom["m4"]),
        k_w_n_s_m=float(k_w),
        mass_kg=float(mass),
        rand_bound_m_s=float(rand_bound_m_s),
    )
    return out
