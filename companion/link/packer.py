"""SET_ATTITUDE_TARGET packed straight into a MAVLink 2 frame: the setpoint's fast path."""

from __future__ import annotations

import struct
from typing import Any

_CRC16 = struct.Struct("<H")


def _crc_function(x25: Any) -> Any:
    """fastcrc's CRC-16/MCRF4XX ``(data, initial)`` when ``x25`` is the pymavlink class that
    calls it (the same CRC without a Python object per frame); None: ``x25`` is used."""
    try:
        from companion.mav import mavlink2  # type: ignore[attr-defined, unused-ignore]
    except Exception:  # noqa: BLE001
        return None
    fn = getattr(mavlink2, "mcrf4xx", None)
    return fn if fn is not None and x25 is mavlink2.x25crc else None


def _frame(header: struct.Struct, x25: Any, crc_extra: bytes, msgid: int, mav: Any, payload: bytes,
           crc16: Any = None) -> bytes:
    """A MAVLink 2 frame (unsigned) around ``payload``: trailing zeros trimmed, the header from
    ``mav``'s sequence and ids, the X.25 CRC with CRC_EXTRA; both packers' last step.
    ``crc16``: :func:`_crc_function`'s (the same CRC, computed without ``x25``'s object)."""
    payload = payload.rstrip(b"\x00") or payload[:1]
    head = header.pack(0xFD, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                       msgid & 0xFFFF, msgid >> 16)
    body = head + payload
    if crc16 is not None:
        return body + _CRC16.pack(crc16(crc_extra, crc16(body[1:], 0xFFFF)))
    crc = x25(body[1:])
    crc.accumulate(crc_extra)
    return body + _CRC16.pack(crc.crc)


class SetpointPacker:
    """SET_ATTITUDE_TARGET packed straight into a MAVLink 2 frame (the tick's critical path).

    Byte for byte what pymavlink's ``set_attitude_target_encode`` + ``pack`` produce (checked
    in tests/companion/test_link.py) without building a message object: header
    ``FD len 0 0 seq sys comp msgid(3)``, the payload in wire order with its trailing zero bytes
    stripped, and the X.25 CRC over header and payload plus the message's CRC_EXTRA. Only for
    unsigned links: with signing on, :meth:`CompanionLink.send_setpoint` uses pymavlink.
    """

    def __init__(self, mavlink_module: Any):
        cls = mavlink_module.MAVLink_set_attitude_target_message
        self._payload = struct.Struct(cls.unpacker.format)
        self._crc_extra = bytes([cls.crc_extra])
        self._msgid = int(cls.id)
        self._x25 = mavlink_module.x25crc
        self._crc16 = _crc_function(self._x25)
        self._header = struct.Struct("<BBBBBBBHB")

    def pack(self, mav: Any, time_boot_ms: int, target_system: int, target_component: int, type_mask: int,
             q: list[float], rates: list[float], thrust: float) -> bytes:
        payload = self._payload.pack(time_boot_ms, q[0], q[1], q[2], q[3], rates[0], rates[1], rates[2], thrust,
                                     target_system, target_component, type_mask)
        return _frame(self._header, self._x25, self._crc_extra, self._msgid, mav, payload, self._crc16)


class FramePacker:
    """Any message of scalar and character fields packed straight into a MAVLink 2 frame, from its
    pymavlink class (the wire struct, ``orders``, CRC_EXTRA): byte for byte what its ``*_encode``
    + ``pack`` produce (tests/companion/test_link.py), for the small messages the daemon sends
    often (NAMED_VALUE_FLOAT ``ell_*``, NAMED_VALUE_INT). Unsigned links only, as
    :class:`SetpointPacker`."""

    def __init__(self, msgtype: Any, x25: Any):
        if any(n != 1 for n in msgtype.lengths):  # pymavlink's own test for "no arrays"
            raise ValueError(f"{msgtype.msgname}: only scalar and character fields")
        self._payload = struct.Struct(msgtype.unpacker.format)
        self._crc_extra = bytes([msgtype.crc_extra])
        self._msgid = int(msgtype.id)
        self._x25 = x25
        self._crc16 = _crc_function(x25)
        self._header = struct.Struct("<BBBBBBBHB")
        n = len(msgtype.fieldnames)
        wire = [0] * n
        for i in range(n):  # declaration field i sits at wire position orders[i]
            wire[msgtype.orders[i]] = i
        self._wire = tuple(wire)

    def pack(self, mav: Any, *fields: Any) -> bytes:
        """The frame of the message with ``fields`` in declaration order (the ``*_encode`` order)."""
        payload = self._payload.pack(*[fields[i] for i in self._wire])
        return _frame(self._header, self._x25, self._crc_extra, self._msgid, mav, payload, self._crc16)
