"""Short-horizon prediction of the deck's heave: an autoregressive model of its dominant modes.

The ship's heave is a narrow-band process (the sea's spectrum through the ship's response,
``docs/world.md``): over a few seconds it is well described by a few damped sinusoids, which is
what a linear autoregression of order ``p`` on evenly spaced samples represents (its
characteristic roots are the modes). A pure sine ``d_k = A sin(w k D + phi)`` obeys
``d_(k+1) = 2 cos(w D) d_k - d_(k-1)`` exactly, so a least-squares fit on a noise-free sine
predicts it exactly at any horizon (``tests/companion/test_predictor.py``); on a seeded sea the
error grows with the horizon (its bound stated in ``docs/control.md``, "The touchdown moment").

Samples: the received pad height, averaged over bins of ``sample_s`` of telemetry time (the
deck's white noise shrinks by the square root of the samples in a bin; the bin means of a sine
are a sine of the same frequency, so the pure-sine property holds), one sample per closed bin,
at most ``window_s`` of them kept. A bin without data, or a gap, restarts the buffer (the
regression needs evenly spaced samples). Fit of ``y_k = sum_i a_i y_(k-i) + c`` (the mean ``c``
removed first): the minimum-norm least-squares solution (:func:`numpy.linalg.lstsq`, singular
values below ``rcond`` of the largest dropped: a sine's regression has rank 2), refitted every
``refit_s``. Prediction: the recursion run forward from the last ``p`` samples.

Cost: :meth:`DeckPredictor.add` once a tick (a comparison and a sum; the bin's close every
``sample_s``); the fit and the forecast only when asked (the touchdown rule asks while it waits).
Batch: (B,) members; numpy only.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class DeckPredictor:
    """AR(``order``) forecasts of the pad height of B members (module notes); no I/O."""

    def __init__(self, batch: int = 1, sample_s: float = 0.2, window_s: float = 40.0, order: int = 8,
                 refit_s: float = 2.0, rcond: float = 1e-9) -> None:
        if not (sample_s > 0.0 and window_s > 0.0 and order >= 2 and refit_s >= 0.0 and rcond >= 0.0):
            raise ValueError(f"predictor: expected sample_s > 0, window_s > 0, order >= 2, refit_s >= 0, rcond >= 0, "
                             f"got {sample_s}, {window_s}, {order}, {refit_s}, {rcond}")
        self.b = int(batch)
        self.sample_s = float(sample_s)
        self.order = int(order)
        self.size = max(int(round(window_s / sample_s)), 3 * self.order + 2)
        self.refit_s = float(refit_s)
        self.rcond = float(rcond)
        self.buf = np.zeros((self.b, self.size))
        """Ring of bin means, the newest at ``head - 1``."""
        self.count = np.zeros(self.b, dtype=np.int64)
        self.bin = np.full(self.b, -1, dtype=np.int64)
        self.bin_sum = np.zeros(self.b)
        self.bin_n = np.zeros(self.b, dtype=np.int64)
        self._heads = np.zeros(self.b, dtype=np.int64)
        self.coef = np.full((self.b, self.order), np.nan)
        self.mean = np.zeros(self.b)
        self.fit_t = np.full(self.b, -math.inf)
        self.resid_var = np.full(self.b, np.nan)
        """The fit's one-step residual variance (m^2), from which :meth:`forecast_sigma` states the error."""
        self._bin_one = -1  # the B = 1 fast path's current bin

    # -- samples --------------------------------------------------------------------------------
    def add(self, t_s: float, height_m: Array, ok: Array) -> None:
        """One tick's pad heights (B,) where ``ok`` (fresh, finite)."""
        h = np.asarray(height_m, dtype=float).reshape(self.b)
        ok = np.asarray(ok, dtype=bool).reshape(self.b) & np.isfinite(h)
        k = int(math.floor(t_s / self.sample_s + 1e-6))  # telemetry times on a grid: no float edge
        if self.b == 1:
            if not ok[0]:
                return
            if k == self._bin_one:
                self.bin_sum[0] += float(h[0])
                self.bin_n[0] += 1
                return
            self._close(np.array([True]), np.array([k]))
            self._bin_one = k
            self.bin_sum[0] = float(h[0])
            self.bin_n[0] = 1
            return
        same = ok & (self.bin == k)
        self.bin_sum = np.where(same, self.bin_sum + h, self.bin_sum)
        self.bin_n = np.where(same, self.bin_n + 1, self.bin_n)
        moved = ok & (self.bin != k)
        if moved.any():
            self._close(moved, np.full(self.b, k))
            self.bin_sum = np.where(moved, h, self.bin_sum)
            self.bin_n = np.where(moved, 1, self.bin_n)

    def _close(self, moved: np.ndarray, k: np.ndarray) -> None:
        """Members ``moved`` enter bin ``k``: their open bin becomes a sample (or, after a gap, the
        buffer restarts)."""
        had = moved & (self.bin_n > 0) & (self.bin >= 0)
        contiguous = had & (k == self.bin + 1)
        mean = np.where(had, self.bin_sum / np.maximum(self.bin_n, 1), 0.0)
        pos = self._heads % self.size
        rows = np.nonzero(contiguous)[0]
        self.buf[rows, pos[rows]] = mean[rows]
        self._heads = np.where(contiguous, self._heads + 1, self._heads)
        self.count = np.where(contiguous, np.minimum(self.count + 1, self.size), self.count)
        # a gap (or the first bin): the buffer restarts with this bin's mean as its first sample
        gap = had & ~contiguous
        rows = np.nonzero(gap)[0]
        self.buf[rows, 0] = mean[rows]
        self._heads = np.where(gap, 1, self._heads)
        self.count = np.where(gap, 1, self.count)
        self.coef[gap] = np.nan
        self.bin = np.where(moved, k, self.bin)

    def samples(self, i: int) -> Array:
        """Member ``i``'s samples, oldest first."""
        n = int(self.count[i])
        h = int(self._heads[i])
        idx = (np.arange(h - n, h)) % self.size
        out: Array = self.buf[i, idx].copy()
        return out

    def last_sample_time_s(self) -> Array:
        """(B,) centre time of the newest sample (the bin before the open one)."""
        out: Array = (self.bin.astype(float) - 0.5) * self.sample_s
        return out

    # -- the model ------------------------------------------------------------------------------
    def ready(self) -> NDArray[np.bool_]:
        """(B,) enough samples for a fit (three times the order, plus two)."""
        ready: NDArray[np.bool_] = self.count >= 3 * self.order + 2
        return ready

    def fit(self, t_s: float, members: NDArray[np.bool_] | None = None) -> None:
        """Refit the members asked for (default all) that are ready and whose fit is older than
        ``refit_s``."""
        want = self.ready() & (t_s - self.fit_t >= self.refit_s)
        if members is not None:
            want &= np.asarray(members, dtype=bool).reshape(self.b)
        rows = np.nonzero(want)[0]
        if rows.size == 0:
            return
        p = self.order
        n = int(self.count[rows].min())
        series = np.stack([self.samples(int(i))[-n:] for i in rows])  # (R, n)
        mean = series.mean(axis=1, keepdims=True)
        y = series - mean
        # regression rows: y_k on (y_(k-1), ..., y_(k-p)), k = p .. n-1
        lags = np.stack([y[:, p - 1 - j:n - 1 - j] for j in range(p)], axis=2)  # (R, n - p, p)
        target = y[:, p:]
        coef = np.full((rows.size, p), np.nan)
        var = np.full(rows.size, np.nan)
        for r in range(rows.size):  # the minimum-norm least-squares solution (SVD): exact on sines
            try:
                coef[r] = np.linalg.lstsq(lags[r], target[r], rcond=self.rcond)[0]
            except np.linalg.LinAlgError:
                continue
            var[r] = float(np.mean(np.square(target[r] - lags[r] @ coef[r])))
        self.coef[rows] = coef
        self.resid_var[rows] = var
        self.mean[rows] = mean[:, 0]
        self.fit_t[rows] = t_s

    def forecast(self, steps: int) -> Array:
        """(B, 2 + steps): the two newest samples, then the predicted bin means of the next
        ``steps`` bins (NaN where no fit); bin ``j`` of the forecast is centred at
        :meth:`last_sample_time_s` ``+ (j - 1) sample_s``."""
        p = self.order
        out = np.full((self.b, 2 + steps), np.nan)
        okm = np.isfinite(self.coef).all(axis=1) & (self.count >= p)
        rows = np.nonzero(okm)[0]
        if rows.size == 0:
            return out
        hist = np.stack([self.samples(int(i))[-p:] for i in rows]) - self.mean[rows, None]  # oldest first
        a = self.coef[rows]
        y = list(hist.T)  # p arrays (R,), oldest first
        for _ in range(steps):
            nxt = np.zeros(rows.size)
            for j in range(p):
                nxt = nxt + a[:, j] * y[-1 - j]
            y.append(nxt)
        seq = np.stack(y[p - 2:], axis=1) + self.mean[rows, None]
        out[rows] = seq
        return out

    def forecast_sigma(self, steps: int) -> Array:
        """(B, steps): the stated 1-sigma error of the forecast's future bins 1 .. ``steps`` (the
        columns after the two samples of :meth:`forecast`), NaN where no fit. The AR model's own
        error: the residual variance ``s^2`` of the fit through the recursion's impulse response
        (the psi weights ``psi_0 = 1``, ``psi_j = sum_i a_i psi_(j-i)``), ``sigma_m^2 = s^2
        sum_(j < m) psi_j^2`` (Box & Jenkins, the forecast error of an AR process). Zero on a pure
        sine; on a seeded stochastic deck it matches the measured error (``tests/companion/
        test_predictor.py``, docs/control.md section 10)."""
        p = self.order
        a = self.coef  # (B, p), NaN: no fit
        psi = np.zeros((self.b, steps))
        psi[:, 0] = 1.0
        for j in range(1, steps):
            acc = np.zeros(self.b)
            for i in range(1, min(j, p) + 1):
                acc = acc + a[:, i - 1] * psi[:, j - i]
            psi[:, j] = acc
        out: Array = np.sqrt(self.resid_var[:, None] * np.cumsum(psi * psi, axis=1))
        return out


__all__ = ["DeckPredictor"]
