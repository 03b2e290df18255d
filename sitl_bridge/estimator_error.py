"""The autopilot's estimator error: what LOCAL_POSITION_NED and ATTITUDE_QUATERNION report is an
EKF-like estimate, not the truth plus white noise.

Observed on the real stacks (the companion against PX4 SITL with SIH and ArduPilot SITL): PX4's
LOCAL_POSITION_NED is not self-consistent (its vz averaged -0.19 m/s for a minute while its z
stood still), its z drifted 0.3 m between take-off and landing, its height was off the
simulator's truth by -0.5 to +0.8 m, and its station-keeping error over a fixed pad was
0.30-0.35 m mean, 0.9 m max in still air; ArduPilot's was 0.02 m.

Model (per member of a batch of B, every state an independent process per axis)::

    position error   e_p = g_p + (0, 0, r_z)     g_p: first-order Gauss-Markov (GM) per axis,
                                                  sigma_h (N, E), sigma_v (D), tau_h, tau_v
                                                  r_z: height drift, a random walk
                                                  dr = q dW, clipped at +-drift_bound
    velocity error   e_v = b_v                    GM per axis, sigma_vh (N, E), sigma_vv (D),
                                                  tau_vel; NOT the derivative of e_p
    attitude error   e_a = (droll, dpitch, dyaw)  GM per axis, sigma_tilt (roll, pitch),
                                                  sigma_yaw, tau_att; reported
                                                  q = q_true (x) q(e_a) (a body-frame rotation)

Each GM state obeys dx = -x/tau dt + sigma sqrt(2/tau) dW (stationary variance sigma^2,
autocorrelation exp(-|lag|/tau)) and is stepped with the exact discretisation
``x' = a x + sigma sqrt(1 - a^2) xi``, ``a = exp(-dt/tau)``, so its statistics do not depend on
the step. The GM states start from their stationary law (the EKF has run before the flight), the
height drift from 0; every GM state is clipped at ``clip_sigma`` sigmas (a hard bound; at 4
sigma 6e-5 of the samples sit on it). A sigma of 0 switches that process off.

Calibration (PX4, :data:`PX4_ESTIMATOR_ERROR`), parameter -> figure:

* ``horizontal_pos_sigma_m`` 0.25 m: the station-keeping error over the pad is
  ``|e_p[N, E]|`` (the autopilot holds its estimate on the setpoint), Rayleigh with mean
  sigma sqrt(pi/2) = 0.31 m (observed 0.30-0.35 m); its largest value over a 130 s flight with
  ``horizontal_pos_tau_s`` 15 s has the median 0.74 m and the 90th percentile 0.91 m (observed
  0.9 m max), 1.0 m sqrt(2) at most (the 4-sigma clip).
* ``vertical_vel_bias_sigma_m_s`` 0.2 m/s with ``vel_bias_tau_s`` 100 s: the one-minute mean of
  the vz error has the rms sigma sqrt(2 (tau/T)^2 (T/tau - 1 + exp(-T/tau))) = 0.18 m/s
  (T = 60 s; observed -0.19 m/s while z stood still); the z channel does not integrate it.
* ``vertical_pos_sigma_m`` 0.2 m (``vertical_pos_tau_s`` 30 s) and ``height_drift_m_per_sqrt_s``
  0.026 m/sqrt(s): the z error's change over a minute has the rms
  sqrt(2 sigma_v^2 (1 - exp(-60/tau_v)) + q^2 60) = 0.33 m, over a 130 s flight 0.41 m (observed
  0.3 m between take-off and landing); the height offset at 130 s has sigma
  sqrt(sigma_v^2 + q^2 130) = 0.36 m, i.e. a 95 % range of +-0.7 m (observed -0.5 .. +0.8 m).
* ``tilt_sigma_rad`` 0.3 deg, ``yaw_sigma_rad`` 0.5 deg, ``attitude_tau_s`` 30 s: "fractions of a
  degree" (no figure was measured).
* ``horizontal_vel_bias_sigma_m_s`` 0.05 m/s: no figure was measured (a quarter of the vertical
  one, as the horizontal velocity is better observed by GPS and optical flow).

ArduPilot (:data:`ARDUPILOT_ESTIMATOR_ERROR`): station keeping 0.02 m mean -> horizontal sigma
0.015 m (mean 0.019 m); the other figures were not measured, they are scaled down alike
(vertical 0.05 m, drift 0.003 m/sqrt(s), vz bias 0.03 m/s, attitude 0.1 deg).

Randomness: :meth:`EstimatorError.__init__` takes its own Generator (the world spawns a fourth
child of its seed after the deck's, the wind's and the noise's, only when the model is on, so
those streams are unchanged); one draw of (B, 12) standard normals per :meth:`step`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from companion.errors import ConfigError

__all__ = [
    "EstimatorErrorParams",
    "EstimatorErrorState",
    "EstimatorError",
    "PX4_ESTIMATOR_ERROR",
    "ARDUPILOT_ESTIMATOR_ERROR",
    "ESTIMATOR_ERROR_CHOICES",
    "estimator_error_preset",
    "initial_state",
    "step",
    "apply_attitude_error",
]

Array = NDArray[np.float64]

@dataclass(frozen=True)
class EstimatorErrorParams:
    """The estimator-error processes (module docstring); validated on creation.

    Attributes:
        horizontal_pos_sigma_m: stationary sigma of the N and E position error (m).
        horizontal_pos_tau_s: its correlation time (s).
        vertical_pos_sigma_m: stationary sigma of the D position error's GM part (m).
        vertical_pos_tau_s: its correlation time (s).
        height_drift_m_per_sqrt_s: intensity q of the height-drift random walk (m/sqrt(s)):
            its sigma after T seconds is q sqrt(T).
        height_drift_bound_m: the drift's bound (m).
        horizontal_vel_bias_sigma_m_s: stationary sigma of the N and E velocity error (m/s).
        vertical_vel_bias_sigma_m_s: stationary sigma of the D velocity error (m/s).
        vel_bias_tau_s: correlation time of the velocity errors (s).
        tilt_sigma_rad: stationary sigma of the roll and pitch errors (rad).
        yaw_sigma_rad: stationary sigma of the yaw error (rad).
        attitude_tau_s: correlation time of the attitude errors (s).
        clip_sigma: every GM state is clipped at this many of its sigmas (-).
    """

    horizontal_pos_sigma_m: float = 0.25
    horizontal_pos_tau_s: float = 15.0
    vertical_pos_sigma_m: float = 0.2
    vertical_pos_tau_s: float = 30.0
    height_drift_m_per_sqrt_s: float = 0.026
    height_drift_bound_m: float = 1.0
    horizontal_vel_bias_sigma_m_s: float = 0.05
    vertical_vel_bias_sigma_m_s: float = 0.2
    vel_bias_tau_s: float = 100.0
    tilt_sigma_rad: float = math.radians(0.3)
    yaw_sigma_rad: float = math.radians(0.5)
    attitude_tau_s: float = 30.0
    clip_sigma: float = 4.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"EstimatorErrorParams.{f.name}={v!r}: expected a finite number")
            positive = f.name.endswith("_tau_s") or f.name in ("clip_sigma", "height_drift_bound_m")
            if positive and not v > 0.0:
                raise ConfigError(f"EstimatorErrorParams.{f.name}={v!r}: expected a value > 0")
            if not positive and v < 0.0:
                raise ConfigError(f"EstimatorErrorParams.{f.name}={v!r}: expected a value >= 0")

    @property
    def gm_sigma(self) -> Array:
        """(9,) stationary sigmas: position N, E, D (m); velocity N, E, D (m/s); roll, pitch, yaw (rad)."""
        h, v = self.horizontal_pos_sigma_m, self.vertical_pos_sigma_m
        vh, vv = self.horizontal_vel_bias_sigma_m_s, self.vertical_vel_bias_sigma_m_s
        t, y = self.tilt_sigma_rad, self.yaw_sigma_rad
        return np.array([h, h, v, vh, vh, vv, t, t, y], dtype=float)

    @property
    def gm_tau_s(self) -> Array:
        """(9,) correlation times (s) in the order of :attr:`gm_sigma`."""
        ph, pv, vb, at = self.horizontal_pos_tau_s, self.vertical_pos_tau_s, self.vel_bias_tau_s, self.attitude_tau_s
        return np.array([ph, ph, pv, vb, vb, vb, at, at, at], dtype=float)


PX4_ESTIMATOR_ERROR = EstimatorErrorParams()
"""PX4 (EKF2 as seen on PX4 SITL with SIH): calibration in the module docstring."""

ARDUPILOT_ESTIMATOR_ERROR = EstimatorErrorParams(
    horizontal_pos_sigma_m=0.015, horizontal_pos_tau_s=15.0,
    vertical_pos_sigma_m=0.05, vertical_pos_tau_s=30.0,
    height_drift_m_per_sqrt_s=0.003, height_drift_bound_m=0.2,
    horizontal_vel_bias_sigma_m_s=0.01, vertical_vel_bias_sigma_m_s=0.03, vel_bias_tau_s=100.0,
    tilt_sigma_rad=math.radians(0.1), yaw_sigma_rad=math.radians(0.2), attitude_tau_s=30.0,
)
"""ArduPilot (EKF3 on ArduPilot SITL): station keeping 0.02 m (module docstring)."""

ESTIMATOR_ERROR_CHOICES = ("off", "px4", "ardupilot")
"""The values of ``--estimator-error``."""


def estimator_error_preset(name: str) -> EstimatorErrorParams | None:
    """``"off"`` -> None (today's white noise only), ``"px4"`` / ``"ardupilot"`` -> the defaults."""
    key = str(name).strip().lower()
    if key == "off":
        return None
    if key == "px4":
        return PX4_ESTIMATOR_ERROR
    if key == "ardupilot":
        return ARDUPILOT_ESTIMATOR_ERROR
    raise ConfigError(f"estimator error {name!r}: expected one of {', '.join(ESTIMATOR_ERROR_CHOICES)}")


@dataclass(frozen=True)
class EstimatorErrorState:
    """The error now, (B, ...): ``gm`` (B, 9) the GM states (position N, E, D m; velocity N, E, D
    m/s; roll, pitch, yaw rad) and ``drift_m`` (B,) the height drift (m, along D)."""

    gm: Array
    drift_m: Array

    @property
    def pos_ned_m(self) -> Array:
        """(B, 3) position error (reported - true), m."""
        p = self.gm[:, 0:3].copy()
        p[:, 2] += self.drift_m
        return p

    @property
    def vel_ned_m_s(self) -> Array:
        """(B, 3) velocity error (reported - true), m/s."""
        return self.gm[:, 3:6].copy()

    @property
    def att_rad(self) -> Array:
        """(B, 3) attitude error (roll, pitch, yaw), rad: a body-frame rotation vector."""
        return self.gm[:, 6:9].copy()


def initial_state(params: EstimatorErrorParams, xi: Array) -> EstimatorErrorState:
    """The GM states drawn from their stationary law (clipped), the drift 0; ``xi`` (B, 9) N(0, 1)."""
    xi = np.asarray(xi, dtype=float)
    if xi.ndim != 2 or xi.shape[1] != 9:
        raise ConfigError(f"initial draws of shape {xi.shape}: expected (B, 9)")
    sig = params.gm_sigma
    bound = params.clip_sigma * sig
    gm = np.clip(xi * sig, -bound, bound)
    return EstimatorErrorState(gm, np.zeros(xi.shape[0]))


def step(params: EstimatorErrorParams, state: EstimatorErrorState, dt_s: float, xi: Array) -> EstimatorErrorState:
    """The error ``dt_s`` later (pure): exact GM discretisation, random-walk drift (clipped).

    ``xi`` (B, 10) standard normals: 9 for the GM states, 1 for the drift."""
    if not (math.isfinite(dt_s) and dt_s >= 0.0):
        raise ConfigError(f"dt_s={dt_s!r}: expected a finite step >= 0 (s)")
    xi = np.asarray(xi, dtype=float)
    b = state.gm.shape[0]
    if xi.shape != (b, 10):
        raise ConfigError(f"draws of shape {xi.shape}: expected ({b}, 10)")
    sig = params.gm_sigma
    a = np.exp(-dt_s / params.gm_tau_s)
    bound = params.clip_sigma * sig
    gm = np.clip(a * state.gm + (sig * np.sqrt(1.0 - a * a)) * xi[:, 0:9], -bound, bound)
    lim = params.height_drift_bound_m
    drift = np.clip(state.drift_m + params.height_drift_m_per_sqrt_s * math.sqrt(dt_s) * xi[:, 9], -lim, lim)
    return EstimatorErrorState(gm, drift)


def apply_attitude_error(q_ned_to_frd: Array, att_rad: Array) -> Array:
    """``q (x) q(att)``: the true attitude (B, 4) turned by the body-frame rotation vector (B, 3)."""
    from companion.frames import quat_from_rotvec, quat_multiply, quat_normalize

    return quat_normalize(quat_multiply(q_ned_to_frd, quat_from_rotvec(att_rad)))


class EstimatorError:
    """The error process of a batch of B members with its own Generator (:func:`step` inside)."""

    def __init__(self, params: EstimatorErrorParams, rng: np.random.Generator, batch: int) -> None:
        if not isinstance(params, EstimatorErrorParams):
            raise ConfigError(f"params={params!r}: expected a sitl_bridge.estimator_error.EstimatorErrorParams")
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng={rng!r}: expected a numpy.random.Generator")
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ConfigError(f"batch={batch!r}: expected an integer >= 1")
        self.params = params
        self.batch = int(batch)
        self._rng = rng
        self.state = initial_state(params, rng.standard_normal((self.batch, 9)))

    def advance(self, dt_s: float) -> EstimatorErrorState:
        """Step the error ``dt_s`` seconds (one draw of (B, 10)); returns the new state."""
        self.state = step(self.params, self.state, dt_s, self._rng.standard_normal((self.batch, 10)))
        return self.state
