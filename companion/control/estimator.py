"""Relative-state estimation: steady-state Kalman filters of the vehicle and the deck.

What the autopilot reports is an estimate (PX4's EKF2, ArduPilot's EKF3), not the truth plus
white noise: noisy, slowly biased, and its velocity is not the derivative of its position (PX4
SITL reported a vz averaging -0.19 m/s for a minute while its z stood still;
``sitl_bridge/estimator_error.py`` models it). The deck's data carry the relative-measurement
noise ``n`` (bound ``E``, paper Section III.B). The paper's law uses both raw; this module
filters them (``docs/control.md``, "Relative-state estimation").

Models (one per channel, discretised at the control period ``T``; every channel independent):

* **vehicle, per axis** (up, north, east): ``x = (p, v, b, a)``, the position, the true
  velocity, the reported velocity's bias and an acceleration disturbance (hover-thrust error,
  ground effect, wind), with the acceleration the vehicle was asked for, ``u``, as the input::

      p' = p + v T + (u + a) T^2 / 2,   v' = v + (u + a) T,   b' = b,   a' = a
      y  = (p + n_p,  v + b + n_v)

  ``u``: up, the vertical specific force the command asks for minus g,
  ``T_cmd cos(phi) cos(theta) / m - g``; north / east, the horizontal thrust acceleration of
  the measured tilt, ``T_cmd cos(phi) cos(theta) / m * tau`` (the lateral law's decoupling).
  White process noise on ``p`` (the estimate's own wander), ``v`` (what the input does not
  explain), ``b`` and ``a`` (random walks). ``b`` is observable because the velocity is
  compared with the rate of the position, ``a`` because the acceleration is compared with the
  input: both with a 4-state model of rank 4.
* **deck** (the pad's height): ``x = (d, r, j)``, height, rate and acceleration, the
  acceleration a random walk (white jerk), ``y = (d + n_1, r + n_2)``.

Each filter is the steady-state (Kalman) predictor-corrector ``x- = A x + B u``,
``x = x- + L (y - C x-)``, ``L = P C' (C P C' + R)^-1`` with ``P`` the prior covariance of the
discrete algebraic Riccati equation (:func:`scipy.linalg.solve_discrete_are`, once, at
construction; ``Q`` from the continuous intensities by Van Loan's matrix exponential). ``A``
and ``B`` use the tick's own ``dt``; ``L`` is the one of the nominal period.

A state that is not finite (no data yet, a NaN sample) restarts from the next finite sample
(``p = y_p``, ``v = y_v``, ``b = a = 0``; deck ``d, r = y``, acceleration 0), as does the deck
filter when a sample is farther than ``reset_m`` from its prediction (the procedure switching
between the frozen and the live pad).

**The pad sensor** (profile ``pad_sensor``; :class:`PadBias`; ``companion/pad_sensor.py`` feeds it):
a downward camera's LANDING_TARGET gives the pad relative to the vehicle, ``r = pad - vehicle``,
measured directly. The telemetry's relative state ``pad - p_reported`` differs from it by the
autopilot's own position error ``c`` (reported minus true: its EKF's station-keeping error, its
height drift), which nothing else observes (deck and vehicle share the local frame). Per NED
axis a scalar Kalman filter of ``c``, a random walk (intensity ``q``)::

    c' = c + w,   E[w^2] = q dt;      m = p_hat(t_c) - pad(t_c) + r  =  c + noise (variance R)

with ``p_hat`` this estimator's filtered position at the capture time ``t_c`` (interpolated in a
short history), ``pad`` the live deck data there; ``P`` is propagated exactly (``P += q dt``;
``K = P / (P + R)``, ``c += K (m - c)``, ``P = (1 - K) P``), the first fix sets ``c = m``,
``P = R``, and an innovation beyond ``gate`` sigmas is refused (counted). The laws then fly on
``p_hat - c``: the relative state with the autopilot's bias removed (``docs/control.md``,
"The pad sensor"). Without fixes ``c`` is 0 and nothing changes.

Batch: the state is one array ``(..., 18)`` (up 0-3, north 4-7, east 8-11, deck 12-14, the
three input accelerations 15-17). :meth:`RelativeEstimator.filter` works on any batch shape;
:meth:`RelativeEstimator.filter_one` is the same arithmetic on Python floats (the daemon's
B = 1 path), both written through :func:`_channel` / :func:`_deck`, which use only ``+ - *``
in one order, so the two are equal bit for bit (``tests/companion/test_estimator.py``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm, solve_discrete_are

from companion.constants import GRAVITY_M_S2
from companion.control.contract import Measurement

if TYPE_CHECKING:
    from companion.profile import LandingProfile

Array = NDArray[np.float64]

N_STATE = 18
"""Length of the estimator's state vector (see the module notes)."""
_UP, _N, _E, _DECK, _IN = 0, 4, 8, 12, 15


@dataclass(frozen=True)
class ChannelNoise:
    """Noise of one vehicle channel: measurement sigmas and continuous process intensities.

    ``pos_sigma_m``, ``vel_sigma_m_s``: white noise of the reported position and velocity;
    ``pos_psd_m2_s`` (m^2/s), ``accel_psd_m2_s3`` (m^2/s^3), ``bias_psd_m2_s3`` (m^2/s^3),
    ``disturbance_psd_m2_s5`` (m^2/s^5): intensities of the white noises driving ``p``, ``v``,
    ``b`` and ``a``."""

    pos_sigma_m: float
    vel_sigma_m_s: float
    pos_psd_m2_s: float
    accel_psd_m2_s3: float
    bias_psd_m2_s3: float
    disturbance_psd_m2_s5: float


@dataclass(frozen=True)
class EstimatorParams:
    """The estimator's models (``relative_estimator_*`` of the landing profile)."""

    vertical: ChannelNoise
    lateral: ChannelNoise
    deck_sigma: tuple[float, float]
    """White noise of the pad's height (m) and rate (m/s): ``E / 3`` of the paper's bound."""
    deck_jerk_psd_m2_s5: float
    reset_m: float

    @classmethod
    def from_profile(cls, p: LandingProfile) -> EstimatorParams:
        v, lat = p.estimator_vertical, p.estimator_lateral
        return cls(ChannelNoise(*(float(x) for x in v)), ChannelNoise(*(float(x) for x in lat)),
                   (float(p.estimator_deck[0]), float(p.estimator_deck[1])), float(p.estimator_deck[2]),
                   float(p.estimator_reset_m))


def discretise(f: Array, g_cov: Array, dt_s: float) -> tuple[Array, Array]:
    """``(A, Q)`` of ``x_dot = F x + w`` (``E[w w'] = W delta``) over ``dt_s`` (Van Loan)."""
    n = f.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -f
    m[:n, n:] = g_cov
    m[n:, n:] = f.T
    e = expm(m * dt_s)
    a = e[n:, n:].T
    q = a @ e[:n, n:]
    return a, 0.5 * (q + q.T)


def channel_model(noise: ChannelNoise, dt_s: float) -> tuple[Array, Array, Array, Array]:
    """``(A, C, Q, R)`` of a vehicle channel (module notes), state ``(p, v, b, a)``."""
    f = np.zeros((4, 4))
    f[0, 1] = 1.0
    f[1, 3] = 1.0
    w = np.diag([noise.pos_psd_m2_s, noise.accel_psd_m2_s3, noise.bias_psd_m2_s3, noise.disturbance_psd_m2_s5])
    a, q = discretise(f, w, dt_s)
    c = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0]])
    r = np.diag([max(noise.pos_sigma_m, 1e-4) ** 2, max(noise.vel_sigma_m_s, 1e-4) ** 2])
    return a, c, q, r


def deck_model(sigma: tuple[float, float], jerk_psd: float, dt_s: float) -> tuple[Array, Array, Array, Array]:
    """``(A, C, Q, R)`` of the deck filter, state ``(d, r, acceleration)``."""
    f = np.zeros((3, 3))
    f[0, 1] = 1.0
    f[1, 2] = 1.0
    a, q = discretise(f, np.diag([0.0, 0.0, jerk_psd]), dt_s)
    c = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    r = np.diag([max(sigma[0], 1e-4) ** 2, max(sigma[1], 1e-4) ** 2])
    return a, c, q, r


def steady_gain(a: Array, c: Array, q: Array, r: Array) -> tuple[Array, Array]:
    """``(L, P)``: the steady-state Kalman gain of the corrector ``x = x- + L (y - C x-)`` and
    the prior covariance ``P`` (DARE)."""
    p = solve_discrete_are(a.T, c.T, q, r)
    s = c @ p @ c.T + r
    gain = np.linalg.solve(s.T, (p @ c.T).T).T
    return gain, p


def _channel(x0: Any, x1: Any, x2: Any, x3: Any, u: Any, y0: Any, y1: Any, dt: Any,
             lg: tuple[float, ...]) -> tuple[Any, Any, Any, Any]:
    """One predict-correct step of a vehicle channel on floats or arrays (``+ - *`` only)."""
    acc = u + x3
    h = 0.5 * dt * dt
    p0 = x0 + x1 * dt + acc * h
    p1 = x1 + acc * dt
    i0 = y0 - p0
    i1 = y1 - (p1 + x2)
    return (p0 + lg[0] * i0 + lg[1] * i1, p1 + lg[2] * i0 + lg[3] * i1,
            x2 + lg[4] * i0 + lg[5] * i1, x3 + lg[6] * i0 + lg[7] * i1)


def _deck(x0: Any, x1: Any, x2: Any, y0: Any, y1: Any, dt: Any,
          lg: tuple[float, ...]) -> tuple[Any, Any, Any, Any]:
    """One predict-correct step of the deck filter; also returns the height innovation."""
    p0 = x0 + x1 * dt + x2 * (0.5 * dt * dt)
    p1 = x1 + x2 * dt
    i0 = y0 - p0
    i1 = y1 - p1
    return p0 + lg[0] * i0 + lg[1] * i1, p1 + lg[2] * i0 + lg[3] * i1, x2 + lg[4] * i0 + lg[5] * i1, i0


@dataclass(frozen=True)
class PadSensorParams:
    """The pad sensor's fusion (``pad_sensor_*`` of the landing profile, module notes)."""

    angle_sigma_rad: float
    range_sigma_m: float
    range_sigma_frac: float
    extra_sigma_m: tuple[float, float]
    """Horizontal and vertical sigma of the rest of ``m``: the filtered position, the deck data."""
    bias_psd_m2_s: tuple[float, float]
    """Intensity ``q`` of the bias random walk, horizontal and vertical (m^2/s)."""
    gate_sigma: float
    history_s: float

    @classmethod
    def from_profile(cls, p: LandingProfile) -> PadSensorParams:
        n = p.pad_sensor_noise
        return cls(float(n[0]), float(n[1]), float(n[2]), (float(p.pad_sensor_extra_sigma_m[0]),
                   float(p.pad_sensor_extra_sigma_m[1])), (float(p.pad_sensor_bias_psd_m2_s[0]),
                   float(p.pad_sensor_bias_psd_m2_s[1])), float(p.pad_sensor_gate_sigma), float(p.pad_sensor_max_age_s))

    def variance(self, distance_m: float) -> tuple[float, float, float]:
        """``R`` (3,) of one fix at ``distance_m``: the camera's angle noise across the line of
        sight (N, E), its range noise along it (D), plus :attr:`extra_sigma_m`."""
        h = (self.angle_sigma_rad * distance_m) ** 2 + self.extra_sigma_m[0] ** 2
        v = (self.range_sigma_m + self.range_sigma_frac * distance_m) ** 2 + self.extra_sigma_m[1] ** 2
        return (h, h, v)


class PadBias:
    """The autopilot's position error ``c`` (NED) from the pad sensor's fixes (module notes).

    Batch shape ``()`` (the daemon's), in plain floats (a tick's budget); the caller gives the
    telemetry time of each step (:meth:`clock`) and the fixes (:meth:`add_fix`); :meth:`step`
    runs inside the estimator's."""

    def __init__(self, params: PadSensorParams) -> None:
        self.params = params
        q_h, q_v = params.bias_psd_m2_s
        self._q = (q_h, q_h, q_v)
        self._c = [math.nan, math.nan, math.nan]
        self._p = [math.nan, math.nan, math.nan]
        self._known = False
        self._t_next = math.nan
        self._t_last = math.nan
        self._hist: deque[tuple[float, float, float, float]] = deque()
        self._pending: list[tuple[float, tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = []
        self.counts = {"fused": 0, "gated": 0, "stale": 0}

    @property
    def c(self) -> Array:
        """``c`` (NED, m; NaN before the first fix)."""
        return np.array(self._c)

    @property
    def p(self) -> Array:
        """Its variance per axis (m^2)."""
        return np.array(self._p)

    def clock(self, t_s: float) -> None:
        """The telemetry time of the coming step (the receiver calls it at each poll)."""
        self._t_next = float(t_s)

    def add_fix(self, t_capture_s: float, rel_ned_m: Any, pad_ned_m: Any, var_m2: Any) -> None:
        """One LANDING_TARGET: the pad relative to the vehicle (NED, m) at ``t_capture_s``, the live
        pad there (NED, m), the fix's variance ``R`` (3,); fused at the next :meth:`step`."""
        self._pending.append((float(t_capture_s), tuple(float(v) for v in rel_ned_m),
                              tuple(float(v) for v in pad_ned_m), tuple(float(v) for v in var_m2)))

    def correction(self) -> tuple[float, float, float]:
        """``c`` where known, else 0 (NED, m)."""
        if not self._known:
            return (0.0, 0.0, 0.0)
        return (self._c[0], self._c[1], self._c[2])

    def _position_at(self, t: float) -> tuple[float, float, float] | None:
        h = self._hist
        if not h or t > h[-1][0] + 1e-6 or t < h[0][0] - 1e-6:
            return None
        for k in range(len(h) - 1, 0, -1):  # the capture is a few ticks back: search from the end
            t0, t1 = h[k - 1][0], h[k][0]
            if t >= t0:
                a, b = h[k - 1], h[k]
                w = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
                return (a[1] + (b[1] - a[1]) * w, a[2] + (b[2] - a[2]) * w, a[3] + (b[3] - a[3]) * w)
        return (h[0][1], h[0][2], h[0][3])

    def step(self, pn: float, pe: float, pd: float) -> None:
        """After the estimator's step: note ``p_hat`` (NED) at this step's time, propagate ``P``,
        fuse the pending fixes in the order they came."""
        t = self._t_next
        if not math.isfinite(t + pn + pe + pd):
            self._pending.clear()
            return
        h = self._hist
        if h and t <= h[-1][0]:
            h.clear()  # the clock went back (a new run of the filter): start the history again
        dt = t - self._t_last if math.isfinite(self._t_last) else 0.0
        self._t_last = t
        h.append((t, pn, pe, pd))
        while h[0][0] < t - self.params.history_s:
            h.popleft()
        c, p, q = self._c, self._p, self._q
        if self._known and dt > 0.0:
            for i in range(3):
                p[i] = p[i] + q[i] * dt
        gate2 = self.params.gate_sigma ** 2
        for tc, rel, pad, var in self._pending:
            ph = self._position_at(tc)
            if ph is None:
                self.counts["stale"] += 1
                continue
            m = [ph[i] - pad[i] + rel[i] for i in range(3)]
            if not self._known:
                c, p = m, list(var)
                self._c, self._p = c, p
                self._known = True
                self.counts["fused"] += 1
                continue
            nu = [m[i] - c[i] for i in range(3)]
            s = [p[i] + var[i] for i in range(3)]
            if any(nu[i] * nu[i] > gate2 * s[i] for i in range(3)):
                self.counts["gated"] += 1
                continue
            for i in range(3):
                k = p[i] / s[i]
                c[i] = c[i] + k * nu[i]
                p[i] = (1.0 - k) * p[i]
            self.counts["fused"] += 1
        self._pending.clear()

    def reset_history(self) -> None:
        """Forget the position history and the pending fixes (``c``, ``P`` are kept: the
        autopilot's error outlives a restart of the filters)."""
        self._hist.clear()
        self._pending.clear()
        self._t_last = math.nan


class RelativeEstimator:
    """The vehicle's (up, north, east) and the deck's steady-state Kalman filters (module notes).

    ``params``: :class:`EstimatorParams`; ``dt_s``: the nominal control period; no I/O."""

    def __init__(self, params: EstimatorParams, dt_s: float, batch_shape: tuple[int, ...] = ()) -> None:
        self.params = params
        self.dt_s = float(dt_s)
        self.batch_shape = tuple(batch_shape)
        self.gain_vertical, self.cov_vertical = steady_gain(*channel_model(params.vertical, self.dt_s))
        self.gain_lateral, self.cov_lateral = steady_gain(*channel_model(params.lateral, self.dt_s))
        self.gain_deck, self.cov_deck = steady_gain(*deck_model(params.deck_sigma, params.deck_jerk_psd_m2_s5,
                                                                self.dt_s))
        self._lv = tuple(float(v) for v in self.gain_vertical.ravel())
        self._ll = tuple(float(v) for v in self.gain_lateral.ravel())
        self._ld = tuple(float(v) for v in self.gain_deck.ravel())
        self._reset_m = float(params.reset_m)
        self.x: Array = np.full(self.batch_shape + (N_STATE,), np.nan)
        self.pad: PadBias | None = None
        """The pad sensor's bias filter (:meth:`enable_pad_sensor`; None: off, the default)."""

    def enable_pad_sensor(self, params: PadSensorParams) -> PadBias:
        """Fuse the pad sensor (batch shape ``()`` only); returns its :class:`PadBias`."""
        if self.batch_shape:
            raise ValueError(f"the pad sensor fuses at batch shape (), not {self.batch_shape}")
        self.pad = PadBias(params)
        return self.pad

    def reset(self) -> None:
        """Forget everything: every filter restarts from its next finite sample."""
        self.x = np.full(self.batch_shape + (N_STATE,), np.nan)
        if self.pad is not None:
            self.pad.reset_history()

    # -- the input: what the vehicle was asked for ------------------------------------------------
    def set_input(self, thrust_n: Any, tilt_cos: Any, tilt_vector: Any, mass_kg: float) -> None:
        """The accelerations the tick's command asks for, the input of the next step: up
        ``T c / m - g``, north / east ``T c / m * tau`` (non-finite: 0)."""
        f = np.asarray(thrust_n, dtype=float) * np.asarray(tilt_cos, dtype=float) / mass_kg
        tau = np.asarray(tilt_vector, dtype=float)
        u = np.stack(np.broadcast_arrays(f - GRAVITY_M_S2, f * tau[..., 0], f * tau[..., 1]), axis=-1)
        self.x[..., _IN:_IN + 3] = np.where(np.isfinite(u), u, 0.0)

    def set_input_one(self, thrust_n: float, tilt_cos: float, tau_n: float, tau_e: float, mass_kg: float) -> None:
        """:meth:`set_input` at batch shape ``()`` on floats (the same operations)."""
        f = thrust_n * tilt_cos / mass_kg
        u = (f - GRAVITY_M_S2, f * tau_n, f * tau_e)
        self.x[_IN:_IN + 3] = [v if math.isfinite(v) else 0.0 for v in u]

    # -- the step -----------------------------------------------------------------------------------
    def filter(self, dt_s: Any, meas: Measurement) -> Measurement:
        """Advance every filter by ``dt_s`` with the tick's raw measurement; returns the
        measurement the law flies on (position, velocity and pad height / rate estimated; the
        attitude and the pad's north / east as received)."""
        x = self.x
        pos = np.asarray(meas.pos_ned_m, dtype=float)
        vel = np.asarray(meas.vel_ned_m_s, dtype=float)
        pad = np.asarray(meas.pad_pos_ned_m, dtype=float)
        pad_v = np.asarray(meas.pad_vel_ned_m_s, dtype=float)
        dt = np.asarray(dt_s, dtype=float)
        new = np.empty_like(x)
        for k, (y0, y1, lg) in ((_UP, (-pos[..., 2], -vel[..., 2], self._lv)), (_N, (pos[..., 0], vel[..., 0], self._ll)),
                                (_E, (pos[..., 1], vel[..., 1], self._ll))):
            c = _channel(x[..., k], x[..., k + 1], x[..., k + 2], x[..., k + 3], x[..., _IN + k // 4], y0, y1, dt, lg)
            ok = np.isfinite(c[0] + c[1] + c[2] + c[3])
            new[..., k] = np.where(ok, c[0], y0)
            new[..., k + 1] = np.where(ok, c[1], y1)
            new[..., k + 2] = np.where(ok, c[2], 0.0)
            new[..., k + 3] = np.where(ok, c[3], 0.0)
        y0, y1 = -pad[..., 2], -pad_v[..., 2]
        d0, d1, d2, inn = _deck(x[..., _DECK], x[..., _DECK + 1], x[..., _DECK + 2], y0, y1, dt, self._ld)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(d0 + d1 + d2) & (np.abs(inn) <= self._reset_m)
        new[..., _DECK] = np.where(ok, d0, y0)
        new[..., _DECK + 1] = np.where(ok, d1, y1)
        new[..., _DECK + 2] = np.where(ok, d2, 0.0)
        new[..., _IN:] = x[..., _IN:]
        self.x = new
        est_pos = np.stack([new[..., _N], new[..., _E], -new[..., _UP]], axis=-1)
        if self.pad is not None:
            self.pad.step(*(float(v) for v in est_pos))
            est_pos = est_pos - np.array(self.pad.correction())
        est_vel = np.stack([new[..., _N + 1], new[..., _E + 1], -new[..., _UP + 1]], axis=-1)
        est_pad = np.stack(np.broadcast_arrays(pad[..., 0], pad[..., 1], -new[..., _DECK]), axis=-1)
        est_pad_v = np.stack(np.broadcast_arrays(pad_v[..., 0], pad_v[..., 1], -new[..., _DECK + 1]), axis=-1)
        return Measurement(est_pos, est_vel, meas.q_ned_to_frd, est_pad, est_pad_v,
                           pad_q_ned_to_frd=meas.pad_q_ned_to_frd, pad_accel_ned_m_s2=meas.pad_accel_ned_m_s2)

    def filter_one(self, dt: float, px: float, py: float, pz: float, vx: float, vy: float, vz: float,
                   dz: float, dvz: float) -> tuple[float, float, float, float, float, float, float, float]:
        """:meth:`filter` at batch shape ``()`` on floats: returns the estimated
        ``(px, py, pz, vx, vy, vz, pad_z, pad_vz)`` (NED)."""
        x = self.x.tolist()
        out: list[float] = [0.0] * N_STATE
        isfin = math.isfinite
        for k, y0, y1, lg in ((_UP, -pz, -vz, self._lv), (_N, px, vx, self._ll), (_E, py, vy, self._ll)):
            c0, c1, c2, c3 = _channel(x[k], x[k + 1], x[k + 2], x[k + 3], x[_IN + k // 4], y0, y1, dt, lg)
            if isfin(c0 + c1 + c2 + c3):
                out[k], out[k + 1], out[k + 2], out[k + 3] = c0, c1, c2, c3
            else:
                out[k], out[k + 1], out[k + 2], out[k + 3] = y0, y1, 0.0, 0.0
        y0, y1 = -dz, -dvz
        d0, d1, d2, inn = _deck(x[_DECK], x[_DECK + 1], x[_DECK + 2], y0, y1, dt, self._ld)
        if isfin(d0 + d1 + d2) and abs(inn) <= self._reset_m:
            out[_DECK], out[_DECK + 1], out[_DECK + 2] = d0, d1, d2
        else:
            out[_DECK], out[_DECK + 1], out[_DECK + 2] = y0, y1, 0.0
        out[_IN], out[_IN + 1], out[_IN + 2] = x[_IN], x[_IN + 1], x[_IN + 2]
        self.x = np.array(out)
        if self.pad is not None:
            pn, pe, pd = out[_N], out[_E], -out[_UP]
            self.pad.step(pn, pe, pd)
            cn, ce, cd = self.pad.correction()
            return (pn - cn, pe - ce, pd - cd, out[_N + 1], out[_E + 1], -out[_UP + 1], -out[_DECK], -out[_DECK + 1])
        return (out[_N], out[_E], -out[_UP], out[_N + 1], out[_E + 1], -out[_UP + 1], -out[_DECK], -out[_DECK + 1])

    # -- views ------------------------------------------------------------------------------------
    @property
    def velocity_bias_up_m_s(self) -> Array:
        """The estimated bias of the reported vertical velocity (up), m/s."""
        return self.x[..., _UP + 2]

    @property
    def disturbance_up_m_s2(self) -> Array:
        """The estimated vertical acceleration disturbance (hover-thrust error, ...), m/s^2."""
        return self.x[..., _UP + 3]


__all__ = ["ChannelNoise", "EstimatorParams", "N_STATE", "PadBias", "PadSensorParams", "RelativeEstimator", "channel_model", "deck_model",
           "discretise", "steady_gain"]
