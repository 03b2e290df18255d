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
from collections.abc import Mapping
from typing import Any

import numpy as np

from companion.errors import ShipLandingError

__all__ = ["NoiseModelError", "SensorNoise", "PAPER_NOISE_BOUND"]

PAPER_NOISE_BOUND: tuple[float, float] = (0.141, 0.141)
"""E = diag(0.141, 0.141): bounds on the relative-height (m) and vertical-speed (m/s) noise."""


PAIR_BLOCK = 64
"""Pairs of (planar, vertical) draws :meth:`SensorNoise.sample_pair` draws ahead at a time."""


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
        # the one-draw path: shapes and negated bounds built once; np.minimum(np.maximum(...))
        # is np.clip's arithmetic for finite draws without its Python-level dispatch
        self._one_shape = {k: self._shape(None, k) for k in (2, 4)}
        self._neg_bound = -self.bound
        self._neg_planar_bound = -self.planar_bound
        self._pair_blocks: tuple[np.ndarray, np.ndarray] | None = None  # sample_pair's draws ahead
        self._pair_i = 0
        self._pair_state: Mapping[str, Any] = {}

    def sample_pair(self) -> tuple[np.ndarray, np.ndarray]:
        """``(sample_planar(), sample_vertical())``: the same values, from the same stream.

        Drawn ahead in blocks of :data:`PAIR_BLOCK` pairs (one ``standard_normal`` call fills
        them in the order the single draws would have taken, and the scaling and clipping are
        elementwise); the arrays returned are read-only views. A single draw
        (:meth:`sample_planar`, :meth:`sample_vertical`) while a block is open first rewinds the
        generator to just after the pairs handed out, so any sequence of calls gives the values
        it gives without the blocks."""
        blocks = self._pair_blocks
        if blocks is None or self._pair_i == PAIR_BLOCK:
            self._pair_state = self._rng.bit_generator.state
            p, v = self._one_shape[4], self._one_shape[2]
            npl, nv = math.prod(p), math.prod(v)
            z = self._rng.standard_normal((PAIR_BLOCK, npl + nv))
            bp = np.clip(z[:, :npl].reshape((PAIR_BLOCK,) + p) * self.planar_sigma,
                         -self.planar_bound, self.planar_bound)
            bv = np.clip(z[:, npl:].reshape((PAIR_BLOCK,) + v) * self.sigma, -self.bound, self.bound)
            bp.setflags(write=False)
            bv.setflags(write=False)
            blocks = self._pair_blocks = (bp, bv)
            self._pair_i = 0
        i = self._pair_i
        self._pair_i = i + 1
        return blocks[0][i], blocks[1][i]

    def _close_pairs(self) -> None:
        """Rewind the generator to just after the pairs handed out (before a single draw)."""
        if self._pair_blocks is None:
            return
        used = self._pair_i
        self._rng.bit_generator.state = self._pair_state
        if used:
            self._rng.standard_normal(used * (math.prod(self._one_shape[4]) + math.prod(self._one_shape[2])))
        self._pair_blocks = None
        self._pair_i = 0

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
        if self._pair_blocks is not None:
            self._close_pairs()
        if n is None:
            x = self._rng.standard_normal(self._one_shape[2]) * self.sigma
            return np.minimum(np.maximum(x, self._neg_bound), self.bound)
        x = self._rng.standard_normal(self._shape(n, 2)) * self.sigma
        return np.clip(x, -self.bound, self.bound)

    def sample_planar(self, n: int | None = None) -> np.ndarray:
        """Noise on (north m, east m, north velocity m/s, east velocity m/s), clipped."""
        if self._pair_blocks is not None:
            self._close_pairs()
        if n is None:
            x = self._rng.standard_normal(self._one_shape[4]) * self.planar_sigma
            return np.minimum(np.maximum(x, self._neg_planar_bound), self.planar_bound)
        x = self._rng.standard_normal(self._shape(n, 4)) * self.planar_sigma
        return np.clip(x, -self.planar_bound, self.planar_bound)
