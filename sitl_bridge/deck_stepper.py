"""What both deck models share: argument checks and :class:`DeckStepper`, the one-step-at-a-time
view a simulator loop takes of a deck (served from block evaluations).

Used by :class:`sitl_bridge.deck.DeckHeave` and :class:`sitl_bridge.deck_stochastic.StochasticDeck`;
re-exported by :mod:`sitl_bridge.deck`.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from sitl_bridge.sea import SeaModelError, _finite

__all__ = ["BlockDeck", "DeckStepper"]


class BlockDeck(Protocol):
    """A deck that evaluates (heave, rate, accel) on an even time grid (both deck models)."""

    def evaluate_block(
        self, t0_s: float, dt_s: float, n_steps: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def _check_batch(batch: Any) -> int | None:
    if batch is None:
        return None
    if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or int(batch) < 1:
        raise SeaModelError(f"batch={batch!r} is out of range: expected None or an integer >= 1")
    return int(batch)


def _check_time(name: str, value: Any) -> float:
    return _finite(name, value, "s", kind="time")


def _check_dt(dt_s: Any) -> float:
    dt = _check_time("dt_s", dt_s)
    if dt <= 0.0:
        raise SeaModelError(f"dt_s={dt} s is out of range: expected a time step > 0 s")
    return dt


def _check_steps(n_steps: Any) -> int:
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or int(n_steps) < 1:
        raise SeaModelError(f"n_steps={n_steps!r} is out of range: expected an integer >= 1")
    return int(n_steps)


def _check_offset(deck_offset_m: Any) -> float:
    return _finite("deck_offset_m", deck_offset_m, "m", kind="height")


class DeckStepper:
    """Serve a deck's (heave, rate, accel) at t0 + k dt one step at a time, k = 0, 1, 2, ...

    Computes :meth:`DeckHeave.evaluate_block` (or :meth:`StochasticDeck.evaluate_block`) for
    ``block_steps`` steps at a time and hands them out; ``step()`` returns the values at the
    current time ``time_s`` and then advances it by dt. Stateful by design.
    """

    def __init__(self, deck: BlockDeck, t0_s: float, dt_s: float, block_steps: int = 1000) -> None:
        self._deck = deck
        self._t0 = _check_time("t0_s", t0_s)
        self._dt = _check_dt(dt_s)
        self._n = _check_steps(block_steps)
        self._k = 0
        self._i = self._n
        self._buf: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def time_s(self) -> float:
        """Time of the values the next :meth:`step` returns (s)."""
        return self._t0 + self._k * self._dt

    def step(self) -> tuple[Any, Any, Any]:
        """(heave_m, rate_m_s, accel_m_s2) at ``time_s`` (floats, or (B,) arrays), then advance."""
        if self._i >= self._n:
            self._buf = self._deck.evaluate_block(self.time_s, self._dt, self._n)
            self._i = 0
        h, v, a = self._buf  # type: ignore[misc]
        i = self._i
        self._i += 1
        self._k += 1
        return h[i], v[i], a[i]

