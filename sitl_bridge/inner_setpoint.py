"""The inner setpoint of the simulated autopilot (:class:`InnerSetpoint`) and its error type.

What the companion's SET_ATTITUDE_TARGET (or the autopilot's own outer loops,
:mod:`sitl_bridge.outer_loops`) hands to the attitude / rate loop
(:mod:`sitl_bridge.attitude_control`) and :meth:`sitl_bridge.world.World.step` holds over a number
of physics steps. Re-exported by :mod:`sitl_bridge.flight_control`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.errors import ShipLandingError
from companion.frames import IDENTITY_QUAT, quat_from_euler

__all__ = ["FlightControlError", "InnerSetpoint"]

Array = NDArray[np.float64]


class FlightControlError(ShipLandingError, ValueError):
    """Bad input to the simulated autopilot's loops: the message names the value and its range."""


@dataclass
class InnerSetpoint:
    """What the attitude controller tracks, held over a number of physics steps.

    Attributes:
        q_sp_ned_to_frd: (B, 4) attitude setpoint (w, x, y, z), unit.
        body_rate_ff_frd_rad_s: (B, 3) body-rate feed-forward (rad/s, FRD).
        thrust_n: (B,) total thrust (N) before the angle boost.
        angle_boost: (B,) bool: divide the thrust by the current tilt cosine (ArduPilot).
    """

    q_sp_ned_to_frd: Array
    body_rate_ff_frd_rad_s: Array
    thrust_n: Array
    angle_boost: NDArray[np.bool_]

    @classmethod
    def make(cls, batch: int = 1, q_sp_ned_to_frd: ArrayLike = IDENTITY_QUAT,
             body_rate_ff_frd_rad_s: ArrayLike = (0.0, 0.0, 0.0), thrust_n: ArrayLike = 0.0,
             angle_boost: ArrayLike = False) -> InnerSetpoint:
        """Broadcast the given values to a batch of ``batch`` (copies; validated)."""
        b = int(batch)
        if b == 1:  # one vehicle: the values as given, reshaped (the same arrays as broadcast)
            q = np.array(q_sp_ned_to_frd, float)
            w = np.array(body_rate_ff_frd_rad_s, float)
            t = np.array(thrust_n, float)
            a = np.array(angle_boost, bool)
            if q.shape == (4,) and w.shape == (3,) and t.shape == () and a.shape == ():
                sp = cls(q.reshape(1, 4), w.reshape(1, 3), t.reshape(1), a.reshape(1))
                sp.validate(1)
                return sp
        sp = cls(
            np.array(np.broadcast_to(np.asarray(q_sp_ned_to_frd, float), (b, 4))),
            np.array(np.broadcast_to(np.asarray(body_rate_ff_frd_rad_s, float), (b, 3))),
            np.array(np.broadcast_to(np.asarray(thrust_n, float), (b,))),
            np.array(np.broadcast_to(np.asarray(angle_boost, bool), (b,))),
        )
        sp.validate(b)
        return sp

    @classmethod
    def level(cls, batch: int = 1, thrust_n: ArrayLike = 0.0, yaw_rad: ArrayLike = 0.0) -> InnerSetpoint:
        """Level attitude at ``yaw_rad`` with ``thrust_n``, no feed-forward, no boost."""
        y = np.broadcast_to(np.asarray(yaw_rad, float), (int(batch),))
        return cls.make(batch, quat_from_euler(0.0 * y, 0.0 * y, y), thrust_n=thrust_n)

    @property
    def batch(self) -> int:
        return int(self.thrust_n.shape[0])

    def validate(self, batch: int) -> None:
        """Raise :class:`FlightControlError` unless the shapes match ``batch`` and values are finite."""
        shapes = (("q_sp_ned_to_frd", (batch, 4)), ("body_rate_ff_frd_rad_s", (batch, 3)),
                  ("thrust_n", (batch,)), ("angle_boost", (batch,)))
        for name, shp in shapes:
            v = getattr(self, name)
            if not isinstance(v, np.ndarray) or v.shape != shp:
                raise FlightControlError(f"InnerSetpoint.{name} has shape {np.shape(v)}: expected {shp} (a numpy array)")
        q = self.q_sp_ned_to_frd
        total = float(q.sum()) + float(self.body_rate_ff_frd_rad_s.sum()) + float(self.thrust_n.sum())
        if not math.isfinite(total):
            for name, _ in shapes[:3]:
                if not np.all(np.isfinite(getattr(self, name))):
                    raise FlightControlError(f"InnerSetpoint.{name} has non-finite values: expected finite numbers")
        if batch == 1:  # one vehicle on floats; numpy's check only near the threshold
            q0, q1, q2, q3 = q[0].tolist()
            d = abs(math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3) - 1.0)
            if abs(d - 1e-3) > 1e-9 and float(self.thrust_n[0]) >= 0.0:
                if d < 1e-3:
                    return
        n = np.sqrt(np.einsum("ij,ij->i", q, q))
        if np.any(np.abs(n - 1.0) > 1e-3):
            raise FlightControlError(f"InnerSetpoint.q_sp_ned_to_frd has norm {n.min():.6g}..{n.max():.6g}: expected unit quaternions (within 1e-3)")
        if np.any(self.thrust_n < 0.0):
            raise FlightControlError("InnerSetpoint.thrust_n has negative values: expected thrust >= 0 N")

