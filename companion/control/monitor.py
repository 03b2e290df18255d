"""The ellipsoid monitor: where the heave error is relative to the certified invariant ellipsoids.

For the shape matrix ``P`` of an invariant ellipsoid ``{e : e^T P^-1 e <= 1}`` (eq. 23; the
gain file's ``P_nominal`` is the paper's ``P_1``, ``P_noise`` its ``P_2`` of Section III.B)::

    V(e) = e^T P^-1 e       (eq. 13 with Q = P^-1)

is evaluated every tick for both. The state is inside when ``V <= 1``. From an initial error
``e_0`` outside, eq. 28 bounds the time to enter ``{V < sigma}``::

    T_sigma <= (1 / alpha) ln((V_0 - 1) / (sigma - 1))

(:func:`companion.ellipsoid.attraction_time_s`, with the paper's rate ``alpha``; the
certificate's rate ``sum(tau)`` would give a shorter bound).

With integral action (a schema-2 gain file) the certified ellipsoid is of the augmented state
``x = (e_1, e_2, z - z*)``, whose third coordinate (the integrator's distance from the unknown
offset's equilibrium) is not measured: the monitor evaluates its projection on ``(e_1, e_2)``,
the leading 2x2 block of the 3x3 ``P`` (``GainSet.p_nominal`` / ``p_noise`` of such a file),
i.e. the set the heave error stays in whatever the offset. ``V <= 1`` there is necessary for the
augmented state to be inside; the attraction time of eq. 28 from the projection is a lower bound
(it does not see the integrator's initial distance). The 2x2 inverse is precomputed
so that a tick costs a few multiplications; :func:`companion.ellipsoid.lyapunov_value` is the
oracle in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion import ellipsoid
from companion.control._num import arr

if TYPE_CHECKING:
    from companion.gainfile import GainSet

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(slots=True)
class MonitorSample:
    """One evaluation (arrays of the batch shape)."""

    v_nominal: Array
    v_noise: Array
    inside_nominal: BoolArray
    inside_noise: BoolArray


class EllipsoidMonitor:
    """``V`` for ``P_nominal`` and ``P_noise`` and the attraction time of eq. 28.

    ``rate_1_s`` is the exponential rate of eq. 28 (the paper's ``alpha``).
    """

    def __init__(self, p_nominal: ArrayLike, p_noise: ArrayLike, rate_1_s: float, sigma: float = 1.05):
        self.p_nominal = np.array(p_nominal, dtype=float)
        self.p_noise = np.array(p_noise, dtype=float)
        if not rate_1_s > 0.0:
            raise ValueError(f"rate_1_s={rate_1_s!r}: expected > 0 (1/s)")
        if not sigma > 1.0:
            raise ValueError(f"sigma={sigma!r}: expected > 1")
        self.rate_1_s = float(rate_1_s)
        self.sigma = float(sigma)
        self._qn = self._coeffs(self.p_nominal)
        self._qz = self._coeffs(self.p_noise)

    @classmethod
    def from_gains(cls, gains: GainSet, sigma: float = 1.05) -> EllipsoidMonitor:
        """From a :class:`companion.gainfile.GainSet` (rate: its ``alpha``, else ``min(tau)``)."""
        rate = gains.alpha if gains.alpha is not None else float(min(gains.tau))
        return cls(gains.p_nominal, gains.p_noise, rate, sigma)

    @staticmethod
    def _coeffs(p: Array) -> tuple[float, float, float]:
        q = np.linalg.inv(p)
        return float(q[0, 0]), float(q[0, 1] + q[1, 0]), float(q[1, 1])

    @staticmethod
    def _v(c: tuple[float, float, float], e1: Array, e2: Array) -> Array:
        return c[0] * e1 * e1 + c[1] * e1 * e2 + c[2] * e2 * e2

    def evaluate(self, e1: ArrayLike, e2: ArrayLike) -> MonitorSample:
        """``V`` for both ellipsoids at ``e = (e1, e2)`` (m, m/s)."""
        e1 = arr(e1)
        e2 = arr(e2)
        vn = self._v(self._qn, e1, e2)
        vz = self._v(self._qz, e1, e2)
        return MonitorSample(v_nominal=vn, v_noise=vz, inside_nominal=vn <= 1.0, inside_noise=vz <= 1.0)

    def attraction_time_s(self, e0: ArrayLike, which: str = "noise") -> Array:
        """Eq. 28 bound for ``e0`` (..., 2) to enter ``{V < sigma}`` of ``P_noise`` (or ``nominal``)."""
        p = self.p_noise if which == "noise" else self.p_nominal
        return ellipsoid.attraction_time_s(p, e0, self.rate_1_s, self.sigma)
