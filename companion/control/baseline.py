"""The conventional baseline: a PID altitude controller on the same heave error, tuned by step response.

The paper's introduction: "the more commonly used PID controller ..., which is a kind of state
feedback control, is usually tuned such that the settling time or maximum overshoot is
minimized. Performance measures with respect to disturbances such as ship motion are often not
explicitly considered." This module is that controller, so that a campaign can fly it against
the invariant-ellipsoid design on the same seeds (``docs/baseline.md``).

Law (same error as eq. 9, same feed-forward and decoupling as :mod:`companion.control.altitude`)::

    u = -k_p e_1 - k_i z - k_d e_2 + d2H/dt2,      z_dot = e_1,      T = m (u + g) / (cos phi cos theta)

i.e. ``u_eq = K e - k_i z`` with ``K = (-k_p, -k_d)``: P and I on the height error, D on the
measured relative vertical-speed error ``e_2`` (derivative on the measurement, no derivative
kick). Anti-windup: ``|k_i z| <= integral_limit_m_s2`` and the integral is frozen while the
previous tick saturated the thrust or commanded idle.

Tuning (:func:`tune_pid`), the usual way: a step of the commanded height ``Delta H`` (default
1 m) from rest on the linear plant ``e_1'' = u_eq`` (eq. 10 without disturbances). Among gains
with the integral time ``T_i = k_p / k_i`` fixed (default 30 s: a 10 % hover-thrust error is
trimmed out within a minute), find the one with the shortest 2 % settling time subject to

* overshoot at most ``overshoot_max`` (default 5 %),
* a peak virtual control of the step at most ``u_max`` (the gain file's control bound, the same
  budget as the invariant-ellipsoid design's eq. 27).

With the derivative on the measurement, the step's peak control is ``k_p Delta H`` at the
step, so ``k_p = u_max / Delta H`` is the fastest admissible choice; ``k_d`` is then the
damping that minimises the settling time with the overshoot bound (a one-dimensional search on
the exact discretised step response, ``scipy.linalg.expm``). For the paper's gain file
(``u_max = 6.12 m/s^2``) this gives ``k_p = 6.12 1/s^2``, ``k_d = 3.69 1/s``, ``k_i = 0.204 1/s^3``
(2 % settling 3.26 s, overshoot 4.97 %; closed-loop poles -1.83 +- 1.63j and -0.034 1/s).
Print it with ``python -m companion.control.baseline [--gains FILE]``.

The controller plugs into the :class:`~companion.control.law.LandingController` contract: it
is a subclass whose ``update`` adds the integral term to the reference's feed-forward
acceleration (``u = K e + (d2H/dt2 - k_i z)``) and delegates everything else (decoupling,
lateral law, thrust mapping, monitor, counters) to the same code.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.control import altitude
from companion.control._num import arr
from companion.control.law import Command, LandingController, Measurement, Reference
from companion.errors import ConfigError

if TYPE_CHECKING:
    from companion.control.thrust import ThrustMapping
    from companion.gainfile import GainSet
    from companion.params import VehicleParams
    from companion.profile import LandingProfile

Array = NDArray[np.float64]

CONTROLLERS = ("ie", "pid")
"""Names of the altitude controllers (``--controller``): the invariant-ellipsoid law and the PID baseline."""


@dataclass(frozen=True)
class PIDGains:
    """PID gains on the heave error: ``u_eq = -kp e1 - ki int(e1) - kd e2``.

    ``kp`` (1/s^2), ``ki`` (1/s^3), ``kd`` (1/s), ``integral_limit_m_s2`` the clamp of ``ki z``;
    ``step_m``, ``settling_time_s``, ``overshoot``, ``peak_u_m_s2``: the tuning step and what it gave.
    """

    kp: float
    ki: float
    kd: float
    integral_limit_m_s2: float = 2.0
    step_m: float = 1.0
    settling_time_s: float = math.nan
    overshoot: float = math.nan
    peak_u_m_s2: float = math.nan

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"PIDGains.{name}={v!r}: expected a finite gain > 0")
        if not (math.isfinite(self.ki) and self.ki >= 0.0):
            raise ConfigError(f"PIDGains.ki={self.ki!r}: expected a finite gain >= 0 (1/s^3)")
        if not (self.integral_limit_m_s2 >= 0.0):
            raise ConfigError(f"PIDGains.integral_limit_m_s2={self.integral_limit_m_s2!r}: expected >= 0 (m/s^2)")
        if self.ki > 0.0 and not is_stable(self.kp, self.ki, self.kd):
            raise ConfigError(f"PIDGains (kp={self.kp:g}, ki={self.ki:g}, kd={self.kd:g}): closed loop unstable "
                              f"(Routh-Hurwitz needs kd kp > ki)")

    @property
    def k(self) -> Array:
        """``K = (-kp, -kd)`` of the state-feedback part (same convention as the gain file)."""
        return np.array([-self.kp, -self.kd])

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def is_stable(kp: float, ki: float, kd: float) -> bool:
    """Routh-Hurwitz for ``s^3 + kd s^2 + kp s + ki``: all positive and ``kd kp > ki``."""
    return kp > 0.0 and kd > 0.0 and ki >= 0.0 and kd * kp > ki


def step_response(kp: float, ki: float, kd: float, step_m: float = 1.0, horizon_s: float = 30.0,
                  dt_s: float = 0.002) -> tuple[Array, Array, Array]:
    """``(t, e1, u)`` after a step ``step_m`` of H from rest: ``x = (z, e1, e2)``, ``x(0) = (0, -dH, 0)``,
    ``x' = [[0, 1, 0], [0, 0, 1], [-ki, -kp, -kd]] x``, exact zero-order discretisation."""
    from scipy.linalg import expm

    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-ki, -kp, -kd]])
    n = int(round(horizon_s / dt_s)) + 1
    m = expm(a * dt_s)
    xs = np.empty((n, 3))
    xs[0] = (0.0, -float(step_m), 0.0)
    filled, mt = 1, m.T  # doubling: rows [L, 2L) = rows [0, L) @ (M^L)^T
    while filled < n:
        k = min(filled, n - filled)
        xs[filled:filled + k] = xs[:k] @ mt
        filled += k
        mt = mt @ mt if filled == 2 * k else mt
    t = np.arange(n) * dt_s
    u = -(xs @ np.array([ki, kp, kd]))
    return cast(Array, t), xs[:, 1], u


def step_figures(kp: float, ki: float, kd: float, step_m: float = 1.0, band: float = 0.02,
                 horizon_s: float = 30.0) -> tuple[float, float, float]:
    """``(settling time (s) to within band * step, overshoot (fraction of the step), peak |u| (m/s^2))``;
    settling time ``inf`` if the response is still outside the band at the horizon."""
    t, e1, u = step_response(kp, ki, kd, step_m, horizon_s)
    out = np.flatnonzero(np.abs(e1) > band * abs(step_m))
    if out.size == 0:
        ts = 0.0
    elif out[-1] >= t.size - 1:
        ts = math.inf
    else:
        ts = float(t[out[-1] + 1])
    overshoot = max(float(np.max(e1 * np.sign(step_m))), 0.0) / abs(step_m)
    return ts, overshoot, float(np.max(np.abs(u)))


def tune_pid(u_max_m_s2: float, step_m: float = 1.0, overshoot_max: float = 0.05,
             integral_time_s: float = 30.0, integral_limit_m_s2: float = 2.0,
             n_grid: int = 241) -> PIDGains:
    """The step-response tuning of the module docstring: ``kp = u_max / dH``, ``ki = kp / T_i`` and the
    ``kd`` with the shortest 2 % settling time whose overshoot is at most ``overshoot_max``.

    Raises :class:`ConfigError` for a bad input or when no ``kd`` meets the overshoot bound."""
    for name, v in (("u_max_m_s2", u_max_m_s2), ("step_m", step_m), ("integral_time_s", integral_time_s)):
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"tune_pid {name}={v!r}: expected a finite value > 0")
    if not 0.0 < overshoot_max < 1.0:
        raise ConfigError(f"tune_pid overshoot_max={overshoot_max!r}: expected a fraction in (0, 1)")
    kp = u_max_m_s2 / step_m
    ki = kp / integral_time_s
    wn = math.sqrt(kp)
    best: tuple[float, float, float, float] | None = None
    for zeta in np.linspace(0.4, 2.0, n_grid):
        kd = 2.0 * zeta * wn
        if not is_stable(kp, ki, kd):
            continue
        ts, os_, pk = step_figures(kp, ki, kd, step_m)
        if os_ <= overshoot_max and pk <= u_max_m_s2 * (1.0 + 1e-9) and (best is None or ts < best[0]):
            best = (ts, kd, os_, pk)
    if best is None:
        raise ConfigError(f"tune_pid: no derivative gain meets overshoot <= {overshoot_max:g} with "
                          f"kp = {kp:g} 1/s^2 and T_i = {integral_time_s:g} s")
    ts, kd, os_, pk = best
    return PIDGains(kp=kp, ki=ki, kd=float(kd), integral_limit_m_s2=integral_limit_m_s2, step_m=step_m,
                    settling_time_s=ts, overshoot=os_, peak_u_m_s2=pk)


class PIDLandingController(LandingController):
    """The :class:`LandingController` with the PID altitude law of the module docstring.

    Same constructor as the base class plus ``pid``; the gain file is still used by the monitor
    (its ``P_noise`` ellipsoid and the wave-off rule stay the same safety envelope).
    """

    def __init__(self, pid: PIDGains, gains: GainSet, vehicle: VehicleParams, profile: LandingProfile,
                 thrust_map: ThrustMapping, batch_shape: tuple[int, ...] = ()) -> None:
        super().__init__(gains, vehicle, profile, thrust_map, batch_shape)
        self.integral = None  # the PID has its own integrator (not a schema-2 file's)
        self.pid = pid
        self.k = pid.k
        self._z: Array = np.zeros(self.batch_shape)
        self._t_prev: Array | None = None
        self._hold = np.zeros(self.batch_shape, dtype=bool)

    def reset(self, q_ned_to_frd: ArrayLike | None = None, wind_estimate_ned_m_s2: ArrayLike | None = None) -> None:
        super().reset(q_ned_to_frd, wind_estimate_ned_m_s2)
        self._z = np.zeros(self.batch_shape)
        self._t_prev = None
        self._hold = np.zeros(self.batch_shape, dtype=bool)

    @property
    def integral_m_s(self) -> Array:
        """``z = int e_1 dt`` (m s)."""
        z: Array = self._z.copy()
        return z

    def update(self, t_s: ArrayLike, meas: Measurement, ref: Reference) -> Command:
        """One tick: integrate ``e_1`` (held where the last tick saturated or idled), then the base law
        with ``d2H/dt2 - k_i z`` as the feed-forward."""
        t = arr(t_s)
        dt = np.zeros(np.shape(t)) if self._t_prev is None else np.minimum(np.maximum(t - self._t_prev, 0.0), self.max_dt_s)
        self._t_prev = t
        pos = arr(meas.pos_ned_m)
        vel = arr(meas.vel_ned_m_s)
        pad = arr(meas.pad_pos_ned_m)
        pad_v = arr(meas.pad_vel_ned_m_s)
        deck = -pad[..., 2] - self.pad_above_deck_m
        e1, _ = altitude.heave_error(-pos[..., 2], -vel[..., 2], deck, -pad_v[..., 2], ref.height_m, ref.height_rate_m_s)
        e1 = np.nan_to_num(np.asarray(e1, dtype=float))
        z = self._z + np.where(self._hold, 0.0, e1 * dt)
        p = self.pid
        if p.ki > 0.0:
            lim = p.integral_limit_m_s2 / p.ki
            z = np.clip(z, -lim, lim)
        self._z = np.asarray(z, dtype=float)
        ff = arr(ref.height_accel_m_s2) - p.ki * self._z
        cmd = super().update(t_s, meas, dataclasses.replace(ref, height_accel_m_s2=ff[()] if np.ndim(ff) == 0 else ff))
        self._hold = np.asarray(cmd.thrust_saturated | np.asarray(ref.idle, dtype=bool), dtype=bool)
        return cmd


def make_controller(kind: str, gains: GainSet, vehicle: VehicleParams, profile: LandingProfile,
                    thrust_map: ThrustMapping, batch_shape: tuple[int, ...] = (),
                    pid: PIDGains | None = None) -> LandingController:
    """``ie``: the invariant-ellipsoid :class:`LandingController` of the gain file; ``pid``: the
    baseline with ``pid`` (default: :func:`tune_pid` at the gain file's ``u_max``)."""
    if kind == "ie":
        return LandingController(gains, vehicle, profile, thrust_map, batch_shape)
    if kind == "pid":
        return PIDLandingController(pid or tune_pid(float(gains.u_max_m_s2)), gains, vehicle, profile,
                                    thrust_map, batch_shape)
    raise ConfigError(f"controller {kind!r}: expected one of {', '.join(CONTROLLERS)}")


def main(argv: list[str] | None = None) -> int:
    """Print the tuning for a gain file (default: the paper's)."""
    import argparse
    import sys

    from companion.gainfile import default_gain_file_path, load_gain_file

    ap = argparse.ArgumentParser(prog="python -m companion.control.baseline", description=__doc__.splitlines()[0])
    ap.add_argument("--gains", default=None, help="gain file (default: the paper's); its u_max is the budget")
    ap.add_argument("--step", type=float, default=1.0, help="step of H (m)")
    ap.add_argument("--overshoot", type=float, default=0.05, help="overshoot bound (fraction)")
    ap.add_argument("--integral-time", type=float, default=30.0, help="T_i = kp / ki (s)")
    a = ap.parse_args(argv)
    try:
        g = load_gain_file(a.gains or default_gain_file_path())
        p = tune_pid(float(g.u_max_m_s2), a.step, a.overshoot, a.integral_time)
    except (ConfigError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"u_max {g.u_max_m_s2:.4g} m/s^2, step {p.step_m:g} m, overshoot <= {a.overshoot:g}, T_i {a.integral_time:g} s")
    print(f"kp = {p.kp:.4g} 1/s^2, ki = {p.ki:.4g} 1/s^3, kd = {p.kd:.4g} 1/s")
    print(f"2 % settling time {p.settling_time_s:.3f} s, overshoot {100 * p.overshoot:.2f} %, peak u {p.peak_u_m_s2:.3f} m/s^2")
    poles = np.roots([1.0, p.kd, p.kp, p.ki])
    print("closed-loop poles (1/s): " + ", ".join(f"{z.real:.3f}{z.imag:+.3f}j" for z in poles))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
