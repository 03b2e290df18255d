"""The endpoint's stream links: a serial port over a pseudo-terminal cable, TCP client and server;
frames cut from a byte stream (pymavlink-packed frames the oracle), garbage counted by the
endpoint's health counters as a UDP datagram of it would be."""

import os
import random
import socket
import sys
import time
from pathlib import Path

import pytest

from companion.errors import ConfigError, LinkError
from companion.link.stream import StreamFramer
from companion.mav import mavlink2 as M
from sitl_bridge.decode import FrameDecoder
from sitl_bridge.health import Counters
from sitl_bridge.links import UdpLink
from sitl_bridge.stream import StreamLink, check_link_url, link_for_url, open_serial
from sitl_bridge.stream_pty import PtyCable

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from server_fakes import make_server  # noqa: E402


def _frames(n, sysid=1, compid=191):
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    out = []
    for k in range(n):
        m = (M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3) if k % 2 else
             M.MAVLink_set_attitude_target_message(k, 1, 1, 7, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.5))
        out.append(bytes(m.pack(mav)))
    return out


def _recv_until(link, want, timeout_s=5.0):
    out = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        out += link.recv()
        if sum(1 for c in out if _is_frame(c)) >= want:
            break
        time.sleep(0.002)
    return out


def _is_frame(chunk):
    cut = StreamFramer().feed(chunk)
    return len(cut) == 1 and cut[0] == (True, chunk)


def _decode_all(chunks):
    counters = Counters()
    dec = FrameDecoder(counters, 1, 1)
    msgs = [m for c in chunks for m in dec.decode(c)]
    return msgs, counters


def test_urls_choose_the_transport():
    assert isinstance(link_for_url("udpout:127.0.0.1:14540", "ap"), UdpLink)
    assert isinstance(link_for_url("tcpin:127.0.0.1:0", "ap"), StreamLink)
    assert isinstance(link_for_url("serial:/dev/ttyUSB0:921600", "ap"), StreamLink)
    assert check_link_url("/dev/ttyAMA0,921600").baud == 921600
    with pytest.raises(ConfigError, match="udpout:HOST:PORT"):
        check_link_url("sctp:127.0.0.1:1")


def test_serial_over_a_pty_cable_frames_garbage_and_counts():
    rng = random.Random(3)
    frames = _frames(60)
    gaps = [bytes(rng.choice((0xFD, 0xFE, rng.randrange(256))) for _ in range(rng.randrange(0, 16)))
            for _ in frames]
    data = b"".join(g + f for g, f in zip(gaps, frames, strict=True))
    with PtyCable(baud=921600) as cable:
        link = StreamLink(cable.url(0), name="autopilot")
        link.open()
        far = open_serial(cable.paths[1], 921600)
        try:
            for i in range(0, len(data), 3):  # three bytes a write
                os.write(far, data[i:i + 3])
            chunks = _recv_until(link, len(frames))
            msgs, counters = _decode_all(chunks)
            assert [bytes(m.get_msgbuf()) for m in msgs] == frames
            # the same as UDP: each garbage run decoded as a datagram holding it
            oracle = Counters()
            dec = FrameDecoder(oracle, 1, 1)
            for _ok, c in StreamFramer().feed(data):
                dec.decode(c)
            assert counters.rejections() == oracle.rejections() and counters.rejected_total() > 0
            assert link.stats["rx_garbage_bytes"] == sum(map(len, gaps))
            # and back: what the endpoint sends arrives whole at the far end
            link.send(frames[1])
            end = time.monotonic() + 5
            back = b""
            while len(back) < len(frames[1]) and time.monotonic() < end:
                try:
                    back += os.read(far, 4096)
                except BlockingIOError:
                    time.sleep(0.002)
            assert back == frames[1]
        finally:
            link.close()
            os.close(far)


def test_a_missing_serial_device_is_a_link_error():
    link = StreamLink("/dev/does-not-exist-h1,921600")
    with pytest.raises(LinkError, match="cannot open"):
        link.open()


def test_tcp_server_serves_each_client_with_its_own_framer():
    link = StreamLink("tcpin:127.0.0.1:0", name="autopilot")
    link.open()
    a = b = None
    try:
        host, port = link.local_address
        a = socket.create_connection((host, port), timeout=5)
        b = socket.create_connection((host, port), timeout=5)
        fa, fb = _frames(2, sysid=1), _frames(2, sysid=3)
        # interleaved halves: a single framer would splice them into garbage
        a.sendall(fa[0][:9])
        b.sendall(fb[0][:5])
        end = time.monotonic() + 5
        while link.peer_count < 2 and time.monotonic() < end:
            link.recv()
            time.sleep(0.005)
        a.sendall(fa[0][9:] + fa[1])
        b.sendall(fb[0][5:] + fb[1])
        chunks = _recv_until(link, 4)
        assert sorted(chunks) == sorted(fa + fb)
        link.send(fa[1])
        for s in (a, b):
            s.settimeout(5)
            got = b""
            while len(got) < len(fa[1]):
                got += s.recv(4096)
            assert got == fa[1]
        a.close()
        a = None
        end = time.monotonic() + 5
        while link.stats["peers_closed"] == 0 and time.monotonic() < end:
            link.recv()
            time.sleep(0.005)
        assert link.stats["peers_closed"] == 1 and link.peer_count == 1
    finally:
        for s in (a, b):
            if s is not None:
                s.close()
        link.close()


def test_tcp_client_keeps_frames_whole_when_the_kernel_takes_part():
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a small window: the kernel fills soon
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    link = StreamLink(f"tcp:127.0.0.1:{srv.getsockname()[1]}", name="autopilot")
    link.open()
    peer, _ = srv.accept()
    try:
        frame = _frames(1)[0]
        n = 0
        while not link.tx_pending() and n < 200000:  # the peer does not read: fill the kernel
            link.send(frame)
            n += 1
        assert link.tx_pending()
        peer.settimeout(5)
        got = bytearray()
        end = time.monotonic() + 20
        while time.monotonic() < end:
            link.service(0.0)
            try:
                got += peer.recv(1 << 16)
            except TimeoutError:
                break
            if not link.tx_pending() and len(got) >= link.stats["tx_bytes"]:
                break
        sent = link.stats["tx_frames"]
        fr = StreamFramer()
        chunks = fr.feed(bytes(got))
        assert all(ok for ok, _ in chunks) and len(chunks) == sent  # no frame cut or lost
        assert link.stats["tx_overflow"] == n - sent
    finally:
        peer.close()
        link.close()
        srv.close()


def test_endpoint_on_a_serial_link_answers_and_counts_garbage():
    """The whole endpoint on one end of a pty cable: its HEARTBEAT reaches the far end, and line
    noise written there is counted by its health counters (rx_bad_*), as over UDP."""
    with PtyCable() as cable:
        link = StreamLink(cable.url(0), name="autopilot")
        srv = make_server(link)
        far = open_serial(cable.paths[1], 921600)
        try:
            srv.open()
            noise = b"\x00\x11 boot loader noise \x22" + _frames(2)[1]
            os.write(far, noise)
            # the cable's thread moves the bytes at the baud rate: the server's 300 iterations
            # (no wait in them) start once the noise is at its end, however loaded the machine
            end = time.monotonic() + 30
            while sum(cable.bytes_moved) < len(noise) and time.monotonic() < end:
                time.sleep(0.01)
            srv.run(max_iterations=300)
            assert srv.counters.get("rx_bad_prefix") >= 1
            end = time.monotonic() + 5
            got = b""
            while time.monotonic() < end:
                try:
                    got += os.read(far, 65536)
                except BlockingIOError:
                    if got:
                        break
                    time.sleep(0.01)
            msgs = [m for ok, c in StreamFramer().feed(got) if ok for m in (M.MAVLink(None).parse_buffer(c) or [])]
            assert any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 for m in msgs)
        finally:
            srv.close()
            os.close(far)


def test_pty_cable_ends_are_raw_at_the_nominal_baud():
    import termios

    with PtyCable(baud=921600) as cable:
        for path in cable.paths:
            fd = open_serial(path, 921600)
            try:
                attrs = termios.tcgetattr(fd)
                assert attrs[4] == attrs[5] == termios.B921600
                assert not attrs[3] & (termios.ECHO | termios.ICANON)  # no echo, no line editing
            finally:
                os.close(fd)
        a, b = (open_serial(p, 921600) for p in cable.paths)
        try:
            os.write(a, b"\r\n\x00\xfd")  # bytes a cooked terminal would translate or echo
            end = time.monotonic() + 5
            got = b""
            while len(got) < 4 and time.monotonic() < end:
                try:
                    got += os.read(b, 64)
                except BlockingIOError:
                    time.sleep(0.005)
            assert got == b"\r\n\x00\xfd"
            # the cable's thread counts a write after it returns: the reader may be first
            while cable.bytes_moved[0] < 4 and time.monotonic() < end:
                time.sleep(0.005)
            assert cable.bytes_moved[0] == 4
        finally:
            os.close(a)
            os.close(b)
