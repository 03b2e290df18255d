"""Test peers for the companion over UDP loopback: a scripted PX4-like autopilot with its ship, and
a generator of bad input.

:class:`ScriptedAutopilot` is a thread that speaks the ``docs/mavlink.md`` contract on a socket
bound to 127.0.0.1: HEARTBEAT (PX4, its mode and arming), EXTENDED_SYS_STATE, the ship's ODOMETRY,
ATTITUDE_QUATERNION and LOCAL_POSITION_NED at 50 Hz for a vehicle that stands still 1.4 m off a
still pad, 9.3 m above it (wall clock since start as ``time_boot_ms``), and answers COMMAND_LONG (mode changes,
arming: accepted), PARAM_REQUEST_READ (MPC_THR_HOVER). It ignores the setpoints it receives but
records every message from the companion with its arrival time, so that a test observes the wire:
which setpoint answered which telemetry frame and how late, the safe setpoint at shutdown, the
health messages, the signatures. With ``key`` it signs what it sends and checks what it receives
(:func:`companion.signing.setup_signing`).

:func:`bad_frames` builds the bad input of issue 8 (random bytes, truncated and corrupted frames,
wrong CRC, unknown ids, MAVLink 1 frames, NaN / infinity / out-of-range fields, messages from other
systems), each datagram tagged with the counter the companion should put it under.

Not the project's simulator (``sitl_bridge``): nothing here moves.
"""

from __future__ import annotations

import math
import select
import socket
import struct
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion import signing
from companion.mav import mavlink2

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))  # one port allocator for all tests
from procs import free_udp_port  # noqa: E402, F401 - the companion tests take it from here

M = mavlink2
PX4_OFFBOARD = 6 << 16
PX4_LOITER = (4 << 16) | (3 << 24)




class _SockFile:
    """The ``file`` of a pymavlink MAVLink encoder: each frame is one datagram to ``dest``."""

    def __init__(self, sock: socket.socket, dest: tuple[str, int]):
        self.sock = sock
        self.dest = dest

    def write(self, buf: bytes) -> None:
        try:
            self.sock.sendto(bytes(buf), self.dest)
        except OSError:
            pass


def encoder(sysid: int, compid: int, key: bytes | None = None, out: Any = None) -> Any:
    """A pymavlink MAVLink 2 encoder (``out`` has ``write(bytes)``), signing with ``key``."""
    mav = M.MAVLink(out, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    if key is not None:
        signing.setup_signing(mav, key, 0)
    return mav


@dataclass
class Received:
    wall_s: float
    msg: Any

    @property
    def type(self) -> str:
        return self.msg.get_type()


@dataclass
class ScriptedAutopilot:
    """A still PX4-like vehicle and its ship on one UDP socket (see the module docstring)."""

    companion_port: int
    key: bytes | None = None
    rate_hz: float = 50.0
    heartbeat_every: int = 10
    """Frames between HEARTBEATs (5 Hz: a quicker test than PX4's 1 Hz)."""
    hover: float = 0.5
    pos_ned_m: tuple[float, float, float] = (1.0, 1.0, -10.3)
    """Where the vehicle stands still: off the pad, so that the companion's setpoints are not level."""
    received: list[Received] = field(default_factory=list)
    sent_frames: dict[int, float] = field(default_factory=dict)
    """time_boot_ms of each LOCAL_POSITION_NED -> wall time it was sent."""
    answers: dict[int, float] = field(default_factory=dict)
    """time_boot_ms -> wall time of the first SET_ATTITUDE_TARGET that echoed it."""
    rx_bad: int = 0

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        out = _SockFile(self.sock, ("127.0.0.1", self.companion_port))
        self.ap = encoder(1, 1, self.key, out)
        self.ship = encoder(2, 1, self.key, out)
        self.parser = M.MAVLink(None, srcSystem=250, srcComponent=1)
        self.parser.robust_parsing = True
        self.monitor = signing.setup_signing(self.parser, self.key, 0, sign_outgoing=False) if self.key else None
        self.mode = PX4_LOITER
        self.armed = True
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="scripted-autopilot", daemon=True)
        self.t0 = time.monotonic()

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    # -- lifecycle -------------------------------------------------------------------------------
    def start(self) -> ScriptedAutopilot:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.sock.close()

    def __enter__(self) -> ScriptedAutopilot:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    # -- queries -----------------------------------------------------------------------------------
    def of_type(self, mtype: str) -> list[Received]:
        with self.lock:
            return [r for r in self.received if r.type == mtype]

    def wait_for(self, pred, timeout_s: float) -> bool:  # noqa: ANN001
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if pred(self):
                return True
            time.sleep(0.02)
        return bool(pred(self))

    # -- the loop ----------------------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_frame = time.monotonic()
        n = 0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_frame:
                self._frame(n, now)
                n += 1
                next_frame += period
                if now - next_frame > 0.5:  # fell far behind (a loaded machine): do not burst
                    next_frame = now + period
                continue
            r, _, _ = select.select([self.sock], [], [], max(0.0, min(next_frame - now, 0.05)))
            if r:
                self._receive()

    def _frame(self, n: int, now: float) -> None:
        tb = int(round((now - self.t0) * 1000.0))
        if n % self.heartbeat_every == 0:
            self.ap.heartbeat_send(2, 12, 1 | (128 if self.armed else 0), self.mode, 4 if self.armed else 3)
            self.ship.heartbeat_send(11, 8, 0, 0, 4)
        if n % 10 == 0:
            self.ap.extended_sys_state_send(0, 2 if self.armed else 1)
        nan = [math.nan] * 21
        self.ship.odometry_send(tb * 1000, 1, 1, 0.0, 0.0, -1.0, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                nan, nan, 0, 0, 100)
        self.ap.attitude_quaternion_send(tb, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.sent_frames[tb] = time.monotonic()
        self.ap.local_position_ned_send(tb, *self.pos_ned_m, 0.0, 0.0, 0.0)

    def _receive(self) -> None:
        for _ in range(200):
            try:
                data, _addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            now = time.monotonic()
            msgs = self.parser.parse_buffer(data) or []
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.rx_bad += 1
                    continue
                with self.lock:
                    self.received.append(Received(now, m))
                self._answer(m, now)

    def _answer(self, m: Any, now: float) -> None:
        t = m.get_type()
        if t == "SET_ATTITUDE_TARGET":
            self.answers.setdefault(int(m.time_boot_ms), now)
        elif t == "COMMAND_LONG":
            if m.command == 176:
                self.mode = PX4_OFFBOARD if int(m.param2) == 6 else PX4_LOITER
            elif m.command == 400:
                self.armed = bool(int(m.param1))
            self.ap.command_ack_send(m.command, 0)
        elif t == "PARAM_REQUEST_READ":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            if name == "MPC_THR_HOVER":
                self.ap.param_value_send(b"MPC_THR_HOVER", self.hover, 9, 1, 0)

    # -- measures ------------------------------------------------------------------------------
    def frame_latencies_s(self, t_from: float, t_to: float) -> tuple[int, np.ndarray]:
        """Frames sent in ``[t_from, t_to)`` (wall) and the latency of each answered one."""
        frames = [(tb, ts) for tb, ts in list(self.sent_frames.items()) if t_from <= ts < t_to]
        lat = [self.answers[tb] - ts for tb, ts in frames if tb in self.answers]
        return len(frames), np.array(lat)


# ================================================================================================
# Bad input


def _frame_v2(msgid: int, payload: bytes, sysid: int, compid: int, seq: int = 0, crc_extra: int = 0) -> bytes:
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16)
    crc = M.x25crc(head[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return head + payload + struct.pack("<H", crc.crc)


def bad_frames(rng: np.random.Generator, n: int = 2000) -> list[tuple[str, bytes]]:
    """``n`` datagrams of bad input, each ``(kind, bytes)``: ``random``, ``truncated``,
    ``bad_crc``, ``unknown_id``, ``mavlink1``, ``not_finite``, ``out_of_range``, ``foreign``,
    ``not_an_autopilot``. None of them is valid input for the companion."""
    out: list[tuple[str, bytes]] = []
    ap = M.MAVLink(None, srcSystem=1, srcComponent=1)
    foreign = M.MAVLink(None, srcSystem=77, srcComponent=1)
    v1 = M.MAVLink(None, srcSystem=1, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    nan = [math.nan] * 21

    def good() -> bytes:
        k = int(rng.integers(3))
        if k == 0:
            return ap.local_position_ned_encode(int(rng.integers(1, 2**31)), 1.0, 2.0, -10.0, 0.0, 0.0, 0.0).pack(ap)
        if k == 1:
            return ap.attitude_quaternion_encode(5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap)
        return ap.odometry_encode(5, 1, 1, 0.0, 0.0, -1.0, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                  nan, nan, 0, 0, 100).pack(ap)

    kinds = ("random", "truncated", "bad_crc", "unknown_id", "mavlink1", "not_finite", "out_of_range",
             "foreign", "not_an_autopilot")
    for i in range(n):
        kind = kinds[i % len(kinds)]
        if kind == "random":
            data = rng.bytes(int(rng.integers(1, 300)))
        elif kind == "truncated":
            g = good()
            data = g[: int(rng.integers(1, len(g) - 1))]
            if data[:1] != b"\xfd":
                data = b"\xfd" + data[1:]
        elif kind == "bad_crc":
            g = bytearray(good())
            g[-1] ^= 0x5A
            data = bytes(g)
        elif kind == "unknown_id":
            data = _frame_v2(0xABCDE, rng.bytes(int(rng.integers(1, 60))), 1, 1)
        elif kind == "mavlink1":
            data = v1.local_position_ned_encode(3, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0).pack(v1, force_mavlink1=True)
        elif kind == "not_finite":
            v = [1.0, 2.0, -10.0, 0.0, 0.0, 0.0]
            v[int(rng.integers(6))] = [math.nan, math.inf, -math.inf][int(rng.integers(3))]
            data = ap.local_position_ned_encode(int(rng.integers(1, 2**31)), *v).pack(ap)
        elif kind == "out_of_range":
            data = ap.attitude_quaternion_encode(7, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap)
        elif kind == "foreign":
            data = foreign.local_position_ned_encode(9, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0).pack(foreign)
        else:  # an autopilot's HEARTBEAT that says it is no autopilot
            data = ap.heartbeat_encode(2, 8, 0, 0, 4).pack(ap)
        out.append((kind, bytes(data)))
    return out


FLOOD_SCRIPT = r"""
import os, sys, time
import numpy as np
sys.path.insert(0, sys.argv[5])
from udp_peer import bad_frames
import socket
os.nice(10)  # the flooder shares the machine's 2 cores: the companion and the peer have them first
port, rate, total, seed = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
frames = [f for _, f in bad_frames(np.random.default_rng(seed), 4000)]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
sent, t0, i = 0, time.monotonic(), 0
while sent < total:
    now = time.monotonic()
    if now - t0 >= 60.0:  # a guard against a hang, far beyond the flood's own length at RATE
        break
    due = min(total, int((now - t0) * rate))
    while sent < due:
        try:
            s.sendto(frames[i % len(frames)], ("127.0.0.1", port))
        except OSError:
            pass
        sent += 1
        i += 1
    time.sleep(0.001)
print(sent, flush=True)
"""
"""A process that sends TOTAL of :func:`bad_frames` to ``127.0.0.1:PORT`` at up to RATE datagrams
per second (argv: PORT RATE TOTAL SEED DIR-OF-THIS-MODULE); prints how many it sent. A count, not
a duration: a flooder starved of the CPU sends the same flood, later (a time-boxed one sent fewer
datagrams on a loaded machine)."""
