"""The messages the link reads at every frame, decoded straight from the dialect's own layout.

pymavlink's ``MAVLink.decode`` builds a full message object (a header object, the CRC through a
class, the fields reordered in a Python loop, a generated ``__init__``): some 40 us a message
here, three or four times a frame (LOCAL_POSITION_NED, ATTITUDE_QUATERNION, the deck ODOMETRY,
EXTENDED_SYS_STATE, HEARTBEAT). :func:`decode` does the same work for the ids of
:data:`FAST_IDS` with the dialect's own tables, read once from the pymavlink message class
(``unpacker``: the wire struct in wire order, ``orders`` and ``lengths``: where each declared
field sits in it, ``crc_extra``): the CRC-16/MCRF4XX over header and payload with CRC_EXTRA,
a MAVLink 2 payload cut of its trailing zeros padded back to the struct's size (a longer one
cut to it, as pymavlink does), the fields in declaration order, arrays as lists, character
arrays without their trailing NULs. The result is a :class:`FastMessage`: the fields as
attributes, and the part of pymavlink's message interface the link uses.

Unsigned MAVLink 2 frames only (the callers, :func:`companion.link.fastpath.split_frames`,
hold that): a frame whose CRC fails returns None and goes pymavlink's way, which counts it.
``tests/companion/test_link_fastdecode.py`` holds every field equal to pymavlink's decode, on
random payloads (NaN and infinities included) of every length.
"""

from __future__ import annotations

import struct
from typing import Any

from companion.mav import mavlink2  # type: ignore[attr-defined, unused-ignore]

_MAP: dict[int, Any] = mavlink2.mavlink_map
_MCRF4XX: Any = getattr(mavlink2, "mcrf4xx", None)
"""fastcrc's CRC-16/MCRF4XX (what pymavlink's ``x25crc`` calls when fastcrc is installed)."""
_X25: Any = mavlink2.x25crc
_CRC16 = struct.Struct("<H")

FAST_NAMES = ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "ODOMETRY", "EXTENDED_SYS_STATE", "HEARTBEAT")
"""The messages decoded here: those the link reads at every frame (or every few)."""


class FastMessage:
    """A message decoded by :func:`decode`: its fields as attributes (``_fieldnames`` in
    declaration order) and pymavlink's accessors the link uses."""

    __slots__ = ("_msgbuf", "_src_sys", "_src_comp", "_seq")
    _msgbuf: bytes
    _src_sys: int
    _src_comp: int
    _seq: int
    _type = ""
    _msg_id = 0
    _fieldnames: tuple[str, ...] = ()

    def get_type(self) -> str:
        return self._type

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's name
        return self._msg_id

    def get_srcSystem(self) -> int:  # noqa: N802
        return self._src_sys

    def get_srcComponent(self) -> int:  # noqa: N802
        return self._src_comp

    def get_seq(self) -> int:
        return self._seq

    def get_msgbuf(self) -> bytes:
        return self._msgbuf

    def get_fieldnames(self) -> list[str]:
        return list(self._fieldnames)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"mavpackettype": self._type}
        for name in self._fieldnames:
            d[name] = getattr(self, name)
        return d

    def __repr__(self) -> str:
        return f"{self._type} {self.to_dict()}"


class _Layout:
    """One message's decode plan, from its pymavlink class."""

    __slots__ = ("cls", "unpack", "size", "crc_extra", "plan")

    def __init__(self, msgtype: Any):
        names = tuple(msgtype.fieldnames)
        self.cls: Any = type("Fast_" + str(msgtype.msgname), (FastMessage,),
                             {"__slots__": names, "_type": str(msgtype.msgname), "_msg_id": int(msgtype.id),
                              "_fieldnames": names})
        self.unpack = msgtype.unpacker.unpack_from
        self.size = int(msgtype.unpacker.size)
        self.crc_extra = bytes((int(msgtype.crc_extra),))
        lengths = list(msgtype.lengths)
        zero = msgtype.unpacker.unpack(bytes(self.size))
        plan: list[tuple[str, int, int]] = []
        for i, name in enumerate(names):  # pymavlink's decode: field i is wire field orders[i]
            order = msgtype.orders[i]
            n = lengths[order]
            tip = sum(lengths[:order])
            # 0: a scalar; -1: a character array (bytes, trailing NULs stripped); n > 0: a list of n
            plan.append((name, tip, -1 if isinstance(zero[tip], bytes) else (0 if n == 1 else n)))
        self.plan = tuple(plan)


_LAYOUTS: dict[int, _Layout] = {int(getattr(mavlink2, "MAVLINK_MSG_ID_" + n)): _Layout(_MAP[
    int(getattr(mavlink2, "MAVLINK_MSG_ID_" + n))]) for n in FAST_NAMES}
FAST_IDS = frozenset(_LAYOUTS)
"""The ids of :data:`FAST_NAMES`."""


def crc_ok(frame: bytes, crc_extra: bytes) -> bool:
    """The CRC-16/MCRF4XX of an unsigned frame (header and payload, then CRC_EXTRA) matches."""
    if _MCRF4XX is not None:
        crc = _MCRF4XX(crc_extra, _MCRF4XX(frame[1:-2], 0xFFFF))
    else:
        c = _X25(frame[1:-2])
        c.accumulate(crc_extra)
        crc = c.crc
    return bool(crc == _CRC16.unpack_from(frame, len(frame) - 2)[0])


def decode(frame: bytes, msg_id: int) -> FastMessage | None:
    """An unsigned MAVLink 2 frame of an id in :data:`FAST_IDS` (a whole frame: header, payload,
    CRC) as a :class:`FastMessage`; None if its CRC fails."""
    lay = _LAYOUTS[msg_id]
    if not crc_ok(frame, lay.crc_extra):
        return None
    payload = frame[10:-2]
    short = lay.size - len(payload)
    if short > 0:
        payload += bytes(short)  # MAVLink 2 cuts the payload's trailing zeros
    t = lay.unpack(payload)  # a longer payload (a newer dialect's extensions): its first ``size`` bytes
    m: FastMessage = lay.cls()
    for name, tip, n in lay.plan:
        if n == 0:
            setattr(m, name, t[tip])
        elif n < 0:
            setattr(m, name, t[tip].rstrip(b"\x00"))
        else:
            setattr(m, name, list(t[tip:tip + n]))
    m._msgbuf = frame
    m._src_sys = frame[5]
    m._src_comp = frame[6]
    m._seq = frame[4]
    return m
