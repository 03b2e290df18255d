"""Test doubles for the simulator's MAVLink endpoint: a small plant, in-process links, frames.

Imported by the fault, fuzz and signing tests (``sys.path`` insert: ``--import-mode=importlib``).
"""

from __future__ import annotations

import math
import struct
from collections import deque
from collections.abc import Callable

import numpy as np

from companion.constants import GRAVITY_M_S2
from companion.frames import tilt_cosine
from companion.mav import mavlink2
from companion.params import load_vehicle
from sitl_bridge.clock import ClockConfig, ClockMode, SimClock
from sitl_bridge.links import Link
from sitl_bridge.personas import AutopilotType, DemandKind, VehicleView
from sitl_bridge.server import DeckSample, ServerConfig, SitlServer

M = mavlink2
VEH = load_vehicle()
LPN_ID = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED


class PointMassPlant:
    """A vertical point mass under the persona's demand: enough to exercise the protocol."""

    physics_dt_s = 0.001

    def __init__(self, airborne: bool = True) -> None:
        self.steps = 0
        self.pos = np.array([1.0, 1.0, -10.0 if airborne else 0.0])
        self.vel = np.zeros(3)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.thrust_n = VEH.weight_n if airborne else 0.0
        self.demand = None

    @property
    def time_s(self) -> float:
        return self.steps * self.physics_dt_s

    def vehicle_view(self) -> VehicleView:
        return VehicleView(self.pos.copy(), self.vel.copy(), self.q.copy(), np.zeros(3),
                           self.thrust_n / VEH.max_thrust_n)

    def deck_sample(self) -> DeckSample:
        t = self.time_s
        return DeckSample(np.array([0.0, 0.0, 0.3 * math.sin(t)]),
                          np.array([0.0, 0.0, 0.3 * math.cos(t)]),
                          np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))

    def apply(self, demand, armed: bool) -> None:
        self.demand = demand
        m, k = VEH.mass_kg, demand.kind
        if k in (DemandKind.DISARMED, DemandKind.IDLE):
            thrust = 0.0
        elif k is DemandKind.ATTITUDE_THRUST:
            self.q = np.array(demand.q_sp_ned_to_frd)
            thrust = demand.thrust_n
        elif k is DemandKind.ATTITUDE_CLIMB:
            self.q = np.array(demand.q_sp_ned_to_frd)
            thrust = m * (GRAVITY_M_S2 + 3.0 * (demand.climb_rate_m_s + self.vel[2]))
        elif k is DemandKind.HOLD:
            thrust = m * (GRAVITY_M_S2 + 2.0 * (self.pos[2] - demand.hold_pos_ned_m[2]) + 3.0 * self.vel[2])
        else:  # LAND
            thrust = m * (GRAVITY_M_S2 + 3.0 * (self.vel[2] - demand.descent_speed_m_s))
        self.thrust_n = float(min(max(thrust, 0.0), VEH.max_thrust_n))

    def step(self, n: int) -> None:
        dt = self.physics_dt_s
        az0 = GRAVITY_M_S2 - self.thrust_n * float(tilt_cosine(self.q)) / VEH.mass_kg
        for _ in range(n):
            self.vel[2] += az0 * dt
            self.pos[2] += self.vel[2] * dt
            if self.pos[2] >= 0.0:
                self.pos[2], self.vel[2] = 0.0, min(self.vel[2], 0.0)
        self.steps += n

    def attitude_target(self):
        return self.q, np.zeros(3), self.thrust_n / VEH.max_thrust_n


class LoopLink(Link):
    """An in-process link: records every datagram the server sends (with the server's
    simulation time when ``clock`` is set) and hands out queued datagrams; optionally answers
    every LOCAL_POSITION_NED with a hover setpoint echoing its ``time_boot_ms`` (an ideal
    companion)."""

    name = "loop"

    def __init__(self, answer: bool = False, thrust: float = 0.5,
                 clock: Callable[[], float] | None = None) -> None:
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=191)
        self.answer = answer
        self.thrust = thrust
        self.clock = clock
        self.inbox: deque[bytes] = deque()
        self.sent: list[tuple[float, bytes]] = []

    def queue(self, data: bytes) -> None:
        self.inbox.append(bytes(data))

    def queue_msg(self, msg) -> bytes:
        data = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.inbox.append(data)
        return data

    def send(self, data: bytes) -> None:
        self.sent.append((self.clock() if self.clock else math.nan, bytes(data)))
        if self.answer and len(data) >= 14 and data[0] == 0xFD:
            if data[7] | (data[8] << 8) | (data[9] << 16) == LPN_ID:
                t_ms = struct.unpack_from("<I", bytes(data[10:10 + data[1]]).ljust(4, b"\0"))[0]
                self.queue_msg(self.mav.set_attitude_target_encode(
                    t_ms, 1, 1, 7, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, self.thrust))

    def recv(self, max_datagrams: int = 256) -> list[bytes]:
        out: list[bytes] = []
        while self.inbox and len(out) < max_datagrams:
            out.append(self.inbox.popleft())
        return out

    def decoded(self) -> list:
        """Every frame sent so far, decoded (a fresh parser: signatures not checked)."""
        p = M.MAVLink(None)
        out = []
        for _, data in self.sent:
            for m in p.parse_buffer(data) or []:
                out.append(m)
        return out


def make_server(link: Link | None = None, mode: ClockMode = ClockMode.SELFSTEP,
                autopilot: AutopilotType = AutopilotType.PX4, duration_s: float = 600.0,
                plant=None, **cfg) -> SitlServer:
    """A server on an in-process link (no sockets) with a deterministic clock."""
    link = link or LoopLink()
    clock = SimClock(ClockConfig(mode=mode, speedup=1000.0, duration_s=duration_s))
    return SitlServer(ServerConfig(autopilot=autopilot, **cfg), plant or PointMassPlant(), VEH,
                      clock=clock, links={"autopilot": link})


def frame(msg_id: int, payload: bytes, sysid: int = 1, compid: int = 191, crc_ok: bool = True,
          seq: int = 0, incompat: int = 0) -> bytes:
    """A raw MAVLink 2 frame (the CRC computed with the message's CRC_EXTRA when known)."""
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), incompat, 0, seq, sysid, compid,
                         msg_id & 0xFFFF, msg_id >> 16)
    crc = M.x25crc(header[1:] + payload)
    extra = M.mavlink_map[msg_id].crc_extra if msg_id in M.mavlink_map else 0
    crc.accumulate(bytes([extra]))
    value = crc.crc if crc_ok else crc.crc ^ 0xFFFF
    return header + payload + struct.pack("<H", value)


__all__ = ["LoopLink", "PointMassPlant", "VEH", "frame", "make_server"]
