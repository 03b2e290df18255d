"""Test doubles for the companion: an in-memory MAVLink pipe and a tiny scripted PX4 / ArduPilot.

:class:`FakeWorld` is deliberately simple (a point mass whose tilt follows the setpoint through
a first-order lag, a sinusoidal deck, an inelastic pad contact): it is a fake link peer for the
daemon's tests, not the project's simulator (``sitl_bridge``), and it runs on simulated time so
that a landing takes a few seconds of CPU.
"""

from __future__ import annotations

import math
import struct
import types
from collections import deque
from dataclasses import dataclass

import numpy as np

from companion import frames
from companion.constants import GRAVITY_M_S2
from companion.mav import mavlink2

PAPER_P1 = np.array([[0.0558919623075175, -0.11178390856247133], [-0.11178390856247133, 0.6309451948444493]])
PAPER_P2 = np.array([[0.5296292155999067, -1.5888876467997202], [-1.5888876467997202, 6.239202127618671]])
PAPER_K = np.array([-22.305321241548864, -9.508333440992157])


def paper_gains() -> types.SimpleNamespace:
    """A GainSet-like object with the paper's Section IV.B numbers (no file needed)."""
    return types.SimpleNamespace(k=PAPER_K, p_nominal=PAPER_P1, p_noise=PAPER_P2, alpha=2.0, tau=(2.0, 2.0),
                                 impulse_bound_n_s=3.12, mass_kg=1.25, sha256="")


class FakeConn:
    """A pymavlink-like connection over in-memory byte queues (no fd: polled)."""

    def __init__(self, sysid: int, compid: int, inbox: deque, outbox: deque):
        self.mav = mavlink2.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.inbox = inbox
        self.outbox = outbox
        self.fd = None
        self.closed = False

    def write(self, buf: bytes) -> None:
        self.outbox.append(bytes(buf))

    def recv_match(self, blocking: bool = False):  # noqa: ANN201
        while True:
            data = self.inbox.popleft() if self.inbox else b""
            m = self.mav.parse_char(data)
            if m is not None:
                return m
            if not self.inbox:
                return None

    def close(self) -> None:
        self.closed = True


def pipe(a_sys: int, a_comp: int, b_sys: int, b_comp: int) -> tuple[FakeConn, FakeConn]:
    """Two connected :class:`FakeConn` ends."""
    ab: deque = deque()
    ba: deque = deque()
    return FakeConn(a_sys, a_comp, ba, ab), FakeConn(b_sys, b_comp, ab, ba)


@dataclass
class WorldConfig:
    kind: str = "px4"                # or "ardupilot"
    hover: float = 0.5
    t_max_n: float = 24.5166
    mass_kg: float = 1.25
    start_pos: tuple[float, float, float] = (1.0, 1.0, -10.0)
    heave_amp_m: float = 1.0
    heave_period_s: float = 9.0
    pad_above_deck_m: float = 1.0
    gear_m: float = 0.15
    wind_accel_n_m_s2: float = 2.59   # K_w V / m for 15.4 m/s
    attitude_bandwidth: float = 8.0
    rate_hz: float = 50.0
    answer_commands: bool = True
    send_heartbeat: bool = True
    deck_alive: bool = True
    attitude_alive: bool = True
    deck_offset_m: float = 0.0        # a bias added to the reported pad height (a faulty deck sensor)
    param_set_works: bool = True
    offboard_needs_stream_s: float = 1.0


class FakeWorld:
    """A scripted autopilot (system 1, component 1) and ship (system 2) on one in-memory link."""

    def __init__(self, cfg: WorldConfig | None = None):
        self.cfg = cfg or WorldConfig()
        c = self.cfg
        self.companion_conn, self.ap_conn = pipe(1, 191, 1, 1)
        self.ship_mav = mavlink2.MAVLink(self.ap_conn, srcSystem=2, srcComponent=1)
        self.t = 0.0
        self.pos = np.array(c.start_pos, dtype=float)
        self.vel = np.zeros(3)
        self.tau = np.array([-c.wind_accel_n_m_s2 / GRAVITY_M_S2, 0.0])
        self.yaw = 0.0
        self.armed = True
        self.mode = "hold"
        self.landed = False
        self.contact = False
        self.touchdown_speed: float | None = None
        self.touchdown_lateral: float | None = None
        self.params = {"MPC_THR_HOVER": (c.hover, 9), "MOT_THST_HOVER": (c.hover, 9), "GUID_OPTIONS": (0.0, 2),
                       "COM_OF_LOSS_T": (1.0, 9), "GUID_TIMEOUT": (3.0, 9),
                       # PX4's offboard-loss failsafe, at PX4's defaults (6: INT32, bytewise on the wire)
                       "COM_OBL_RC_ACT": (0.0, 6), "COM_FAIL_ACT_T": (5.0, 9), "RTL_CONE_ANG": (45.0, 6),
                       "RTL_LAND_DELAY": (0.0, 9)}
        self.sp: tuple | None = None
        self.sp_times: list[int] = []
        self.stream_start: float | None = None
        self.last_sp_t = -math.inf
        self.named: dict[str, float] = {}
        self.texts: list[str] = []
        self.commands: list[tuple[int, float, float]] = []
        self._next_hb = 0.0
        self._next_ess = 0.0
        self.garbage_next = False
        self.nan_next = False

    # -- deck ---------------------------------------------------------------------------------
    def deck(self, t: float) -> tuple[float, float]:
        w = 2 * math.pi / self.cfg.heave_period_s
        return self.cfg.heave_amp_m * math.sin(w * t), self.cfg.heave_amp_m * w * math.cos(w * t)

    def pad_z(self, t: float) -> float:
        return -(self.deck(t)[0] + self.cfg.pad_above_deck_m)

    # -- MAVLink in ---------------------------------------------------------------------------
    def _ack(self, cmd: int, result: int) -> None:
        if self.cfg.answer_commands:
            self.ap_conn.mav.command_ack_send(cmd, result)

    def receive(self) -> None:
        while True:
            m = self.ap_conn.recv_match()
            if m is None:
                return
            t = m.get_type()
            if t == "SET_ATTITUDE_TARGET":
                self.sp = (tuple(m.q), (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate), m.thrust, m.type_mask)
                self.sp_times.append(m.time_boot_ms)
                if self.stream_start is None or self.t - self.last_sp_t > 0.5:
                    self.stream_start = self.t
                self.last_sp_t = self.t
            elif t == "COMMAND_LONG":
                self.commands.append((m.command, m.param1, m.param2))
                if m.command == 511:
                    self._ack(511, 0)
                elif m.command == 176:
                    want = int(m.param2)
                    if self.cfg.kind == "px4" and want == 6:
                        ok = self.stream_start is not None and self.t - self.stream_start >= self.cfg.offboard_needs_stream_s
                        if ok:
                            self.mode = "offboard"
                        self._ack(176, 0 if ok else 1)
                    elif self.cfg.kind == "ardupilot" and want in (20, 4):
                        self.mode = "offboard"
                        self._ack(176, 0)
                    else:
                        self.mode = "hold"
                        self._ack(176, 0)
                elif m.command == 400:
                    if m.param1 == 0:
                        if self.landed or int(m.param2) == 21196:
                            self.armed = False
                            self._ack(400, 0)
                        else:
                            self._ack(400, 2)
                    else:
                        self.armed = True
                        self._ack(400, 0)
                else:
                    self._ack(m.command, 3)
            elif t == "PARAM_REQUEST_READ":
                self._param_value(m.param_id)
            elif t == "PARAM_SET":
                name = m.param_id
                if name in self.params and self.cfg.param_set_works:
                    ty = self.params[name][1]
                    v = float(m.param_value)
                    if self.cfg.kind == "px4" and ty != 9:  # PX4 sends integers bytewise
                        v = float(struct.unpack("<i", struct.pack("<f", v))[0])
                    self.params[name] = (v, ty)
                self._param_value(name)
            elif t == "NAMED_VALUE_FLOAT":
                self.named[m.name] = m.value
            elif t == "STATUSTEXT":
                self.texts.append(m.text)

    def _param_value(self, name: str) -> None:
        if name in self.params and self.cfg.answer_commands:
            v, ty = self.params[name]
            if self.cfg.kind == "px4" and ty != 9:
                v = struct.unpack("<f", struct.pack("<i", int(v)))[0]
            self.ap_conn.mav.param_value_send(name.encode(), v, ty, len(self.params), 0)

    # -- physics ------------------------------------------------------------------------------
    def _q(self) -> np.ndarray:
        tf, tr = self.tau[0], self.tau[1]  # yaw 0: heading frame = NED
        theta = -math.atan(tf)
        phi = math.atan(tr * math.cos(theta))
        return frames.quat_from_euler(phi, theta, self.yaw)

    def step(self, dt: float) -> None:
        c = self.cfg
        n = 4
        h = dt / n
        for _ in range(n):
            ds, dsd = self.deck(self.t)
            pad_h = ds + c.pad_above_deck_m
            if self.mode == "offboard" and self.armed and self.sp is not None:
                q, rates, thrust, mask = self.sp
                q = np.array(q)
                r = frames.rotation_frd_to_ned(q)
                tau_sp = -r[:2, 2] / r[2, 2]
                ff = np.zeros(2)
                self.tau += h * (c.attitude_bandwidth * (tau_sp - self.tau))
                _ = ff
                cz = 1.0 / math.sqrt(1.0 + float(self.tau @ self.tau))
                t_n = thrust * c.t_max_n
                if c.kind == "ardupilot":
                    t_n = t_n / cz
                acc_v = t_n * cz / c.mass_kg - GRAVITY_M_S2  # up
                acc_h = t_n * cz / c.mass_kg * self.tau + np.array([c.wind_accel_n_m_s2, 0.0])
            elif self.armed and not self.landed:
                # hold: the autopilot holds position, leaning into the wind
                self.tau = np.array([-c.wind_accel_n_m_s2 / GRAVITY_M_S2, 0.0])
                acc_v = -2.0 * (-self.pos[2] - (-c.start_pos[2])) - 2.0 * (-self.vel[2])
                acc_h = -1.0 * (self.pos[:2] - np.array(c.start_pos[:2])) - 2.0 * self.vel[:2]
            else:
                acc_v, acc_h = 0.0, np.zeros(2)
            self.vel[2] -= h * acc_v
            self.vel[:2] += h * acc_h
            self.pos += h * self.vel
            hh = -self.pos[2]
            if hh - pad_h <= c.gear_m:
                if not self.contact:
                    self.contact = True
                    self.touchdown_speed = (-self.vel[2]) - dsd
                    self.touchdown_lateral = float(np.hypot(self.pos[0], self.pos[1]))
                self.pos[2] = -(pad_h + c.gear_m)
                self.vel[2] = -dsd
                self.vel[:2] *= 0.0
                if self.sp is None or self.sp[2] < 0.3 * c.hover:
                    self.landed = True
            self.t += h

    # -- MAVLink out --------------------------------------------------------------------------
    def custom_mode(self) -> int:
        if self.cfg.kind == "px4":
            return (6 << 16) if self.mode == "offboard" else ((4 << 16) | (3 << 24))
        return 20 if self.mode == "offboard" else 5

    def send_frame(self) -> None:
        """One telemetry frame: HEARTBEATs when due, ODOMETRY, ATTITUDE_QUATERNION, LOCAL_POSITION_NED."""
        c = self.cfg
        mav = self.ap_conn.mav
        tb = int(round(self.t * 1000))
        if self.t >= self._next_hb and c.send_heartbeat:
            mav.heartbeat_send(2, 12 if c.kind == "px4" else 3, 1 | (128 if self.armed else 0), self.custom_mode(), 4)
            self.ship_mav.heartbeat_send(11, 8, 0, 0, 4)
            self._next_hb = self.t + 1.0
        if self.t >= self._next_ess and c.send_heartbeat:
            mav.extended_sys_state_send(0, 1 if self.landed or not self.armed else 2)
            self._next_ess = self.t + 0.2
        if self.garbage_next:
            self.ap_conn.write(b"\xfd\x09garbage-bytes-that-are-not-mavlink\x00\x01")
            self.garbage_next = False
        if c.deck_alive:
            ds, dsd = self.deck(self.t)
            nan = [math.nan] * 21
            self.ship_mav.odometry_send(int(self.t * 1e6), 1, 1, 0.0, 0.0, self.pad_z(self.t) - c.deck_offset_m, [1, 0, 0, 0],
                                        0.0, 0.0, -dsd, 0.0, 0.0, 0.0, nan, nan, 0, 0, 100)
        q = self._q()
        if c.attitude_alive:
            mav.attitude_quaternion_send(tb, *[float(v) for v in q], 0.0, 0.0, 0.0)
        x = math.nan if self.nan_next else float(self.pos[0])
        self.nan_next = False
        mav.local_position_ned_send(tb, x, float(self.pos[1]), float(self.pos[2]),
                                    float(self.vel[0]), float(self.vel[1]), float(self.vel[2]))


def run_lockstep(daemon, world: FakeWorld, seconds: float, stop_when=None) -> None:  # noqa: ANN001
    """Alternate world frames and daemon steps on simulated time (the daemon's clock is ``world.t``)."""
    dt = 1.0 / world.cfg.rate_hz
    end = world.t + seconds
    while world.t < end and not daemon.phase.terminal:
        world.send_frame()
        daemon.step(wait_s=0.0)
        daemon.step(wait_s=0.0)  # task steps and command answers within the frame
        world.receive()
        daemon.step(wait_s=0.0)
        world.receive()
        world.step(dt)
        if stop_when is not None and stop_when(daemon, world):
            break
