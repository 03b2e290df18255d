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

from companion.frames import euler_from_quat, ned_to_frd
from companion.mav import mavlink2
from sitl_bridge.endpoint import EndpointState
from sitl_bridge.personas import AutopilotType
from sitl_bridge.systems import STREAM_ORDER, Stream

M = mavlink2
UINT32 = 2**32


def q_tuple(q: Any) -> tuple[float, float, float, float]:
    """A quaternion (w, x, y, z) as four Python floats."""
    a = np.asarray(q, dtype=float).reshape(-1)
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


class Telemetry:
    """The encoders of the endpoint's outgoing messages (one per server).

    ``server`` is what they read of the endpoint (:class:`sitl_bridge.endpoint.EndpointState`,
    in practice the :class:`sitl_bridge.server.SitlServer`)."""

    def __init__(self, server: EndpointState) -> None:
        self.server = server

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
                for sname in ("HEARTBEAT", "ODOMETRY"):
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
        p = s.persona
        if name == "HEARTBEAT":
            ap.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, p.mav_autopilot, p.base_mode,
                                                p.custom_mode, p.system_status, 3))
        elif name == "LOCAL_POSITION_NED":
            v = s.vehicle_view()
            x, y, z = (float(a) for a in v.pos_ned_m)
            vx, vy, vz = (float(a) for a in v.vel_ned_m_s)
            ap.send(M.MAVLink_local_position_ned_message(ms, x, y, z, vx, vy, vz))
        elif name == "ATTITUDE_QUATERNION":
            v = s.vehicle_view()
            q = q_tuple(v.q_ned_to_frd)
            w = v.omega_frd_rad_s
            ap.send(M.MAVLink_attitude_quaternion_message(ms, *q, float(w[0]), float(w[1]),
                                                          float(w[2]), (0.0, 0.0, 0.0, 0.0)))
        elif name == "ATTITUDE":
            v = s.vehicle_view()
            roll, pitch, yaw = (float(a) for a in euler_from_quat(v.q_ned_to_frd))
            w = v.omega_frd_rad_s
            ap.send(M.MAVLink_attitude_message(ms, roll, pitch, yaw, float(w[0]), float(w[1]),
                                               float(w[2])))
        elif name == "ODOMETRY":
            v = s.vehicle_view()
            vb = ned_to_frd(v.q_ned_to_frd, v.vel_ned_m_s)
            cov = [math.nan] + [0.0] * 20
            w = v.omega_frd_rad_s
            ap.send(M.MAVLink_odometry_message(
                now_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD,
                float(v.pos_ned_m[0]), float(v.pos_ned_m[1]), float(v.pos_ned_m[2]),
                q_tuple(v.q_ned_to_frd), float(vb[0]), float(vb[1]), float(vb[2]),
                float(w[0]), float(w[1]), float(w[2]), cov, cov, 0,
                M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100))
        elif name == "SYS_STATUS":
            sensors = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                       | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                       | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                       | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                       | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                       | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                       | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_AHRS)
            errors = s.counters.rejected_total()
            total = max(1, s.counters.get("rx_datagrams"))
            drop = min(10000, int(10000 * errors / total))
            # no battery model: a full 4S pack, current and remaining unknown-free nominal values
            ap.send(M.MAVLink_sys_status_message(sensors, sensors, sensors, 100, 16200, -1, 100,
                                                 drop, min(errors, 65535), 0, 0, 0, 0))
        elif name == "EXTENDED_SYS_STATE":
            ap.send(M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, p.landed_state))
        elif name == "TIMESYNC":
            ap.send(M.MAVLink_timesync_message(0, self.sim_ns()))
        elif name == "ATTITUDE_TARGET":
            q_sp, rates, thrust = s.plant.attitude_target()
            ap.send(M.MAVLink_attitude_target_message(ms, 0, q_tuple(q_sp), float(rates[0]),
                                                      float(rates[1]), float(rates[2]),
                                                      float(thrust)))

    # -- the ship --------------------------------------------------------------------------------
    def send_ship_stream(self, name: str) -> None:
        ship = self.server.ship
        if ship is None:
            return
        if name == "HEARTBEAT":
            ship.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_INVALID,
                                                  0, 0, M.MAV_STATE_ACTIVE, 3))
        elif name == "ODOMETRY":
            self.send_ship_odometry()

    def send_ship_odometry(self) -> None:
        """The pad as ODOMETRY (docs/mavlink.md): LOCAL_NED position and velocity, deck q."""
        s = self.server
        if s.ship is None:
            return
        d = s.plant.deck_sample()
        pcov = [float(d.pos_var_m2)] + [0.0] * 20
        vcov = [float(d.vel_var_m2_s2)] + [0.0] * 20
        w = d.omega_frd_rad_s
        s.ship.send(M.MAVLink_odometry_message(
            s.time_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED,
            float(d.pos_ned_m[0]), float(d.pos_ned_m[1]), float(d.pos_ned_m[2]),
            q_tuple(d.q_ned_to_frd), float(d.vel_ned_m_s[0]), float(d.vel_ned_m_s[1]),
            float(d.vel_ned_m_s[2]), float(w[0]), float(w[1]), float(w[2]), pcov, vcov, 0,
            M.MAV_ESTIMATOR_TYPE_NAIVE, int(min(max(d.quality, 0), 100))))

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
