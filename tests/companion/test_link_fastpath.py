"""The receive fast path (companion.link.fastpath, issue 15 item 4): ignored ids not decoded.

Oracle: the same datagrams through a link with the fast path and one without it (every frame
through pymavlink's parser, as before) leave the same counts (rx, ignored by kind, bad by reason,
rejected), the same liveness, events, queued commands and telemetry log, for every message id of
the dialect from every kind of source. A corrupt or forged frame is never accepted as ignored.
"""

from __future__ import annotations

import hashlib
import socket
import struct
from types import SimpleNamespace
from typing import Any

import pytest

from companion.link import CompanionLink, LinkConfig, Transport
from companion.link.fastpath import SkippedFrame, split_frames
from companion.mav import mavlink2
from companion.signing import signing_timestamp

M = mavlink2
KEY = bytes(range(32))
SOURCES = [(1, 1), (2, 1), (2, 7), (1, 191), (1, 50), (7, 1), (255, 190)]
"""The autopilot, the ship (two components), the companion's own echo, another component of the
vehicle, another system, a ground station."""


def frame(msg_id: int, payload: bytes | None = None, sysid: int = 1, compid: int = 1, seq: int = 0,
          key: bytes | None = None) -> bytes:
    """A MAVLink 2 frame built by hand (independent of pymavlink's packer), valid CRC."""
    if payload is None:
        payload = bytes(M.mavlink_map[msg_id].unpacker.size)  # all zeros
    flags = 0x01 if key is not None else 0
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), flags, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16)
    crc = M.x25crc(head[1:] + payload)
    crc.accumulate(bytes([M.mavlink_map[msg_id].crc_extra if msg_id in M.mavlink_map else 0]))
    out = head + payload + struct.pack("<H", crc.crc)
    if key is None:
        return out
    ts = signing_timestamp()
    out += bytes([0]) + struct.pack("<IH", ts & 0xFFFFFFFF, ts >> 32)
    return out + hashlib.sha256(key + out).digest()[:6]


class Tlog:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, b: bytes) -> None:
        self.frames.append(bytes(b))


class Rig:
    """A link over a datagram socket pair (the UDP receive path, no network)."""

    def __init__(self, fast: bool = True):
        self.tx, rx = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
        rx.setblocking(False)
        mav = M.MAVLink(None, srcSystem=1, srcComponent=191)
        mav.robust_parsing = True
        conn = SimpleNamespace(mav=mav, port=rx, fd=rx.fileno(), clients=set(), udp_server=False)
        self.rx = rx
        self.tlog = Tlog()
        self.link = CompanionLink(Transport(conn, tlog=self.tlog), None, LinkConfig(), clock=lambda: 7.0)
        if not fast:
            self.link.ap.skip = None

    def send(self, *frames: bytes) -> list[str]:
        self.tx.send(b"".join(frames))
        return [e.kind for e in self.link.poll()]

    def state(self) -> dict[str, Any]:
        lk = self.link
        return {"ignored": dict(lk.ignored), "counters": dict(lk.counters), "rejected": dict(lk.rejected),
                "unknown_ids": dict(lk.unknown_ids), "ap": dict(lk.ap.counters), "bad": dict(lk.ap.bad_data),
                "alive": lk.last_autopilot_rx_s, "commands_in": len(lk.commands_in), "tlog": list(self.tlog.frames),
                "heartbeat": lk.heartbeat is not None, "ship_heartbeat": lk.ship_heartbeat is not None}

    def close(self) -> None:
        self.tx.close()
        self.rx.close()


@pytest.fixture
def rigs():
    a, b = Rig(fast=True), Rig(fast=False)
    yield a, b
    a.close()
    b.close()


@pytest.mark.parametrize("src", SOURCES)
def test_every_id_from_every_source_counts_as_without_the_fast_path(rigs, src):
    fast, slow = rigs
    skipped = 0
    for msg_id in sorted(M.mavlink_map):
        f = frame(msg_id, sysid=src[0], compid=src[1])
        skipped += isinstance(split_frames(f, M.MAVLink(None), fast.link.skip_kind)[0], SkippedFrame)
        assert fast.send(f) == slow.send(f), msg_id
        assert fast.state() == slow.state(), msg_id
    assert skipped > 100  # the fast path did run (most ids are ignored from any source)
    assert sum(fast.link.ignored.values()) >= skipped


def test_a_burst_in_one_datagram_and_the_frames_the_link_reads(rigs):
    fast, slow = rigs
    burst = [frame(M.MAVLINK_MSG_ID_ATTITUDE, seq=1), frame(M.MAVLINK_MSG_ID_HEARTBEAT,
             struct.pack("<IBBBBB", 6 << 16, 2, 12, 129, 4, 3), seq=2),
             frame(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, seq=3),
             frame(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, struct.pack("<I6f", 40, 1, 1, -10, 0, 0, 0), seq=4),
             frame(M.MAVLINK_MSG_ID_COMMAND_LONG, struct.pack("<7fHBBB", *[0.0] * 7, 186, 1, 191, 0),
                   sysid=255, compid=190)]
    assert fast.send(*burst) == slow.send(*burst) == ["heartbeat", "position"]
    assert fast.state() == slow.state()
    assert fast.link.ignored["unhandled"] == 2 and fast.link.position is not None
    assert fast.link.position.time_boot_ms == 40 and len(fast.link.commands_in) == 1


def test_a_corrupt_ignored_frame_is_bad_not_ignored_and_not_liveness(rigs):
    fast, slow = rigs
    f = bytearray(frame(M.MAVLINK_MSG_ID_ATTITUDE))
    f[-1] ^= 0x55  # CRC
    g = bytearray(frame(M.MAVLINK_MSG_ID_ATTITUDE))
    g[12] ^= 0x01  # payload under a stale CRC
    for bad in (bytes(f), bytes(g)):
        assert fast.send(bad) == slow.send(bad) == []
    assert fast.state() == slow.state()
    assert fast.link.ap.bad_data.get("bad_crc") == 2
    assert fast.link.ignored["unhandled"] == 0 and fast.link.last_autopilot_rx_s is None


def test_odd_datagrams_take_the_ordinary_parser(rigs):
    fast, slow = rigs
    att = frame(M.MAVLINK_MSG_ID_ATTITUDE)
    for data in (att[:-3], att + att[:5], b"\x00\x01garbage" + att, frame(M.MAVLINK_MSG_ID_ATTITUDE, key=KEY)):
        assert split_frames(data, M.MAVLink(None), fast.link.skip_kind) is None
        assert fast.send(data) == slow.send(data)
        assert fast.state() == slow.state()


def test_no_fast_path_on_a_signed_link_or_while_an_observer_watches(monkeypatch):
    rig = Rig()
    try:
        rig.link.rx_observers.append(lambda msg, now: None)
        assert rig.link.skip_kind(1, 1, M.MAVLINK_MSG_ID_ATTITUDE) is None
        rig.link.rx_observers.clear()
        assert rig.link.skip_kind(1, 1, M.MAVLINK_MSG_ID_ATTITUDE) == "unhandled"
        rig.link.ap.enable_signing(KEY)

        def boom(*a: object) -> None:
            raise AssertionError("the fast path ran on a signed link")

        monkeypatch.setattr("companion.link.transport.split_frames", boom)
        rig.send(frame(M.MAVLINK_MSG_ID_ATTITUDE, key=KEY))
        rig.send(frame(M.MAVLINK_MSG_ID_ATTITUDE))  # unsigned, not on the allow-list: rejected
        assert rig.link.ignored["unhandled"] == 1
        assert rig.link.ap.bad_data.get("bad_signature") == 1
    finally:
        rig.close()
