"""Benchmark of the SITL bridge: self-stepping speed and real-time telemetry jitter.

    python tools/bench_sitl.py [--sim-s 30] [--repeats 3] [--realtime-s 12]

1. **Self-stepping speed** (simulated seconds per wall second, median of ``--repeats`` runs of
   ``--sim-s`` simulated seconds at 1 kHz physics, the paper's sea and wind):

   * ``hold/selfstep``: the PX4 persona hovering in AUTO.LOITER with PX4's default streams and
     no peer (``--clock selfstep``: the simulator stepping itself);
   * ``offboard/lockstep``: lockstep with an in-process companion on a :class:`EchoLink` that
     answers every LOCAL_POSITION_NED with a SET_ATTITUDE_TARGET at once (LOCAL_POSITION_NED
     and ATTITUDE_QUATERNION at 50 Hz as the companion requests them, OFFBOARD after 1.5 s):
     the full handshake without a second process. Target: >= 20x real time (issue 15: >= 50x).

   Each case prints the real-time factor by the wall clock (simulated s / wall s) and by the
   process's CPU time (simulated s / CPU s of this process, ``time.process_time``): on a loaded
   machine the wall figure falls with the load, the CPU figure much less. ``--speed-only``
   skips the real-time jitter runs; ``--case offboard/lockstep`` runs only that speed case.

2. **Real-time jitter** for ATTITUDE (100 Hz), LOCAL_POSITION_NED (30 Hz) and the ship's
   ODOMETRY (50 Hz): the median, 99th percentile and maximum of ``|interval - nominal|`` (the
   nominal interval is the difference of the messages' simulation-time stamps) after a 2 s
   warm-up, at the sender (a :class:`StampLink` notes when each frame leaves) and at a receiver
   (``sitl-bridge --clock realtime`` in a subprocess, a raw UDP socket here timestamps every
   datagram; this includes the receiver's own scheduling) and, for the same datagrams, by the
   kernel's arrival stamp (``SO_TIMESTAMPNS``: the wire, without the receiver's wake-up).
   Target: p99 within 1 ms.

No timing is asserted anywhere in the tests; this script prints the figures.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import struct
import subprocess
import sys
import time
from collections import deque

import numpy as np

from companion.mav import mavlink2 as M
from sitl_bridge.cli import build, build_parser
from sitl_bridge.server import Link, UdpLink
from tools.bench_load import cpu_busy, load_since

LPN_ID = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED


class EchoLink(Link):
    """A link to an ideal in-process companion: every LOCAL_POSITION_NED the server sends is
    answered at once with a hover SET_ATTITUDE_TARGET echoing its ``time_boot_ms``; it also
    requests 50 Hz LPN / ATTITUDE_QUATERNION at the start and OFFBOARD after ``offboard_at_ms``."""

    name = "echo"

    def __init__(self, thrust: float = 0.5, offboard_at_ms: int = 1500) -> None:
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=191)
        self.thrust = thrust
        self.offboard_at_ms = offboard_at_ms
        self.inbox: deque[bytes] = deque()
        self._mode_sent = False
        for mid in (LPN_ID, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION):
            self._queue(self.mav.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                     mid, 20000, 0, 0, 0, 0, 0))

    def _queue(self, msg) -> None:
        self.inbox.append(bytes(msg.pack(self.mav)))
        self.mav.seq = (self.mav.seq + 1) % 256

    def send(self, data: bytes) -> None:
        if len(data) >= 14 and data[0] == 0xFD:
            msgid = data[7] | (data[8] << 8) | (data[9] << 16)
            if msgid == LPN_ID:
                t_ms = struct.unpack_from("<I", data, 10)[0]
                self._queue(self.mav.set_attitude_target_encode(t_ms, 1, 1, 7, (1.0, 0.0, 0.0, 0.0),
                                                                0.0, 0.0, 0.0, self.thrust))
                if not self._mode_sent and t_ms >= self.offboard_at_ms:
                    self._mode_sent = True
                    self._queue(self.mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0,
                                                             1, 6, 0, 0, 0, 0, 0))

    def recv(self, max_datagrams: int = 256) -> list[bytes]:
        out: list[bytes] = []
        while self.inbox and len(out) < max_datagrams:
            out.append(self.inbox.popleft())
        return out


def _server(argv: list[str], links=None):
    server, _world = build(build_parser().parse_args(argv), links=links)
    return server


SPEED_CASES = {
    "hold/selfstep": (["--clock", "selfstep", "--url", "udpout:127.0.0.1:9"], None),
    "offboard/lockstep": (["--clock", "lockstep"], "echo"),
}


def bench_speed(sim_s: float, repeats: int, only: list[str] | None = None) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, (argv, link) in SPEED_CASES.items():
        if only and name not in only:
            continue
        load0 = cpu_busy()
        speeds, cpu_speeds = [], []
        for _ in range(repeats):
            links = {"autopilot": EchoLink()} if link == "echo" else None
            srv = _server(argv + ["--duration", str(sim_s), "--log-level", "warning"], links)
            t0, c0 = time.perf_counter(), time.process_time()
            stats = srv.run()
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            srv.close()
            speeds.append(sim_s / wall)
            cpu_speeds.append(sim_s / cpu)
            if link == "echo":
                assert srv.persona.mode_name == "OFFBOARD", srv.persona.mode_name
                assert stats["lockstep_timeouts"] == 0, stats
        out[name] = statistics.median(speeds)
        out[name + " cpu"] = statistics.median(cpu_speeds)
        target = "  (target >= 50x)" if link == "echo" else ""
        print(f"{name:20s} real-time factor x{statistics.median(speeds):6.1f} by wall, "
              f"x{statistics.median(cpu_speeds):6.1f} by CPU time{target} "
              f"(runs wall: {', '.join(f'{s:.1f}' for s in speeds)}; "
              f"CPU: {', '.join(f'{s:.1f}' for s in cpu_speeds)}; {load_since(load0)})")
    return out


class StampLink(UdpLink):
    """A UDP link that notes the wall time at which each frame leaves (sender-side jitter)."""

    def __init__(self, url: str) -> None:
        super().__init__(url, name="stamp")
        self.sent: dict[tuple[int, int], list[tuple[float, float]]] = {}

    def send(self, data: bytes) -> None:
        super().send(data)
        _note(self.sent, data, time.perf_counter())


def _note(table: dict, data: bytes, wall_s: float) -> None:
    if len(data) >= 18 and data[0] == 0xFD:
        key = (data[5], data[7] | (data[8] << 8) | (data[9] << 16))
        if key[1] == M.MAVLINK_MSG_ID_ODOMETRY:
            stamp_s = struct.unpack_from("<Q", data, 10)[0] * 1e-6  # time_usec
        else:
            stamp_s = struct.unpack_from("<I", data, 10)[0] * 1e-3  # time_boot_ms
        table.setdefault(key, []).append((wall_s, stamp_s))


def _report(title: str, table: dict) -> None:
    print(title)
    for label, key, hz in (("ATTITUDE", (1, M.MAVLINK_MSG_ID_ATTITUDE), 100.0),
                           ("LOCAL_POSITION_NED", (1, LPN_ID), 30.0),
                           ("deck ODOMETRY", (2, M.MAVLINK_MSG_ID_ODOMETRY), 50.0)):
        a = np.asarray(table.get(key, []), dtype=float).reshape(-1, 2)
        if len(a) < 10:
            print(f"  {label:20s} too few samples ({len(a)})")
            continue
        a = a[a[:, 0] > a[0, 0] + 2.0]
        # nominal interval: the difference of the simulation-time stamps (= wall time in real
        # time; the 30 Hz stream sits on the 1 ms physics grid, 33 or 34 ms)
        err = np.abs(np.diff(a[:, 0]) - np.diff(a[:, 1])) * 1e3
        print(f"  {label:20s} {hz:5.0f} Hz n={len(err):5d}  p50 {np.median(err):.3f} ms  p99 "
              f"{np.percentile(err, 99):.3f} ms  max {err.max():.3f} ms")


def bench_jitter_sender(seconds: float) -> None:
    link = StampLink("udpout:127.0.0.1:9")
    srv = _server(["--clock", "realtime", "--duration", str(seconds), "--log-level", "warning"],
                  {"autopilot": link})
    srv.run()
    srv.close()
    _report(f"real-time interval error |dt - nominal| at the sender over {seconds:.0f} s "
            "(2 s warm-up dropped):", link.sent)


def bench_jitter(seconds: float) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.settimeout(0.5)
    kernel_stamps = _enable_kernel_stamps(sock)
    port = sock.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "sitl_bridge", "--clock", "realtime",
                             "--duration", str(seconds), "--url", f"udpout:127.0.0.1:{port}",
                             "--log-level", "warning"])
    arrivals: dict[tuple[int, int], list[tuple[float, float]]] = {}
    in_kernel: dict[tuple[int, int], list[tuple[float, float]]] = {}
    deadline = time.monotonic() + seconds + 30
    try:
        while time.monotonic() < deadline:
            try:
                data, anc, _, _ = sock.recvmsg(65535, socket.CMSG_SPACE(16))
            except TimeoutError:
                if proc.poll() is not None:
                    break
                continue
            _note(arrivals, data, time.perf_counter())
            for level, kind, raw in anc:
                if kernel_stamps and level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(raw) >= 16:
                    sec, nsec = struct.unpack_from("qq", raw)
                    _note(in_kernel, data, sec + nsec * 1e-9)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
        sock.close()
    _report(f"real-time interval error |dt - nominal| at a receiver in another process over "
            f"{seconds:.0f} s (2 s warm-up dropped):", arrivals)
    if in_kernel:
        _report("  the same datagrams by the kernel's arrival stamp (SO_TIMESTAMPNS: the wire, without "
                "the receiver's wake-up):", in_kernel)


SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
"""Linux's per-datagram arrival stamp (struct timespec, CLOCK_REALTIME) as ancillary data."""


def _enable_kernel_stamps(sock: socket.socket) -> bool:
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim-s", type=float, default=30.0, help="simulated seconds per speed run")
    ap.add_argument("--repeats", type=int, default=3, help="speed runs per case (median)")
    ap.add_argument("--realtime-s", type=float, default=12.0, help="length of the real-time run (s)")
    ap.add_argument("--speed-only", action="store_true", help="skip the real-time jitter runs")
    ap.add_argument("--case", action="append", choices=sorted(SPEED_CASES),
                    help="run only this speed case (repeatable; default: all)")
    args = ap.parse_args(argv)
    bench_speed(args.sim_s, args.repeats, args.case)
    if args.speed_only:
        return 0
    bench_jitter_sender(args.realtime_s)
    bench_jitter(args.realtime_s)
    return 0


if __name__ == "__main__":
    sys.exit(main())
