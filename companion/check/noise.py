"""The measurement noise of a smooth signal from its samples: the residual of a local polynomial fit.

The deck's height and vertical speed move smoothly (the heave's periods are seconds, its samples
come every 20 ms); the sensor's white noise does not. In each window of ``window`` consecutive
samples ``x_j`` at times ``t_j`` (the sender's timestamps, so uneven spacing is exact) a
polynomial of degree ``order`` is fitted by least squares, and its value at the window's centre
sample ``c`` is compared with that sample. For white noise of variance ``sigma^2`` on a signal the
polynomial follows, the residual ``r_c = x_c - fit(t_c)`` has variance ``sigma^2 (1 - h_cc)``,
with ``h_cc`` the hat matrix's centre diagonal (``[(X^T X)^-1]_00`` for the design matrix ``X``
in powers of ``t - t_c``), so

    sigma_hat^2 = mean_c r_c^2 / (1 - h_cc)

is unbiased whatever the spacing. The signal's own curvature beyond the degree leaks in as
``x^(order+1) (window period / 2)^(order+1) / (order + 1)!`` at most: for a 2 m heave at
0.8 rad/s over a 0.3 s window and degree 2, below a millimetre. The estimate's relative standard
error is about ``1 / sqrt(2 N)`` for ``N`` residuals (7 % for 100). Pure numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class NoiseEstimate:
    """``sigma`` (the unit of the samples), ``peak`` the largest ``|r_c| / sqrt(1 - h_cc)``,
    ``count`` the residuals used (0: too few samples, ``sigma`` is NaN)."""

    sigma: float
    peak: float
    count: int


def local_fit_noise(t_s: ArrayLike, x: ArrayLike, window: int = 15, order: int = 2) -> NoiseEstimate:
    """White-noise level of ``x(t)`` from the centre residuals of a sliding polynomial fit.

    ``window`` (odd, > order + 1) consecutive samples per fit; ``t_s`` strictly increasing."""
    t = np.asarray(t_s, dtype=float).ravel()
    v = np.asarray(x, dtype=float).ravel()
    if t.shape != v.shape:
        raise ValueError(f"t_s and x: expected the same length, got {t.size} and {v.size}")
    if window % 2 == 0 or window < order + 2:
        raise ValueError(f"window={window}: expected an odd number of samples > order + 1 = {order + 1}")
    ok = np.isfinite(t) & np.isfinite(v)
    t, v = t[ok], v[ok]
    if t.size < window:
        return NoiseEstimate(math.nan, math.nan, 0)
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("t_s: expected strictly increasing times")
    half = window // 2
    scaled: list[float] = []
    for c in range(half, t.size - half):
        tt = t[c - half:c + half + 1] - t[c]
        span = max(float(np.max(np.abs(tt))), 1e-12)
        xmat = np.vander(tt / span, order + 1, increasing=True)  # scaled for conditioning
        gram_inv = np.linalg.inv(xmat.T @ xmat)
        beta = gram_inv @ (xmat.T @ v[c - half:c + half + 1])
        h_cc = float(gram_inv[0, 0])
        r = float(v[c] - beta[0])
        scaled.append(r / math.sqrt(max(1.0 - h_cc, 1e-12)))
    s = np.asarray(scaled)
    return NoiseEstimate(float(np.sqrt(np.mean(s * s))), float(np.max(np.abs(s))), int(s.size))
