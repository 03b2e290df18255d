"""The simulated autopilot's own outer loops (every control period, :class:`OuterLoops`).

Outer loops (every control period, :class:`OuterLoops`)
-------------------------------------------------------
What the firmware flies by itself: ``hold_setpoint`` (PX4 AUTO.LOITER / ArduPilot LOITER and the
offboard-loss failsafes: position P -> velocity PI -> acceleration, PX4's MPC_* defaults),
``land_setpoint`` (descend at a fixed speed, default 0.7 m/s = MPC_LAND_SPEED, holding the
horizontal position) and ``climb_rate_setpoint`` (ArduPilot GUIDED_NOGPS with the default
thrust-as-climb-rate, :func:`climb_rate_from_thrust`: attitude as commanded, a vertical-speed PI
loop makes the thrust, with angle boost). An acceleration setpoint ``a`` (NED) becomes the
thrust ``T = m |a - g e3|`` along the body -z axis ``b3 = -(a - g e3) / |a - g e3|`` with the
tilt limited to ``max_tilt_deg`` (vertical thrust first, as PX4's PositionControl) and the
commanded yaw; roll and pitch follow from b3 in the heading frame:
``b' = Rz(psi)^T b3 = (sin(theta) cos(phi), -sin(phi), cos(theta) cos(phi))``.

Re-exported by :mod:`sitl_bridge.flight_control`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.frames import quat_from_euler, quat_normalize, rotation_frd_to_ned
from companion.params import VehicleParams, param
from sitl_bridge.inner_setpoint import FlightControlError, InnerSetpoint

__all__ = ["OuterLoopGains", "OuterLoops", "climb_rate_from_thrust", "attitude_from_acceleration"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class OuterLoopGains:
    """Position / velocity loops of the autopilot's own modes (PX4 MPC_* defaults)."""

    pos_p_1_s: tuple[float, float, float] = param("1/s", default=(0.95, 0.95, 1.0), gt=0.0, length=3,
                                                  doc="MPC_XY_P, MPC_Z_P")
    vel_p_1_s: tuple[float, float, float] = param("1/s", default=(1.8, 1.8, 4.0), gt=0.0, length=3,
                                                  doc="MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC")
    vel_i_1_s2: tuple[float, float, float] = param("1/s^2", default=(0.4, 0.4, 2.0), ge=0.0, length=3,
                                                   doc="MPC_XY_VEL_I_ACC, MPC_Z_VEL_I_ACC")
    vel_integral_limit_m_s2: tuple[float, float, float] = param(
        "m/s^2", default=(6.0, 6.0, 6.0), ge=0.0, length=3, doc="anti-windup clamp of the velocity integral")
    max_speed_xy_m_s: float = param("m/s", default=12.0, gt=0.0, doc="MPC_XY_VEL_MAX")
    max_speed_up_m_s: float = param("m/s", default=3.0, gt=0.0, doc="MPC_Z_VEL_MAX_UP")
    max_speed_down_m_s: float = param("m/s", default=1.5, gt=0.0, doc="MPC_Z_VEL_MAX_DN")
    land_speed_m_s: float = param("m/s", default=0.7, gt=0.0, doc="MPC_LAND_SPEED")
    min_thrust_ratio: float = param("-", default=0.12, ge=0.0, lt=1.0, doc="MPC_THR_MIN of T_max")


def climb_rate_from_thrust(thrust: ArrayLike, speed_up_m_s: float = 2.5, speed_down_m_s: float = 1.5) -> Array:
    """ArduPilot GUIDED_NOGPS default: thrust in [0, 1] as a climb rate (m/s, up positive).

    0.5 holds; above, ``(t - 0.5) * 2 * WPNAV_SPEED_UP``; below, ``-(0.5 - t) * 2 * WPNAV_SPEED_DN``
    (``../shared/docs/flight-stacks.md``; defaults 2.5 and 1.5 m/s)."""
    t = np.clip(np.asarray(thrust, dtype=float), 0.0, 1.0)
    return np.where(t >= 0.5, (t - 0.5) * 2.0 * speed_up_m_s, -(0.5 - t) * 2.0 * speed_down_m_s)


def attitude_from_acceleration(accel_ned_m_s2: ArrayLike, yaw_rad: ArrayLike, params: VehicleParams,
                               min_thrust_ratio: float = 0.12) -> tuple[Array, Array]:
    """(q_sp (B, 4), thrust_n (B,)) that produce the acceleration setpoint (module docstring).

    The specific force ``f = a - g e3`` is kept at least ``min_thrust_ratio`` T_max / m upward,
    its horizontal part limited to ``|f_z| tan(max_tilt)`` and the total to T_max / m (the
    horizontal part is cut first)."""
    a = np.atleast_2d(np.asarray(accel_ned_m_s2, dtype=float))
    yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=float), a.shape[:1])
    m = params.mass_kg
    f_max = params.max_thrust_n / m
    f = a - np.array([0.0, 0.0, GRAVITY_M_S2])
    fz = np.minimum(f[:, 2], -min_thrust_ratio * f_max)  # up (negative z) at least the minimum
    fz = np.maximum(fz, -f_max)
    fxy = f[:, 0:2]
    nxy = np.linalg.norm(fxy, axis=1)
    lim = np.minimum(-fz * math.tan(math.radians(params.max_tilt_deg)), np.sqrt(np.maximum(f_max**2 - fz**2, 0.0)))
    scale = np.where(nxy > lim, lim / np.maximum(nxy, 1e-12), 1.0)
    f = np.concatenate([fxy * scale[:, None], fz[:, None]], axis=1)
    norm = np.linalg.norm(f, axis=1)
    b3 = -f / norm[:, None]
    # body z axis in the heading frame: ned_to_frd(quat_from_euler(0, 0, yaw), b3), the
    # rotation of the heading cached (a hold keeps its heading)
    bh = np.einsum("...ji,...j->...i", _heading_rotation(yaw), b3)
    roll = np.arctan2(-bh[:, 1], np.hypot(bh[:, 0], bh[:, 2]))
    pitch = np.arctan2(bh[:, 0], bh[:, 2])
    return quat_from_euler(roll, pitch, yaw), m * norm


_HEADING_CACHE: dict[tuple[bytes, tuple[int, ...]], Array] = {}


def _heading_rotation(yaw: Array) -> Array:
    """``rotation_frd_to_ned(quat_from_euler(0 yaw, 0 yaw, yaw))`` (read-only; a few cached)."""
    key = (yaw.tobytes(), yaw.shape)
    r = _HEADING_CACHE.get(key)
    if r is None:
        if len(_HEADING_CACHE) >= 16:
            _HEADING_CACHE.clear()
        r = rotation_frd_to_ned(quat_from_euler(0.0 * yaw, 0.0 * yaw, yaw))
        r.setflags(write=False)
        _HEADING_CACHE[key] = r
    return r


class OuterLoops:
    """The autopilot's position, velocity and climb-rate loops for a batch (module docstring).

    Stateful (velocity integrals); call one of the ``*_setpoint`` methods every control period
    with that period ``dt_s`` and the autopilot's estimate of position and velocity. Switching
    between the modes keeps the integrals (bumpless for the wind it has learnt); :meth:`reset`
    zeroes them.
    """

    def __init__(self, params: VehicleParams, batch: int = 1, gains: OuterLoopGains | None = None) -> None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise FlightControlError(f"batch={batch!r} is out of range: expected an integer >= 1")
        self.params = params
        self.gains = gains or OuterLoopGains()
        self.batch = int(batch)
        self.vel_integral_m_s2 = np.zeros((self.batch, 3))
        self.climb_integral_m_s2 = np.zeros(self.batch)

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Zero the integrals (all, or where ``mask``)."""
        if mask is None:
            self.vel_integral_m_s2[:] = 0.0
            self.climb_integral_m_s2[:] = 0.0
        else:
            mk = np.asarray(mask, bool)
            self.vel_integral_m_s2[mk] = 0.0
            self.climb_integral_m_s2[mk] = 0.0

    def _b3(self, v: ArrayLike, name: str) -> Array:
        a = np.asarray(v, dtype=float)
        if self.batch == 1 and a.shape in ((1, 3), (3,)):
            # one vehicle: the same values as the broadcast below, without its overhead
            x, y, z = a.reshape(3).tolist()
            if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
                return a.reshape(1, 3)
        try:
            a = np.broadcast_to(a, (self.batch, 3))
        except ValueError:
            raise FlightControlError(f"{name} has shape {a.shape}: expected (3,) or ({self.batch}, 3)") from None
        if not np.all(np.isfinite(a)):
            raise FlightControlError(f"{name} has non-finite values: expected finite numbers")
        return a

    def _b1(self, v: ArrayLike, name: str) -> Array:
        a = np.asarray(v, dtype=float)
        try:
            a = np.broadcast_to(a, (self.batch,))
        except ValueError:
            raise FlightControlError(f"{name} has shape {a.shape}: expected () or ({self.batch},)") from None
        if not np.all(np.isfinite(a)):
            raise FlightControlError(f"{name} has non-finite values: expected finite numbers")
        return a

    @staticmethod
    def _dt(dt_s: float) -> float:
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
            raise FlightControlError(f"dt_s={dt_s!r} is out of range: expected 0 < dt_s <= 1 s")
        return float(dt_s)

    def _velocity_loop(self, vel_sp: Array, vel: Array, dt: float) -> Array:
        g = self.gains
        err = vel_sp - vel
        lim = np.array(g.vel_integral_limit_m_s2)
        self.vel_integral_m_s2 = np.clip(self.vel_integral_m_s2 + np.array(g.vel_i_1_s2) * err * dt, -lim, lim)
        return np.array(g.vel_p_1_s) * err + self.vel_integral_m_s2

    def _limit_velocity(self, vel_sp: Array) -> Array:
        g = self.gains
        if vel_sp.shape == (1, 3):  # one vehicle on floats: the same operations (norm of two
            # components = sqrt(x x + y y), np.clip = min(max()) for finite values)
            vx, vy, vz1 = vel_sp[0].tolist()
            n1 = math.sqrt(vx * vx + vy * vy)
            k = g.max_speed_xy_m_s / (n1 if n1 > 1e-12 else 1e-12) if n1 > g.max_speed_xy_m_s else 1.0
            if math.isfinite(vz1):
                vz1 = min(max(vz1, -g.max_speed_up_m_s), g.max_speed_down_m_s)
                return np.array([[vx * k, vy * k, vz1]])
        vxy = vel_sp[:, 0:2]
        n = np.linalg.norm(vxy, axis=1)
        s = np.where(n > g.max_speed_xy_m_s, g.max_speed_xy_m_s / np.maximum(n, 1e-12), 1.0)
        vz = np.clip(vel_sp[:, 2], -g.max_speed_up_m_s, g.max_speed_down_m_s)
        return np.concatenate([vxy * s[:, None], vz[:, None]], axis=1)

    def _to_setpoint(self, acc: Array, yaw: Array) -> InnerSetpoint:
        q, t = attitude_from_acceleration(acc, yaw, self.params, self.gains.min_thrust_ratio)
        return InnerSetpoint(q, np.zeros((self.batch, 3)), t, np.zeros(self.batch, dtype=bool))

    def hold_setpoint(self, pos_ned_m: ArrayLike, vel_ned_m_s: ArrayLike, target_pos_ned_m: ArrayLike,
                      yaw_rad: ArrayLike, dt_s: float,
                      target_vel_ned_m_s: ArrayLike = (0.0, 0.0, 0.0)) -> InnerSetpoint:
        """Position and altitude hold at ``target_pos_ned_m`` (B, 3) with heading ``yaw_rad`` (B,),
        the target moving at ``target_vel_ned_m_s`` (B, 3) (a trajectory; zero for a hold).

        ``vel_sp = K_pos (target - pos) + v_target`` (speed-limited), ``a = K_vel (vel_sp - vel) + I``."""
        dt = self._dt(dt_s)
        pos, vel = self._b3(pos_ned_m, "pos_ned_m"), self._b3(vel_ned_m_s, "vel_ned_m_s")
        tgt = self._b3(target_pos_ned_m, "target_pos_ned_m")
        tgt_vel = self._b3(target_vel_ned_m_s, "target_vel_ned_m_s")
        yaw = self._b1(yaw_rad, "yaw_rad")
        vel_sp = self._limit_velocity(np.array(self.gains.pos_p_1_s) * (tgt - pos) + tgt_vel)
        return self._to_setpoint(self._velocity_loop(vel_sp, vel, dt), yaw)

    def land_setpoint(self, pos_ned_m: ArrayLike, vel_ned_m_s: ArrayLike, hold_pos_ned_m: ArrayLike,
                      yaw_rad: ArrayLike, dt_s: float, descent_speed_m_s: float | None = None) -> InnerSetpoint:
        """Descend at ``descent_speed_m_s`` (default MPC_LAND_SPEED 0.7 m/s) holding the
        horizontal position of ``hold_pos_ned_m`` (its z is ignored)."""
        dt = self._dt(dt_s)
        pos, vel = self._b3(pos_ned_m, "pos_ned_m"), self._b3(vel_ned_m_s, "vel_ned_m_s")
        tgt = self._b3(hold_pos_ned_m, "hold_pos_ned_m")
        yaw = self._b1(yaw_rad, "yaw_rad")
        speed = self.gains.land_speed_m_s if descent_speed_m_s is None else float(descent_speed_m_s)
        if not (math.isfinite(speed) and 0.0 < speed <= 10.0):
            raise FlightControlError(f"descent_speed_m_s={descent_speed_m_s!r} is out of range: expected 0 < speed <= 10 m/s")
        vel_sp = np.array(self.gains.pos_p_1_s) * (tgt - pos)
        vel_sp[:, 2] = speed
        vel_sp = self._limit_velocity(vel_sp)
        vel_sp[:, 2] = speed
        return self._to_setpoint(self._velocity_loop(vel_sp, vel, dt), yaw)

    def climb_rate_setpoint(self, q_sp_ned_to_frd: ArrayLike, climb_rate_m_s: ArrayLike,
                            vel_ned_m_s: ArrayLike, dt_s: float,
                            body_rate_ff_frd_rad_s: ArrayLike = (0.0, 0.0, 0.0)) -> InnerSetpoint:
        """ArduPilot's attitude + climb rate (``climb_rate_m_s`` up positive, see
        :func:`climb_rate_from_thrust`): the commanded attitude, and the thrust of a vertical-speed
        PI loop ``m (g + K (c - h') + I)`` with angle boost on."""
        dt = self._dt(dt_s)
        q = np.asarray(q_sp_ned_to_frd, dtype=float)
        q = quat_normalize(np.broadcast_to(q, (self.batch, 4)))
        c = self._b1(climb_rate_m_s, "climb_rate_m_s")
        vel = self._b3(vel_ned_m_s, "vel_ned_m_s")
        g = self.gains
        err = c - (-vel[:, 2])
        lim = g.vel_integral_limit_m_s2[2]
        self.climb_integral_m_s2 = np.clip(self.climb_integral_m_s2 + g.vel_i_1_s2[2] * err * dt, -lim, lim)
        a_up = g.vel_p_1_s[2] * err + self.climb_integral_m_s2
        t = np.clip(self.params.mass_kg * (GRAVITY_M_S2 + a_up), 0.0, self.params.max_thrust_n)
        ff = np.array(np.broadcast_to(np.asarray(body_rate_ff_frd_rad_s, float), (self.batch, 3)))
        return InnerSetpoint(np.array(q), ff, t, np.ones(self.batch, dtype=bool))
