"""One MAVLink connection: send, drain without blocking, the UDP and stream receive paths, signing.

:class:`Transport` wraps one injected pymavlink-like connection (``conn.mav.send(msg)``,
``conn.recv_match(blocking=False)``, ``conn.fd``): it sends, drains without blocking (never
``recv_match(timeout=0)``, which returns without reading, see ../shared/docs/flight-stacks.md),
writes every frame in both directions to the telemetry log, counts, and carries the MAVLink 2
signing hook (:meth:`Transport.enable_signing`).

Two receive paths bypass pymavlink's ``recv_match``: UDP (one datagram, whole frames) and a
byte stream (pymavlink's ``mavserial``, ``mavtcp``, ``mavtcpin``): the bytes of each read go
through :class:`companion.link.stream.StreamFramer`, and each frame or garbage run it cuts is
parsed as a datagram is, so that a serial port or TCP counts what UDP counts, under the same
frame budget (and at most :data:`RX_BUDGET_BYTES` a drain).
"""

from __future__ import annotations

import errno
import logging
import socket
import time
from collections.abc import Callable, Collection
from typing import Any

from companion.errors import ConfigError, LinkError
from companion.link.fastdecode import FAST_IDS, FastMessage
from companion.link.fastpath import SkippedFrame, SkipRule, split_frames
from companion.link.stream import StreamFramer
from companion.link.validate import BAD_DATA_REASONS, frame_msg_id
from companion.signing import PX4_UNSIGNED_ALLOWED, SigningMonitor, setup_signing

log = logging.getLogger("companion.link")  # the package's one logger, as before the split

RX_BUDGET_FRAMES = 2000
"""Most frames one :meth:`Transport.drain` reads (with the time budget of the call)."""
RX_BUDGET_BYTES = 65536
"""Most bytes one :meth:`Transport.drain` reads from a stream (checked between reads)."""
RX_STREAM_READ = 4096
"""Bytes asked for by one read of a stream."""
STREAM_CLASSES = ("mavserial", "mavtcp", "mavtcpin")
"""pymavlink's connection classes that carry a byte stream (read by the stream path)."""


class Transport:
    """One MAVLink connection (injected), with the telemetry log and counters.

    ``conn`` needs ``mav.send(msg)`` (and ``mav`` as the message factory), ``recv_match`` with
    ``blocking=False``; optional ``fd`` (for select), ``setup_signing``, ``close``.
    ``tlog``: an object with ``write(frame: bytes)`` (:class:`companion.logs.TlogWriter`).
    """

    def __init__(self, conn: Any, name: str = "autopilot", tlog: Any = None, max_drain: int = RX_BUDGET_FRAMES):
        self.conn = conn
        self.name = name
        self.tlog = tlog
        self.max_drain = int(max_drain)
        self.counters: dict[str, int] = {"rx": 0, "tx": 0, "bad_data": 0, "truncated": 0, "tx_errors": 0,
                                         "rx_errors": 0, "budget_exhausted": 0}
        self.bad_data: dict[str, int] = {}
        """BAD_DATA by reason (``bad_crc``, ``bad_prefix``, ``bad_signature``, ...)."""
        self.signing: SigningMonitor | None = None
        self._rxbuf = bytearray(65536)
        self.framer: StreamFramer | None = StreamFramer() if _is_stream(conn) else None
        """The stream's framer (None: not a stream connection)."""
        self._stream_eof = False
        self.skip: SkipRule | None = None
        """The link's rule for frames it ignores (set by :class:`companion.link.CompanionLink`):
        with it, ignored ids are counted without being decoded; None: every frame decoded."""
        self._skip_now: SkipRule | None = None
        self.fast_decode: Callable[[], bool] | None = None
        """Whether the read messages may be decoded by :mod:`companion.link.fastdecode` now (set by
        the link: not while a pre-flight observer watches); None: whenever the fast path runs."""
        self._fast_ids_now: frozenset[int] = FAST_IDS
        self._sock_of: Any = None
        self._sock: socket.socket | None = None

    @property
    def mav(self) -> Any:
        return self.conn.mav

    def fileno(self) -> int | None:
        if self._stream_eof:
            return None  # a TCP connection the peer closed: nothing more will come
        fd = getattr(self.conn, "fd", None)
        return fd if isinstance(fd, int) and fd >= 0 else None

    def send(self, msg: Any) -> bool:
        """Send (never raises: a write error is counted and logged once per kind)."""
        try:
            self.conn.mav.send(msg)
        except Exception as exc:  # noqa: BLE001 - a socket / device error must not stop the loop
            self.counters["tx_errors"] += 1
            if self.counters["tx_errors"] == 1:
                log.warning("%s: send failed: %s", self.name, exc)
            return False
        self.counters["tx"] += 1
        if self.tlog is not None:
            try:
                self.tlog.write(msg.get_msgbuf())
            except Exception:  # noqa: BLE001
                pass
        return True

    def _udp_socket(self) -> socket.socket | None:
        """The socket of a pymavlink UDP connection (``mavudp``), for the fast receive path."""
        port = getattr(self.conn, "port", None)
        if port is self._sock_of:  # the answer for this port object, found once
            return self._sock
        self._sock_of = port
        ok = isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM and hasattr(self.conn, "clients")
        self._sock = port if ok else None
        return self._sock

    def _recv_udp(self, sock: socket.socket) -> list[Any] | None:
        """One datagram parsed straight with ``conn.mav.parse_buffer`` (pymavlink's mavutil layer
        adds some 20 us a message of bookkeeping the companion does not use); a ``udpin:``
        connection learns its peers here, as ``mavudp.recv`` does. None when nothing is waiting."""
        try:
            n, addr = sock.recvfrom_into(self._rxbuf)
            data = bytes(memoryview(self._rxbuf)[:n])
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                return None
            raise
        conn = self.conn
        if getattr(conn, "udp_server", False):
            conn.clients.add(addr)
            conn.clients_last_alive[addr] = time.time()
        return self._parse_datagram(data)

    def _parse_datagram(self, data: bytes) -> list[Any]:
        """The messages of one datagram (or one chunk of a stream's framer), the parser reset
        after it: bytes left over are a truncated frame, counted. Whole unsigned MAVLink 2
        frames take the fast path (:mod:`companion.link.fastpath`: ignored ids not decoded)."""
        mav = self.conn.mav
        skip = self._skip_now
        if skip is not None:
            fast = split_frames(data, mav, skip, self._fast_ids_now)
            if fast is not None:
                return fast
        msgs = mav.parse_buffer(data) or []
        # A UDP datagram carries whole frames: bytes left in the parser at its end are a truncated
        # frame (or garbage whose length field runs past the datagram). Drop them here so that
        # they cannot swallow the frames of the next datagram.
        if len(mav.buf) - mav.buf_index > 0:
            self.counters["truncated"] += 1
            self.counters["bad_data"] += 1
            mav.buf = bytearray()
            mav.buf_index = 0
            mav.expected_length = 8  # pymavlink's initial HEADER_LEN_V1 + 2
        return msgs

    def _fast_ok(self, mav: Any) -> bool:
        """The fast path's conditions: signing off (a signed link decodes every frame, signature
        checked), pymavlink's robust parser with no callback and nothing half-parsed."""
        if self.signing is not None or getattr(getattr(mav, "signing", None), "secret_key", None) is not None:
            return False
        buf = getattr(mav, "buf", None)
        return (buf is not None and getattr(mav, "buf_index", -1) == len(buf)
                and getattr(mav, "robust_parsing", False) is True and getattr(mav, "callback", 0) is None)

    def _recv_stream(self) -> tuple[list[Any], int] | None:
        """One read of a stream cut into frames and garbage runs, each parsed as a datagram;
        with the number of bytes read. None when nothing is waiting."""
        framer = self.framer
        assert framer is not None
        data = self._read_stream(RX_STREAM_READ)
        if not data:
            return None
        msgs: list[Any] = []
        for _is_frame, chunk in framer.feed(data):
            msgs.extend(self._parse_datagram(chunk))
        return msgs, len(data)

    def _read_stream(self, n: int) -> bytes | None:
        """Up to ``n`` bytes of the stream, None if none is waiting (EOF of a TCP peer: counted
        as ``link_closed``, logged; a ``tcpin:`` connection then listens for the next client)."""
        if self._stream_eof:
            return None
        conn = self.conn
        port = getattr(conn, "port", None)
        if isinstance(port, socket.socket):
            try:
                data = port.recv(n)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                    return None
                self._stream_closed(str(exc.strerror or exc))
                return None
            if not data:
                self._stream_closed("closed by the peer")
                return None
            return data
        data = conn.recv(n)  # a serial port (pyserial, non-blocking), or tcpin: accept first
        return bytes(data) if data else None

    def _stream_closed(self, why: str) -> None:
        self.counters["link_closed"] = self.counters.get("link_closed", 0) + 1
        log.warning("%s: stream connection lost: %s", self.name, why)
        if self.framer is not None:
            self.framer.reset()
        conn = self.conn
        listen = getattr(conn, "listen", None)
        if isinstance(listen, socket.socket):  # tcpin: wait for the next client
            try:
                conn.port.close()
            except Exception:  # noqa: BLE001
                pass
            conn.port = None
            conn.fd = listen.fileno()
        else:
            self._stream_eof = True

    def send_raw(self, frame: bytes) -> bool:
        """Write a frame packed here (:class:`SetpointPacker`), keeping pymavlink's sequence count."""
        mav = self.conn.mav
        try:
            self.conn.write(frame)
        except Exception as exc:  # noqa: BLE001
            self.counters["tx_errors"] += 1
            if self.counters["tx_errors"] == 1:
                log.warning("%s: send failed: %s", self.name, exc)
            return False
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(frame)
        self.counters["tx"] += 1
        if self.tlog is not None:
            try:
                self.tlog.write(frame)
            except Exception:  # noqa: BLE001
                pass
        return True

    def drain(self, deadline_s: float | None = None, clock: Callable[[], float] = time.monotonic) -> list[Any]:
        """The messages available now, BAD_DATA dropped and counted by reason.

        Reads at most ``max_drain`` frames, and stops at ``deadline_s`` on ``clock`` (the link's
        clock: ``time.monotonic``, or a simulated one, so that a test's wall-clock history decides
        where a drain stops, not the machine's load) if given: the budget that keeps a flood from
        stalling the control loop (what is left stays in the socket for the next call; counted as
        ``budget_exhausted``).
        """
        out: list[Any] = []
        sock = self._udp_socket()
        # the fast path's conditions hold for the whole drain (the parser is empty between datagrams)
        self._skip_now = self.skip if self.skip is not None and self._fast_ok(self.conn.mav) else None
        self._fast_ids_now = FAST_IDS if self.fast_decode is None or self.fast_decode() else frozenset()
        stream = self.framer is not None
        if sock is not None and not stream and self._skip_now is not None:
            return self._drain_udp(sock, deadline_s, clock)
        pending: list[Any] = []
        n = 0
        nbytes = 0
        while True:
            # between datagrams (or a stream's reads) only: what one brought is parsed together
            if not pending and (n >= self.max_drain or nbytes >= RX_BUDGET_BYTES
                                or (deadline_s is not None and n and clock() >= deadline_s)):
                self.counters["budget_exhausted"] += 1
                break
            try:
                if stream:
                    if not pending:
                        read = self._recv_stream()
                        if read is None:
                            break
                        pending, got_bytes = read
                        nbytes += got_bytes
                        if not pending:
                            n += 1
                            continue
                    msg = pending.pop(0)
                elif sock is not None:
                    if not pending:
                        got = self._recv_udp(sock)
                        if got is None:
                            break
                        pending = got
                        if not pending:
                            n += 1
                            continue
                    msg = pending.pop(0)
                else:
                    msg = self.conn.recv_match(blocking=False)
            except Exception as exc:  # noqa: BLE001 - a parser or socket error must not stop the loop
                self.counters["rx_errors"] += 1
                if self.counters["rx_errors"] == 1:
                    log.warning("%s: receive failed: %s", self.name, exc)
                break
            if msg is None:
                break
            n += 1
            try:
                mtype = msg.get_type()
            except Exception:  # noqa: BLE001
                self._bad("bad_other")
                continue
            if mtype == "BAD_DATA":
                self._bad(self._bad_reason(msg))
                continue
            if self.signing is not None and mtype[:8] == "UNKNOWN_" and not self._unknown_signed_ok(msg):
                self._bad("bad_signature")
                continue
            self.counters["rx"] += 1
            if self.tlog is not None:
                try:
                    self.tlog.write(msg.get_msgbuf())
                except Exception:  # noqa: BLE001
                    pass
            out.append(msg)
        return out

    def _drain_udp(self, sock: socket.socket, deadline_s: float | None,
                   clock: Callable[[], float] = time.monotonic) -> list[Any]:
        """:meth:`drain` of a UDP connection on the fast path (signing off): the same reads,
        budget, counts and log as the general loop, with the checks the fast path's messages
        cannot fail (:class:`SkippedFrame`, :class:`FastMessage`: CRC-checked, never BAD_DATA nor
        an unknown id) left out. Every datagram waiting is read (the socket drained) within the
        budget, so that one wake-up handles a whole burst."""
        out: list[Any] = []
        counters = self.counters
        tlog = self.tlog
        conn = self.conn
        server = getattr(conn, "udp_server", False)
        rxbuf = self._rxbuf
        view = memoryview(rxbuf)
        max_drain = self.max_drain
        mav, skip, fast_ids = conn.mav, self._skip_now, self._fast_ids_now
        n = 0
        while True:
            if n >= max_drain or (deadline_s is not None and n and clock() >= deadline_s):
                counters["budget_exhausted"] += 1
                break
            try:
                try:
                    nbytes, addr = sock.recvfrom_into(rxbuf)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError as exc:
                    if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                        break
                    raise
                if server:
                    conn.clients.add(addr)
                    conn.clients_last_alive[addr] = time.time()
                data = bytes(view[:nbytes])
                # _parse_datagram's fast path called here at once (None: the ordinary parse)
                msgs = split_frames(data, mav, skip, fast_ids) if skip is not None else None
                if msgs is None:
                    msgs = self._parse_datagram(data)
            except Exception as exc:  # noqa: BLE001 - a parser or socket error must not stop the loop
                counters["rx_errors"] += 1
                if counters["rx_errors"] == 1:
                    log.warning("%s: receive failed: %s", self.name, exc)
                break
            if not msgs:
                n += 1
                continue
            for msg in msgs:
                n += 1
                cls = msg.__class__
                if cls is not SkippedFrame and not isinstance(msg, FastMessage):
                    try:
                        mtype = msg.get_type()
                    except Exception:  # noqa: BLE001
                        self._bad("bad_other")
                        continue
                    if mtype == "BAD_DATA":
                        self._bad(self._bad_reason(msg))
                        continue
                counters["rx"] += 1
                if tlog is not None:
                    try:
                        tlog.write(msg.get_msgbuf())
                    except Exception:  # noqa: BLE001
                        pass
                out.append(msg)
        return out

    def _unknown_signed_ok(self, msg: Any) -> bool:
        """The signing rules for a frame whose id is outside the dialect, which pymavlink hands
        over unchecked (it returns such a frame before its signature check): a signed one must
        pass the check, an unsigned one the allow-list, as every other frame does."""
        buf = msg.get_msgbuf()
        mav = self.conn.mav
        signing = mav.signing
        msg_id = frame_msg_id(buf)
        callback = signing.allow_unsigned_callback
        if buf[0] == 0xFD and buf[2] & 0x01:
            if mav.check_signature(buf, buf[5], buf[6]):
                signing.goodsig_count += 1
                return True
            signing.badsig_count += 1
        ok = bool(callback is not None and callback(mav, msg_id))
        if ok:
            signing.unsigned_count += 1
        else:
            signing.reject_count += 1
        return ok

    def _bad(self, reason: str) -> None:
        self.counters["bad_data"] += 1
        n = self.bad_data.get(reason, 0) + 1
        self.bad_data[reason] = n
        if n == 1:
            log.warning("%s: rejected a frame: %s (counted from now on)", self.name, reason)

    @staticmethod
    def _bad_reason(msg: Any) -> str:
        text = str(getattr(msg, "reason", ""))
        for needle, key in BAD_DATA_REASONS:
            if needle in text:
                return key
        return "bad_other"

    def enable_signing(self, secret_key: bytes,
                       allow_unsigned: Collection[int] | Callable[[Any, int], bool] | None = PX4_UNSIGNED_ALLOWED,
                       link_id: int = 0) -> SigningMonitor:
        """MAVLink 2 signing on this connection (:func:`companion.signing.setup_signing`): sign
        everything sent; accept signed frames with the right key and a fresh timestamp, unsigned
        ones only for the ids of ``allow_unsigned`` (PX4's rule); count every outcome."""
        if len(secret_key) != 32:
            raise ConfigError(f"signing key has {len(secret_key)} bytes (expected 32)")
        mav = getattr(self.conn, "mav", None)
        if getattr(mav, "signing", None) is None:
            raise LinkError(f"{self.name}: this connection does not support MAVLink 2 signing")
        self.signing = setup_signing(mav, secret_key, link_id, allow_unsigned=allow_unsigned)
        return self.signing

    def signing_counters(self) -> dict[str, int]:
        """The signing monitor's counts and pymavlink's own (``{}`` when signing is off)."""
        sig = getattr(getattr(self.conn, "mav", None), "signing", None)
        if sig is None or getattr(sig, "secret_key", None) is None:
            return {}
        out = {k: int(getattr(sig, k, 0)) for k in ("goodsig_count", "badsig_count", "unsigned_count", "reject_count")}
        if self.signing is not None:
            out.update(self.signing.counts)
            out["rejected"] = self.signing.rejected
        return out

    def close(self) -> None:
        close = getattr(self.conn, "close", None)
        if close is not None:
            try:
                close()
            except Exception:  # noqa: BLE001
                pass


def _is_stream(conn: Any) -> bool:
    """True for a pymavlink connection that carries a byte stream (:data:`STREAM_CLASSES`, or a
    connection that says so with ``stream = True``)."""
    if getattr(conn, "stream", False) is True:
        return True
    return any(c.__name__ in STREAM_CLASSES for c in type(conn).__mro__)
