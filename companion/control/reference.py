"""Height references: the paper's sigmoid descent (eq. 33) and a smooth climb / hold.

Every function returns the reference and its exact first and second time derivatives (the
altitude law needs ``H``, ``dH/dt`` and ``d2H/dt2``: ``e_2 = dh/dt - dd_s/dt - dH/dt`` and
``u = K e + d2H/dt2``, Section II.C), and accepts arrays with leading batch dimensions.

Sigmoid (eq. 33)::

    H(t) = H_0 + (H_f - H_0) / (1 + exp(-6 (2 (t - t_0) - dt) / dt))

With ``x = 12 (t - t_0) / dt - 6`` and the logistic ``s(x) = 1 / (1 + e^-x) = (1 + tanh(x/2)) / 2``
(the tanh form does not overflow), ``dx/dt = kappa = 12 / dt`` and ``s' = s (1 - s)``,
``s'' = s (1 - s)(1 - 2 s)``::

    dH/dt   = (H_f - H_0) kappa   s (1 - s)
    d2H/dt2 = (H_f - H_0) kappa^2 s (1 - s) (1 - 2 s)

At ``t = t_0`` the sigmoid has already moved by ``(H_f - H_0) s(-6) = 0.25 %`` of the descent;
counting ``t`` from the start of tracking (``t = 0``, ``s(-6 - 12 t_0 / dt)``, 5e-12 for the
paper's numbers) makes the tracking phase and the descent one continuous reference.

Smooth climb (quintic): from ``(p_0, v_0, a_0)`` at ``t = 0`` to ``(p_1, 0, 0)`` at ``t = T``,
held at ``p_1`` after ``T`` and at the start state before 0, so that a phase change starting
from the vehicle's current relative height and speed does not step the error ``e``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.control._num import arr

Array = NDArray[np.float64]


@dataclass(frozen=True)
class HeightReference:
    """``H`` (m), ``dH/dt`` (m/s), ``d2H/dt2`` (m/s^2): height above the deck surface ``d_s``."""

    height_m: Array
    rate_m_s: Array
    accel_m_s2: Array


def sigmoid_descent(
    t_s: ArrayLike, h0_m: ArrayLike, hf_m: ArrayLike, t0_s: ArrayLike, dt_s: ArrayLike
) -> HeightReference:
    """Eq. 33 and its exact derivatives; ``t_s`` counted from the start of tracking."""
    t = arr(t_s)
    h0 = arr(h0_m)
    dh = arr(hf_m) - h0
    dt = arr(dt_s)
    kappa = 12.0 / dt
    x = kappa * (t - arr(t0_s)) - 6.0
    th = np.tanh(0.5 * x)
    s = 0.5 * (1.0 + th)
    s1 = 0.25 * (1.0 - th * th)  # s (1 - s)
    return HeightReference(
        height_m=h0 + dh * s,
        rate_m_s=dh * kappa * s1,
        accel_m_s2=dh * kappa * kappa * s1 * (1.0 - 2.0 * s),
    )


def sigmoid_time_at(h_m: ArrayLike, h0_m: ArrayLike, hf_m: ArrayLike, t0_s: ArrayLike, dt_s: ArrayLike) -> Array:
    """The time at which eq. 33 passes the height ``h_m`` (strictly between ``H_f`` and ``H_0``):
    ``s = (H_0 - h) / (H_0 - H_f)``, ``x = ln(s / (1 - s))``, ``t = t_0 + dt (x + 6) / 12``."""
    s = (arr(h0_m) - arr(h_m)) / (arr(h0_m) - arr(hf_m))
    s = np.clip(s, 1e-12, 1.0 - 1e-12)
    return arr(t0_s) + arr(dt_s) * (np.log(s / (1.0 - s)) + 6.0) / 12.0


@dataclass(frozen=True)
class LandingDescent:
    """Eq. 33 down to ``h_sink_m`` (the top of the contact zone), then a steady sink through the pad.

    The sigmoid's own approach slows to a stop at ``H_f`` (0.07 m/s at the paper's contact
    height), so once it passes ``h_sink_m`` at ``t_c`` (:func:`sigmoid_time_at`) the reference
    keeps descending: its rate goes from the sigmoid's ``Hdot_c`` to ``-sink_rate`` at the
    constant ``sink_accel`` and stays there (C1, exact derivatives). Contact then shows as an
    error ``e_1`` that grows at the sink rate while the pad holds the vehicle, and as the pad's
    push (the daemon's touchdown test). ``h_sink_m <= H_f`` keeps the pure eq. 33.

    The parameters may be arrays (one descent per landing of a batch); ``t_c`` and the state at
    ``t_c`` are computed once here, so a call costs one sigmoid evaluation.
    """

    h0_m: ArrayLike
    hf_m: ArrayLike
    t0_s: ArrayLike
    dt_s: ArrayLike
    h_sink_m: ArrayLike
    sink_rate_m_s: ArrayLike
    sink_accel_m_s2: ArrayLike
    if TYPE_CHECKING:  # set once by __post_init__; not dataclass fields at run time
        _tc: Array = field(init=False)
        _hc: Array = field(init=False)
        _rc: Array = field(init=False)
        _a: Array = field(init=False)
        _t_ramp: Array = field(init=False)
        _r_end: Array = field(init=False)
        _scalar: bool = field(init=False)

    def __post_init__(self) -> None:
        h0, hf, h_sink = arr(self.h0_m), arr(self.hf_m), arr(self.h_sink_m)
        active = h_sink > hf
        tc = sigmoid_time_at(np.where(active, h_sink, 0.5 * (h0 + hf)), h0, hf, self.t0_s, self.dt_s)
        tc = np.where(active, tc, np.inf)[()]
        at_c = sigmoid_descent(np.where(active, tc, 0.0), h0, hf, self.t0_s, self.dt_s)
        v_s = -np.abs(arr(self.sink_rate_m_s))
        a = np.abs(arr(self.sink_accel_m_s2))
        r0 = at_c.rate_m_s
        t_ramp = np.where(r0 > v_s, (r0 - v_s) / np.where(a > 0, a, np.inf), 0.0)[()]
        for k, v in (("tc", tc), ("hc", at_c.height_m), ("rc", r0), ("a", a), ("t_ramp", t_ramp),
                     ("r_end", np.where(r0 > v_s, v_s, r0)[()]), ("scalar", np.ndim(tc) == 0)):
            object.__setattr__(self, "_" + k, v)

    @property
    def sink_start_s(self) -> Array:
        """``t_c``: when the reference leaves eq. 33 (inf when it never does)."""
        return self._tc

    def __call__(self, t_s: ArrayLike) -> HeightReference:
        t = arr(t_s)
        tc = self._tc
        if self._scalar and np.ndim(t) == 0 and t <= tc:
            return sigmoid_descent(t, self.h0_m, self.hf_m, self.t0_s, self.dt_s)
        sig = sigmoid_descent(t, self.h0_m, self.hf_m, self.t0_s, self.dt_s)
        a, r0, t_ramp, r_end = self._a, self._rc, self._t_ramp, self._r_end
        tau = np.maximum(t - tc, 0.0)
        in_ramp = tau < t_ramp
        tr = np.minimum(tau, t_ramp)
        h = self._hc + r0 * tr - 0.5 * a * tr * tr + r_end * (tau - tr)
        rate = np.where(in_ramp, r0 - a * tau, r_end)
        acc = np.where(in_ramp, -a, 0.0)
        after = t > tc
        return HeightReference(
            height_m=np.where(after, h, sig.height_m)[()],
            rate_m_s=np.where(after, rate, sig.rate_m_s)[()],
            accel_m_s2=np.where(after, acc, sig.accel_m_s2)[()],
        )


def landing_descent(
    t_s: ArrayLike, h0_m: ArrayLike, hf_m: ArrayLike, t0_s: ArrayLike, dt_s: ArrayLike,
    h_sink_m: ArrayLike, sink_rate_m_s: ArrayLike, sink_accel_m_s2: ArrayLike,
) -> HeightReference:
    """:class:`LandingDescent` evaluated at ``t_s`` (one call; build the object to evaluate often)."""
    return LandingDescent(h0_m, hf_m, t0_s, dt_s, h_sink_m, sink_rate_m_s, sink_accel_m_s2)(t_s)


def quintic(
    t_s: ArrayLike, duration_s: ArrayLike, p0: ArrayLike, v0: ArrayLike, a0: ArrayLike, p1: ArrayLike
) -> tuple[Array, Array, Array]:
    """Position, velocity and acceleration of the quintic from ``(p0, v0, a0)`` at 0 to ``(p1, 0, 0)``
    at ``duration_s``; clamped outside ``[0, duration]``. Units follow the inputs (m, m/s, m/s^2).

    Coefficients of ``p(t) = sum c_i t^i`` with end velocity and acceleration zero:
    ``c_0 = p0, c_1 = v0, c_2 = a0 / 2``,
    ``c_3 = (20 D - 12 v0 T - 3 a0 T^2) / (2 T^3)``,
    ``c_4 = (-30 D + 16 v0 T + 3 a0 T^2) / (2 T^4)``,
    ``c_5 = (12 D - 6 v0 T - a0 T^2) / (2 T^5)``, ``D = p1 - p0``.
    """
    t = arr(t_s)
    T = arr(duration_s)
    if np.ndim(t) == 0 and np.ndim(T) == 0 and t >= T:  # done: the end state (cheap for the daemon)
        p1 = arr(p1)
        z = np.zeros(np.broadcast_shapes(np.shape(p0), np.shape(p1)))[()]
        return np.broadcast_to(p1, np.shape(z)).copy()[()], z, z
    p0 = arr(p0)
    v0 = arr(v0)
    a0 = arr(a0)
    p1 = arr(p1)
    d = p1 - p0
    c3 = (20.0 * d - 12.0 * v0 * T - 3.0 * a0 * T**2) / (2.0 * T**3)
    c4 = (-30.0 * d + 16.0 * v0 * T + 3.0 * a0 * T**2) / (2.0 * T**4)
    c5 = (12.0 * d - 6.0 * v0 * T - a0 * T**2) / (2.0 * T**5)
    tau = np.clip(t, 0.0, T)
    pos = p0 + tau * (v0 + tau * (0.5 * a0 + tau * (c3 + tau * (c4 + tau * c5))))
    vel = v0 + tau * (a0 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5)))
    acc = a0 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5))
    after = t >= T
    before = t < 0.0
    vel = np.where(after, 0.0, np.where(before, v0, vel))
    acc = np.where(after, 0.0, np.where(before, a0, acc))
    pos = np.where(after, p1, pos)
    return pos, vel, acc


def smooth_climb(
    t_s: ArrayLike, duration_s: ArrayLike, h_start_m: ArrayLike, rate_start_m_s: ArrayLike, h_end_m: ArrayLike
) -> HeightReference:
    """A height reference from the current height and rate (zero acceleration) to ``h_end_m``."""
    h, v, a = quintic(t_s, duration_s, h_start_m, rate_start_m_s, 0.0, h_end_m)
    return HeightReference(height_m=h, rate_m_s=v, accel_m_s2=a)


def hold(h_m: ArrayLike) -> HeightReference:
    """A constant height."""
    h = arr(h_m)
    z = np.zeros_like(h)
    return HeightReference(height_m=h, rate_m_s=z, accel_m_s2=z)


def climb_duration_s(
    h_start_m: ArrayLike, h_end_m: ArrayLike, speed_m_s: float, min_duration_s: float
) -> Array:
    """Duration of a smooth climb: ``|dH| / speed`` (the mean speed), at least ``min_duration_s``."""
    dh = np.abs(arr(h_end_m) - arr(h_start_m))
    return np.maximum(dh / float(speed_m_s), float(min_duration_s))
