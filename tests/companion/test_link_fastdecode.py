"""The direct decode of the messages the link reads (companion.link.fastdecode, issue 15 item 4).

Oracle: pymavlink's own ``MAVLink.decode`` on the same frame. Every field of every id in
``FAST_IDS`` is equal (value and type, NaN where pymavlink has NaN), on random payloads (random
bytes: NaN, infinities and denormals included) cut to every length MAVLink 2 may send, and longer
ones; a frame whose CRC fails is refused as pymavlink refuses it. Through the link, the samples
made from the fast decode equal those made from pymavlink's.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from companion.link.fastdecode import FAST_IDS, FastMessage, decode
from companion.link.fastpath import split_frames
from companion.mav import mavlink2
from tests.companion.test_link_fastpath import Rig, frame

M = mavlink2


def same(a: object, b: object) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))  # type: ignore[arg-type]
    return a == b


def assert_equal(fm: FastMessage, pm: object) -> None:
    assert fm.get_type() == pm.get_type()  # type: ignore[attr-defined]
    assert fm.get_msgId() == pm.get_msgId()  # type: ignore[attr-defined]
    assert fm.get_srcSystem() == pm.get_srcSystem()  # type: ignore[attr-defined]
    assert fm.get_srcComponent() == pm.get_srcComponent()  # type: ignore[attr-defined]
    assert fm.get_seq() == pm.get_seq()  # type: ignore[attr-defined]
    assert bytes(fm.get_msgbuf()) == bytes(pm.get_msgbuf())  # type: ignore[attr-defined]
    assert fm.get_fieldnames() == list(pm.get_fieldnames())  # type: ignore[attr-defined]
    for name in pm.get_fieldnames():  # type: ignore[attr-defined]
        assert same(getattr(fm, name), getattr(pm, name)), (fm.get_type(), name, getattr(fm, name), getattr(pm, name))


def test_the_fast_set_is_what_the_link_reads_every_frame():
    names = {M.mavlink_map[i].msgname for i in FAST_IDS}
    assert names == {"LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "ODOMETRY", "EXTENDED_SYS_STATE", "HEARTBEAT"}


@pytest.mark.parametrize("msg_id", sorted(FAST_IDS))
def test_every_field_equals_pymavlinks_decode_on_random_payloads_of_every_length(msg_id):
    rng = np.random.default_rng(msg_id)
    size = M.mavlink_map[msg_id].unpacker.size
    parser = M.MAVLink(None)
    n = 0
    reps = max(4, min(60, 600 // size))
    for length in list(range(0, size + 1)) + [size + 3, size + 17]:
        for _ in range(reps):
            payload = rng.integers(0, 256, length, dtype=np.uint8).tobytes()
            if length and rng.random() < 0.3:  # a zero-trimmed MAVLink 2 payload ends in a non-zero byte
                payload = payload.rstrip(b"\x00")
            sysid, compid, seq = (int(v) for v in rng.integers(0, 256, 3))
            f = frame(msg_id, payload, sysid=sysid, compid=compid, seq=seq)
            fm = decode(f, msg_id)
            assert fm is not None
            assert_equal(fm, parser.decode(bytearray(f)))
            n += 1
    assert n == reps * (size + 3)


@pytest.mark.parametrize("msg_id", sorted(FAST_IDS))
def test_a_bad_crc_is_refused_as_pymavlink_refuses_it(msg_id):
    f = bytearray(frame(msg_id, bytes(range(1, 1 + M.mavlink_map[msg_id].unpacker.size))))
    for i in (4, 5, 10, len(f) - 3, len(f) - 2, len(f) - 1):  # header, payload, CRC
        g = bytearray(f)
        g[i] ^= 0x21
        assert decode(bytes(g), msg_id) is None
        with pytest.raises(M.MAVError):
            M.MAVLink(None).decode(g)


def test_split_frames_hands_the_read_ids_over_fast_decoded():
    lpn = frame(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, struct.pack("<I6f", 40, 1, 2, -10, 0.5, 0, 0))
    att = frame(M.MAVLINK_MSG_ID_ATTITUDE)
    out = split_frames(lpn + att, M.MAVLink(None), lambda s, c, i: "unhandled" if i == M.MAVLINK_MSG_ID_ATTITUDE else None)
    assert out is not None and isinstance(out[0], FastMessage) and out[0].x == 1.0 and out[0].z == -10.0


def _frames(rng: np.random.Generator, k: int) -> list[bytes]:
    """A frame's telemetry with plausible, random values (the ship's ODOMETRY from system 2)."""
    t = 20 * (k + 1)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    hb = struct.pack("<IBBBBB", int(rng.integers(0, 1 << 32)), 2, 12, 129, 4, 3)
    odo = struct.pack("<Qfff4fffffff21f21fBBBBb", t * 1000, *rng.normal(size=3), *q, *rng.normal(size=6),
                      *[math.nan] * 42, 1, 1, 0, 0, 100)
    return [frame(M.MAVLINK_MSG_ID_HEARTBEAT, hb, seq=k & 255),
            frame(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, bytes([0, int(rng.integers(0, 5))])),
            frame(M.MAVLINK_MSG_ID_ODOMETRY, odo, sysid=2, compid=1),
            frame(M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, struct.pack("<I7f", t, *q, *rng.normal(size=3))),
            frame(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, struct.pack("<I6f", t, *rng.normal(size=6) * 5))]


def test_the_links_samples_from_the_fast_decode_equal_pymavlinks():
    fast, slow = Rig(fast=True), Rig(fast=False)
    rng = np.random.default_rng(3)
    try:
        for k in range(60):
            burst = _frames(rng, k)
            assert fast.send(*burst) == slow.send(*burst)
            assert fast.state() == slow.state()
            a, b = fast.link, slow.link
            for got, want in ((a.position, b.position), (a.attitude, b.attitude), (a.deck, b.deck)):
                assert got is not None and want is not None
                for name, v in vars(want).items():
                    w = getattr(got, name)
                    assert (np.array_equal(w, v, equal_nan=True) if isinstance(v, np.ndarray) else w == v), name
            assert a.heartbeat == b.heartbeat and a.landed_state == b.landed_state
    finally:
        fast.close()
        slow.close()


def test_a_pre_flight_observer_sees_pymavlinks_messages():
    rig = Rig(fast=True)
    seen: list[object] = []
    try:
        lpn = frame(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, struct.pack("<I6f", 40, 1, 2, -10, 0.5, 0, 0))
        rig.link.rx_observers.append(lambda msg, now: seen.append(msg))
        assert rig.send(lpn) == ["position"]
        rig.link.rx_observers.clear()
        rig.link.rx_observers.append(lambda msg, now: None)
        rig.link.rx_observers.clear()
        assert rig.send(frame(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, struct.pack("<I6f", 60, 1, 2, -10, 0, 0, 0))) \
            == ["position"]
        assert len(seen) == 1 and not isinstance(seen[0], FastMessage) and seen[0].get_type() == "LOCAL_POSITION_NED"
        assert rig.link.position is not None and rig.link.position.time_boot_ms == 60
    finally:
        rig.close()
