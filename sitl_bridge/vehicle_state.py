"""The vehicle's state vector: its layout, the model's error type and the standard start states.

State: a flat array ``(B, 17)`` (or ``(17,)`` for one vehicle)::

    [0:3] pos_ned_m  [3:6] vel_ned_m_s  [6:10] q_ned_to_frd (w, x, y, z)
    [10:13] omega_frd_rad_s  [13:17] rotor_speed_rad_s (PX4 motor order)

:func:`hover_state` and :func:`rest_state` build level states (rotors at the hover speed, or
stopped). Re-exported by :mod:`sitl_bridge.vehicle`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.errors import ShipLandingError
from companion.params import VehicleParams

__all__ = ["STATE_SIZE", "POS", "VEL", "QUAT", "OMEGA", "ROTOR", "VehicleModelError",
           "hover_state", "rest_state"]

STATE_SIZE = 17
"""Length of the flat state vector."""
POS = slice(0, 3)
"""pos_ned_m (m) in the state vector."""
VEL = slice(3, 6)
"""vel_ned_m_s (m/s)."""
QUAT = slice(6, 10)
"""q_ned_to_frd (w, x, y, z)."""
OMEGA = slice(10, 13)
"""omega_frd_rad_s (rad/s)."""
ROTOR = slice(13, 17)
"""rotor_speed_rad_s (rad/s), PX4 motor order."""

Array = NDArray[np.float64]


class VehicleModelError(ShipLandingError, ValueError):
    """Bad input to the vehicle model (shape, time step): the message names it and the range."""



def hover_state(params: VehicleParams, pos_ned_m: ArrayLike = (0.0, 0.0, -10.0),
                batch: int | None = None, vel_ned_m_s: ArrayLike = (0.0, 0.0, 0.0),
                yaw_rad: float = 0.0) -> Array:
    """A level state at ``pos_ned_m`` with every rotor at the hover speed sqrt(m g / (4 k_l)).

    Shape (17,) for ``batch=None`` or (B, 17) (``pos_ned_m`` may be (B, 3))."""
    b = 1 if batch is None else int(batch)
    x = np.zeros((b, STATE_SIZE))
    x[:, POS] = np.broadcast_to(np.asarray(pos_ned_m, float), (b, 3))
    x[:, VEL] = np.broadcast_to(np.asarray(vel_ned_m_s, float), (b, 3))
    x[:, 6] = math.cos(0.5 * yaw_rad)
    x[:, 9] = math.sin(0.5 * yaw_rad)
    x[:, ROTOR] = params.hover_rotor_speed_rad_s
    return x[0] if batch is None else x


def rest_state(params: VehicleParams, pos_ned_m: ArrayLike, batch: int | None = None,
               yaw_rad: float = 0.0) -> Array:
    """A level state at rest at ``pos_ned_m`` with the rotors stopped (shapes as :func:`hover_state`)."""
    x = hover_state(params, pos_ned_m, batch, yaw_rad=yaw_rad)
    x[..., ROTOR] = 0.0
    return x
