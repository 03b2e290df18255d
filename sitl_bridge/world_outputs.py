"""What a simulated world reports: the true vehicle and deck state, the noisy measurements of
the vehicle's and the ship's sensors, and MAVLink's landed-state codes.

Records with a leading batch axis (B, ...), built by :class:`sitl_bridge.world.World`
(:meth:`~sitl_bridge.world.World.truth`, :meth:`~sitl_bridge.world.World.deck_truth`,
:meth:`~sitl_bridge.world.World.measured_vehicle`, :meth:`~sitl_bridge.world.World.measured_deck`,
:attr:`~sitl_bridge.world.World.landed_state`). Re-exported by :mod:`sitl_bridge.world`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["VehicleTruth", "DeckTruth", "VehicleMeasurement", "DeckMeasurement",
           "LANDED_STATE_UNDEFINED", "LANDED_STATE_ON_GROUND", "LANDED_STATE_IN_AIR"]

LANDED_STATE_UNDEFINED = 0
"""MAV_LANDED_STATE_UNDEFINED (reported after a fall into the sea)."""
LANDED_STATE_ON_GROUND = 1
"""MAV_LANDED_STATE_ON_GROUND."""
LANDED_STATE_IN_AIR = 2
"""MAV_LANDED_STATE_IN_AIR (3 taking off and 4 landing are the persona's, from its mode)."""
Array = NDArray[np.float64]


@dataclass(frozen=True)
class VehicleTruth:
    """The vehicle's true state, arrays with a leading batch axis (B, ...).

    ``accel_ned_m_s2`` is the mean acceleration over the last physics step; ``thrust_n`` the
    rotors' total thrust k_l sum w^2; ``tilt_cos`` = cos(phi) cos(theta)."""

    pos_ned_m: Array
    vel_ned_m_s: Array
    accel_ned_m_s2: Array
    q_ned_to_frd: Array
    omega_frd_rad_s: Array
    rotor_speed_rad_s: Array
    thrust_n: Array
    tilt_cos: Array


@dataclass(frozen=True)
class DeckTruth:
    """The pad's true state: position and velocity (B, 3) NED; heave d (up), d', d'' (B,).

    Also (always filled by :meth:`sitl_bridge.world.World.deck_truth`; None only from other
    builders): the pad's acceleration (B, 3) NED, the deck's attitude ``q_ned_to_deck`` (B, 4)
    (the ship's FRD axes; identity for the paper's heave-only deck) and body rates (B, 3) FRD,
    the ship's centre of motion (B, 3), its velocity (B, 3) and heading (B,) rad. In ship mode
    the heave is the pad's own vertical motion (pitch and roll through the lever arm included)."""

    pad_pos_ned_m: Array
    pad_vel_ned_m_s: Array
    heave_m: Array
    heave_rate_m_s: Array
    heave_accel_m_s2: Array
    pad_accel_ned_m_s2: Array | None = None
    q_ned_to_deck: Array | None = None
    deck_omega_frd_rad_s: Array | None = None
    ship_pos_ned_m: Array | None = None
    ship_vel_ned_m_s: Array | None = None
    ship_heading_rad: Array | None = None


@dataclass(frozen=True)
class VehicleMeasurement:
    """What the vehicle's own sensors report: planar position and velocity with noise, the
    vertical channel and the attitude exact (the relative-height noise is on the deck side);
    with ``WorldConfig.estimator_error`` on, position, velocity and attitude also carry the
    autopilot's estimator error (:mod:`sitl_bridge.estimator_error`)."""

    pos_ned_m: Array
    vel_ned_m_s: Array
    q_ned_to_frd: Array
    omega_frd_rad_s: Array


@dataclass(frozen=True)
class DeckMeasurement:
    """What the ship's deck reference unit reports: the pad with the noise of the relative
    measurement (n = E w_n on the pad's height and vertical speed, |n_i| <= E_ii); the deck's
    attitude (B, 4) and body rates (B, 3) as its motion reference unit gives them (exact)."""

    pad_pos_ned_m: Array
    pad_vel_ned_m_s: Array
    q_ned_to_deck: Array | None = None
    deck_omega_frd_rad_s: Array | None = None
    pad_accel_ned_m_s2: Array | None = None
