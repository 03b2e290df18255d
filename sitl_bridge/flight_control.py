"""The simulated autopilot's own control loops (the firmware side of the SITL bridge).

* :mod:`sitl_bridge.inner_setpoint`: :class:`InnerSetpoint`, what the loops below track
  (attitude, body-rate feed-forward, thrust, angle boost), and :class:`FlightControlError`;
* :mod:`sitl_bridge.attitude_control`: the inner loops, run at every physics step
  (:class:`AttitudeController`, :class:`ScalarAttitudeController`, :class:`AttitudeGains`:
  PX4's attitude P -> rate PI cascade in physical units, with angle boost);
* :mod:`sitl_bridge.outer_loops`: the outer loops, run every control period
  (:class:`OuterLoops`, :class:`OuterLoopGains`: position hold, land, ArduPilot's
  thrust-as-climb-rate; :func:`attitude_from_acceleration`, :func:`climb_rate_from_thrust`).

Every name is importable from here.

Layouts: the public methods take and return row-major batches (B, ...). The physics-step kernel
:meth:`AttitudeController.moments_cm` works on component-major (n, B) arrays, which is what
:class:`sitl_bridge.world.World` keeps; :class:`ScalarAttitudeController` is the same law on
Python floats for one vehicle (the server's path, 4x faster than NumPy for B = 1).
"""

from __future__ import annotations

from sitl_bridge.attitude_control import (
    AttitudeController,
    AttitudeGains,
    ScalarAttitudeController,
    error_matrix,
)
from sitl_bridge.inner_setpoint import FlightControlError, InnerSetpoint
from sitl_bridge.outer_loops import (
    OuterLoopGains,
    OuterLoops,
    attitude_from_acceleration,
    climb_rate_from_thrust,
)

__all__ = [
    "FlightControlError",
    "InnerSetpoint",
    "AttitudeGains",
    "OuterLoopGains",
    "AttitudeController",
    "ScalarAttitudeController",
    "OuterLoops",
    "climb_rate_from_thrust",
    "attitude_from_acceleration",
    "error_matrix",
]
