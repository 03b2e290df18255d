"""MAVLink over a byte stream (a serial port, TCP): frames cut out of the stream, link URLs.

A UDP datagram carries whole frames; a serial port or a TCP connection carries bytes, cut
wherever the reads fall: a frame split across reads, garbage between frames (line noise, a
boot loader's banner, a frame cut by a reconnect), a frame arriving one byte at a time.
:class:`StreamFramer` turns such a stream back into chunks that the datagram path of each side
parses as it parses a datagram (the companion's :class:`companion.link.Transport`, the
simulator's :class:`sitl_bridge.stream.StreamLink`), so that the counters and budgets are those
of UDP:

* a **frame** is a chunk that starts at a MAVLink 2 (0xFD) or MAVLink 1 (0xFE) marker, whose
  length follows from its header (13 more bytes when signed), whose incompatibility flags are
  known, whose payload is no longer than its message's, and whose CRC (with the message's
  CRC_EXTRA from the dialect) checks;
* a **garbage** chunk is a run of bytes that is part of no frame. It is handed on like a frame
  (to the same parser, as a datagram holding those bytes would be), so that it is counted as
  the UDP path counts it (``bad_prefix``, or ``truncated`` / ``bad_crc`` when it starts at a
  false marker), the same counts whatever the reads: a run is handed on when the frame after
  it checks (the run is complete then), or in pieces of :data:`MAX_GARBAGE_CHUNK` bytes.

A false marker inside garbage (0xFD or 0xFE by chance) is resynchronised on: the framer steps
one byte past a candidate whose flags or CRC are wrong, or whose message id is outside the
dialect (no CRC_EXTRA to check it against), and scans on, so that the false marker cannot
swallow the real frames after it (pymavlink's own stream parser drops the whole claimed length).
A candidate whose claimed length has not yet arrived is given up as soon as a later marker in
the buffer starts a complete frame that checks: a false marker claiming 250 bytes cannot stall
a link whose next real frame is complete (a lockstep simulator waits for that very frame).
Between reads, what the framer holds is at most one incomplete frame (280 bytes) and a garbage
run shorter than :data:`MAX_GARBAGE_CHUNK` before it: nothing that a wait on the descriptor
could miss (no complete frame is ever held back).

URLs (:func:`normalize_url`): pymavlink's serial form ``/dev/ttyAMA0,921600`` (device, comma,
baud; a bare device at pymavlink's 115200), MAVSDK's ``serial:///dev/ttyUSB0:921600`` and
``serial:/dev/ttyUSB0:921600`` (rewritten to pymavlink's form), ``tcp:HOST:PORT`` (connect),
``tcpin:HOST:PORT`` (listen for one client), and the UDP forms unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from companion.errors import ConfigError
from companion.mav import mavlink2

M = mavlink2

MARKER_V2 = 0xFD
MARKER_V1 = 0xFE
HEADER_LEN_V2 = 10
HEADER_LEN_V1 = 6
SIGNATURE_LEN = 13
MAX_FRAME_BYTES = HEADER_LEN_V2 + 255 + 2 + SIGNATURE_LEN
"""280: the longest MAVLink 2 frame (signed)."""
MAX_GARBAGE_CHUNK = 1024
"""Longest garbage chunk handed on at once (a longer run is handed on in pieces of this size)."""
DEFAULT_SERIAL_BAUD = 115200
"""pymavlink's baud for a serial device given without one."""
SERIAL_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                1000000, 1500000, 2000000, 3000000)
"""Rates a serial URL may name (what termios and the flight stacks' SERIALn_BAUD / MAV_n_RATE
offer)."""

MessageInfo = Callable[[int], "tuple[int, int] | None"]
"""``info(msg_id)``: the message's CRC_EXTRA and its longest payload (bytes), None if unknown."""

_DIALECT: dict[int, tuple[int, int]] = {
    int(i): (int(cls.crc_extra), int(cls.unpacker.size)) for i, cls in M.mavlink_map.items()}


def dialect_info(msg_id: int) -> tuple[int, int] | None:
    """The CRC_EXTRA and the longest payload (with its extensions) of ``msg_id`` in the
    project's dialect (ardupilotmega), None if the id is not in it."""
    return _DIALECT.get(msg_id)


def _crc16(data: bytes | bytearray | memoryview, extra: int) -> int:
    """CRC-16/MCRF4XX (X.25) of ``data`` then ``extra``, as MAVLink computes it (pymavlink's
    ``x25crc``: its C ``fastcrc`` when installed)."""
    crc = M.x25crc(bytes(data))
    crc.accumulate(bytes((extra,)))
    return int(crc.crc)


class StreamFramer:
    """Cuts a MAVLink byte stream into whole frames and garbage runs (module docstring).

    :meth:`feed` takes the bytes of one read and returns the chunks now complete, in stream
    order, each as ``(is_frame, data)``. ``info(msg_id)`` is the dialect's table
    (:func:`dialect_info`); a message id it does not know cannot be checked and is treated as a
    false marker, and so is a payload longer than the message's (checked before the CRC, the
    cheap test that most false markers fail). Counters: :attr:`stats` (frames, garbage chunks
    and bytes, resyncs).
    """

    def __init__(self, info: MessageInfo = dialect_info) -> None:
        self._info = info
        self._buf = bytearray()
        self.stats: dict[str, int] = {"frames": 0, "garbage_chunks": 0, "garbage_bytes": 0,
                                      "resyncs": 0, "bytes": 0}

    @property
    def pending_bytes(self) -> int:
        """Bytes held: an incomplete frame and / or a garbage run not yet handed on."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget what is held (a reconnect: the new stream owes nothing to the old one)."""
        self._buf.clear()

    def _check(self, buf: bytearray, i: int, n: int) -> int:
        """At a marker ``buf[i]``: the frame's length if one starts here and checks, 0 if not
        (a false marker), -1 if its bytes have not all arrived."""
        if buf[i] == MARKER_V2:
            if n - i < 3:
                return -1
            if buf[i + 2] & ~0x01:
                return 0  # an incompatibility flag other than "signed": not MAVLink 2 we know
            if n - i < HEADER_LEN_V2:
                return -1
            plen = buf[i + 1]
            msg_id = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
            body = HEADER_LEN_V2 + plen
            size = body + 2 + (SIGNATURE_LEN if buf[i + 2] & 0x01 else 0)
        else:
            if n - i < HEADER_LEN_V1:
                return -1
            plen = buf[i + 1]
            msg_id = buf[i + 5]
            body = HEADER_LEN_V1 + plen
            size = body + 2
        known = self._info(msg_id)
        if known is None or plen > known[1]:
            return 0
        extra = known[0]
        if n - i < body + 2:
            return -1
        crc = buf[i + body] | (buf[i + body + 1] << 8)
        if _crc16(memoryview(buf)[i + 1:i + body], extra) != crc:
            return 0
        return size if n - i >= size else -1

    def _later_frame(self, buf: bytearray, i: int, n: int) -> int:
        """The index of the first marker after ``i`` that starts a complete frame that checks
        (-1: none)."""
        j = i + 1
        while j < n:
            j = _next_marker(buf, j, n)
            if j >= n:
                return -1
            if self._check(buf, j, n) > 0:
                return j
            j += 1
        return -1

    def feed(self, data: bytes | bytearray | memoryview) -> list[tuple[bool, bytes]]:
        """The chunks completed by ``data``: ``(True, frame)`` or ``(False, garbage)``."""
        buf = self._buf
        buf += data
        self.stats["bytes"] += len(data)
        out: list[tuple[bool, bytes]] = []
        n = len(buf)
        i = 0
        g = -1  # start of the garbage run being gathered (-1: none)
        later = -1  # a frame found ahead by the look-ahead (valid for every candidate before it)
        while i < n:
            b = buf[i]
            if b != MARKER_V2 and b != MARKER_V1:
                if g < 0:
                    g = i
                i = _next_marker(buf, i, n)
                continue
            size = self._check(buf, i, n)
            if size == -1:
                if later <= i:
                    later = self._later_frame(buf, i, n)
                if later > i:
                    size = 0
            if size == 0:  # a false marker: one byte of garbage, scan on
                self.stats["resyncs"] += 1
                if g < 0:
                    g = i
                i += 1
                continue
            if size == -1:
                break  # an incomplete frame: wait for its bytes
            if g >= 0:
                self._garbage(out, buf, g, i)
                g = -1
            out.append((True, bytes(buf[i:i + size])))
            self.stats["frames"] += 1
            i += size
        # a garbage run not yet ended by a frame stays held (the incomplete candidate at i may
        # still prove false and join it), but for its full-size pieces: so that a run is cut
        # into the same chunks whatever the reads
        if g >= 0:
            while i - g >= MAX_GARBAGE_CHUNK:
                self._garbage(out, buf, g, g + MAX_GARBAGE_CHUNK)
                g += MAX_GARBAGE_CHUNK
            i = g
        del buf[:i]
        return out

    def _garbage(self, out: list[tuple[bool, bytes]], buf: bytearray, start: int, end: int) -> None:
        while start < end:
            stop = min(end, start + MAX_GARBAGE_CHUNK)
            out.append((False, bytes(buf[start:stop])))
            self.stats["garbage_chunks"] += 1
            self.stats["garbage_bytes"] += stop - start
            start = stop


def _next_marker(buf: bytearray, i: int, n: int) -> int:
    """The index of the next 0xFD or 0xFE at or after ``i`` (``n`` if none)."""
    a = buf.find(MARKER_V2, i)
    b = buf.find(MARKER_V1, i)
    if a < 0:
        return b if b >= 0 else n
    return a if b < 0 or a < b else b


@dataclass(frozen=True)
class LinkUrl:
    """A parsed link URL: ``kind`` is ``serial`` (``path``, ``baud``), ``tcp`` (connect to
    ``host``:``port``), ``tcpin`` (listen on ``host``:``port``) or a UDP kind (``udpin``,
    ``udpout``, ``udp``, ``udpbcast``); :attr:`url` is the pymavlink string."""

    kind: str
    url: str
    host: str = ""
    port: int = 0
    path: str = ""
    baud: int = 0

    @property
    def is_stream(self) -> bool:
        return self.kind in ("serial", "tcp", "tcpin")


def normalize_url(url: str) -> str:
    """The pymavlink connection string for ``url`` (``serial:`` forms rewritten to
    ``/dev/PATH,BAUD``; everything else unchanged)."""
    text = str(url).strip()
    if text.lower().startswith("serial:"):
        rest = text[len("serial:"):]
        if rest.startswith("//"):
            rest = rest[2:]
        path, sep, baud = rest.rpartition(":")
        if not sep:
            path, baud = rest, ""
        return f"{path},{baud}" if baud else path
    return text


def parse_link_url(url: str, option: str = "link URL") -> LinkUrl:
    """Parse and check a link URL (module docstring); a mistake raises :class:`ConfigError`
    naming ``option``, what was wrong and what was expected."""
    text = normalize_url(url)
    expected = ("expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a "
                "serial device /dev/PATH[,BAUD] (or serial:/dev/PATH:BAUD)")
    scheme, sep, rest = text.partition(":")
    scheme = scheme.lower()
    if sep and scheme in ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin"):
        host, _, port_text = rest.rpartition(":")
        if not host or not port_text.isdigit():
            raise ConfigError(f"{option} {url!r}: expected HOST:PORT after {scheme}: ({expected})")
        port = int(port_text)
        ephemeral_ok = scheme in ("udpin", "udp", "tcpin")
        if port > 65535 or (port == 0 and not ephemeral_ok):
            raise ConfigError(f"{option} {url!r}: port {port} out of range (expected 1..65535)")
        return LinkUrl(scheme, text, host=host, port=port)
    if text.startswith("/dev/") or text.upper().startswith("COM"):
        path, comma, baud_text = text.partition(",")
        baud = DEFAULT_SERIAL_BAUD
        if comma:
            if not baud_text.isdigit() or int(baud_text) not in SERIAL_BAUDS:
                raise ConfigError(f"{option} {url!r}: baud {baud_text!r} (expected one of "
                                  f"{', '.join(str(b) for b in SERIAL_BAUDS)})")
            baud = int(baud_text)
        if not path or path.endswith("/"):
            raise ConfigError(f"{option} {url!r}: expected a device path such as /dev/ttyAMA0")
        return LinkUrl("serial", f"{path},{baud}", path=path, baud=baud)
    raise ConfigError(f"{option} {url!r}: {expected}")


__all__ = ["DEFAULT_SERIAL_BAUD", "LinkUrl", "MAX_FRAME_BYTES", "MAX_GARBAGE_CHUNK", "SERIAL_BAUDS",
           "StreamFramer", "dialect_info", "normalize_url", "parse_link_url"]
