"""The world's per-event caches hold its outputs bit-equal: the forcing series against the
plain implementation (every knot interval rebuilt, every chunk through the general loop), the
setpoint validation and the scalar controller's preparation against no caching at all."""

from __future__ import annotations

import random
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from sitl_bridge import world_kernels
from sitl_bridge.deck import DeckHeave
from sitl_bridge.flight_control import FlightControlError, InnerSetpoint
from sitl_bridge.world import World, WorldConfig
from sitl_bridge.world_forcing import ForcingSeries

Array = np.ndarray


class ReferenceForcing(ForcingSeries):
    """The forcing series as first written (no single-interval path, no cached differences)."""

    def _knots(self, cache: dict[int, Any], spacing: int, k0: int, n: int,
               evaluate: Callable[[Array], tuple[Array, ...]]) -> list[int]:
        """Grid knots (in physics steps, multiples of ``spacing``) covering [k0, k0 + n], with
        their values in ``cache`` (evaluated once each, older knots dropped)."""
        j0 = k0 // spacing
        j1 = max(-(-(k0 + n) // spacing), j0 + 1)
        kn = [j * spacing for j in range(j0, j1 + 1)]
        missing = [k for k in kn if k not in cache]
        if missing:
            vals = evaluate(self.dt_s * np.asarray(missing, dtype=float))
            for i, k in enumerate(missing):
                cache[k] = tuple(v[i] for v in vals)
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
        if not isinstance(self.deck, DeckHeave):
            return self.deck.evaluate_block(t0, dt, n + 1)
        sp = self._deck_knot_steps
        kn = self._knots(self._deck_cache, sp, k0, n, self.deck.evaluate)
        b = self.batch
        out_h, out_r, out_a = np.empty((n + 1, b)), np.empty((n + 1, b)), np.empty((n + 1, b))
        for ka, kb in zip(kn[:-1], kn[1:], strict=True):
            lo, hi = max(ka, k0), min(kb, k0 + n)
            if hi < lo:
                continue
            bh, br, ba = (m_[lo - ka:hi - ka + 1] for m_ in self._hermite)  # (L + 1, 6) each
            ya, yb = self._deck_cache[ka], self._deck_cache[kb]
            coef = np.stack([ya[0], ya[1], ya[2], yb[0], yb[1], yb[2]])  # (6, B)
            sl = slice(lo - k0, hi - k0 + 1)
            out_h[sl] = bh @ coef
            out_r[sl] = br @ coef
            out_a[sl] = ba @ coef
        return out_h, out_r, out_a

    def wind_series(self, k0: int, t0: float, n: int) -> Array:
        """Wind force (n, 3, B) N at t0 + k dt (t0 = k0 dt), k = 0..n-1: exact on a grid of knots
        :data:`WIND_KNOT_S` apart, linear between them (the random part's band ends at 0.5 Hz:
        the interpolation error is below 1e-3 m/s of wind, 2e-4 N)."""
        sp = self._wind_knot_steps
        kw = self.k_w_n_s_m

        def ev(t: Array) -> tuple[Array]:
            return (np.ascontiguousarray(self.wind.force_ned_n(t, kw).transpose(0, 2, 1)),)  # (K, 3, B)

        kn = self._knots(self._wind_cache, sp, k0, n, ev)
        out = np.empty((n, 3, self.batch))
        for ka, kb in zip(kn[:-1], kn[1:], strict=True):
            lo, hi = max(ka, k0), min(kb, k0 + n - 1)
            if hi < lo:
                continue
            s = ((np.arange(lo, hi + 1) - ka) / sp)[:, None, None]
            fa, fb = self._wind_cache[ka][0], self._wind_cache[kb][0]
            out[lo - k0:hi - k0 + 1] = fa[None] + s * (fb - fa)[None]
        return out


def _chunks(rng: random.Random, total: int) -> list[int]:
    """Chunk lengths as the server's events make them, with knot-exact and long ones."""
    out: list[int] = []
    k = 0
    while k < total:
        r = rng.random()
        if r < 0.1:
            n = 50 - k % 50 or 50  # ends exactly on a wind knot
        elif r < 0.2:
            n = 100 - k % 100 or 100  # ends exactly on a deck knot
        elif r < 0.25:
            n = rng.randint(100, 400)
        else:
            n = rng.randint(1, 12)
        out.append(n)
        k += n
    return out


@pytest.mark.parametrize("batch", [1, 3])
def test_forcing_series_bit_equal_to_the_plain_implementation(batch):
    world = World(WorldConfig(seed=5), batch)
    f = world._forcing
    ref = ReferenceForcing(f.deck, f.wind, batch, f.dt_s, 1.0 / f.dt_s, f.k_w_n_s_m)
    new = ForcingSeries(f.deck, f.wind, batch, f.dt_s, 1.0 / f.dt_s, f.k_w_n_s_m)
    for fs in (ref, new):
        fs.deck_series(0, 0.0, 0)  # the world's start
    rng = random.Random(batch)
    k = 0
    for n in _chunks(rng, 3000):
        t0 = k * f.dt_s
        for a, b in zip(ref.deck_series(k, t0, n), new.deck_series(k, t0, n), strict=True):
            assert a.shape == b.shape == (n + 1, batch)
            assert a.tobytes() == b.tobytes(), (k, n)
        a, b = ref.wind_series(k, t0, n), new.wind_series(k, t0, n)
        assert a.shape == b.shape == (n, 3, batch)
        assert a.tobytes() == b.tobytes(), (k, n)
        k += n


def _fly(world: World, setpoints: list[InnerSetpoint], chunks: list[int], mutate: bool) -> Array:
    """Step through the chunks, changing the setpoint now and then (in place when ``mutate``)."""
    held = InnerSetpoint.make(1, thrust_n=world.hover_thrust_n)
    for i, n in enumerate(chunks):
        if i % 7 == 3:
            src = setpoints[(i // 7) % len(setpoints)]
            if mutate:
                for name in ("q_sp_ned_to_frd", "body_rate_ff_frd_rad_s", "thrust_n", "angle_boost"):
                    getattr(held, name)[:] = getattr(src, name)
            else:
                held = src
        world.step(held, n)
    return np.concatenate([world.state.ravel(), world.truth().accel_ned_m_s2.ravel()])


def _setpoints(world: World) -> list[InnerSetpoint]:
    h = world.hover_thrust_n
    return [InnerSetpoint.make(1, (0.999, 0.03, -0.02, 0.01) / np.linalg.norm((0.999, 0.03, -0.02, 0.01)),
                               (0.1, -0.05, 0.02), 1.02 * h),
            InnerSetpoint.make(1, thrust_n=0.97 * h, angle_boost=True),
            InnerSetpoint.make(1, (0.998, -0.04, 0.03, 0.0) / np.linalg.norm((0.998, -0.04, 0.03, 0.0)),
                               thrust_n=h)]


@pytest.mark.parametrize("mutate", [False, True], ids=["new-objects", "mutated-in-place"])
def test_setpoint_caches_bit_equal_to_no_caching(mutate, monkeypatch):
    chunks = _chunks(random.Random(11), 4000)
    cfg = WorldConfig(seed=3, backend="scalar")
    w = World(cfg, 1)
    cached = _fly(w, _setpoints(w), chunks, mutate)
    monkeypatch.setattr(world_kernels, "setpoint_key", lambda sp: None)  # validate and prepare every chunk
    w = World(cfg, 1)
    plain = _fly(w, _setpoints(w), chunks, mutate)
    assert cached.tobytes() == plain.tobytes()


def test_a_held_setpoint_made_invalid_in_place_is_still_rejected():
    w = World(WorldConfig(seed=1), 1)
    sp = InnerSetpoint.make(1, thrust_n=w.hover_thrust_n)
    w.step(sp, 5)
    w.step(sp, 5)
    sp.thrust_n[0] = float("nan")
    with pytest.raises(FlightControlError):
        w.step(sp, 5)
    sp.thrust_n[0] = -1.0
    with pytest.raises(FlightControlError):
        w.step(sp, 5)


def test_scalar_acceleration_is_the_array_formula_bit_for_bit():
    w = World(WorldConfig(seed=4, backend="scalar"), 1)
    sp = InnerSetpoint.make(1, thrust_n=1.05 * w.hover_thrust_n)
    for n in (1, 1, 7, 1):
        if n > 1:
            w.step(sp, n - 1)
        v0 = w.state[0, 3:6].copy()
        w.step(sp, 1)
        v1 = w.state[0, 3:6]
        expected = ((np.asarray(v1) - np.asarray(v0)) / w.dt_s)[None, :]  # the numpy reference
        got = w.truth().accel_ned_m_s2
        assert got.shape == expected.shape and got.tobytes() == expected.tobytes()
        assert np.any(got != 0.0)
