"""Benchmark: the stream framer (companion.link.stream.StreamFramer) and the companion's stream
receive path, on pymavlink-packed frames, clean and with garbage between them.

``python -m tools.bench_stream [--frames N] [--repeats R]`` prints the median cost per frame of:

* ``framer``: cutting a stream into frames (one read of 4096 bytes at a time);
* ``framer+garbage``: the same with 0-24 random bytes (markers included) before each frame;
* ``transport``: :meth:`companion.link.Transport.drain` over a socket pair (framer, pymavlink's
  decode of each frame, the counters), against the UDP path over loopback for comparison.

The companion's tick handles about 250 messages a second (PX4's onboard streams at the rates the
companion asks for); a 921600-baud line carries at most ~2300 40-byte frames a second.
"""

from __future__ import annotations

import argparse
import random
import socket
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any, cast

from companion.link import Transport
from companion.link.stream import StreamFramer
from companion.mav import connect
from companion.mav import mavlink2 as M
from tools.bench_load import cpu_busy, load_since


def _frames(n: int) -> list[bytes]:
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    for k in range(n):
        m = (M.MAVLink_local_position_ned_message(k, 1.0, 2.0, -10.0, 0.1, 0.2, 0.3) if k % 2 else
             M.MAVLink_attitude_quaternion_message(k, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3, [0.0] * 4))
        out.append(bytes(m.pack(mav)))
    return out


def _median_us(fn: Callable[[], int], repeats: int) -> float:
    costs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = fn()
        costs.append((time.perf_counter() - t0) / max(n, 1) * 1e6)
    return statistics.median(costs)


def bench_framer(data: bytes, repeats: int) -> float:
    def run() -> int:
        fr = StreamFramer()
        n = 0
        for i in range(0, len(data), 4096):
            n += sum(1 for ok, _ in fr.feed(data[i:i + 4096]) if ok)
        return n
    return _median_us(run, repeats)


class _SockStream:
    stream = True

    def __init__(self, sock: socket.socket) -> None:
        self.port = sock
        self.fd = sock.fileno()
        self.mav = M.MAVLink(self, srcSystem=1, srcComponent=191)
        self.mav.robust_parsing = True

    def write(self, buf: bytes) -> None:
        self.port.sendall(bytes(buf))


def bench_transport_stream(frames: list[bytes], repeats: int) -> float:
    data = b"".join(frames)

    def run() -> int:
        ours, theirs = socket.socketpair()
        ours.setblocking(False)
        try:
            t = Transport(_SockStream(ours), "bench")
            n = 0
            for i in range(0, len(data), 32768):
                theirs.sendall(data[i:i + 32768])
                n += len(t.drain())
            while n < len(frames):
                got = t.drain()
                if not got:
                    break
                n += len(got)
            return n
        finally:
            ours.close()
            theirs.close()
    return _median_us(run, repeats)


def bench_transport_udp(frames: list[bytes], repeats: int) -> float:
    def run() -> int:
        a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        a.bind(("127.0.0.1", 0))
        conn = connect(f"udpout:127.0.0.1:{a.getsockname()[1]}", 1, 191)
        sock: socket.socket = cast(Any, conn).port  # pymavlink's mavudp socket
        sock.bind(("127.0.0.1", 0))
        try:
            t = Transport(conn, "bench")
            n = 0
            for k, f in enumerate(frames):
                a.sendto(f, sock.getsockname())
                if k % 200 == 199:
                    n += len(t.drain())
            n += len(t.drain())
            return n
        finally:
            conn.close()
            a.close()
    return _median_us(run, repeats)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_stream", description=__doc__.split("\n")[0])
    p.add_argument("--frames", type=int, default=5000)
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args(argv)
    rng = random.Random(0)
    frames = _frames(args.frames)
    clean = b"".join(frames)
    dirty = b"".join(bytes(rng.choice((0xFD, 0xFE, rng.randrange(256))) for _ in range(rng.randrange(25))) + f
                     for f in frames)
    start = cpu_busy()
    print(f"{'framer (clean)':<28} {bench_framer(clean, args.repeats):8.2f} us/frame")
    print(f"{'framer (garbage between)':<28} {bench_framer(dirty, args.repeats):8.2f} us/frame")
    print(f"{'Transport.drain, stream':<28} {bench_transport_stream(frames, args.repeats):8.2f} us/frame")
    print(f"{'Transport.drain, UDP':<28} {bench_transport_udp(frames, args.repeats):8.2f} us/frame")
    print(f"medians of {args.repeats} runs of {args.frames} frames; {load_since(start)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
