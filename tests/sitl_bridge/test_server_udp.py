"""The MAVLink endpoint over UDP loopback, with a scripted pymavlink client in the test process.

The server runs in a thread on a small point-mass plant (the wire protocol does not depend on
the physics); one test at the end runs it on the real world if that is importable. Every port is
ephemeral (tests may run in parallel) and every wait has a deadline.
"""

from __future__ import annotations

import contextlib
import math
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from companion.frames import quat_from_euler
from companion.mav import connect, mavlink2
from companion.params import load_vehicle
from sitl_bridge.clock import ClockConfig, ClockMode, SimClock
from sitl_bridge.personas import AutopilotType
from sitl_bridge.server import ServerConfig, SitlServer

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from server_fakes import PointMassPlant, frame  # noqa: E402

M = mavlink2
VEH = load_vehicle()
PX4_LOITER = (4 << 16) | (3 << 24)
PX4_LAND = (4 << 16) | (6 << 24)
PX4_OFFBOARD = 6 << 16


class Companion:
    """A scripted client: optionally answers every LOCAL_POSITION_NED with a setpoint."""

    def __init__(self, conn) -> None:
        self.conn = conn
        self.streaming = False
        self.thrust = 0.5
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.type_mask = 7
        self.sent = 0
        self.log: list = []

    def send_setpoint(self, time_boot_ms: int) -> None:
        self.conn.mav.set_attitude_target_send(time_boot_ms, 1, 1, self.type_mask, self.q,
                                               0.0, 0.0, 0.0, self.thrust)
        self.sent += 1

    def pump(self, pred=lambda m: False, timeout: float = 5.0):
        """Receive (answering frames) until ``pred(msg)``; return that message or None."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            if m.get_type() == "BAD_DATA":
                continue
            self.log.append(m)
            if m.get_type() == "LOCAL_POSITION_NED" and self.streaming:
                self.send_setpoint(m.time_boot_ms)
            if pred(m):
                return m
        return None

    def expect(self, mtype: str, cond=lambda m: True, timeout: float = 5.0):
        m = self.pump(lambda m: m.get_type() == mtype and cond(m), timeout)
        assert m is not None, f"no {mtype} within {timeout} s"
        return m

    def command(self, command: int, *params: float, target=(1, 1), timeout: float = 5.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(target[0], target[1], command, 0, *p)
        return self.expect("COMMAND_ACK", lambda m: m.command == command, timeout)

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 4)


@contextlib.contextmanager
def running(autopilot=AutopilotType.PX4, mode=ClockMode.LOCKSTEP, speedup=4.0, airborne=True,
            lockstep_timeout_s=0.05, ship_client=False):
    conn = connect("udpin:127.0.0.1:0", 1, 191)
    port = conn.port.getsockname()[1]
    ship_conn = connect("udpin:127.0.0.1:0", 1, 191) if ship_client else None
    ship_url = f"udpout:127.0.0.1:{ship_conn.port.getsockname()[1]}" if ship_conn else None
    plant = PointMassPlant(airborne)
    clock = SimClock(ClockConfig(mode=mode, speedup=speedup, lockstep_timeout_s=lockstep_timeout_s,
                                 duration_s=600.0))
    srv = SitlServer(ServerConfig(autopilot=autopilot, url=f"udpout:127.0.0.1:{port}",
                                  ship_url=ship_url, start_airborne=airborne), plant, VEH, clock=clock)
    errors: list[BaseException] = []

    def target():
        try:
            srv.run()
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            errors.append(exc)

    th = threading.Thread(target=target, daemon=True)
    th.start()
    comp = Companion(conn)
    try:
        yield srv, comp, (Companion(ship_conn) if ship_conn else None)
    finally:
        srv.request_stop()
        th.join(10)
        alive = th.is_alive()
        srv.close()
        conn.close()
        if ship_conn:
            ship_conn.close()
        assert not alive, "server thread did not stop"
        assert not errors, errors


def from_ap(m) -> bool:
    return m.get_srcSystem() == 1 and m.get_srcComponent() == 1


# ---------------------------------------------------------------------------------------------


def test_px4_heartbeats_ship_and_default_stream_rates():
    with running(mode=ClockMode.SPEEDUP, speedup=5.0) as (srv, comp, _):
        hb = comp.expect("HEARTBEAT", from_ap)
        assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
        assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.base_mode & 1
        assert hb.custom_mode == PX4_LOITER and hb.system_status == M.MAV_STATE_ACTIVE
        assert not hb._signed and hb.get_header().incompat_flags == 0  # signing off by default
        ship = comp.expect("HEARTBEAT", lambda m: m.get_srcSystem() == 2)
        assert (ship.type, ship.autopilot, ship.get_srcComponent()) == (
            M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_INVALID, 1)
        comp.log.clear()
        comp.pump(timeout=1.2)   # ~6 s of simulation at 5x
        times: dict[str, list[int]] = {}
        for m in comp.log:
            if from_ap(m) and hasattr(m, "time_boot_ms"):
                times.setdefault(m.get_type(), []).append(m.time_boot_ms)
        deck = [m.time_usec for m in comp.log if m.get_type() == "ODOMETRY" and m.get_srcSystem() == 2]
        for mtype, hz in (("ATTITUDE", 100), ("ATTITUDE_QUATERNION", 50), ("LOCAL_POSITION_NED", 30),
                          ("ATTITUDE_TARGET", 10)):
            dt = np.diff(times[mtype])
            assert len(dt) > 10
            assert np.median(dt) == pytest.approx(1000 / hz, abs=1.0), mtype
        assert np.median(np.diff(deck)) == pytest.approx(20000, abs=1)  # deck ODOMETRY 50 Hz
        assert {"SYS_STATUS", "EXTENDED_SYS_STATE", "TIMESYNC", "ODOMETRY"} <= {
            m.get_type() for m in comp.log if from_ap(m)}
        odo = next(m for m in comp.log if m.get_type() == "ODOMETRY" and m.get_srcSystem() == 2)
        assert odo.frame_id == odo.child_frame_id == M.MAV_FRAME_LOCAL_NED and odo.quality == 100
        assert math.isnan(odo.pose_covariance[0])
        ess = next(m for m in comp.log if m.get_type() == "EXTENDED_SYS_STATE")
        assert ess.landed_state == M.MAV_LANDED_STATE_IN_AIR


def test_lockstep_frame_order_and_release():
    with running(lockstep_timeout_s=1.0) as (srv, comp, _):
        comp.expect("HEARTBEAT", from_ap)
        for mid in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION):
            assert comp.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 20000).result == 0
        comp.streaming = True
        comp.pump(timeout=0.3)
        comp.log.clear()
        comp.pump(timeout=1.0)
        log = comp.log
        lpn_idx = [i for i, m in enumerate(log) if m.get_type() == "LOCAL_POSITION_NED"]
        assert len(lpn_idx) > 20
        for i in lpn_idx[1:]:
            t = log[i].time_boot_ms
            # the frame: deck ODOMETRY, ATTITUDE_QUATERNION, then LOCAL_POSITION_NED, same time
            same = [(m.get_type(), m.get_srcSystem()) for m in log[lpn_idx[lpn_idx.index(i) - 1] + 1:i]
                    if getattr(m, "time_boot_ms", getattr(m, "time_usec", -1) // 1000) == t]
            assert same[-2:] == [("ODOMETRY", 2), ("ATTITUDE_QUATERNION", 1)], same
        assert np.all(np.diff([log[i].time_boot_ms for i in lpn_idx]) == 20)
        st = srv.stats
    assert st["lockstep_frames"] > 20 and st["lockstep_releases"] >= st["lockstep_frames"] - 2
    assert st["lockstep_timeouts"] <= 1


def test_lockstep_rate_change_in_the_hold_goes_out_at_t0_before_the_first_setpoint():
    """A SET_MESSAGE_INTERVAL handled while the world is held at t = 0 makes the stream due at
    t = 0 again: it goes out at t = 0 before the next input is handled, even if the first
    setpoint is already waiting behind it (a fast companion), not at the first physics step (an
    extra frame at t = 1 ms that made a seeded landing depend on the wall clock)."""
    with running(lockstep_timeout_s=1.0) as (srv, comp, _):
        comp.expect("LOCAL_POSITION_NED", from_ap)  # the t = 0 frame
        comp.conn.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000, 0, 0, 0, 0, 0)
        comp.send_setpoint(0)  # at once, behind the command: the hold ends on it
        comp.streaming = True
        comp.log.clear()
        comp.pump(timeout=0.5)
        lpn = [m.time_boot_ms for m in comp.log if m.get_type() == "LOCAL_POSITION_NED" and from_ap(m)]
    assert lpn[0] == 0, lpn[:5]  # the rate change's t = 0 frame, before the world moved
    assert len(lpn) > 10 and all(t % 20 == 0 for t in lpn), lpn[:5]


def test_ardupilot_streams_only_heartbeat_until_asked():
    with running(autopilot=AutopilotType.ARDUPILOT, mode=ClockMode.SPEEDUP, speedup=5.0) as (srv, comp, _):
        hb = comp.expect("HEARTBEAT", from_ap)
        assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 5
        comp.log.clear()
        comp.pump(timeout=0.8)
        assert {m.get_type() for m in comp.log if from_ap(m)} <= {"HEARTBEAT", "STATUSTEXT"}
        ack = comp.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert (ack.target_system, ack.target_component) == (1, 191)
        first = comp.expect("LOCAL_POSITION_NED")
        comp.log.clear()
        comp.pump(timeout=0.5)
        t = [m.time_boot_ms for m in comp.log if m.get_type() == "LOCAL_POSITION_NED"]
        assert t and np.all(np.diff([first.time_boot_ms] + t) == 20)
        ack = comp.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        ack = comp.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 20000)  # not a stream
        assert ack.result == M.MAV_RESULT_DENIED


def test_command_acks_and_requested_messages():
    with running(mode=ClockMode.SPEEDUP, speedup=2.0) as (srv, comp, _):
        comp.expect("HEARTBEAT", from_ap)
        assert comp.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1).result == M.MAV_RESULT_UNSUPPORTED
        assert comp.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
        av = comp.expect("AUTOPILOT_VERSION")
        assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        assert comp.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == 0
        home = comp.expect("HOME_POSITION")
        assert home.latitude != 0 and home.z == pytest.approx(-10.0)
        # COMMAND_INT is acknowledged too
        comp.conn.mav.command_int_send(1, 1, 0, M.MAV_CMD_DO_SET_MODE, 0, 0, 1, 4, 6, 0, 0, 0, 0)
        ack = comp.expect("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        hb = comp.expect("HEARTBEAT", lambda m: from_ap(m) and m.custom_mode == PX4_LAND)
        assert hb is not None
        # a command for another system is not answered, but counted
        comp.conn.mav.command_long_send(7, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
        assert comp.pump(lambda m: m.get_type() == "COMMAND_ACK", timeout=0.4) is None
        # disarming in the air is denied; a message interval can be read back
        assert comp.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_DENIED
        assert comp.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE).result == 0
        mi = comp.expect("MESSAGE_INTERVAL")
        assert (mi.message_id, mi.interval_us) == (M.MAVLINK_MSG_ID_ATTITUDE, 10000)
        comp.conn.mav.timesync_send(0, 123456789)
        ts = comp.expect("TIMESYNC", lambda m: m.ts1 == 123456789)
        assert ts.tc1 > 0
    assert srv.stats["rx_foreign_target"] == 1 and srv.stats["cmd_unsupported"] == 1


def test_px4_offboard_refused_without_stream_accepted_with_one_then_loss_failsafe():
    with running(speedup=5.0, lockstep_timeout_s=0.1) as (srv, comp, _):
        comp.expect("HEARTBEAT", from_ap)
        ack = comp.command(M.MAV_CMD_DO_SET_MODE, 1, 6)
        assert ack.result in (M.MAV_RESULT_TEMPORARILY_REJECTED, M.MAV_RESULT_DENIED)
        # shorten the hold before landing through the parameter protocol
        comp.conn.mav.param_set_send(1, 1, b"COM_FAIL_ACT_T", 1.0, M.MAV_PARAM_TYPE_REAL32)
        pv = comp.expect("PARAM_VALUE", lambda m: m.param_id == "COM_FAIL_ACT_T")
        assert pv.param_value == pytest.approx(1.0)
        # land on offboard loss (PX4's default, 0, is Position mode: a hold without RC)
        wire = struct.unpack("<f", struct.pack("<i", 4))[0]
        comp.conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", wire, M.MAV_PARAM_TYPE_INT32)
        comp.expect("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
        comp.streaming = True
        first = comp.expect("LOCAL_POSITION_NED")
        comp.pump(lambda m: m.get_type() == "LOCAL_POSITION_NED"
                  and m.time_boot_ms >= first.time_boot_ms + 1200, timeout=10)
        assert comp.command(M.MAV_CMD_DO_SET_MODE, 1, 6).result == M.MAV_RESULT_ACCEPTED
        hb = comp.expect("HEARTBEAT", lambda m: from_ap(m) and m.custom_mode == PX4_OFFBOARD)
        assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        comp.thrust = 0.6  # climbs: applied in OFFBOARD
        lpn0 = comp.expect("LOCAL_POSITION_NED")
        lpn1 = comp.expect("LOCAL_POSITION_NED", lambda m: m.time_boot_ms >= lpn0.time_boot_ms + 500)
        assert lpn1.vz < -0.5
        comp.streaming = False  # the companion dies
        t_stop = lpn1.time_boot_ms
        hb = comp.expect("HEARTBEAT", lambda m: from_ap(m) and m.custom_mode == PX4_LOITER, timeout=10)
        assert hb.system_status == M.MAV_STATE_CRITICAL
        assert any(m.get_type() == "STATUSTEXT" and "offboard" in m.text.lower() for m in comp.log)
        hb = comp.expect("HEARTBEAT", lambda m: from_ap(m) and m.custom_mode == PX4_LAND, timeout=10)
        lpn = comp.expect("LOCAL_POSITION_NED")
        assert lpn.time_boot_ms - t_stop > 1000 + 1000   # COM_OF_LOSS_T, then COM_FAIL_ACT_T
        st = srv.stats
    assert st["setpoint_applied"] > 10 and st["persona_offboard_lost"] == 1
    assert st["lockstep_freerun_entries"] >= 1 and st["lockstep_timeouts"] >= 3


def test_ardupilot_guided_nogps_and_guid_timeout_failsafe():
    with running(autopilot=AutopilotType.ARDUPILOT, speedup=5.0, lockstep_timeout_s=0.1) as (srv, comp, _):
        comp.expect("HEARTBEAT", from_ap)
        for mid in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE_TARGET):
            assert comp.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 20000).result == 0
        assert comp.command(M.MAV_CMD_DO_SET_MODE, 1, 20).result == M.MAV_RESULT_ACCEPTED
        comp.expect("HEARTBEAT", lambda m: from_ap(m) and m.custom_mode == 20)
        comp.q = tuple(float(v) for v in quat_from_euler(0.1, 0.0, 0.0))
        comp.thrust = 0.9   # climb rate (0.9 - 0.5) * 2 * 2.5 = 2 m/s
        comp.streaming = True
        lpn = comp.expect("LOCAL_POSITION_NED", lambda m: m.vz < -1.9, timeout=10)
        comp.streaming = False
        t_stop = lpn.time_boot_ms
        txt = comp.expect("STATUSTEXT", lambda m: "timed out" in m.text, timeout=10)
        assert txt is not None
        lpn = comp.expect("LOCAL_POSITION_NED", lambda m: m.time_boot_ms > t_stop + 4000, timeout=10)
        assert abs(lpn.vz) < 0.1       # zero climb rate
        at = comp.expect("ATTITUDE_TARGET")
        assert at.q[0] == pytest.approx(1.0, abs=1e-6)  # level
        hb = comp.expect("HEARTBEAT", from_ap)
        assert hb.custom_mode == 20
    assert srv.stats["persona_guided_timeout"] == 1


def test_param_protocol():
    with running(autopilot=AutopilotType.ARDUPILOT, mode=ClockMode.SPEEDUP) as (srv, comp, _):
        comp.expect("HEARTBEAT", from_ap)
        comp.conn.mav.param_request_list_send(1, 1)
        values = {}
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            m = comp.expect("PARAM_VALUE")
            values[m.param_id] = m
            if len(values) == m.param_count:
                break
        count = len(srv.persona.params)
        assert len(values) == count and sorted(v.param_index for v in values.values()) == list(range(count))
        assert values["MOT_THST_HOVER"].param_value == pytest.approx(0.5)
        assert values["GUID_OPTIONS"].param_value == 0.0
        comp.conn.mav.param_set_send(1, 1, b"GUID_OPTIONS", 8.0, M.MAV_PARAM_TYPE_INT32)
        pv = comp.expect("PARAM_VALUE", lambda m: m.param_id == "GUID_OPTIONS")
        assert pv.param_value == 8.0
        comp.conn.mav.param_request_read_send(1, 1, b"GUID_OPTIONS", -1)
        assert comp.expect("PARAM_VALUE", lambda m: m.param_id == "GUID_OPTIONS").param_value == 8.0
        comp.conn.mav.param_request_read_send(1, 1, b"", 0)
        assert comp.expect("PARAM_VALUE").param_index == 0
        comp.conn.mav.param_request_read_send(1, 1, b"NOT_A_PARAM", -1)
        comp.conn.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 1e9, M.MAV_PARAM_TYPE_REAL32)
        pv = comp.expect("PARAM_VALUE", lambda m: m.param_id == "GUID_TIMEOUT")
        assert pv.param_value == 3.0   # out of range: refused, the old value echoed
    assert srv.persona.params["GUID_OPTIONS"] == 8
    assert srv.stats["param_unknown"] == 1 and srv.stats["param_rejected"] == 1


def test_px4_integer_params_are_bytewise():
    with running(mode=ClockMode.SPEEDUP) as (srv, comp, _):
        comp.expect("HEARTBEAT", from_ap)
        comp.conn.mav.param_request_read_send(1, 1, b"COM_OBL_RC_ACT", -1)
        pv = comp.expect("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
        assert pv.param_type == M.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 0
        wire = struct.unpack("<f", struct.pack("<i", 5))[0]
        comp.conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", wire, M.MAV_PARAM_TYPE_INT32)
        pv = comp.expect("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
        assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 5
    assert srv.persona.params["COM_OBL_RC_ACT"] == 5


def test_garbage_unknown_nan_and_foreign_setpoints_are_counted_and_survived():
    with running(mode=ClockMode.SPEEDUP, speedup=2.0) as (srv, comp, _):
        comp.expect("HEARTBEAT", from_ap)
        sock, addr = comp.conn.port, next(iter(comp.conn.clients))
        rng = np.random.default_rng(7)
        for _ in range(50):
            sock.sendto(rng.integers(0, 256, rng.integers(1, 300)).astype(np.uint8).tobytes(), addr)
        good = comp.conn.mav.heartbeat_encode(18, 8, 0, 0, 4).pack(comp.conn.mav)
        sock.sendto(good[: len(good) // 2], addr)                               # truncated
        sock.sendto(frame(0, good[10:-2], crc_ok=False), addr)                   # bad CRC
        sock.sendto(frame(0xABCD1, b"\x01\x02\x03"), addr)                       # unknown id
        v1 = comp.conn.mav.heartbeat_encode(18, 8, 0, 0, 4).pack(comp.conn.mav, force_mavlink1=True)
        sock.sendto(v1, addr)                                                     # MAVLink 1
        nan_q = (math.nan, 0.0, 0.0, 0.0)
        comp.conn.mav.set_attitude_target_send(0, 1, 1, 7, nan_q, 0, 0, 0, 0.5)   # NaN
        comp.conn.mav.set_attitude_target_send(0, 1, 1, 7, (1, 0, 0, 0), 0, 0, 0, math.nan)
        comp.conn.mav.set_attitude_target_send(0, 5, 1, 7, (1, 0, 0, 0), 0, 0, 0, 0.5)  # sysid 5
        comp.conn.mav.set_attitude_target_send(0, 1, 1, 7 | 64, (1, 0, 0, 0), 0, 0, 0, 0.5)
        # still alive and answering
        assert comp.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
        t0 = comp.expect("ATTITUDE").time_boot_ms
        assert comp.expect("ATTITUDE", lambda m: m.time_boot_ms > t0 + 500) is not None
        st = srv.stats
    bad = sum(v for k, v in st.items() if k.startswith("rx_bad"))
    assert bad >= 2 and st["rx_bad_crc"] >= 1
    assert st["rx_unknown_id"] >= 1 and st["rx_mavlink1"] >= 1 and st["rx_truncated"] >= 1
    assert st["setpoint_rejected_not_finite"] == 2
    assert st["setpoint_rejected_wrong_target"] == 1
    assert st["setpoint_rejected_throttle_ignored"] == 1
    assert st.get("rx_handler_errors", 0) == 0


def test_ship_on_its_own_link():
    with running(mode=ClockMode.SPEEDUP, speedup=2.0, ship_client=True) as (srv, comp, ship):
        odo = ship.expect("ODOMETRY")
        assert odo.get_srcSystem() == 2 and odo.frame_id == M.MAV_FRAME_LOCAL_NED
        comp.log.clear()
        comp.pump(timeout=0.5)
        assert comp.log and all(m.get_srcSystem() == 1 for m in comp.log)


def test_bad_configuration_is_a_one_line_config_error():
    from companion.errors import ConfigError

    with pytest.raises(ConfigError, match="udpout:HOST:PORT"):
        ServerConfig(url="tcp:localhost")
    with pytest.raises(ConfigError, match="ship-sysid"):
        ServerConfig(ship_sysid=1)
    with pytest.raises(ConfigError, match="port"):
        ServerConfig(url="udpout:127.0.0.1:70000")


# ---------------------------------------------------------------------------------------------
# the real world behind the endpoint, and the command line


def test_real_world_offboard_hover_in_lockstep():
    from sitl_bridge.server import WorldPlant
    from sitl_bridge.world import World, WorldConfig

    conn = connect("udpin:127.0.0.1:0", 1, 191)
    port = conn.port.getsockname()[1]
    world = World(WorldConfig(vehicle=VEH, seed=3, wind_mean_m_s=0.0))
    clock = SimClock(ClockConfig(mode=ClockMode.LOCKSTEP, speedup=5.0, duration_s=600.0))
    srv = SitlServer(ServerConfig(url=f"udpout:127.0.0.1:{port}"), WorldPlant(world), VEH, clock=clock)
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    comp = Companion(conn)
    try:
        comp.expect("HEARTBEAT", from_ap)
        for mid in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION):
            assert comp.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 20000).result == 0
        comp.streaming = True
        t0 = comp.expect("LOCAL_POSITION_NED").time_boot_ms
        comp.expect("LOCAL_POSITION_NED", lambda m: m.time_boot_ms > t0 + 1100)
        assert comp.command(M.MAV_CMD_DO_SET_MODE, 1, 6).result == M.MAV_RESULT_ACCEPTED
        t1 = comp.expect("LOCAL_POSITION_NED").time_boot_ms
        lpn = comp.expect("LOCAL_POSITION_NED", lambda m: m.time_boot_ms > t1 + 2000, timeout=20)
        # thrust 0.5 = the true hover thrust: level and no wind, it stays where it was
        assert abs(lpn.z + 10.0) < 0.5 and abs(lpn.vz) < 0.3
        odo = comp.expect("ODOMETRY", lambda m: m.get_srcSystem() == 2)
        assert -8.0 < odo.z < 6.0  # the pad: 1 m above a heave of a few metres
        assert comp.expect("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_IN_AIR
    finally:
        srv.request_stop()
        th.join(10)
        srv.close()
        conn.close()
    st = srv.stats
    assert st["lockstep_releases"] > 100 and st["setpoint_applied"] > 50


@pytest.mark.slow
def test_cli_defaults_record_and_clean_sigterm(tmp_path):
    import signal
    import subprocess
    import sys

    conn = connect("udpin:127.0.0.1:0", 1, 191)
    port = conn.port.getsockname()[1]
    rec = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "sitl_bridge", "--url", f"udpout:127.0.0.1:{port}",
                             "--record", str(rec), "--log-level", "warning"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        comp = Companion(conn)
        hb = comp.expect("HEARTBEAT", from_ap, timeout=20)
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4
        comp.expect("ATTITUDE", lambda m: m.time_boot_ms > 500, timeout=10)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        conn.close()
    assert proc.returncode == 0, err
    from sitl_bridge.record import load_record

    r = load_record(rec)
    assert r["metadata"]["closed"] is True
    t = r["arrays"]["time_s"]
    assert len(t) > 20 and np.all(np.diff(t) > 0)


@pytest.mark.parametrize("argv, text", [
    (["--clock", "warp"], "--clock"),
    (["--speedup", "0"], "speedup"),
    (["--url", "sctp:127.0.0.1:5760"], "udpout:HOST:PORT"),
    (["--url", "/dev/ttyAMA0,12345"], "baud"),
    (["--sea-state", "12"], "sea-state"),
    (["--ship-sysid", "1"], "ship-sysid"),
    (["--duration", "abc"], "--duration"),
])
def test_cli_bad_input_is_one_line_and_exit_2(argv, text, capsys):
    from sitl_bridge.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert text in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_cli_help_documents_every_option(capsys):
    from sitl_bridge.cli import build_parser

    text = build_parser().format_help()
    for opt in ("--autopilot-type", "--url", "--ship-url", "--ship-sysid", "--clock", "--speedup",
                "--lockstep-timeout", "--duration", "--seed", "--sea-state", "--wind-kt", "--deck",
                "--record", "--start", "--vehicle"):
        assert opt in text
    for action in build_parser()._actions:
        assert action.help, action.option_strings


def test_signing_hook_signs_and_rejects_unsigned():
    key = bytes(range(32))
    conn = connect("udpin:127.0.0.1:0", 1, 191)
    port = conn.port.getsockname()[1]
    clock = SimClock(ClockConfig(mode=ClockMode.SPEEDUP, speedup=2.0, duration_s=600.0))
    srv = SitlServer(ServerConfig(url=f"udpout:127.0.0.1:{port}"), PointMassPlant(), VEH, clock=clock)
    srv.setup_signing(key)
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    comp = Companion(conn)
    try:
        hb = comp.expect("HEARTBEAT", from_ap)
        assert hb.get_header().incompat_flags & M.MAVLINK_IFLAG_SIGNED
        comp.conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                        M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        assert comp.pump(lambda m: m.get_type() == "COMMAND_ACK", timeout=0.5) is None
        comp.conn.setup_signing(key, sign_outgoing=True)
        assert comp.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
    finally:
        srv.request_stop()
        th.join(10)
        srv.close()
        conn.close()
    assert srv.stats["rx_bad_signature"] == 1
    with pytest.raises(ValueError, match="32 bytes"):
        srv.setup_signing(b"short")
