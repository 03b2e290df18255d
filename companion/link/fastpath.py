"""The receive fast path: a datagram cut into whole MAVLink 2 frames, ignored ids never decoded.

A real-time landing brings some 350 frames a second, more than half of them ids the companion
does not use (PX4's ATTITUDE at 100 Hz, GLOBAL_POSITION_INT, its own ODOMETRY, TIMESYNC,
SYS_STATUS, ...). pymavlink's ``parse_buffer`` runs its byte parser and a full decode (field
unpacking, reordering, a message object) on each; that was some 40 % of the companion's CPU.

:func:`split_frames` walks a datagram (or a stream framer's chunk) frame by frame from the
MAVLink 2 header alone (marker, length, flags: bytes 0..2; source 5..6; id 7..9). A frame the
link ignores by its source and id (``skip(src_sys, src_comp, msg_id)``, the link's rule,
:meth:`companion.link.receive.ReceiveMixin.skip_kind`) becomes a :class:`SkippedFrame` after its
CRC (with the id's CRC_EXTRA) is checked: a corrupt one goes the full way and is counted as bad,
as before. The messages read at every frame (:data:`companion.link.fastdecode.FAST_IDS`) are
decoded straight from the dialect's layout (:mod:`companion.link.fastdecode`), every other frame
by pymavlink's own ``MAVLink.decode`` (CRC, signature, fields), both without the byte parser's
per-call bookkeeping, a decode error becoming pymavlink's BAD_DATA as its robust parser makes it. Anything else (MAVLink 1, a signed frame, incompatible
flags, garbage, a truncated tail) returns None: the caller parses the whole datagram the
ordinary way, so that every odd case keeps its one, tested, path.

Used only with signing off (a signed link parses everything, so that no frame is accepted
without its signature) and with no pymavlink callback; :class:`companion.link.transport.Transport`
checks both.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from companion.link.fastdecode import FAST_IDS as _FAST_IDS
from companion.link.fastdecode import crc_ok as _crc_ok
from companion.link.fastdecode import decode as _fast_decode
from companion.mav import mavlink2  # type: ignore[attr-defined, unused-ignore]

_MAP: dict[int, Any] = mavlink2.mavlink_map
_BadData: Any = mavlink2.MAVLink_bad_data
_MAVError: Any = mavlink2.MAVError
_CRC_EXTRA: dict[int, bytes] = {i: bytes((int(c.crc_extra),)) for i, c in _MAP.items()}
_MCRF4XX: Any = getattr(mavlink2, "mcrf4xx", None)
"""fastcrc's CRC-16/MCRF4XX (:func:`companion.link.fastdecode.crc_ok`'s), or None."""

SkipRule = Callable[[int, int, int], "str | None"]
"""``(src_sys, src_comp, msg_id)`` -> the ignored kind (``rx_ignored``) of a frame the link does
not use, or None for a frame it reads."""


class SkippedFrame:
    """A well-formed frame (CRC checked) the link ignores, not decoded: what the receive path
    needs of it (source, id, the ignored kind) and its bytes for the telemetry log."""

    __slots__ = ("src_sys", "src_comp", "msg_id", "kind", "frame")

    def __init__(self, src_sys: int, src_comp: int, msg_id: int, kind: str, frame: bytes):
        self.src_sys = src_sys
        self.src_comp = src_comp
        self.msg_id = msg_id
        self.kind = kind
        self.frame = frame

    def get_type(self) -> str:
        return str(_MAP[self.msg_id].msgname)

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's name
        return self.msg_id

    def get_srcSystem(self) -> int:  # noqa: N802
        return self.src_sys

    def get_srcComponent(self) -> int:  # noqa: N802
        return self.src_comp

    def get_msgbuf(self) -> bytes:
        return self.frame


def crc_ok(frame: bytes, msg_id: int) -> bool:
    """The frame's CRC-16/MCRF4XX over header and payload with the id's CRC_EXTRA (unsigned)."""
    return _crc_ok(frame, _CRC_EXTRA[msg_id])


def split_frames(data: bytes, mav: Any, skip: SkipRule, fast_ids: frozenset[int] = _FAST_IDS) -> list[Any] | None:
    """The messages of ``data`` if it is a run of whole unsigned MAVLink 2 frames, else None.

    Ignored frames (by ``skip``, CRC valid) are :class:`SkippedFrame`; those of ``fast_ids``
    decoded by :func:`companion.link.fastdecode.decode`, the others with ``mav.decode``
    (pymavlink's ``MAVLink``; its receive counters kept as its parser keeps them).
    """
    n = len(data)
    if n >= 12 and data[0] == 0xFD and data[2] == 0 and n == 12 + data[1]:
        # one whole frame: the usual datagram; an ignored one (most are) handled here at once
        msg_id = data[7] | (data[8] << 8) | (data[9] << 16)
        if msg_id in _MAP and _MCRF4XX is not None:
            kind = skip(data[5], data[6], msg_id)
            if kind is not None and _MCRF4XX(_CRC_EXTRA[msg_id], _MCRF4XX(data[1:-2], 0xFFFF)) == \
                    data[n - 2] | (data[n - 1] << 8):
                mav.total_bytes_received += n
                mav.total_packets_received += 1
                return [SkippedFrame(data[5], data[6], msg_id, kind, data)]
        spans: list[tuple[int, int]] | None = [(0, n)]
    else:
        spans = _spans(data, n)
    if spans is None:
        return None
    out: list[Any] = []
    for a, b in spans:
        frame = data if b - a == n else data[a:b]
        msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        mav.total_bytes_received += b - a
        if msg_id in _MAP:
            kind = skip(frame[5], frame[6], msg_id)
            if kind is not None:
                if crc_ok(frame, msg_id):
                    mav.total_packets_received += 1
                    out.append(SkippedFrame(frame[5], frame[6], msg_id, kind, frame))
                    continue
            elif msg_id in fast_ids:
                fm = _fast_decode(frame, msg_id)  # the messages read at every frame (fastdecode)
                if fm is not None:
                    mav.total_packets_received += 1
                    out.append(fm)
                    continue
        try:
            m = mav.decode(bytearray(frame))
        except _MAVError as reason:
            m = _BadData(bytearray(frame), reason.message)
            mav.total_receive_errors += 1
        mav.total_packets_received += 1
        out.append(m)
    return out


def _spans(data: bytes, n: int) -> list[tuple[int, int]] | None:
    """The (start, end) of each frame of a run of whole unsigned MAVLink 2 frames, else None."""
    off = 0
    spans: list[tuple[int, int]] = []
    while off < n:
        if n - off < 12 or data[off] != 0xFD or data[off + 2] != 0:  # v2, no flags (unsigned)
            return None
        end = off + 12 + data[off + 1]
        if end > n:
            return None
        spans.append((off, end))
        off = end
    return spans
