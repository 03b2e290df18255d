"""What the endpoint needs from the world and the autopilot's own controllers: the plant.

:class:`Plant` is the protocol the server drives (the vehicle as the autopilot estimates it, the
deck as the ship's reference unit measures it, the persona's demand applied, the physics
stepped); :class:`WorldPlant` adapts :class:`sitl_bridge.world.World` (batch 1) with the
autopilot's outer loops of :mod:`sitl_bridge.flight_control`. Tests substitute small plants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from companion.errors import ConfigError
from companion.params import VehicleParams
from sitl_bridge.personas import Demand, DemandKind, VehicleView


@dataclass(frozen=True)
class DeckSample:
    """The landing pad as the ship's deck reference unit reports it (local NED of the vehicle).

    ``quality`` 0-100 (0: invalid); ``pos_var_m2`` / ``vel_var_m2_s2`` NaN when unknown.
    """

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    q_ned_to_frd: np.ndarray
    omega_frd_rad_s: np.ndarray
    quality: int = 100
    pos_var_m2: float = math.nan
    vel_var_m2_s2: float = math.nan
    accel_ned_m_s2: np.ndarray | None = None


class Plant(Protocol):
    """The world with the autopilot's controllers, for one vehicle (see :class:`WorldPlant`)."""

    physics_dt_s: float

    @property
    def time_s(self) -> float: ...

    def vehicle_view(self) -> VehicleView:
        """The autopilot's estimate of its vehicle (with its last thrust command)."""

    def deck_sample(self) -> DeckSample:
        """The deck reference unit's measurement of the pad."""

    def apply(self, demand: Demand, armed: bool) -> None:
        """Turn the persona's demand into the inner setpoint held until the next call."""

    def step(self, n_steps: int) -> None:
        """Advance the physics ``n_steps`` steps under the held inner setpoint."""

    def attitude_target(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(q_sp, body-rate feed-forward, thrust / T_max) the attitude controller tracks."""


class WorldPlant:
    """:class:`sitl_bridge.world.World` (batch 1) with the autopilot's outer loops, as a :class:`Plant`.

    The persona's :class:`Demand` becomes the world's :class:`InnerSetpoint`:

    * DISARMED / IDLE: level at the held heading, thrust 0 (rotors stopped / at idle);
    * ATTITUDE_THRUST: the attitude, feed-forward and ``thrust_n`` as given, ``angle_boost`` as
      the persona says (the world divides by the tilt cosine itself);
    * HOLD, LAND, ATTITUDE_CLIMB: :class:`sitl_bridge.flight_control.OuterLoops`
      (``hold_setpoint``, ``land_setpoint``, ``climb_rate_setpoint``) re-evaluated at
      ``outer_rate_hz`` (default 50 Hz, the rate of PX4's position controller) and whenever the
      demand changes, with ``dt`` the time since the last evaluation.

    The autopilot's estimate (:meth:`vehicle_view`) is ``World.measured_vehicle()``; the deck
    sample is ``World.measured_deck()`` (the deck's attitude and body rates: identity and zero
    for the paper's heave-only deck; covariance unknown, quality 100).
    """

    def __init__(self, world: Any, outer_rate_hz: float = 50.0, outer_loops: Any = None) -> None:
        from sitl_bridge.flight_control import OuterLoops

        if not (math.isfinite(outer_rate_hz) and 1.0 <= outer_rate_hz <= 1000.0):
            raise ConfigError(f"outer-loop rate {outer_rate_hz!r}: expected a number in 1..1000 (Hz)")
        if getattr(world, "batch", 1) != 1:
            raise ConfigError(f"world batch {world.batch}: expected 1 (one vehicle per server)")
        self.world = world
        self.vehicle: VehicleParams = world.vehicle
        self.physics_dt_s = float(world.dt_s)
        self.outer = outer_loops or OuterLoops(self.vehicle, 1)
        self._outer_steps = max(1, int(round(1.0 / (outer_rate_hz * self.physics_dt_s))))
        self._sp = world.setpoint
        self._demand: Demand | None = None
        self._outer_k: int | None = None
        self._armed: bool | None = None
        self._identity = np.array([1.0, 0.0, 0.0, 0.0])

    @property
    def time_s(self) -> float:
        return float(self.world.time_s)

    @property
    def setpoint(self) -> Any:
        return self._sp

    def vehicle_view(self) -> VehicleView:
        m = self.world.measured_vehicle()
        return VehicleView(m.pos_ned_m[0], m.vel_ned_m_s[0], m.q_ned_to_frd[0],
                           m.omega_frd_rad_s[0],
                           float(self._sp.thrust_n[0]) / self.vehicle.max_thrust_n)

    def deck_sample(self) -> DeckSample:
        d = self.world.measured_deck()
        q = self._identity if getattr(d, "q_ned_to_deck", None) is None else d.q_ned_to_deck[0]
        w = np.zeros(3) if getattr(d, "deck_omega_frd_rad_s", None) is None else d.deck_omega_frd_rad_s[0]
        acc = getattr(d, "pad_accel_ned_m_s2", None)
        return DeckSample(d.pad_pos_ned_m[0], d.pad_vel_ned_m_s[0], q, w,
                          accel_ned_m_s2=None if acc is None else acc[0])

    def apply(self, demand: Demand, armed: bool) -> None:
        from sitl_bridge.flight_control import InnerSetpoint

        w = self.world
        if armed != self._armed:
            w.set_armed(np.array([armed]))
            if not armed:
                self.outer.reset()
            self._armed = armed
        k = int(w.steps)
        kind = demand.kind
        needs_outer = kind in (DemandKind.HOLD, DemandKind.LAND, DemandKind.ATTITUDE_CLIMB)
        if demand == self._demand and (not needs_outer or (
                self._outer_k is not None and k - self._outer_k < self._outer_steps)):
            return
        self._demand = demand
        if kind in (DemandKind.DISARMED, DemandKind.IDLE):
            self._sp = InnerSetpoint.make(1, demand.q_sp_ned_to_frd, thrust_n=0.0)
            return
        if kind is DemandKind.ATTITUDE_THRUST:
            self._sp = InnerSetpoint.make(1, demand.q_sp_ned_to_frd, demand.body_rate_ff_frd_rad_s,
                                          max(0.0, demand.thrust_n), demand.angle_boost)
            return
        last = self._outer_k
        dt_steps = self._outer_steps if last is None else min(max(k - last, 1), 2 * self._outer_steps)
        dt = dt_steps * self.physics_dt_s
        self._outer_k = k
        m = w.measured_vehicle()
        pos, vel = m.pos_ned_m, m.vel_ned_m_s
        if kind is DemandKind.HOLD:
            self._sp = self.outer.hold_setpoint(pos, vel, demand.hold_pos_ned_m, demand.yaw_rad, dt,
                                                demand.hold_vel_ned_m_s)
        elif kind is DemandKind.LAND:
            self._sp = self.outer.land_setpoint(pos, vel, demand.hold_pos_ned_m, demand.yaw_rad, dt,
                                                demand.descent_speed_m_s)
        else:
            sp = self.outer.climb_rate_setpoint(demand.q_sp_ned_to_frd, demand.climb_rate_m_s, vel,
                                                dt, demand.body_rate_ff_frd_rad_s)
            sp.angle_boost[:] = demand.angle_boost
            self._sp = sp

    def step(self, n_steps: int) -> None:
        self.world.step(self._sp, int(n_steps))

    def attitude_target(self) -> tuple[np.ndarray, np.ndarray, float]:
        sp = self._sp
        return sp.q_sp_ned_to_frd[0], sp.body_rate_ff_frd_rad_s[0], \
            float(sp.thrust_n[0]) / self.vehicle.max_thrust_n


__all__ = ["DeckSample", "Plant", "WorldPlant"]
