"""What the autopilot and the ship do with the messages they receive.

:class:`Dispatcher` routes each decoded message (see :mod:`sitl_bridge.decode`) to its handler
``_on_<message name>``: setpoints to the persona (and the lockstep clock), COMMAND_LONG /
COMMAND_INT to the autopilot or the ship with a COMMAND_ACK to the sender, SET_MODE, the legacy
REQUEST_DATA_STREAM (ArduPilot only), the parameter protocol and TIMESYNC. Messages from the
endpoint's own systems (an echo on a shared link) are ``rx_own_echo``; known messages without a
handler ``rx_unhandled``; commands and parameter requests for another system
``rx_foreign_target`` (not answered).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from companion.mav import mavlink2
from sitl_bridge.endpoint import DispatchHost
from sitl_bridge.links import Link
from sitl_bridge.personas import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    AttitudeSetpoint,
    AutopilotType,
    SetpointVerdict,
)
from sitl_bridge.systems import ARDUPILOT_DATA_STREAMS, MIN_INTERVAL_US, MSG, MavSystem, interval_us
from sitl_bridge.telemetry import Telemetry

log = logging.getLogger(__name__)

M = mavlink2

PARAM_LIST_MIN_PERIOD_S = 1.0
"""A PARAM_REQUEST_LIST within this much simulation time of the last one served is ignored
(``rx_rate_limited``): each costs one PARAM_VALUE per parameter, a flood of them must not."""


class Dispatcher:
    """The message handlers of one endpoint (the autopilot and the ship).

    ``server`` is the endpoint's state (:class:`sitl_bridge.endpoint.DispatchHost`, in practice
    the :class:`sitl_bridge.server.SitlServer`), ``telemetry`` its encoders (replies, parameter
    values, messages on request)."""

    def __init__(self, server: DispatchHost, telemetry: Telemetry) -> None:
        self.server = server
        self.telemetry = telemetry
        self.counters = server.counters
        self._last_param_list_s = -math.inf
        self.forward: Callable[[Any], None] | None = None
        """Called with every accepted message from a peer before it is handled (the
        ground-station link's router, :meth:`sitl_bridge.gcs.GcsLink.from_companion`)."""

    # -- routing ---------------------------------------------------------------------------------
    def dispatch(self, msg: Any, link: Link) -> None:
        """Handle one accepted message (exceptions are the caller's to catch and count)."""
        c = self.counters
        cfg = self.server.config
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src in ((cfg.sysid, cfg.compid), (cfg.ship_sysid, cfg.ship_compid)):
            c.add("rx_own_echo")
            return
        c.add("rx_messages")
        if self.forward is not None:
            self.forward(msg)
        handler = getattr(self, f"_on_{msg.get_type().lower()}", None)
        if handler is None:
            c.add("rx_unhandled")
            return
        handler(msg)

    def for_autopilot(self, target_system: int, target_component: int) -> bool:
        cfg = self.server.config
        return target_system in (0, cfg.sysid) and target_component in (0, cfg.compid)

    def for_ship(self, target_system: int, target_component: int) -> bool:
        cfg = self.server.config
        return target_system == cfg.ship_sysid and target_component in (0, cfg.ship_compid)

    # -- handlers --------------------------------------------------------------------------------
    def _on_heartbeat(self, msg: Any) -> None:
        self.counters.add("rx_heartbeats")

    def _on_set_attitude_target(self, msg: Any) -> None:
        s = self.server
        c = self.counters
        sp = AttitudeSetpoint.from_message(msg)
        if sp.target_system not in (0, s.config.sysid):
            c.add("setpoint_rejected_wrong_target", warn=True)
            return
        s.clock.on_setpoint(sp.time_boot_ms, s.time_s)
        verdict = s.persona.on_setpoint(sp, s.time_s)
        if verdict in (SetpointVerdict.APPLIED, SetpointVerdict.STORED):
            c.add(f"setpoint_{verdict.value}")
            s.mark_dirty()
        else:
            c.add(f"setpoint_rejected_{verdict.value}", warn=True)

    def _on_command_long(self, msg: Any) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(msg, int(msg.command), [float(p) for p in params])

    def _on_command_int(self, msg: Any) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
        self._command(msg, int(msg.command), [float(p) for p in params])

    def _on_set_mode(self, msg: Any) -> None:
        s = self.server
        if int(msg.target_system) != s.config.sysid:
            self.counters.add("rx_foreign_target", warn=True)
            return
        result = s.persona.set_mode_message(int(msg.base_mode), int(msg.custom_mode),
                                            s.time_s, s.vehicle_view())
        self._ack(s.ap, M.MAVLINK_MSG_ID_SET_MODE, result,
                  (msg.get_srcSystem(), msg.get_srcComponent()))
        s.mark_dirty()

    def _on_request_data_stream(self, msg: Any) -> None:
        """The legacy stream request, answered by ArduPilot only (PX4 ignores it)."""
        s = self.server
        if (s.persona.autopilot_type is not AutopilotType.ARDUPILOT
                or not self.for_autopilot(int(msg.target_system), int(msg.target_component))
                or s.ap is None):
            return
        sid, rate, on = int(msg.req_stream_id), int(msg.req_message_rate), int(msg.start_stop)
        groups = ARDUPILOT_DATA_STREAMS.values() if sid == 0 else [ARDUPILOT_DATA_STREAMS.get(sid, ())]
        for names in groups:
            for name in names:
                iv = interval_us(rate) if on and rate > 0 else None
                s.ap.streams[name].set_interval(iv, s.time_us)
        s.clock_frames_check()

    def _on_param_request_list(self, msg: Any) -> None:
        if not self.for_autopilot(int(msg.target_system), int(msg.target_component)):
            self.counters.add("rx_foreign_target", warn=True)
            return
        now = self.server.time_s
        if now - self._last_param_list_s < PARAM_LIST_MIN_PERIOD_S:
            self.counters.add("rx_rate_limited", warn=True)
            return
        self._last_param_list_s = now
        for name in self.server.persona.params.names():
            self.telemetry.send_param(name)

    def _on_param_request_read(self, msg: Any) -> None:
        if not self.for_autopilot(int(msg.target_system), int(msg.target_component)):
            self.counters.add("rx_foreign_target", warn=True)
            return
        store = self.server.persona.params
        pid = msg.param_id
        name = pid.decode("ascii", "replace") if isinstance(pid, bytes) else str(pid)
        name = name.rstrip("\x00")
        if int(msg.param_index) >= 0:
            name = store.name_at(int(msg.param_index)) or ""
        if name not in store:
            self.counters.add("param_unknown", warn=True)
            return
        self.telemetry.send_param(name)

    def _on_param_set(self, msg: Any) -> None:
        if not self.for_autopilot(int(msg.target_system), int(msg.target_component)):
            self.counters.add("rx_foreign_target", warn=True)
            return
        store = self.server.persona.params
        pid = msg.param_id
        name = (pid.decode("ascii", "replace") if isinstance(pid, bytes) else str(pid)).rstrip("\x00")
        if name not in store:
            self.counters.add("param_unknown", warn=True)
            return
        value = store.decode(name, float(msg.param_value))
        if store.set(name, value):
            self.counters.add("param_set")
            log.info("parameter %s set to %g", name, store[name])
        else:
            self.counters.add("param_rejected", warn=True)
        self.telemetry.send_param(name)  # the current value, changed or not (both stacks)
        self.server.mark_dirty()

    def _on_timesync(self, msg: Any) -> None:
        s = self.server
        if int(msg.tc1) == 0:
            if s.ap is not None:
                s.ap.send(M.MAVLink_timesync_message(self.telemetry.sim_ns(), int(msg.ts1)))
            self.counters.add("timesync_answered")
        else:
            self.counters.add("timesync_replies")

    # -- commands --------------------------------------------------------------------------------
    def _command(self, msg: Any, command: int, p: list[float]) -> None:
        s = self.server
        c = self.counters
        ts, tc = int(msg.target_system), int(msg.target_component)
        requester = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.for_ship(ts, tc):
            result = self._ship_command(command, p)
            self._ack(s.ship, command, result, requester)
            return
        if not self.for_autopilot(ts, tc):
            c.add("rx_foreign_target", warn=True)
            return
        c.add(f"cmd_{command}")
        result, after = self._autopilot_command(command, p)
        if result == MAV_RESULT_UNSUPPORTED:
            c.add("cmd_unsupported", warn=True)
        self._ack(s.ap, command, result, requester)
        if after is not None:
            after()
        s.mark_dirty()

    def gcs_command(self, msg: Any, answer: MavSystem | None) -> bool:
        """A COMMAND_LONG from the ground-station link (:mod:`sitl_bridge.gcs`): handled as on
        the companion's link when it targets the autopilot, the COMMAND_ACK on ``answer`` (the
        autopilot on the ground station's link); False if it is not for the autopilot."""
        if not self.for_autopilot(int(msg.target_system), int(msg.target_component)) or \
                int(msg.target_system) == 0:
            return False
        params = [float(v) for v in (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                     msg.param6, msg.param7)]
        command = int(msg.command)
        self.counters.add(f"gcs_cmd_{command}")
        result, after = self._autopilot_command(command, params)
        self._ack(answer, command, result, (msg.get_srcSystem(), msg.get_srcComponent()))
        if after is not None:
            after()
        self.server.mark_dirty()
        return True

    def _ack(self, sysm: MavSystem | None, command: int, result: int,
             requester: tuple[int, int]) -> None:
        if sysm is None:
            return
        sysm.send(M.MAVLink_command_ack_message(command, result, 0, 0, requester[0], requester[1]))
        self.counters.add(f"ack_result_{result}")

    def _autopilot_command(self, command: int, p: list[float]) -> tuple[int, Callable[[], None] | None]:
        """The result of a command to the autopilot and what to send after its ACK."""
        s = self.server
        now = s.time_s
        persona = s.persona
        tm = self.telemetry
        if command == M.MAV_CMD_DO_SET_MODE:
            return persona.command_set_mode(p[0], p[1], p[2], now, s.vehicle_view()), None
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return persona.command_arm(p[0], p[1], now, s.vehicle_view()), None
        if command == M.MAV_CMD_NAV_LAND:
            return persona.command_land(now, s.vehicle_view()), None
        if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return persona.command_return(now, s.vehicle_view()), None
        if command == M.MAV_CMD_NAV_TAKEOFF:  # param7: the height (m above the take-off point)
            return persona.command_takeoff(p[6], now, s.vehicle_view()), None
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.set_message_interval(s.ap, p[0], p[1]), None
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            return self._get_message_interval(s.ap, p[0])
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(p[0])
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return MAV_RESULT_ACCEPTED, tm.send_autopilot_version
        if command == M.MAV_CMD_GET_HOME_POSITION:
            return MAV_RESULT_ACCEPTED, tm.send_home_position
        if command == M.MAV_CMD_DO_SET_HOME:
            return self._set_home(p), None
        return MAV_RESULT_UNSUPPORTED, None

    def _set_home(self, p: list[float]) -> int:
        """MAV_CMD_DO_SET_HOME (both stacks, docs/safety.md): param1 1 the current position, else
        param5-7 WGS-84 latitude, longitude (deg), altitude (m AMSL) in the local frame of the
        origin (PX4 HomePosition::setManually: the origin stays); non-finite: DENIED. The home is
        the persona's Return target and HOME_POSITION's."""
        from companion.frames import ned_from_geodetic

        s = self.server
        if math.isfinite(p[0]) and p[0] > 0.5:
            home = np.array(s.vehicle_view().pos_ned_m, dtype=float)
        elif all(math.isfinite(v) for v in p[4:7]) and abs(p[4]) <= 90.0 and abs(p[5]) <= 180.0:
            cfg = s.config
            home = np.asarray(ned_from_geodetic(p[4], p[5], p[6], cfg.home_lat_deg, cfg.home_lon_deg,
                                                cfg.home_alt_m), dtype=float).reshape(3)
        else:
            return MAV_RESULT_DENIED
        s.home_ned_m = home
        s.persona.home_ned_m = home.copy()
        self.counters.add("home_set")
        return MAV_RESULT_ACCEPTED

    def _ship_command(self, command: int, p: list[float]) -> int:
        s = self.server
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.set_message_interval(s.ship, p[0], p[1])
        if command == M.MAV_CMD_REQUEST_MESSAGE and math.isfinite(p[0]) and int(p[0]) == MSG["ODOMETRY"]:
            self.telemetry.send_ship_odometry()
            return MAV_RESULT_ACCEPTED
        return MAV_RESULT_UNSUPPORTED

    @staticmethod
    def stream_name(sysm: MavSystem, msg_id: float) -> str | None:
        if not math.isfinite(msg_id):
            return None
        for name, mid in MSG.items():
            if mid == int(msg_id) and name in sysm.streams:
                return name
        return None

    def set_message_interval(self, sysm: MavSystem | None, msg_id: float, interval: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: interval µs, -1 off, 0 default; DENIED if not a stream."""
        s = self.server
        if sysm is None:
            return MAV_RESULT_DENIED
        name = self.stream_name(sysm, msg_id)
        if name is None or not math.isfinite(interval):
            return MAV_RESULT_DENIED
        stream = sysm.streams[name]
        iv = int(interval)
        if iv == -1:
            stream.set_interval(None, s.time_us)
        elif iv == 0:
            stream.set_interval(stream.default_interval_us, s.time_us)
        elif iv > 0:
            stream.set_interval(max(MIN_INTERVAL_US, iv), s.time_us)
        else:
            return MAV_RESULT_DENIED
        s.clock_frames_check()
        return MAV_RESULT_ACCEPTED

    def _get_message_interval(self, sysm: MavSystem | None,
                              msg_id: float) -> tuple[int, Callable[[], None] | None]:
        if sysm is None:
            return MAV_RESULT_DENIED, None
        name = self.stream_name(sysm, msg_id)
        if name is None:
            return MAV_RESULT_DENIED, None
        iv = sysm.streams[name].interval_us
        mid = MSG[name]
        return MAV_RESULT_ACCEPTED, lambda: sysm.send(
            M.MAVLink_message_interval_message(mid, -1 if iv is None else iv))

    def _request_message(self, msg_id: float) -> tuple[int, Callable[[], None] | None]:
        s = self.server
        tm = self.telemetry
        if not math.isfinite(msg_id):
            return MAV_RESULT_DENIED, None
        mid = int(msg_id)
        if mid == MSG["AUTOPILOT_VERSION"]:
            return MAV_RESULT_ACCEPTED, tm.send_autopilot_version
        if mid == MSG["HOME_POSITION"]:
            return MAV_RESULT_ACCEPTED, tm.send_home_position
        if mid == M.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return MAV_RESULT_DENIED, None
        name = self.stream_name(s.ap, msg_id) if s.ap else None
        if name is not None:
            return MAV_RESULT_ACCEPTED, lambda: tm.send_stream(name, s.time_us)
        return MAV_RESULT_DENIED, None


__all__ = ["Dispatcher"]
