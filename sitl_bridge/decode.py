"""Datagrams to MAVLink 2 messages, with every rejection classified and counted.

One :class:`FrameDecoder` per link (a pymavlink parser with robust parsing: garbage is skipped,
not fatal). A datagram is parsed whole and the parser's state is reset after it, so that a
datagram ending inside a frame (``rx_truncated``) cannot corrupt the next one. What the parser
rejects comes back as BAD_DATA and is counted by its reason: ``rx_bad_prefix`` (garbage),
``rx_bad_crc``, ``rx_bad_length``, ``rx_bad_signature``, ``rx_bad_other``; unknown message ids
are ``rx_unknown_id`` and MAVLink 1 frames ``rx_mavlink1`` (the link is MAVLink 2 only). An
exception inside pymavlink (a hostile datagram) is ``rx_bad_parse_exception``. At most
:data:`MAX_FRAMES_PER_DATAGRAM` messages of one datagram are handled (the rest: ``rx_shed``).
"""

from __future__ import annotations

from typing import Any

from companion.mav import mavlink2
from sitl_bridge.health import Counters

M = mavlink2

MAX_FRAMES_PER_DATAGRAM = 32
"""Messages handled from one datagram at most (pymavlink sends one frame per datagram)."""


def bad_data_kind(reason: str) -> str:
    """The counter suffix of a BAD_DATA reason from pymavlink."""
    return ("crc" if "CRC" in reason else "prefix" if "prefix" in reason else
            "signature" if "signature" in reason else "length" if "length" in reason else "other")


class FrameDecoder:
    """A per-link MAVLink 2 parser that returns only well-formed, known, MAVLink 2 messages."""

    def __init__(self, counters: Counters, sysid: int = 0, compid: int = 0) -> None:
        self.counters = counters
        self.parser = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser.robust_parsing = True

    @property
    def signing(self) -> Any:
        return self.parser.signing

    def decode(self, data: bytes) -> list[Any]:
        """The accepted messages of one datagram (never raises)."""
        c = self.counters
        parser = self.parser
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - a hostile datagram must not escape
            msgs = []
            c.add("rx_bad_parse_exception", warn=True)
        if parser.buf_len() > 0:
            c.add("rx_truncated", warn=True)
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = M.HEADER_LEN_V1 + 2
        out: list[Any] = []
        for msg in msgs:
            mtype = msg.get_type()
            if mtype == "BAD_DATA":
                c.add(f"rx_bad_{bad_data_kind(str(getattr(msg, 'reason', '')))}", warn=True)
                continue
            if mtype.startswith("UNKNOWN_"):
                c.add("rx_unknown_id", warn=True)
                continue
            buf = getattr(msg, "_msgbuf", None)
            if buf and buf[0] == M.PROTOCOL_MARKER_V1:
                c.add("rx_mavlink1", warn=True)
                continue
            out.append(msg)
        if len(out) > MAX_FRAMES_PER_DATAGRAM:
            c.add("rx_shed", len(out) - MAX_FRAMES_PER_DATAGRAM, warn=True)
            del out[MAX_FRAMES_PER_DATAGRAM:]
        return out


__all__ = ["FrameDecoder", "MAX_FRAMES_PER_DATAGRAM", "bad_data_kind"]
