"""Sensor noise of the paper's Section IV.B: n = E w_n on the relative height and vertical speed.

The design assumes n = E w_n with E = diag(0.141, 0.141) and ||w_n||_inf = 1, so each channel
obeys |n_i| <= E_ii. The simulation draws Gaussian white noise with sigma_i = E_ii / 3 (default)
**clipped** at +-E_ii (np.clip), so the noise never leaves the design's box (0.27 % of the
samples sit on the bound at the default sigma). The planar states (north, east position and
velocity) get Gaussian white noise too (paper: "to simulate the effect of measurement noise as
well as lateral ship movement"), clipped at ``planar_clip_sigma`` standard deviations; the paper
gives no value, the default sigma equals the vertical one (0.047 m, 0.047 m/s).

Sign: the noise is added to the true value (measured = true + n). Randomness comes from a child
generator spawned from the ``rng`` passed in, so the noise sequence depends only on that seed and
on the sequence of calls, not on other users of the parent generator.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.errors import ShipLandingError

__all__ = ["NoiseModelError", "SensorNoise", "PAPER_NOISE_BOUND"]

PAPER_NOISE_BOUND: tuple[float, float] = (0.141, 0.141)
"""E = diag(0.141, 0.141): bounds on the relative-height (m) and vertical-speed (m/s) noise."""


class NoiseModelError(ShipLandingError, ValueError):
    """Bad input to the noise model: the message names the value and its valid range."""


def _pair(name: str, value: Any, unit: str) -> np.ndarray:
    arr = (
        np.broadcast_to(np.asarray(value, dtype=float), (2,))
        if np.ndim(value) == 0
        else np.asarray(value, dtype=float)
    )
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise NoiseModelError(
            f"{name}={value!r} is out of range: expected two finite values > 0 ({unit})"
        )
    return arr.astype(float).copy()


def _pos(name: str, value: Any, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise NoiseModelError(
            f"{name}={value!r} is not a number: expected a finite value > 0 {unit}"
        ) from None
    if not math.isfinite(v) or v <= 0.0:
        raise NoiseModelError(
            f"{name}={v} {unit} is out of range: expected a finite value > 0 {unit}"
        )
    return v


class SensorNoise:
    """Clipped Gaussian measurement noise (module docstring).

    Output shapes: ``n=None`` -> (k,) or (B, k); ``n`` samples -> (n, k) or (n, B, k), with k = 2
    for :meth:`sample_vertical` (relative height m, relative vertical speed m/s) and k = 4 for
    :meth:`sample_planar` (north m, east m, north velocity m/s, east velocity m/s).
    """

    def __init__(
        self,
        rng: np.random.Generator,
        bound: Any = PAPER_NOISE_BOUND,
        sigma: Any = None,
        planar_sigma_m: float = 0.141 / 3.0,
        planar_vel_sigma_m_s: float = 0.141 / 3.0,
        batch: int | None = None,
        *,
        planar_clip_sigma: float = 3.0,
    ) -> None:
        """Args:
            rng: seeded numpy Generator (a child is spawned from it).
            bound: E's diagonal (height m, speed m/s), a pair or one value for both, > 0.
            sigma: Gaussian standard deviations (pair or scalar); None = bound / 3.
            planar_sigma_m: planar position noise sigma (m), > 0.
            planar_vel_sigma_m_s: planar velocity noise sigma (m/s), > 0.
            batch: None or B >= 1.
            planar_clip_sigma: planar clip at this many sigmas, > 0.

        Raises:
            NoiseModelError: any argument out of range.
        """
        if not isinstance(rng, np.random.Generator):
            raise NoiseModelError(
                f"rng={rng!r} is not a numpy.random.Generator: pass numpy.random.default_rng(seed)"
            )
        self.bound = _pair("bound", bound, "m, m/s")
        self.sigma = self.bound / 3.0 if sigma is None else _pair("sigma", sigma, "m, m/s")
        ps = _pos("planar_sigma_m", planar_sigma_m, "m")
        pv = _pos("planar_vel_sigma_m_s", planar_vel_sigma_m_s, "m/s")
        clip = _pos("planar_clip_sigma", planar_clip_sigma, "")
        self.planar_sigma = np.array([ps, ps, pv, pv])
        self.planar_bound = clip * self.planar_sigma
        if batch is not None and (
            isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or int(batch) < 1
        ):
            raise NoiseModelError(
                f"batch={batch!r} is out of range: expected None or an integer >= 1"
            )
        self.batch = None if batch is None else int(batch)
        for arr in (self.bound, self.sigma, self.planar_sigma, self.planar_bound):
            arr.setflags(write=False)
        self._rng = rng.spawn(1)[0]

    def _shape(self, n: Any, k: int) -> tuple[int, ...]:
        lead: tuple[int, ...] = ()
        if n is not None:
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or int(n) < 0:
                raise NoiseModelError(f"n={n!r} is out of range: expected None or an integer >= 0")
            lead = (int(n),)
        if self.batch is not None:
            lead = lead + (self.batch,)
        return lead + (k,)

    def sample_vertical(self, n: int | None = None) -> np.ndarray:
        """Noise on (relative height m, relative vertical speed m/s): clip(sigma xi, -E, E)."""
        x = self._rng.standard_normal(self._shape(n, 2)) * self.sigma
        return np.clip(x, -self.bound, self.bound)

    def sample_planar(self, n: int | None = None) -> np.ndarray:
        """Noise on (north m, east m, north velocity m/s, east velocity m/s), clipped."""
        x = self._rng.standard_normal(self._shape(n, 4)) * self.planar_sigma
        return np.clip(x, -self.planar_bound, self.planar_bound)
