"""The controller's typed contract (RotorPy's template, as dataclasses): what
``LandingController.update(t, measurement, reference) -> command`` reads and returns, and the
controller's memory. Shared by the batch reference (:mod:`companion.control.law`) and the
one-vehicle float path (:mod:`companion.control.single`), so neither imports the other back.

Units and frames: local NED (m, m/s), attitude ``q_ned_to_frd``, heights up (``h = -z``); every
field may carry leading batch dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from companion.constants import GRAVITY_M_S2

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Measurement:
    """What the controller sees at one tick (the vehicle from the autopilot, the pad from the ship)."""

    pos_ned_m: Array
    """Vehicle position (..., 3), local NED (LOCAL_POSITION_NED x, y, z)."""
    vel_ned_m_s: Array
    """Vehicle velocity (..., 3) (LOCAL_POSITION_NED vx, vy, vz)."""
    q_ned_to_frd: Array
    """Vehicle attitude (..., 4) (ATTITUDE_QUATERNION q1..q4)."""
    pad_pos_ned_m: Array
    """Landing pad position (..., 3) in the same local NED frame (ship ODOMETRY x, y, z)."""
    pad_vel_ned_m_s: Array
    """Landing pad velocity (..., 3) (ship ODOMETRY vx, vy, vz)."""
    pad_q_ned_to_frd: Array | None = None
    """Deck attitude (..., 4) where the deck source gives it: its yaw is the ship's heading, which
    the held heading turns toward before the descent (profile align_heading_rate_deg_s)."""
    pad_accel_ned_m_s2: Array | None = None
    """Landing pad acceleration (..., 3) where the deck source gives it (the beacon's FOLLOW_TARGET,
    companion.deck_source): its horizontal part is fed forward in the lateral law; None: not."""


@dataclass(frozen=True)
class Reference:
    """What the controller is asked to do at one tick."""

    height_m: Array
    """``H``: height above the deck's heave surface ``d_s`` (m)."""
    height_rate_m_s: Array
    height_accel_m_s2: Array
    yaw_rad: Array
    """Heading to hold (rad)."""
    lateral_offset_ned_m: Array | float = 0.0
    """Horizontal target relative to the pad (..., 2) (m); 0 = over the pad."""
    lateral_offset_rate_m_s: Array | float = 0.0
    lateral_offset_accel_m_s2: Array | float = 0.0
    idle: Array | bool = False
    """Where True: thrust to idle, level attitude (touchdown)."""


@dataclass(slots=True)
class Command:
    """The controller's output and its internals (arrays of the batch shape)."""

    q_ned_to_frd: Array
    body_rates_frd_rad_s: Array
    thrust: Array
    """SET_ATTITUDE_TARGET.thrust in [0, 1] (per autopilot, :mod:`~companion.control.thrust`)."""
    thrust_n: Array
    """``T`` after saturation (N)."""
    u_m_s2: Array
    """Virtual control ``u = K e + d2H/dt2`` (m/s^2)."""
    e1_m: Array
    e2_m_s: Array
    v_nominal: Array
    v_noise: Array
    deck_m: Array
    """``d_s`` (m), height of the deck's heave surface."""
    tilt_cos: Array
    """Measured ``cos(phi) cos(theta)`` (-): ``T tilt_cos / m - g`` is the heave acceleration
    this command produces (the daemon's contact observer uses it)."""
    roll_sp_rad: Array
    pitch_sp_rad: Array
    wind_estimate_ned_m_s2: Array
    """``d_hat`` (..., 2) after this tick's update."""
    lateral_error_ned_m: Array
    """``p - p_r`` (..., 2)."""
    tilt_limited: BoolArray
    thrust_saturated: BoolArray
    thrust_clipped: BoolArray
    lateral_tilt_limited: BoolArray
    finite: Array
    """False where a non-finite value was replaced by the safe command (level, hover thrust)."""


@dataclass
class ControllerCounters:
    """Running totals (summed over the batch)."""

    ticks: int = 0
    tilt_limited: int = 0
    thrust_saturated: int = 0
    thrust_clipped: int = 0
    lateral_tilt_limited: int = 0
    non_finite: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass
class ControllerState:
    """The controller's memory: the wind estimate ``d_hat``, the low-passed vertical specific
    force ``u + g`` the lateral law divides by, and the last tick's time."""

    wind_estimate_ned_m_s2: Array
    specific_force_m_s2: Array | float = GRAVITY_M_S2
    t_prev_s: Array | None = None
    counters: ControllerCounters = field(default_factory=ControllerCounters)
    heave_integral_m_s2: Array | float = 0.0
    """The integral action's command ``K_3 z`` (m/s^2; :class:`companion.control.altitude.IntegralAction`),
    0 with the paper's law."""
