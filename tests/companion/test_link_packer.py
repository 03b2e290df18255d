"""The frames the link packs itself (companion.link.packer.FramePacker, issue 15 item 4).

Oracle: pymavlink's ``*_encode`` + ``send`` on a twin connection: the same bytes, sequence after
sequence, for NAMED_VALUE_FLOAT and NAMED_VALUE_INT (trailing zeros trimmed, names of every
length, extreme values), and the link's sends take the packer only on an unsigned link.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from companion.link import CompanionLink, LinkConfig, Transport
from companion.link.packer import FramePacker
from companion.mav import mavlink2

M = mavlink2


class Buf:
    def __init__(self) -> None:
        self.data: list[bytes] = []

    def write(self, b: bytes) -> None:
        self.data.append(bytes(b))


@pytest.mark.parametrize("name", ["NAMED_VALUE_FLOAT", "NAMED_VALUE_INT"])
def test_frames_are_byte_identical_to_pymavlinks(name):
    msgtype = M.mavlink_map[getattr(M, "MAVLINK_MSG_ID_" + name)]
    encode = getattr(M.MAVLink, name.lower() + "_encode")
    ref_out, fast_out = Buf(), Buf()
    ref = M.MAVLink(ref_out, srcSystem=1, srcComponent=191)
    fast = M.MAVLink(fast_out, srcSystem=1, srcComponent=191)
    packer = FramePacker(msgtype, M.x25crc)
    rng = np.random.default_rng(7)
    values = [0, 1, -1, 2**31 - 1, -2**31] if name.endswith("INT") else \
        [0.0, -0.0, 1e-30, -3.5, math.inf, math.nan, float(np.float32(1e38))]
    for k in range(300):
        tb = int(rng.choice([0, 1, 0xFFFFFFFF, int(rng.integers(0, 2**32))]))
        nm = bytes(rng.integers(97, 123, int(rng.integers(0, 11)), dtype=np.uint8))
        v = values[k % len(values)] if k < 50 else (int(rng.integers(-2**31, 2**31)) if name.endswith("INT")
                                                    else float(rng.normal() * 100))
        ref.send(encode(ref, tb, nm, v))
        fast_out.write(packer.pack(fast, tb, nm, v))
        fast.seq = (fast.seq + 1) % 256
    assert fast_out.data == ref_out.data


def test_a_message_with_arrays_is_refused():
    with pytest.raises(ValueError):
        FramePacker(M.MAVLink_set_attitude_target_message, M.x25crc)


class Conn:
    """A pymavlink-like connection that records what is written."""

    def __init__(self) -> None:
        self.out = Buf()
        self.mav = M.MAVLink(self.out, srcSystem=1, srcComponent=191)

    def write(self, b: bytes) -> None:
        self.out.write(b)


@pytest.mark.parametrize("signed", [False, True])
def test_the_links_named_values_reach_the_wire_as_pymavlink_sends_them(signed):
    conn, twin = Conn(), Conn()
    link = CompanionLink(Transport(conn), None, LinkConfig())
    if signed:
        link.ap.enable_signing(bytes(range(32)))
    link.send_named_value_float(40, "ell_V", 0.25)
    link.send_named_value_int(40, "rx_bad", 2**40)
    if signed:  # pymavlink's path: signed frames
        assert all(f[2] & 0x01 for f in conn.out.data) and len(conn.out.data) == 2
        return
    twin.mav.send(twin.mav.named_value_float_encode(40, b"ell_V", 0.25))
    twin.mav.send(twin.mav.named_value_int_encode(40, b"rx_bad", 2**31 - 1))
    assert conn.out.data == twin.out.data and link.ap.mav.seq == 2 and link.ap.counters["tx"] == 2
    assert struct.unpack_from("<Ii", conn.out.data[1], 10) == (40, 2**31 - 1)
