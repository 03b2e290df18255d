"""Ship-deck heave: the N-sinusoid realisation of eq. 32 and the stochastic deck of Section IV.D.

Deck heave realisation (eq. 32)
-------------------------------
The paper's deck follows the wave elevation (unit response amplitude operator, RAO)::

    d(t) = sum_j a_j sin(w_j t + eps_j),   a_j = sqrt(2 S(w_j) dw_j)                    (32)

with S the modified Pierson-Moskowitz spectrum of eq. 31 (:mod:`sitl_bridge.sea`), N = 500 waves
and random phases eps_j ~ U[0, 2 pi). Discretisation used here (:meth:`DeckHeave.from_sea`):

* band [w_lo, w_hi] (default [0.5 w_p, 5 w_p], :func:`sitl_bridge.sea.default_band_rad_s`) cut
  into N equal bins of width dw = (w_hi - w_lo)/N;
* **one frequency drawn uniformly inside each bin**, w_j = w_lo + (j + u_j) dw, u_j ~ U[0, 1).
  On an equal grid the sum is periodic with period 2 pi/dw (21 min for the paper's sea); with
  the randomised frequencies the w_j are incommensurate, the sum never repeats exactly, and its
  autocorrelation R(tau) = sum a_j^2/2 cos(w_j tau) stays far below R(0) at every lag from a few
  wave periods up to (at least) an hour -- tested in ``tests/sitl_bridge/test_deck.py``;
* S(w_j) dw_j of eq. 32 is taken as the bin's exact energy int_bin S dw (closed form,
  :func:`sitl_bridge.sea.pm_cumulative_m2`), equal to it to first order, so that the
  realisation's variance sum a_j^2/2 equals the band's m0 exactly;
* an optional RAO H(w) (callable, complex) multiplies a_j by |H(w_j)| and adds arg H(w_j) to
  eps_j. Unit by default, as the paper assumes.

Heave is UP positive: d is the deck's elevation above its mean position; the landing pad is at
``deck_offset_m + d`` above mean sea level (paper: 1 m, :meth:`DeckHeave.pad_height_m`). In NED
the pad's down coordinate is ``-pad_height_m``. Rate and acceleration are the exact analytic
derivatives sum a_j w_j cos(.) and -sum a_j w_j^2 sin(.).

Batch: ``batch=B`` builds B independent seas for the Monte Carlo campaign. They share one
jittered frequency grid (drawn once) and have independent phases (B, N) (amplitudes are stored
(B, N)); in the random-phase model the members are independent realisations of the same sea, and
sharing the grid makes a block evaluation one matrix product for the whole batch.

Evaluation cost: ``sin(w_j (T + k dt) + eps_j)`` is split by the angle-addition formula into a
(K x 2N) table of cos/sin(w_j k dt), cached per (dt, K), times per-block coefficients, so
:meth:`DeckHeave.evaluate_block` is one BLAS matrix product -- exact (no recurrence drift).

Stochastic deck (Section IV.D)
------------------------------
:class:`StochasticDeck` (:mod:`sitl_bridge.deck_stochastic`) makes the heave acceleration a
shaped Gaussian process that exceeds the design bound now and then. Both decks serve a simulator
loop through :class:`DeckStepper` (:mod:`sitl_bridge.deck_stepper`); all three are importable
from here.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from sitl_bridge.deck_stepper import (
    DeckStepper,
    _check_batch,
    _check_dt,
    _check_offset,
    _check_steps,
    _check_time,
)
from sitl_bridge.deck_stochastic import StochasticDeck
from sitl_bridge.sea import (
    SeaModelError,
    SeaState,
    default_band_rad_s,
    pm_cumulative_m2,
    validate_band,
)

__all__ = ["DeckHeave", "DeckStepper", "StochasticDeck"]

_log = logging.getLogger(__name__)

_BLOCK_STEPS = 1024
"""Time steps per block in :meth:`DeckHeave.evaluate_block` (rows of the cached cos/sin table)."""
_MAX_RHS_ELEMS = 4_000_000
"""Largest right-hand side (2N x columns) built at once in a block evaluation."""
_EVAL_CHUNK = 4096
"""Times per chunk in :meth:`DeckHeave.evaluate` (memory bound)."""


class DeckHeave:
    """A deck heave realisation of eq. 32: d(t) = sum_j a_j sin(w_j t + eps_j) (heave up, m).

    Build it with :meth:`from_sea`. Shapes: ``omega_rad_s`` (N,); ``amplitude_m`` and
    ``phase_rad`` (N,) for a scalar sea or (B, N) for a batch of B seas. Output shapes of
    :meth:`evaluate` for a time array of shape S: S for a scalar sea, S + (B,) for a batch; a
    Python/NumPy scalar time gives 0-d values (scalar sea) or (B,) (batch). The object is
    immutable apart from a private cache of cos/sin tables for :meth:`evaluate_block`.
    """

    def __init__(
        self,
        omega_rad_s: Any,
        amplitude_m: Any,
        phase_rad: Any,
        *,
        deck_offset_m: float = 1.0,
        band_rad_s: tuple[float, float] | None = None,
        sea: SeaState | None = None,
    ) -> None:
        """Wrap given frequencies (rad/s), amplitudes (m) and phases (rad); see :meth:`from_sea`.

        Raises:
            SeaModelError: empty or mismatched arrays, non-finite values, negative amplitudes.
        """
        w = np.asarray(omega_rad_s, dtype=float)
        a = np.asarray(amplitude_m, dtype=float)
        e = np.asarray(phase_rad, dtype=float)
        if w.ndim != 1 or w.size < 1:
            raise SeaModelError(f"omega_rad_s has shape {w.shape}: expected (N,) with N >= 1 waves")
        n = w.size
        if a.shape[-1:] != (n,) or e.shape[-1:] != (n,) or a.ndim > 2 or e.ndim > 2:
            raise SeaModelError(
                f"amplitude_m {a.shape} / phase_rad {e.shape}: expected (N,) or (B, N) with N = {n}"
            )
        for name, arr in (("omega_rad_s", w), ("amplitude_m", a), ("phase_rad", e)):
            if not np.all(np.isfinite(arr)):
                raise SeaModelError(f"{name} has non-finite values: expected finite numbers")
        if np.any(a < 0.0):
            raise SeaModelError("amplitude_m has negative values: expected amplitudes >= 0 m")
        self._batch: int | None = None
        if a.ndim == 2 or e.ndim == 2:
            b = a.shape[0] if a.ndim == 2 else e.shape[0]
            if (a.ndim == 2 and a.shape[0] != b) or (e.ndim == 2 and e.shape[0] != b):
                raise SeaModelError(
                    f"amplitude_m {a.shape} and phase_rad {e.shape} disagree on the batch size"
                )
            self._batch = int(b)
        self._w = w.copy()
        self._a2 = np.broadcast_to(a, (self._batch or 1, n)).astype(float)  # (B|1, N)
        self._e2 = np.broadcast_to(e, (self._batch or 1, n)).astype(float)
        self.deck_offset_m = _check_offset(deck_offset_m)
        self.band_rad_s = band_rad_s
        self.sea = sea
        for arr in (self._w, self._a2, self._e2):
            arr.setflags(write=False)
        # Right-hand side of the angle-addition product (2N, 3 * B1): rows multiply sin(w t), cos(w t).
        ac, as_ = self._a2 * np.cos(self._e2), self._a2 * np.sin(self._e2)  # (B1, N)
        w1, w2 = self._w, self._w**2
        top = np.stack([ac, -as_ * w1, -ac * w2], axis=0)  # (3, B1, N) coefficients of sin(w t)
        bot = np.stack([as_, ac * w1, -as_ * w2], axis=0)  # coefficients of cos(w t)
        self._r_top = np.ascontiguousarray(top.reshape(-1, n).T)  # (N, 3*B1), column = q*B1 + b
        self._r_bot = np.ascontiguousarray(bot.reshape(-1, n).T)
        self._rhs = np.vstack([self._r_top, self._r_bot])
        self._tables: dict[tuple[float, int], np.ndarray] = {}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_sea(
        cls,
        sea: SeaState,
        rng: np.random.Generator,
        n_waves: int = 500,
        band_rad_s: tuple[float, float] | None = None,
        batch: int | None = None,
        rao: Callable[[np.ndarray], Any] | None = None,
        deck_offset_m: float = 1.0,
    ) -> DeckHeave:
        """Discretise eq. 31 into eq. 32 (module docstring): jittered bins, exact bin energies.

        Draw order from ``rng`` (what makes a seed reproduce a sea): N uniforms for the in-bin
        frequency offsets, then N (or B x N) uniform phases in [0, 2 pi).

        Args:
            sea: the sea state (eq. 31's H_1/3 and T1).
            rng: the random generator (seeded by the caller).
            n_waves: N >= 1 (paper: 500).
            band_rad_s: (lo, hi) rad/s with 0 <= lo < hi < inf; None = default band [0.5, 5] w_p.
            batch: None for one sea, B >= 1 for B independent seas (shared grid, own phases).
            rao: optional response amplitude operator H(w) -> complex (N,); None = unit.
            deck_offset_m: pad height above the mean sea level at rest (m, paper: 1 m).

        Raises:
            SeaModelError: bad N, band (empty, infinite), batch, RAO output or offset.
        """
        if not isinstance(sea, SeaState):
            raise SeaModelError(f"sea={sea!r} is not a SeaState: expected sitl_bridge.sea.SeaState")
        if not isinstance(rng, np.random.Generator):
            raise SeaModelError(
                f"rng={rng!r} is not a numpy.random.Generator: pass numpy.random.default_rng(seed)"
            )
        if (
            isinstance(n_waves, bool)
            or not isinstance(n_waves, (int, np.integer))
            or int(n_waves) < 1
        ):
            raise SeaModelError(f"n_waves={n_waves!r} is out of range: expected an integer N >= 1")
        n = int(n_waves)
        b = _check_batch(batch)
        lo, hi = validate_band(default_band_rad_s(sea) if band_rad_s is None else band_rad_s)
        if not math.isfinite(hi):
            raise SeaModelError(
                f"band_rad_s=({lo}, {hi}) rad/s is out of range: expected a finite upper edge"
            )
        dw = (hi - lo) / n
        edges = lo + dw * np.arange(n + 1)
        edges[-1] = hi
        omega = edges[:-1] + dw * rng.uniform(0.0, 1.0, n)
        energy = np.diff(pm_cumulative_m2(edges, sea.hs_m, sea.t1_s))
        amp = np.sqrt(2.0 * np.clip(energy, 0.0, None))
        phase = rng.uniform(0.0, 2.0 * math.pi, n if b is None else (b, n))
        if rao is not None:
            h = np.asarray(rao(omega), dtype=complex)
            if h.shape != (n,) or not np.all(np.isfinite(h)):
                raise SeaModelError(
                    f"rao(omega) returned shape {h.shape} or non-finite values: expected finite complex ({n},)"
                )
            amp = amp * np.abs(h)
            phase = phase + np.angle(h)
        if b is not None:
            amp = np.broadcast_to(amp, (b, n))
        _log.debug(
            "deck heave: N=%d band=(%.4f, %.4f) rad/s batch=%s m0=%.4f m^2",
            n,
            lo,
            hi,
            b,
            float(np.sum(amp**2) / 2 / (b or 1)),
        )
        return cls(omega, amp, phase, deck_offset_m=deck_offset_m, band_rad_s=(lo, hi), sea=sea)

    # ------------------------------------------------------------------ properties
    @property
    def n_waves(self) -> int:
        """Number of sinusoids N."""
        return int(self._w.size)

    @property
    def batch(self) -> int | None:
        """Batch size B, or None for a scalar sea."""
        return self._batch

    @property
    def omega_rad_s(self) -> np.ndarray:
        """Frequencies w_j (N,), rad/s (shared by the batch)."""
        return self._w

    @property
    def amplitude_m(self) -> np.ndarray:
        """Amplitudes a_j, (N,) or (B, N), m."""
        return self._a2 if self._batch is not None else self._a2[0]

    @property
    def phase_rad(self) -> np.ndarray:
        """Phases eps_j, (N,) or (B, N), rad."""
        return self._e2 if self._batch is not None else self._e2[0]

    def realised_moments(self) -> dict[str, np.ndarray | float]:
        """Moments of the discrete spectrum: m_n = sum_j a_j^2 w_j^n / 2 (float or (B,))."""
        a2 = self._a2**2 / 2.0
        out = {f"m{k}": a2 @ self._w**k for k in (0, 1, 2, 4)}
        return {k: (v if self._batch is not None else float(v[0])) for k, v in out.items()}

    def hard_accel_bound_m_s2(self) -> np.ndarray | float:
        """sum_j a_j w_j^2: a strict bound on |d''| (far too loose to design with; science.md)."""
        v = self._a2 @ self._w**2
        return v if self._batch is not None else float(v[0])

    # ------------------------------------------------------------------ evaluation
    def _shape_out(self, flat: np.ndarray, tshape: tuple[int, ...]) -> tuple[np.ndarray, ...]:
        # flat: (T, 3, B1)
        b1 = self._batch or 1
        res = []
        for q in range(3):
            v = flat[:, q, :]
            v = v.reshape(tshape + (b1,))
            if self._batch is None:
                v = v[..., 0][()]  # 0-d -> NumPy scalar for a scalar time
            res.append(v)
        return tuple(res)

    def evaluate(self, t_s: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Heave d (m, up), rate d' (m/s) and acceleration d'' (m/s^2) at times ``t_s`` (s).

        Exact: d = sum a sin(w t + eps), d' = sum a w cos(.), d'' = -sum a w^2 sin(.), computed as
        [sin(w t), cos(w t)] @ coefficients (one matrix product per chunk of times); an evenly
        spaced 1-D array of >= 256 times takes the faster :meth:`evaluate_block` path.

        Args:
            t_s: a scalar or an array of times, shape S (any order).

        Returns:
            (heave_m, rate_m_s, accel_m_s2), each shape S (scalar sea) or S + (B,) (batch).
        """
        t = np.asarray(t_s, dtype=float)
        if not np.all(np.isfinite(t)):
            raise SeaModelError("t_s has non-finite values: expected finite times in s")
        if t.ndim == 0:  # fast path for one time
            ph = self._w * float(t)
            o = (np.sin(ph) @ self._r_top + np.cos(ph) @ self._r_bot).reshape(3, -1)
            if self._batch is None:
                return o[0, 0], o[1, 0], o[2, 0]
            return o[0], o[1], o[2]
        tshape = t.shape
        tf = t.reshape(-1)
        if t.ndim == 1 and tf.size >= 256:
            step = (tf[-1] - tf[0]) / (tf.size - 1)
            if step > 0.0 and np.allclose(
                np.diff(tf), step, rtol=0.0, atol=1e-12 * max(1.0, abs(tf[-1]))
            ):
                return self.evaluate_block(float(tf[0]), float(step), int(tf.size))  # evenly spaced
        b1 = self._batch or 1
        out = np.empty((tf.size, 3 * b1))
        for i in range(0, tf.size, _EVAL_CHUNK):
            ph = np.multiply.outer(tf[i : i + _EVAL_CHUNK], self._w)
            out[i : i + _EVAL_CHUNK] = np.sin(ph) @ self._r_top + np.cos(ph) @ self._r_bot
        return self._shape_out(out.reshape(tf.size, 3, b1), tshape)  # type: ignore[return-value]

    def pad_height_m(self, t_s: Any) -> np.ndarray:
        """Landing-pad height above mean sea level: deck_offset_m + d(t) (m), shapes as evaluate."""
        return self.deck_offset_m + self.evaluate(t_s)[0]

    def _table(self, dt: float, k: int) -> np.ndarray:
        key = (dt, k)
        tab = self._tables.get(key)
        if tab is None:
            ph = np.multiply.outer(dt * np.arange(k), self._w)
            tab = np.hstack([np.cos(ph), np.sin(ph)])  # (K, 2N)
            if len(self._tables) >= 4:
                self._tables.pop(next(iter(self._tables)))
            self._tables[key] = tab
        return tab

    def evaluate_block(
        self, t0_s: float, dt_s: float, n_steps: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Heave, rate, acceleration at t_k = t0 + k dt, k = 0..n-1, shapes (n,) or (n, B).

        With T_b = t0 + b K dt the start of block b and k < K, sin(w(T_b + k dt)) =
        sin(w T_b) cos(w k dt) + cos(w T_b) sin(w k dt): one product of the cached (K, 2N) table
        [cos(w k dt), sin(w k dt)] with per-block coefficients (2N, 3 B) for all blocks at once.
        Exact to rounding; equal to :meth:`evaluate` on the same times (to ~1e-12).

        Raises:
            SeaModelError: non-finite t0, dt <= 0, n_steps < 1.
        """
        t0 = _check_time("t0_s", t0_s)
        dt = _check_dt(dt_s)
        n = _check_steps(n_steps)
        k = min(n, _BLOCK_STEPS)
        nb = -(-n // k)
        tab = self._table(dt, k)  # (K, 2N)
        nw = self.n_waves
        b1 = self._batch or 1
        cols = 3 * b1
        per_group = max(1, _MAX_RHS_ELEMS // (2 * nw * cols))
        out = np.empty((nb * k, cols))
        for g0 in range(0, nb, per_group):
            g1 = min(nb, g0 + per_group)
            tb = t0 + dt * k * np.arange(g0, g1)  # (G,)
            ph = np.multiply.outer(tb, self._w)  # (G, N)
            st, ct = np.sin(ph)[:, :, None], np.cos(ph)[:, :, None]
            u = st * self._r_top + ct * self._r_bot  # (G, N, cols): multiplies cos(w k dt)
            v = ct * self._r_top - st * self._r_bot  # multiplies sin(w k dt)
            rhs = np.concatenate([u, v], axis=1)  # (G, 2N, cols)
            rhs = rhs.transpose(1, 0, 2).reshape(2 * nw, (g1 - g0) * cols)
            res = tab @ rhs  # (K, G*cols)
            res = res.reshape(k, g1 - g0, cols).transpose(1, 0, 2).reshape((g1 - g0) * k, cols)
            out[g0 * k : g1 * k] = res
        return self._shape_out(out[:n].reshape(n, 3, b1), (n,))  # type: ignore[return-value]

    def stepper(self, t0_s: float, dt_s: float, block_steps: int = 1000) -> DeckStepper:
        """A one-step-at-a-time view for a simulator loop, served from blocks (:class:`DeckStepper`)."""
        return DeckStepper(self, t0_s, dt_s, block_steps)
