"""MAVLink over a byte stream: the framer against pymavlink-packed frames (the oracle), and the
companion's Transport over a socket pair, a pseudo-terminal and TCP, counted as UDP counts."""

import os
import random
import socket
import time

import pytest

from companion.errors import ConfigError
from companion.link import Transport
from companion.link.stream import (
    MAX_GARBAGE_CHUNK,
    StreamFramer,
    normalize_url,
    parse_link_url,
)
from companion.link.transport import RX_STREAM_READ
from companion.mav import connect
from companion.mav import mavlink2 as M


def _frames(n, signed=False, sysid=1):
    """``n`` frames packed by pymavlink (the oracle): HEARTBEAT, LOCAL_POSITION_NED, STATUSTEXT."""
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
    if signed:
        mav.signing.secret_key = bytes(range(32))
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 1
    out = []
    for k in range(n):
        if k % 3 == 0:
            m = M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
        elif k % 3 == 1:
            m = M.MAVLink_local_position_ned_message(k, 1.0, -2.0, -10.0, 0.1, 0.2, 0.3)
        else:
            m = M.MAVLink_statustext_message(6, f"status {k}".encode(), 0, 0)
        out.append(bytes(m.pack(mav)))
    return out


def _garbage(rng, lo=0, hi=24):
    """Random bytes, markers included (0xFD, 0xFE as often as any other byte, and more)."""
    n = rng.randrange(lo, hi)
    return bytes(rng.choice((0xFD, 0xFE, rng.randrange(256))) for _ in range(n))


def _stream(rng, frames):
    gaps = [_garbage(rng) for _ in frames]
    return b"".join(g + f for g, f in zip(gaps, frames, strict=True)), gaps


def _feed(framer, data, rng=None, step=None):
    out = []
    i = 0
    while i < len(data):
        k = step or rng.randrange(1, 64)
        out += framer.feed(data[i:i + k])
        i += k
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("cut", ["random", "bytewise", "whole"])
def test_framer_recovers_every_frame_through_garbage_and_any_cut(seed, cut):
    rng = random.Random(seed)
    frames = _frames(120, signed=(seed == 2))
    data, gaps = _stream(rng, frames)
    fr = StreamFramer()
    if cut == "whole":
        chunks = fr.feed(data)
    else:
        chunks = _feed(fr, data, rng, step=1 if cut == "bytewise" else None)
    assert [c for ok, c in chunks if ok] == frames
    # every garbage byte is handed on as garbage, once, and nothing else is
    assert b"".join(c for ok, c in chunks if not ok) == b"".join(gaps)
    assert fr.stats["garbage_bytes"] == sum(map(len, gaps))
    assert fr.pending_bytes == 0


def test_a_garbage_run_is_one_chunk_whatever_the_reads():
    frames = _frames(3)
    data = frames[0] + b"hello, boot loader" + frames[1] + b"x" * 10 + frames[2]
    for step in (1, 2, 7, len(data)):
        chunks = _feed(StreamFramer(), data, step=step)
        assert [c for ok, c in chunks if not ok] == [b"hello, boot loader", b"x" * 10], step


def test_a_false_marker_claiming_a_long_frame_does_not_hold_back_the_next_frame():
    """0xFD 0xFA ... claims a 262-byte frame; the real frame after it is complete, so it is
    delivered now, without waiting for 262 bytes (a lockstep peer waits for that frame)."""
    frame = _frames(1)[0]
    fr = StreamFramer()
    chunks = fr.feed(b"\xfd\xfa\x00\x00\x00\x01\x01\x00\x00\x00" + frame)
    assert [c for ok, c in chunks if ok] == [frame]
    assert fr.pending_bytes == 0


def test_unknown_id_and_bad_flags_are_false_markers():
    frame = _frames(1)[0]
    unknown = bytearray(frame)
    unknown[7:10] = (0x33, 0x33, 0x33)  # an id outside the dialect: nothing to check its CRC with
    flags = bytearray(frame)
    flags[2] = 0x04
    for bad in (bytes(unknown), bytes(flags)):
        chunks = StreamFramer().feed(bad + frame)
        assert [c for ok, c in chunks if ok] == [frame]
        assert b"".join(c for ok, c in chunks if not ok) == bad


def test_mavlink1_frames_are_cut_too():
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.WIRE_PROTOCOL_VERSION = "1.0"
    v1 = bytes(M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(mav, force_mavlink1=True))
    assert v1[0] == 0xFE
    chunks = _feed(StreamFramer(), b"zz" + v1 + v1, step=3)
    assert [c for ok, c in chunks if ok] == [v1, v1]


def test_a_long_garbage_run_is_handed_on_in_bounded_pieces():
    fr = StreamFramer()
    chunks = fr.feed(b"\x00" * (3 * MAX_GARBAGE_CHUNK + 10))
    assert [len(c) for _, c in chunks] == [MAX_GARBAGE_CHUNK] * 3
    assert fr.pending_bytes == 10  # the run's tail, until the next marker ends it
    frame = _frames(1)[0]
    chunks = fr.feed(frame)
    assert chunks == [(False, b"\x00" * 10), (True, frame)]


@pytest.mark.parametrize("url, kind, pymavlink", [
    ("/dev/ttyAMA0,921600", "serial", "/dev/ttyAMA0,921600"),
    ("/dev/ttyUSB0", "serial", "/dev/ttyUSB0,115200"),
    ("serial:///dev/ttyUSB0:921600", "serial", "/dev/ttyUSB0,921600"),
    ("serial:/dev/ttyTHS1:57600", "serial", "/dev/ttyTHS1,57600"),
    ("tcp:127.0.0.1:5760", "tcp", "tcp:127.0.0.1:5760"),
    ("tcpin:0.0.0.0:5760", "tcpin", "tcpin:0.0.0.0:5760"),
    ("udpin:127.0.0.1:14540", "udpin", "udpin:127.0.0.1:14540"),
])
def test_link_urls(url, kind, pymavlink):
    u = parse_link_url(url)
    assert (u.kind, u.url) == (kind, pymavlink)
    assert u.is_stream == (kind in ("serial", "tcp", "tcpin"))


@pytest.mark.parametrize("url, text", [
    ("/dev/ttyAMA0,921601", "baud"),
    ("/dev/ttyAMA0,fast", "baud"),
    ("tcp:127.0.0.1", "HOST:PORT"),
    ("tcp:127.0.0.1:0", "out of range"),
    ("ttyAMA0", "serial device"),
])
def test_bad_link_urls_are_one_line(url, text):
    with pytest.raises(ConfigError, match=text) as exc:
        parse_link_url(url, "--autopilot")
    assert "--autopilot" in str(exc.value) and "\n" not in str(exc.value)


def test_normalize_url_keeps_what_pymavlink_reads():
    assert normalize_url("udpin:127.0.0.1:14540") == "udpin:127.0.0.1:14540"
    assert normalize_url("serial:/dev/ttyS0") == "/dev/ttyS0"


# --- the Transport over real byte streams ---------------------------------------------------


class SockStream:
    """A pymavlink-like stream connection on one end of a socket pair (``stream = True``)."""

    stream = True

    def __init__(self, sock):
        self.port = sock
        self.fd = sock.fileno()
        self.mav = M.MAVLink(self, srcSystem=1, srcComponent=191)
        self.mav.robust_parsing = True

    def write(self, buf):
        self.port.sendall(bytes(buf))

    def recv_match(self, blocking=False):  # pragma: no cover - the stream path never calls it
        raise AssertionError("the stream path reads the socket itself")


def _drain_all(t, want, timeout_s=5.0):
    got = []
    end = time.monotonic() + timeout_s
    while len(got) < want and time.monotonic() < end:
        got += t.drain()
        if len(got) < want:
            time.sleep(0.002)
    return got


def _udp_oracle_counts(chunks):
    """What a UDP Transport counts for the same bytes, each chunk in its own datagram."""
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    conn = connect(f"udpout:127.0.0.1:{a.getsockname()[1]}", 1, 191)
    try:
        conn.port.bind(("127.0.0.1", 0))
        t = Transport(conn, "oracle")
        for _ok, c in chunks:
            a.sendto(c, conn.port.getsockname())
        msgs = _drain_all(t, sum(1 for ok, _ in chunks if ok))
        return len(msgs), t.counters["bad_data"], dict(t.bad_data), t.counters["truncated"]
    finally:
        conn.close()
        a.close()


def test_transport_over_a_socket_pair_counts_garbage_as_udp_does():
    rng = random.Random(7)
    frames = _frames(90)
    data, _gaps = _stream(rng, frames)
    ours, theirs = socket.socketpair()
    ours.setblocking(False)
    try:
        t = Transport(SockStream(ours), "autopilot")
        assert t.framer is not None
        msgs = []
        for i in range(0, len(data), 5):  # in 5-byte writes, read as they come
            theirs.sendall(data[i:i + 5])
            if i % 200 == 0:
                msgs += t.drain()
        msgs += _drain_all(t, len(frames) - len(msgs))
        assert [bytes(m.get_msgbuf()) for m in msgs] == frames
        chunks = StreamFramer().feed(data)
        n, bad, by_kind, truncated = _udp_oracle_counts(chunks)
        assert n == len(frames)
        assert (t.counters["bad_data"], t.bad_data, t.counters["truncated"]) == (bad, by_kind, truncated)
        assert t.counters["bad_data"] > 0 and t.counters["rx"] == len(frames)
    finally:
        ours.close()
        theirs.close()


def test_transport_stream_budget_is_frames_per_drain():
    frames = _frames(600)
    ours, theirs = socket.socketpair()
    ours.setblocking(False)
    try:
        t = Transport(SockStream(ours), "autopilot", max_drain=100)
        theirs.sendall(b"".join(frames))
        first = t.drain()
        assert 100 <= len(first) <= 100 + RX_STREAM_READ // 20  # checked between reads
        assert t.counters["budget_exhausted"] == 1
        rest = _drain_all(t, len(frames) - len(first))
        assert len(first) + len(rest) == len(frames)
    finally:
        ours.close()
        theirs.close()


def test_transport_over_a_pseudo_terminal_with_pymavlink_serial():
    """pymavlink's own serial connection (``/dev/pts/N,921600``) on one end of os.openpty, the
    frames and garbage written one byte at a time on the other."""
    pytest.importorskip("serial")
    from sitl_bridge.stream import set_raw

    master, slave = os.openpty()
    set_raw(slave, 921600)
    conn = connect(f"{os.ttyname(slave)},921600", 1, 191)
    try:
        t = Transport(conn, "autopilot")
        assert t.framer is not None and t.fileno() is not None
        frames = _frames(30)
        data = b"".join(b"\x00\xfd\x01" + f for f in frames)
        for b in data:
            os.write(master, bytes((b,)))
        msgs = _drain_all(t, len(frames))
        assert [bytes(m.get_msgbuf()) for m in msgs] == frames
        assert t.counters["bad_data"] >= 1
        t.send(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        time.sleep(0.05)
        back = os.read(master, 1024)
        assert StreamFramer().feed(back)[0][0] is True
    finally:
        conn.close()
        os.close(master)
        os.close(slave)


def test_transport_over_tcp_and_a_closed_peer():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    conn = connect(f"tcp:127.0.0.1:{srv.getsockname()[1]}", 1, 191)
    peer, _ = srv.accept()
    try:
        t = Transport(conn, "autopilot")
        assert t.framer is not None
        frames = _frames(10)
        peer.sendall(b"".join(frames[:5]) + frames[5][:7])
        got = _drain_all(t, 5)
        peer.sendall(frames[5][7:] + b"".join(frames[6:]))
        got += _drain_all(t, 5)
        assert [bytes(m.get_msgbuf()) for m in got] == frames
        peer.close()
        end = time.monotonic() + 5
        while t.counters.get("link_closed", 0) == 0 and time.monotonic() < end:
            t.drain()
            time.sleep(0.01)
        assert t.counters["link_closed"] == 1
        assert t.fileno() is None and t.drain() == []  # no busy loop on a dead socket
    finally:
        conn.close()
        srv.close()


def test_transport_tcpin_serves_the_next_client_after_one_leaves():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    conn = connect(f"tcpin:127.0.0.1:{port}", 1, 191)
    try:
        t = Transport(conn, "autopilot")
        assert t.framer is not None
        frames = _frames(6)
        for k in range(2):  # a client, then after it closes, the next one
            c = socket.create_connection(("127.0.0.1", port), timeout=5)
            c.sendall(b"".join(frames[3 * k:3 * k + 3]))
            got = _drain_all(t, 3)
            assert [bytes(m.get_msgbuf()) for m in got] == frames[3 * k:3 * k + 3]
            c.close()
            end = time.monotonic() + 5
            while t.counters.get("link_closed", 0) == k and time.monotonic() < end:
                t.drain()
                time.sleep(0.01)
            assert t.counters["link_closed"] == k + 1
            assert t.fileno() == conn.listen.fileno()  # listening again
    finally:
        conn.close()
