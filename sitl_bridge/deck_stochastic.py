"""The stochastic deck of Section IV.D (:class:`StochasticDeck`): heave whose acceleration is a
shaped Gaussian process that exceeds the design bound now and then.

:class:`StochasticDeck` makes the heave acceleration a shaped Gaussian process that exceeds the
design bound now and then: white noise w drives a first-order lag f (corner w_c) which forces a
damped oscillator at the sea's peak w0::

    f' = -w_c f + g w_c w(t),     d'' + 2 zeta w0 d' + w0^2 d = f,     a = d'' = f - 2 zeta w0 d' - w0^2 d

State x = (d, d', f) is sampled exactly on any time grid (x_{k+1} = Phi x_k + L xi_k, Phi = e^{A dt},
L L^T = int_0^dt e^{As} G G^T e^{A^T s} ds), starting from the stationary distribution. g is set so
that the stationary acceleration RMS is ``accel_bound_m_s2 / exceed_ratio``; with the default
ratio 2.5 the acceleration exceeds the bound 1.2 % of the time (two-sided Gaussian), in brief
bursts, and its maximum over a 130 s run is typically 1.6x the bound (the paper's Fig. 10 shows
V = 2.47 for the largest disturbance, i.e. sqrt(2.47) = 1.57x the design value). With
zeta = 0.3 and w_c = 10 w0 the ratio of acceleration to heave RMS is 2.57 w0^2 (0.80 s^-2 at the
paper's sea), close to eq. 31's sqrt(m4/m0) = 0.82 s^-2 over the default band; the heave RMS is
then (bound / exceed_ratio) / 0.80 s^-2 (1.58 m for the paper's sea and Delta_1 = 3.13 m/s^2).

Re-exported by :mod:`sitl_bridge.deck` (with the N-sinusoid deck of eq. 32).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import linalg, signal

from sitl_bridge.deck_stepper import (
    DeckStepper,
    _check_batch,
    _check_dt,
    _check_offset,
    _check_steps,
    _check_time,
)
from sitl_bridge.sea import SeaModelError, SeaState, band_moment, default_band_rad_s

__all__ = ["StochasticDeck"]


class StochasticDeck:
    """Deck heave whose acceleration is a shaped Gaussian process (Section IV.D; module doc).

    Stateful: the state (d, d', f) advances with every evaluation, so times must not decrease
    (a time equal to the current one returns the current state). Randomness comes from a child
    generator spawned from the ``rng`` passed in at construction, so the sea depends only on
    that generator's seed and on the sequence of times asked for (one block of 2n steps or two
    blocks of n give the same sea). Shapes: scalar or (B,) per time; blocks (n,) or (n, B).

    Every evaluated acceleration is folded into a report (:meth:`report`) of the max |accel|
    and the fraction of samples above the bound since the last :meth:`reset_report`.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        accel_bound_m_s2: float,
        *,
        peak_rad_s: float,
        damping: float = 0.3,
        corner_rad_s: float | None = None,
        exceed_ratio: float = 2.5,
        deck_offset_m: float = 1.0,
        batch: int | None = None,
        t0_s: float = 0.0,
    ) -> None:
        """Args:
            rng: seeded generator; a child is spawned from it (it is not otherwise consumed).
            accel_bound_m_s2: the design bound Delta_1 (m/s^2), > 0.
            peak_rad_s: oscillator frequency w0 (rad/s), > 0 (the sea's peak).
            damping: zeta in (0, 1).
            corner_rad_s: w_c of the forcing lag (rad/s), > 0; None = 10 w0.
            exceed_ratio: bound over the stationary acceleration RMS, > 0 (2.5: above it 1.2 % of the time).
            deck_offset_m: pad height above mean sea level at rest (m).
            batch: None or B >= 1 independent decks.
            t0_s: time of the initial (stationary) state.

        Raises:
            SeaModelError: any parameter out of its range.
        """
        if not isinstance(rng, np.random.Generator):
            raise SeaModelError(
                f"rng={rng!r} is not a numpy.random.Generator: pass numpy.random.default_rng(seed)"
            )
        self.accel_bound_m_s2 = _pos("accel_bound_m_s2", accel_bound_m_s2, "m/s^2")
        w0 = _pos("peak_rad_s", peak_rad_s, "rad/s")
        zeta = _pos("damping", damping, "")
        if zeta >= 1.0:
            raise SeaModelError(f"damping={zeta} is out of range: expected 0 < damping < 1")
        wc = 10.0 * w0 if corner_rad_s is None else _pos("corner_rad_s", corner_rad_s, "rad/s")
        self.exceed_ratio = _pos("exceed_ratio", exceed_ratio, "")
        self.deck_offset_m = _check_offset(deck_offset_m)
        self._batch = _check_batch(batch)
        self.peak_rad_s, self.damping, self.corner_rad_s = w0, zeta, wc
        a_mat = np.array([[0.0, 1.0, 0.0], [-w0 * w0, -2.0 * zeta * w0, 1.0], [0.0, 0.0, -wc]])
        g_unit = np.array([0.0, 0.0, wc])
        c_acc = np.array([-w0 * w0, -2.0 * zeta * w0, 1.0])
        p_unit = linalg.solve_continuous_lyapunov(a_mat, -np.outer(g_unit, g_unit))
        target_rms = self.accel_bound_m_s2 / self.exceed_ratio
        gain = target_rms / math.sqrt(c_acc @ p_unit @ c_acc)
        self._a_mat, self._g = a_mat, gain * g_unit
        self._c_out = np.vstack([np.eye(3)[:2], c_acc])  # rows: heave, rate, accel
        self.stationary_cov = gain * gain * p_unit
        mu, vec = np.linalg.eig(a_mat)
        self._mu, self._v, self._vinv = mu, vec, np.linalg.inv(vec)
        self._disc: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._rng = rng.spawn(1)[0]
        b1 = self._batch or 1
        l0 = _psd_sqrt(self.stationary_cov)
        self._x = self._rng.standard_normal((b1, 3)) @ l0.T  # (B1, 3)
        self._t = _check_time("t0_s", t0_s)
        self.reset_report()

    @classmethod
    def from_sea(
        cls,
        sea: SeaState,
        rng: np.random.Generator,
        accel_bound_m_s2: float | None = None,
        k_sigma: float = 3.0,
        band_rad_s: tuple[float, float] | None = None,
        **kwargs: Any,
    ) -> StochasticDeck:
        """A stochastic deck at the sea's peak frequency; bound default k_sigma sqrt(m4) of the band.

        Raises:
            SeaModelError: bad sea, k_sigma <= 0 or band.
        """
        if not isinstance(sea, SeaState):
            raise SeaModelError(f"sea={sea!r} is not a SeaState: expected sitl_bridge.sea.SeaState")
        if accel_bound_m_s2 is None:
            k = _pos("k_sigma", k_sigma, "")
            band = default_band_rad_s(sea) if band_rad_s is None else band_rad_s
            accel_bound_m_s2 = k * math.sqrt(band_moment(4, sea.hs_m, sea.t1_s, band))
        return cls(rng, accel_bound_m_s2, peak_rad_s=sea.peak_rad_s, **kwargs)

    # ------------------------------------------------------------------ properties
    @property
    def batch(self) -> int | None:
        """Batch size B, or None."""
        return self._batch

    @property
    def time_s(self) -> float:
        """Time of the current state (s)."""
        return self._t

    @property
    def accel_rms_m_s2(self) -> float:
        """Stationary acceleration RMS = accel_bound / exceed_ratio (m/s^2)."""
        c = self._c_out[2]
        return float(math.sqrt(c @ self.stationary_cov @ c))

    @property
    def heave_rms_m(self) -> float:
        """Stationary heave RMS (m)."""
        return float(math.sqrt(self.stationary_cov[0, 0]))

    @property
    def rate_rms_m_s(self) -> float:
        """Stationary heave-rate RMS (m/s)."""
        return float(math.sqrt(self.stationary_cov[1, 1]))

    # ------------------------------------------------------------------ discretisation
    def _discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Phi = e^{A dt} and a square root L of Q_d (Van Loan), cached for a few dt."""
        got = self._disc.get(dt)
        if got is None:
            gg = np.outer(self._g, self._g)
            m = np.zeros((6, 6))
            m[:3, :3], m[:3, 3:], m[3:, 3:] = -self._a_mat, gg, self._a_mat.T
            e = linalg.expm(m * dt)
            phi = e[3:, 3:].T
            q = phi @ e[:3, 3:]
            got = (phi, _psd_sqrt(0.5 * (q + q.T)))
            if len(self._disc) >= 4:
                self._disc.pop(next(iter(self._disc)))
            self._disc[dt] = got
        return got

    def _advance_to(self, t: float) -> None:
        dt = t - self._t
        if dt < 0.0:
            if dt > -1e-9 * max(1.0, abs(self._t)):
                return
            raise SeaModelError(
                f"t_s={t} s is before the deck's current time {self._t} s: expected non-decreasing times"
            )
        if dt == 0.0:
            return
        phi, lq = self._discrete(dt)
        xi = self._rng.standard_normal((1, self._batch or 1, 3))[0]
        self._x = self._x @ phi.T + xi @ lq.T
        self._t = t

    def _outputs(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # xs (..., B1, 3) -> three arrays (..., B1) or (...)
        y = xs @ self._c_out.T
        self._fold_report(y[..., 2])
        res = tuple(y[..., q] for q in range(3))
        if self._batch is None:
            res = tuple(r[..., 0] for r in res)
        return res  # type: ignore[return-value]

    def evaluate(self, t_s: Any) -> tuple[Any, Any, Any]:
        """(heave_m, rate_m_s, accel_m_s2) at a scalar time or a 1-D non-decreasing array of times.

        The first time must be >= :attr:`time_s`. An evenly spaced array uses the block path;
        an uneven one steps through the times one at a time (slower). Shapes: () or (B,) for a
        scalar time, (n,) or (n, B) for an array.

        Raises:
            SeaModelError: non-finite, decreasing or past times, or more than one dimension.
        """
        t = np.asarray(t_s, dtype=float)
        if not np.all(np.isfinite(t)):
            raise SeaModelError("t_s has non-finite values: expected finite times in s")
        if t.ndim == 0:
            self._advance_to(float(t))
            h, v, a = self._outputs(self._x[None])
            return h[0], v[0], a[0]
        if t.ndim != 1:
            raise SeaModelError(
                f"t_s has shape {t.shape}: expected a scalar or a 1-D array of times"
            )
        if t.size == 0:
            empty = np.empty((0,) if self._batch is None else (0, self._batch))
            return empty, empty.copy(), empty.copy()
        d = np.diff(t)
        if np.any(d < 0.0):
            raise SeaModelError("t_s is decreasing somewhere: expected non-decreasing times")
        if t.size > 2 and d[0] > 0.0 and np.allclose(d, d[0], rtol=1e-9, atol=0.0):
            return self.evaluate_block(float(t[0]), float(d[0]), int(t.size))
        xs = np.empty((t.size, self._batch or 1, 3))
        for i, ti in enumerate(t):
            self._advance_to(float(ti))
            xs[i] = self._x
        return self._outputs(xs)

    def evaluate_block(
        self, t0_s: float, dt_s: float, n_steps: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Values at t0 + k dt, k = 0..n-1 (t0 >= :attr:`time_s`), shapes (n,) or (n, B).

        The deck first moves to t0 in one exact transition, then takes n - 1 steps of dt,
        vectorised: in modal coordinates z = V^-1 x each mode is the first-order recursion
        z_{k+1} = e^{mu dt} z_k + (V^-1 L xi_k), run by :func:`scipy.signal.lfilter`.

        Raises:
            SeaModelError: t0 in the past, dt <= 0, n_steps < 1.
        """
        t0 = _check_time("t0_s", t0_s)
        dt = _check_dt(dt_s)
        n = _check_steps(n_steps)
        self._advance_to(t0)
        b1 = self._batch or 1
        xs = np.empty((n, b1, 3))
        xs[0] = self._x
        if n > 1:
            _, lq = self._discrete(dt)
            xi = self._rng.standard_normal((n - 1, b1, 3))
            u = (xi @ lq.T) @ self._vinv.T  # (n-1, B1, 3) complex modal inputs
            z0 = self._x @ self._vinv.T  # (B1, 3)
            z = np.empty((n - 1, b1, 3), dtype=complex)
            for i in range(3):
                lam = np.exp(self._mu[i] * dt)
                z[:, :, i], _ = signal.lfilter(
                    [1.0], [1.0, -lam], u[:, :, i], axis=0, zi=(lam * z0[:, i])[None, :]
                )
            xs[1:] = (z @ self._v.T).real
            self._x = xs[-1].copy()
            self._t = t0 + (n - 1) * dt
        return self._outputs(xs)

    def pad_height_m(self, t_s: Any) -> Any:
        """deck_offset_m + heave at ``t_s`` (advances the state like :meth:`evaluate`)."""
        return self.deck_offset_m + self.evaluate(t_s)[0]

    def stepper(self, t0_s: float, dt_s: float, block_steps: int = 1000) -> DeckStepper:
        """One-step-at-a-time view (:class:`DeckStepper`); do not mix with direct evaluation."""
        return DeckStepper(self, t0_s, dt_s, block_steps)

    # ------------------------------------------------------------------ report
    def reset_report(self) -> None:
        """Start a new report window at the current time."""
        b1 = self._batch or 1
        self._rep_max = np.zeros(b1)
        self._rep_over = np.zeros(b1, dtype=np.int64)
        self._rep_n = 0
        self._rep_t0 = self._t

    def _fold_report(self, acc: np.ndarray) -> None:
        a = np.abs(acc).reshape(-1, self._batch or 1)
        if a.size:
            self._rep_max = np.maximum(self._rep_max, a.max(axis=0))
            self._rep_over += (a > self.accel_bound_m_s2).sum(axis=0)
            self._rep_n += a.shape[0]

    def report(self) -> dict[str, Any]:
        """Max |accel| (m/s^2) and fraction of samples above the bound since :meth:`reset_report`.

        Keys: ``max_abs_accel_m_s2`` and ``exceed_fraction`` (floats or (B,)), ``accel_bound_m_s2``,
        ``max_over_bound`` (max |accel| / bound), ``window_start_s``, ``window_end_s``, ``n_samples``.
        """
        frac_arr = self._rep_over / max(self._rep_n, 1)
        mx: Any = self._rep_max
        frac: Any = frac_arr
        if self._batch is None:
            mx, frac = float(self._rep_max[0]), float(frac_arr[0])
        return {
            "max_abs_accel_m_s2": mx,
            "exceed_fraction": frac,
            "accel_bound_m_s2": self.accel_bound_m_s2,
            "max_over_bound": mx / self.accel_bound_m_s2,
            "window_start_s": self._rep_t0,
            "window_end_s": self._t,
            "n_samples": self._rep_n,
        }


def _pos(name: str, value: Any, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SeaModelError(
            f"{name}={value!r} is not a number: expected a finite value > 0 {unit}".rstrip()
        ) from None
    if not math.isfinite(v) or v <= 0.0:
        raise SeaModelError(
            f"{name}={v} is out of range: expected a finite value > 0 {unit}".rstrip()
        )
    return v


def _psd_sqrt(q: np.ndarray) -> np.ndarray:
    """A real L with L L^T = q for a symmetric positive semi-definite q (eigen-decomposition)."""
    s, u = np.linalg.eigh(q)
    return u * np.sqrt(np.clip(s, 0.0, None))
