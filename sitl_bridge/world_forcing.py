"""The world's external drives over a chunk of physics steps: the deck heave and the wind force.

Both are evaluated exactly on a grid of knots (each knot once, cached) and interpolated between
them: the sines deck (:class:`~sitl_bridge.deck.DeckHeave`) by the quintic Hermite polynomial of
its exact heave, rate and acceleration at both knots (:data:`DECK_KNOT_S` apart), the wind force
linearly (:data:`WIND_KNOT_S` apart). The stochastic deck is served by its own exact block.
Used by :class:`sitl_bridge.world.World` once per chunk of :meth:`~sitl_bridge.world.World.step`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sitl_bridge.deck import DeckHeave, StochasticDeck
from sitl_bridge.wind import Wind

__all__ = ["DECK_KNOT_S", "WIND_KNOT_S", "ForcingSeries"]

Array = NDArray[np.float64]

DECK_KNOT_S = 0.1
"""Spacing of the exact deck evaluations between which the heave is interpolated (s)."""
WIND_KNOT_S = 0.05
"""Spacing of the exact wind evaluations between which the force is interpolated (s)."""

def _hermite5_basis(s: Array, big_t: float) -> tuple[Array, Array, Array]:
    """Quintic Hermite basis on [0, T] at s = t / T: value, first and second derivative (in t)
    rows for the coefficients (y0, y0', y0'', y1, y1', y1'')."""
    s2, s3, s4, s5 = s * s, s**3, s**4, s**5
    h00 = 1 - 10 * s3 + 15 * s4 - 6 * s5
    h10 = s - 6 * s3 + 8 * s4 - 3 * s5
    h20 = 0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5
    h01 = 10 * s3 - 15 * s4 + 6 * s5
    h11 = -4 * s3 + 7 * s4 - 3 * s5
    h21 = 0.5 * s3 - s4 + 0.5 * s5
    d00 = -30 * s2 + 60 * s3 - 30 * s4
    d10 = 1 - 18 * s2 + 32 * s3 - 15 * s4
    d20 = s - 4.5 * s2 + 6 * s3 - 2.5 * s4
    d01 = 30 * s2 - 60 * s3 + 30 * s4
    d11 = -12 * s2 + 28 * s3 - 15 * s4
    d21 = 1.5 * s2 - 4 * s3 + 2.5 * s4
    e00 = -60 * s + 180 * s2 - 120 * s3
    e10 = -36 * s + 96 * s2 - 60 * s3
    e20 = 1 - 9 * s + 18 * s2 - 10 * s3
    e01 = 60 * s - 180 * s2 + 120 * s3
    e11 = -24 * s + 84 * s2 - 60 * s3
    e21 = 3 * s - 12 * s2 + 10 * s3
    t, t2 = big_t, big_t * big_t
    val = np.stack([h00, t * h10, t2 * h20, h01, t * h11, t2 * h21], axis=1)
    der = np.stack([d00 / t, d10, t * d20, d01 / t, d11, t * d21], axis=1)
    acc = np.stack([e00 / t2, e10 / t, e20, e01 / t2, e11 / t, e21], axis=1)
    return val, der, acc


class ForcingSeries:
    """Deck heave and wind force of a batch of B worlds, chunk by chunk (module docstring).

    Stateful only through its knot caches: the chunks must come in increasing order of their
    first physics step ``k0`` (older knots are dropped). ``deck`` may be anything with the
    sines deck's ``evaluate(t) -> (value, rate, acceleration)`` of shape (K, ``batch``): the
    ship's six motions (:class:`sitl_bridge.ship_motion.ShipWaves`, ``batch`` = 7 B) take this path.
    """

    def __init__(self, deck: DeckHeave | StochasticDeck | Any, wind: Wind, batch: int, dt_s: float,
                 physics_rate_hz: float, k_w_n_s_m: float) -> None:
        self.deck = deck
        self.wind = wind
        self.batch = batch
        self.dt_s = dt_s
        self.k_w_n_s_m = k_w_n_s_m
        self._deck_cache: dict[int, Any] = {}
        self._wind_cache: dict[int, Any] = {}
        self._deck_knot_steps = max(1, int(round(DECK_KNOT_S * physics_rate_hz)))
        self._wind_knot_steps = max(1, int(round(WIND_KNOT_S * physics_rate_hz)))
        self._hermite = _hermite5_basis(np.arange(self._deck_knot_steps + 1) / self._deck_knot_steps,
                                        self._deck_knot_steps * self.dt_s)
        # (k - ka) / spacing for k - ka = 0..spacing: the wind's interpolation weights
        self._wind_frac = np.arange(self._wind_knot_steps + 1) / self._wind_knot_steps
        # the last knots returned for each cache (by id): (j0, j1, knots)
        self._kn_memo: dict[int, tuple[int, int, list[int]]] = {}
        # the last knot interval's deck coefficients and wind difference, by their knots' values
        self._coef_cache: tuple[Any, Any, Array] | None = None
        self._delta_cache: tuple[Array, Array, Array] | None = None

    def _knots(self, cache: dict[int, Any], spacing: int, k0: int, n: int,
               evaluate: Callable[[Array], tuple[Array, ...]]) -> list[int]:
        """Grid knots (in physics steps, multiples of ``spacing``) covering [k0, k0 + n], with
        their values in ``cache`` (evaluated once each, older knots dropped)."""
        j0 = k0 // spacing
        j1 = max(-(-(k0 + n) // spacing), j0 + 1)
        memo = self._kn_memo.get(id(cache))
        if memo is not None and memo[0] == j0 and memo[1] == j1:
            return memo[2]  # the knots of the last chunk: cached then, nothing older left
        kn = [j * spacing for j in range(j0, j1 + 1)]
        self._kn_memo[id(cache)] = (j0, j1, kn)
        missing = [k for k in kn if k not in cache]
        if missing:
            vals = evaluate(self.dt_s * np.asarray(missing, dtype=float))
            for i, k in enumerate(missing):
                cache[k] = tuple(v[i] for v in vals)
        if len(cache) > len(kn):  # (the cache holds kn: equal sizes, nothing older)
            for k in [k for k in cache if k < kn[0]]:
                del cache[k]
        return kn

    def deck_series(self, k0: int, t0: float, n: int) -> tuple[Array, Array, Array]:
        """Heave, rate, acceleration (n + 1, B) at t0 + k dt, k = 0..n (t0 = k0 dt).

        :class:`StochasticDeck`: its exact block (:meth:`~sitl_bridge.deck.StochasticDeck.evaluate_block`).
        :class:`DeckHeave`: evaluated exactly on a grid of knots :data:`DECK_KNOT_S` apart (each
        knot once) and interpolated between them by the quintic Hermite polynomial of the exact
        heave, rate and acceleration at both knots: the error is ~ (w T)^6 / 46080 of the wave
        amplitude, below 1e-8 m for the paper's band (fastest wave 2.8 rad/s). Evaluating 500
        waves for 500 members at every 1 kHz step would cost ~2 ms a step."""
        dt = self.dt_s
        if isinstance(self.deck, StochasticDeck):
            return self.deck.evaluate_block(t0, dt, n + 1)
        sp = self._deck_knot_steps
        kn = self._knots(self._deck_cache, sp, k0, n, self.deck.evaluate)
        if len(kn) == 2:  # the chunk within one knot interval: its rows directly
            ka = kn[0]
            hv, hd, ha = self._hermite
            lo, hi = k0 - ka, k0 + n - ka + 1
            coef = self._deck_coef(ka, ka + sp)
            return hv[lo:hi] @ coef, hd[lo:hi] @ coef, ha[lo:hi] @ coef
        b = self.batch
        out_h, out_r, out_a = np.empty((n + 1, b)), np.empty((n + 1, b)), np.empty((n + 1, b))
        for ka, kb in zip(kn[:-1], kn[1:], strict=True):
            lo, hi = max(ka, k0), min(kb, k0 + n)
            if hi < lo:
                continue
            bh, br, ba = (m_[lo - ka:hi - ka + 1] for m_ in self._hermite)  # (L + 1, 6) each
            coef = self._deck_coef(ka, kb)
            sl = slice(lo - k0, hi - k0 + 1)
            out_h[sl] = bh @ coef
            out_r[sl] = br @ coef
            out_a[sl] = ba @ coef
        return out_h, out_r, out_a

    def _deck_coef(self, ka: int, kb: int) -> Array:
        """The (6, B) Hermite coefficients of the knot interval [ka, kb] (built once)."""
        ya, yb = self._deck_cache[ka], self._deck_cache[kb]
        hit = self._coef_cache
        if hit is not None and hit[0] is ya and hit[1] is yb:
            return hit[2]
        coef = np.stack([ya[0], ya[1], ya[2], yb[0], yb[1], yb[2]])  # (6, B)
        self._coef_cache = (ya, yb, coef)
        return coef

    def wind_series(self, k0: int, t0: float, n: int) -> Array:
        """Wind force (n, 3, B) N at t0 + k dt (t0 = k0 dt), k = 0..n-1: exact on a grid of knots
        :data:`WIND_KNOT_S` apart, linear between them (the random part's band ends at 0.5 Hz:
        the interpolation error is below 1e-3 m/s of wind, 2e-4 N)."""
        sp = self._wind_knot_steps
        kw = self.k_w_n_s_m

        def ev(t: Array) -> tuple[Array]:
            return (np.ascontiguousarray(self.wind.force_ned_n(t, kw).transpose(0, 2, 1)),)  # (K, 3, B)

        kn = self._knots(self._wind_cache, sp, k0, n, ev)
        frac = self._wind_frac
        if len(kn) == 2:  # the chunk within one knot interval: one expression, no copy
            ka = kn[0]
            fa, d = self._wind_delta(ka)
            s = frac[k0 - ka:k0 + n - ka][:, None, None]
            out: Array = fa[None] + s * d[None]
            return out
        out = np.empty((n, 3, self.batch))
        for ka, kb in zip(kn[:-1], kn[1:], strict=True):
            lo, hi = max(ka, k0), min(kb, k0 + n - 1)
            if hi < lo:
                continue
            s = frac[lo - ka:hi - ka + 1][:, None, None]
            fa, d = self._wind_delta(ka)
            out[lo - k0:hi - k0 + 1] = fa[None] + s * d[None]
        return out

    def _wind_delta(self, ka: int) -> tuple[Array, Array]:
        """The wind force at knot ``ka`` and its difference to the next knot (built once)."""
        fa = self._wind_cache[ka][0]
        fb = self._wind_cache[ka + self._wind_knot_steps][0]
        hit = self._delta_cache
        if hit is not None and hit[0] is fa and hit[1] is fb:
            return fa, hit[2]
        d = fb - fa
        self._delta_cache = (fa, fb, d)
        return fa, d
