"""What the autopilot and the ship send: the telemetry streams and the messages sent on request.

:class:`Telemetry` encodes every outgoing message of the endpoint from the plant and the persona
(``docs/world.md``, "Telemetry and commands"): timestamps are simulation time
(``time_boot_ms = t // 1 ms``, ``time_usec = t`` in µs, TIMESYNC in ns); the streams due at the
same step go out in the order of :data:`sitl_bridge.systems.STREAM_ORDER` with the ship's
HEARTBEAT and deck ODOMETRY just before ATTITUDE_QUATERNION and LOCAL_POSITION_NED (the lockstep
frame: deck ODOMETRY, ATTITUDE_QUATERNION, LOCAL_POSITION_NED last).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.frames import euler_from_quat, geodetic_from_ned, ned_to_frd
from companion.mav import mavlink2
from sitl_bridge import fastpack as FP
from sitl_bridge.endpoint import EndpointState
from sitl_bridge.fastpack import fast_ok, send_fast
from sitl_bridge.personas import AutopilotType
from sitl_bridge.systems import SHIP_STREAMS, STREAM_ORDER, Stream

M = mavlink2
UINT32 = 2**32


def q_tuple(q: Any) -> tuple[float, float, float, float]:
    """A quaternion (w, x, y, z) as four Python floats."""
    a = np.asarray(q, dtype=float).reshape(-1)
    w, x, y, z = a[:4].tolist()
    return (w, x, y, z)


def _floats(a: Any) -> list[float]:
    """A vector's entries as Python floats (``float(a_i)`` each; ``tolist`` for an array)."""
    if isinstance(a, np.ndarray):
        out: list[float] = a.tolist()
        return out
    return [float(v) for v in a]


_NAN_COV = (math.nan,) + (0.0,) * 20
"""The autopilot's ODOMETRY covariances: unknown (NaN first: the whole matrix unknown)."""
_ZERO20 = (0.0,) * 20

_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_AHRS)
"""SYS_STATUS: the sensors present, enabled and healthy."""


class Telemetry:
    """The encoders of the endpoint's outgoing messages (one per server).

    ``server`` is what they read of the endpoint (:class:`sitl_bridge.endpoint.EndpointState`,
    in practice the :class:`sitl_bridge.server.SitlServer`)."""

    def __init__(self, server: EndpointState) -> None:
        self.server = server
        self._origin_sent = False  # ArduPilot: GPS_GLOBAL_ORIGIN once, when its origin is set

    def sim_ns(self) -> int:
        """Simulation time in ns for TIMESYNC (never 0: 0 marks a request)."""
        return max(1, self.server.time_us * 1000)

    # -- the schedule ----------------------------------------------------------------------------
    def send_due(self, now_us: int) -> int | None:
        """Send every stream due at ``now_us``; return the LPN frame time (ms) if one went out."""
        s = self.server
        ap, ship = s.ap, s.ship
        if ap is None or ship is None:
            return None
        ap_due = {st.name for st in ap.due(now_us)}
        ship_due = {st.name for st in ship.due(now_us)}
        if not self._origin_sent and s.persona.autopilot_type is not AutopilotType.PX4 and ap_due:
            self._origin_sent = True
            self.send_stream("GPS_GLOBAL_ORIGIN", now_us)
        if not ap_due and not ship_due:  # an event of the controller or a link alone
            return None
        return self.send_streams(ap_due, ship_due, now_us, advance=True)

    def send_streams(self, ap_names: set[str], ship_names: set[str], now_us: int,
                     advance: bool = False) -> int | None:
        """Send the named streams of the autopilot and the ship in the schedule's order (the
        ship's HEARTBEAT and deck ODOMETRY just before ATTITUDE_QUATERNION and
        LOCAL_POSITION_NED); with ``advance`` schedule their next instants. Without it this is a
        repetition of the instant ``now_us`` (lockstep's hold at the start re-sends the start
        instant's telemetry this way; the deck noise is drawn once per physics step, so a
        repetition sends the same values). Returns the LPN frame time (ms) if one went out."""
        s = self.server
        ap, ship = s.ap, s.ship
        if ap is None or ship is None:
            return None
        frame: int | None = None
        for name in STREAM_ORDER:
            if name == "ATTITUDE_QUATERNION":
                # the ship's messages go before the vehicle's frame (deck ODOMETRY, ATT_Q, LPN)
                for sname in SHIP_STREAMS:
                    if sname in ship_names:
                        self.send_ship_stream(sname)
                        if advance:
                            self.advance(ship.streams[sname], now_us)
            if name in ap_names:
                self.send_stream(name, now_us)
                if advance:
                    self.advance(ap.streams[name], now_us)
                if name == "LOCAL_POSITION_NED":
                    frame = now_us // 1000
        return frame

    @staticmethod
    def advance(stream: Stream, now_us: int) -> None:
        stream.advance(now_us)

    # -- the autopilot's streams -----------------------------------------------------------------
    def send_stream(self, name: str, now_us: int) -> None:
        s = self.server
        ap = s.ap
        if ap is None:
            return
        ms = (now_us // 1000) % UINT32
        mav = ap.mav
        fast = fast_ok(mav)  # else pymavlink's path (signing): the same fields, the same bytes
        if name == "LOCAL_POSITION_NED":
            v = s.vehicle_view()
            x, y, z = _floats(v.pos_ned_m)
            vx, vy, vz = _floats(v.vel_ned_m_s)
            if fast:
                send_fast(mav, FP.LOCAL_POSITION_NED, ms, x, y, z, vx, vy, vz)
            else:
                ap.send(M.MAVLink_local_position_ned_message(ms, x, y, z, vx, vy, vz))
        elif name == "ATTITUDE_QUATERNION":
            v = s.vehicle_view()
            q = q_tuple(v.q_ned_to_frd)
            w0, w1, w2 = _floats(v.omega_frd_rad_s)
            if fast:
                send_fast(mav, FP.ATTITUDE_QUATERNION, ms, *q, w0, w1, w2, 0.0, 0.0, 0.0, 0.0)
            else:
                ap.send(M.MAVLink_attitude_quaternion_message(ms, *q, w0, w1, w2,
                                                              (0.0, 0.0, 0.0, 0.0)))
        elif name == "ATTITUDE":
            v = s.vehicle_view()
            roll, pitch, yaw = (float(a) for a in euler_from_quat(v.q_ned_to_frd))
            w0, w1, w2 = _floats(v.omega_frd_rad_s)
            if fast:
                send_fast(mav, FP.ATTITUDE, ms, roll, pitch, yaw, w0, w1, w2)
            else:
                ap.send(M.MAVLink_attitude_message(ms, roll, pitch, yaw, w0, w1, w2))
        elif name == "ODOMETRY":
            v = s.vehicle_view()
            vb0, vb1, vb2 = _floats(ned_to_frd(v.q_ned_to_frd, v.vel_ned_m_s))
            x, y, z = _floats(v.pos_ned_m)
            q = q_tuple(v.q_ned_to_frd)
            w0, w1, w2 = _floats(v.omega_frd_rad_s)
            if fast:
                send_fast(mav, FP.ODOMETRY, now_us, x, y, z, *q, vb0, vb1, vb2, w0, w1, w2,
                          *_NAN_COV, *_NAN_COV, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, 0,
                          M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)
            else:
                cov = list(_NAN_COV)
                ap.send(M.MAVLink_odometry_message(
                    now_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, x, y, z, q, vb0, vb1,
                    vb2, w0, w1, w2, cov, cov, 0, M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100))
        elif name == "HEARTBEAT":
            p = s.persona
            if fast:
                send_fast(mav, FP.HEARTBEAT, p.custom_mode, M.MAV_TYPE_QUADROTOR, p.mav_autopilot,
                          p.base_mode, p.system_status, 3)
            else:
                ap.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, p.mav_autopilot,
                                                    p.base_mode, p.custom_mode, p.system_status, 3))
        elif name == "SYS_STATUS":
            sensors = _SENSORS
            errors = s.counters.rejected_total()
            total = max(1, s.counters.get("rx_datagrams"))
            drop = min(10000, int(10000 * errors / total))
            errs = min(errors, 65535)
            # no battery model: a full 4S pack, current and remaining unknown-free nominal values
            if fast:
                send_fast(mav, FP.SYS_STATUS, sensors, sensors, sensors, 100, 16200, -1, drop,
                          errs, 0, 0, 0, 0, 100, 0, 0, 0)
            else:
                ap.send(M.MAVLink_sys_status_message(sensors, sensors, sensors, 100, 16200, -1,
                                                     100, drop, errs, 0, 0, 0, 0))
        elif name == "EXTENDED_SYS_STATE":
            landed = s.persona.landed_state
            if fast:
                send_fast(mav, FP.EXTENDED_SYS_STATE, M.MAV_VTOL_STATE_UNDEFINED, landed)
            else:
                ap.send(M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed))
        elif name == "TIMESYNC":
            if fast:
                send_fast(mav, FP.TIMESYNC, 0, self.sim_ns())
            else:
                ap.send(M.MAVLink_timesync_message(0, self.sim_ns()))
        elif name == "GLOBAL_POSITION_INT":
            v = s.vehicle_view()
            yaw = float(euler_from_quat(v.q_ned_to_frd)[2])
            fields = self._global_position_int_fields(ms, v.pos_ned_m, v.vel_ned_m_s, yaw)
            if fast:
                send_fast(mav, FP.GLOBAL_POSITION_INT, *fields)
            else:
                ap.send(M.MAVLink_global_position_int_message(*fields))
        elif name == "GPS_GLOBAL_ORIGIN":
            cfg = s.config
            ap.send(M.MAVLink_gps_global_origin_message(
                int(round(cfg.home_lat_deg * 1e7)), int(round(cfg.home_lon_deg * 1e7)),
                int(round(cfg.home_alt_m * 1000)), now_us))
        elif name == "ATTITUDE_TARGET":
            q_sp, rates, thrust = s.plant.attitude_target()
            q = q_tuple(q_sp)
            r0, r1, r2 = (float(rates[0]), float(rates[1]), float(rates[2]))
            th = float(thrust)
            if fast:
                send_fast(mav, FP.ATTITUDE_TARGET, ms, *q, r0, r1, r2, th, 0)
            else:
                ap.send(M.MAVLink_attitude_target_message(ms, 0, q, r0, r1, r2, th))

    # -- the ship --------------------------------------------------------------------------------
    def send_ship_stream(self, name: str) -> None:
        ship = self.server.ship
        if ship is None:
            return
        if name == "HEARTBEAT":
            if fast_ok(ship.mav):
                send_fast(ship.mav, FP.HEARTBEAT, 0, M.MAV_TYPE_SURFACE_BOAT,
                          M.MAV_AUTOPILOT_INVALID, 0, M.MAV_STATE_ACTIVE, 3)
            else:
                ship.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_SURFACE_BOAT,
                                                      M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      M.MAV_STATE_ACTIVE, 3))
        elif name == "ODOMETRY":
            self.send_ship_odometry()
        elif name in ("GLOBAL_POSITION_INT", "ATTITUDE", "FOLLOW_TARGET"):
            self.send_ship_beacon(name)

    def _global_position_int(self, ms: int, pos_ned_m: Any, vel_ned_m_s: Any, yaw_rad: float) -> Any:
        """GLOBAL_POSITION_INT of a local NED position and velocity: WGS-84 lat/lon (degE7) and
        altitude (mm AMSL) of the origin ``home_lat_deg, home_lon_deg, home_alt_m`` plus the
        position (companion.frames.geodetic_from_ned), relative_alt above home, cm/s, hdg cdeg."""
        return M.MAVLink_global_position_int_message(
            *self._global_position_int_fields(ms, pos_ned_m, vel_ned_m_s, yaw_rad))

    def _global_position_int_fields(self, ms: int, pos_ned_m: Any, vel_ned_m_s: Any,
                                    yaw_rad: float) -> tuple[int, ...]:
        """The fields of :meth:`_global_position_int` in wire order (= constructor order)."""
        s = self.server
        cfg = s.config
        lat, lon, alt = geodetic_from_ned(np.asarray(pos_ned_m, float)[:3], cfg.home_lat_deg,
                                          cfg.home_lon_deg, cfg.home_alt_m)
        home_alt_m = cfg.home_alt_m - float(s.home_ned_m[2])
        vx, vy, vz = (int(max(-32767, min(32767, round(100.0 * float(c))))) for c in vel_ned_m_s[:3])
        hdg = int(round(math.degrees(yaw_rad) * 100.0)) % 36000
        return (ms, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                int(round(float(alt) * 1000)), int(round((float(alt) - home_alt_m) * 1000)),
                vx, vy, vz, hdg)

    def send_ship_beacon(self, name: str) -> None:
        """The ship's beacon (docs/mavlink.md): the pad's GLOBAL_POSITION_INT (hdg = the ship's
        heading), the deck's ATTITUDE, and FOLLOW_TARGET (position, velocity, acceleration,
        attitude and rates: est_capabilities 0b1111), as ArduPilot's AP_Follow reads them."""
        s = self.server
        ship = s.ship
        if ship is None:
            return
        d = s.plant.deck_sample()
        ms = (s.time_us // 1000) % UINT32
        roll, pitch, yaw = (float(a) for a in euler_from_quat(d.q_ned_to_frd))
        w0, w1, w2 = (float(a) for a in d.omega_frd_rad_s[:3])
        if name == "GLOBAL_POSITION_INT":
            ship.send(self._global_position_int(ms, d.pos_ned_m, d.vel_ned_m_s, yaw))
        elif name == "ATTITUDE":
            ship.send(M.MAVLink_attitude_message(ms, roll, pitch, yaw, w0, w1, w2))
        else:
            cfg = s.config
            lat, lon, alt = geodetic_from_ned(np.asarray(d.pos_ned_m, float)[:3], cfg.home_lat_deg,
                                              cfg.home_lon_deg, cfg.home_alt_m)
            acc = d.accel_ned_m_s2 if d.accel_ned_m_s2 is not None else np.zeros(3)
            ship.send(M.MAVLink_follow_target_message(
                s.time_us // 1000, 0b1111, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                float(alt), [float(a) for a in d.vel_ned_m_s[:3]], [float(a) for a in acc[:3]],
                list(q_tuple(d.q_ned_to_frd)), [w0, w1, w2], [math.nan] * 3, 0))

    def send_ship_odometry(self) -> None:
        """The pad as ODOMETRY (docs/mavlink.md): LOCAL_NED position and velocity, deck q."""
        s = self.server
        ship = s.ship
        if ship is None:
            return
        d = s.plant.deck_sample()
        pvar, vvar = float(d.pos_var_m2), float(d.vel_var_m2_s2)
        x, y, z = (float(a) for a in d.pos_ned_m[:3])
        vx, vy, vz = (float(a) for a in d.vel_ned_m_s[:3])
        w = d.omega_frd_rad_s
        w0, w1, w2 = float(w[0]), float(w[1]), float(w[2])
        q = q_tuple(d.q_ned_to_frd)
        quality = int(min(max(d.quality, 0), 100))
        if fast_ok(ship.mav):
            send_fast(ship.mav, FP.ODOMETRY, s.time_us, x, y, z, *q, vx, vy, vz, w0, w1, w2,
                      pvar, *_ZERO20, vvar, *_ZERO20, M.MAV_FRAME_LOCAL_NED,
                      M.MAV_FRAME_LOCAL_NED, 0, M.MAV_ESTIMATOR_TYPE_NAIVE, quality)
            return
        pcov = [pvar] + [0.0] * 20
        vcov = [vvar] + [0.0] * 20
        ship.send(M.MAVLink_odometry_message(
            s.time_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED, x, y, z, q, vx, vy, vz,
            w0, w1, w2, pcov, vcov, 0, M.MAV_ESTIMATOR_TYPE_NAIVE, quality))

    # -- on demand -------------------------------------------------------------------------------
    def send_statustext(self, severity: int, text: str) -> None:
        ap = self.server.ap
        if ap is not None:
            ap.send(M.MAVLink_statustext_message(severity, text.encode("ascii", "replace")[:50]))

    def send_param(self, name: str) -> None:
        s = self.server
        if s.ap is None:
            return
        store = s.persona.params
        value, ptype = store.encode(name)
        s.ap.send(M.MAVLink_param_value_message(name.encode("ascii"), value, ptype,
                                                len(store), store.index(name)))

    def send_autopilot_version(self) -> None:
        s = self.server
        if s.ap is None:
            return
        px4 = s.persona.autopilot_type is AutopilotType.PX4
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if px4
                   else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST))
        version = ((1 << 24) | (14 << 16) | (0 << 8) | 255) if px4 else \
            ((4 << 24) | (5 << 16) | (0 << 8) | 255)
        custom = list(b"sitlbrdg")
        s.ap.send(M.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, custom, custom, custom, 0, 0, 0x5117B0000 + s.config.sysid,
            [0] * 18))

    def send_home_position(self) -> None:
        s = self.server
        if s.ap is None:
            return
        cfg = s.config
        h = s.home_ned_m
        s.ap.send(M.MAVLink_home_position_message(
            int(round(cfg.home_lat_deg * 1e7)), int(round(cfg.home_lon_deg * 1e7)),
            int(round((cfg.home_alt_m - float(h[2])) * 1000)), float(h[0]), float(h[1]),
            float(h[2]), (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, s.time_us))

    def send_message_interval(self, msg_id: int, interval_us: int | None) -> None:
        ap = self.server.ap
        if ap is not None:
            ap.send(M.MAVLink_message_interval_message(msg_id, -1 if interval_us is None
                                                       else interval_us))


__all__ = ["Telemetry", "q_tuple"]
