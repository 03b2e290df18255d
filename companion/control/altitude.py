"""The invariant-ellipsoid altitude law (paper Section II.C and III), as pure batch functions.

Heave tracking error (eq. 9), with ``h = -z`` the vehicle's height, ``d_s`` the deck's heave
surface and ``H`` the commanded height above it::

    e_1 = h - d_s - H,        e_2 = dh/dt - dd_s/dt - dH/dt

Virtual control (eqs. 8, 9, 11): ``u_eq = K e`` and ``u = u_eq + d2H/dt2``, so that the error
dynamics are ``e_dot = (A + B K) e + D_1 w_s + D_2 w_d`` (eq. 12) whatever the reference.

Decoupling transform (Section II.C): the vertical component of the thrust is
``T cos(phi) cos(theta)``, so eq. 7 ``m h_ddot = T cos(phi) cos(theta) - m g + m d_w`` with

    T = m (u + g) / (cos(phi) cos(theta))

gives ``h_ddot = u + d_w`` at any attitude: the heave loop does not see the lean the lateral
law (or the wind) imposes. ``cos(phi) cos(theta)`` is the vertical component of the body z axis,
measured from the attitude quaternion (:func:`companion.frames.tilt_cosine`). The division is
limited at ``cos(max tilt)`` (beyond the tilt limit the vertical acceleration is no longer
``u``: flagged ``tilt_limited``), and ``T`` is saturated to ``[T_min, T_max]`` (flagged
``thrust_saturated``; the flags are counted by :class:`companion.control.law.LandingController`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.control._num import arr

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(slots=True)
class ThrustResult:
    """Output of :func:`decoupled_thrust` (arrays of the batch shape)."""

    thrust_n: Array
    """``T`` after saturation (N)."""
    thrust_unsat_n: Array
    """``m (u + g) / c`` before saturation (N)."""
    tilt_cos_used: Array
    """The ``cos(phi) cos(theta)`` divided by, after the tilt limit (-)."""
    tilt_limited: BoolArray
    """True where the measured tilt exceeded the limit."""
    thrust_saturated: BoolArray
    """True where ``T`` was clipped to ``[T_min, T_max]``."""


def heave_error(
    height_m: ArrayLike,
    height_rate_m_s: ArrayLike,
    deck_m: ArrayLike,
    deck_rate_m_s: ArrayLike,
    ref_height_m: ArrayLike,
    ref_rate_m_s: ArrayLike,
) -> tuple[Array, Array]:
    """``(e_1, e_2)`` of eq. 9 in (m, m/s)."""
    e1 = arr(height_m) - arr(deck_m) - arr(ref_height_m)
    e2 = arr(height_rate_m_s) - arr(deck_rate_m_s) - arr(ref_rate_m_s)
    return e1, e2


def virtual_control(k: ArrayLike, e1: ArrayLike, e2: ArrayLike, ref_accel_m_s2: ArrayLike) -> Array:
    """``u = K e + d2H/dt2`` (m/s^2), ``K = (K_1, K_2)`` in (1/s^2, 1/s) (eq. 11 and ``u_eq = u - H_ddot``)."""
    k = arr(k)
    return k[..., 0][()] * arr(e1) + k[..., 1][()] * arr(e2) + arr(ref_accel_m_s2)


def decoupled_thrust(
    mass_kg: ArrayLike,
    u_m_s2: ArrayLike,
    tilt_cos: ArrayLike,
    *,
    min_tilt_cos: float,
    thrust_min_n: ArrayLike,
    thrust_max_n: ArrayLike,
) -> ThrustResult:
    """``T = m (u + g) / (cos phi cos theta)`` with the tilt limit and saturation (Section II.C)."""
    m = arr(mass_kg)
    u = arr(u_m_s2)
    c = arr(tilt_cos)
    limited = c < min_tilt_cos
    c_used = np.maximum(c, min_tilt_cos)
    t_raw = m * (u + GRAVITY_M_S2) / c_used
    t_lo = arr(thrust_min_n)
    t_hi = arr(thrust_max_n)
    t_sat = np.minimum(np.maximum(t_raw, t_lo), t_hi)
    return ThrustResult(
        thrust_n=t_sat,
        thrust_unsat_n=t_raw,
        tilt_cos_used=c_used,
        tilt_limited=limited,
        thrust_saturated=(t_raw > t_hi) | (t_raw < t_lo),
    )


def vertical_acceleration(mass_kg: ArrayLike, thrust_n: ArrayLike, tilt_cos: ArrayLike) -> Array:
    """Eq. 6: ``h_ddot = T cos(phi) cos(theta) / m - g`` (m/s^2), without disturbances."""
    return arr(thrust_n) * arr(tilt_cos) / arr(mass_kg) - GRAVITY_M_S2


@dataclass(frozen=True)
class IntegralAction:
    """The integrator of the heave law with integral action (a schema-2 gain file, ``K_3 < 0``).

    The state is the integral's contribution to the command, ``i = K_3 z`` (m/s^2), so that
    ``u = K e + i + d2H/dt2``; each tick ``i <- clip(i + K_3 e_1 dt, lo, hi)`` (explicit Euler of
    ``z_dot = e_1``). Anti-windup (docs/control.md, "Integral action"):

    * **clamped to the thrust margin**: ``lo = T_min / m - g``, ``hi = T_max / m - g`` (the
      specific force the clipped thrust can give above / below hover, level);
    * **frozen while saturated**: no update on a tick whose thrust was saturated or clipped or
      whose tilt was limited (the loop is open there: integrating would wind up);
    * **held at touchdown** (an idle tick) and on a non-finite tick; not reset by a wave-off (it
      is the hover-thrust estimate the climb needs); reset to 0 when the controller is reset
      (streaming starts).
    """

    k_integral: float
    """``K_3`` (1/s^3), < 0."""
    lo_m_s2: float
    hi_m_s2: float

    @classmethod
    def from_gains(cls, k_integral: float, mass_kg: float, thrust_min_n: float,
                   thrust_max_n: float) -> IntegralAction | None:
        """None for ``K_3 = 0`` (the paper's law); else the clamp from the thrust limits."""
        if k_integral == 0.0:
            return None
        return cls(float(k_integral), float(thrust_min_n / mass_kg - GRAVITY_M_S2),
                   float(thrust_max_n / mass_kg - GRAVITY_M_S2))

    def step(self, i_m_s2: ArrayLike, e1_m: ArrayLike, dt_s: ArrayLike, frozen: ArrayLike) -> Array:
        """The next ``i`` (batch arrays); ``frozen`` where the tick saturated, idled or was not finite."""
        i = arr(i_m_s2)
        new = i + self.k_integral * arr(e1_m) * arr(dt_s)
        new = np.minimum(np.maximum(new, self.lo_m_s2), self.hi_m_s2)
        hold = np.asarray(frozen, dtype=bool) | ~np.isfinite(new)
        out: Array = np.where(hold, i, new)[()]
        return out

    def step_one(self, i_m_s2: float, e1_m: float, dt_s: float, frozen: bool) -> float:
        """:meth:`step` on floats (the same operations: bit-equal)."""
        new = i_m_s2 + self.k_integral * e1_m * dt_s
        new = min(max(new, self.lo_m_s2), self.hi_m_s2) if new == new else new
        if frozen or not math.isfinite(new):
            return i_m_s2
        return new
