"""MAVLink 2 message signing for both processes: the key file, PX4's unsigned rule, the checks.

Shared by the companion and the simulator (``sitl_bridge`` imports it; it imports neither
``sitl_bridge`` nor pymavlink itself: it configures the pymavlink ``MAVLink`` objects it is
given, so that every pymavlink import still goes through :mod:`companion.mav`).

**Key file** (:func:`load_signing_key`): exactly 32 raw bytes, or 64 hexadecimal digits (text;
surrounding whitespace and a trailing newline allowed). Refused with a one-line
:class:`SigningKeyError` (a :class:`companion.errors.ConfigError`: a CLI prints it and exits 2)
when the file is missing, unreadable, not a regular file, of another length, or when its mode
gives group or others any permission (looser than 0600: ``chmod 600 FILE``).

**The signature** (MAVLink 2, ``signature = SHA-256(key || frame[:-6])[:6]``, where ``frame[:-6]``
is the header, payload, CRC, ``link_id`` and the 48-bit ``timestamp`` in units of 10 µs since
2015-01-01 00:00 UTC). A signed frame is accepted when (in this order, as the C library does):

1. the signature matches the key (else ``bad_wrong_key``);
2. for a stream ``(link_id, sysid, compid)`` already seen, its timestamp is strictly greater than
   the last accepted one (else ``bad_replay``); for a new stream, it is at most 60 s behind the
   receiver's own timestamp (else ``bad_stale``: an old recording replayed);
3. then the stream's timestamp and the receiver's (``max``) are updated.

pymavlink's own ``check_signature`` records a stream's timestamp *before* it compares the
signature, so that one forged frame with a timestamp far in the future makes every later genuine
frame of that stream look replayed; :func:`setup_signing` installs :class:`SigningMonitor`'s check
instead, which updates only after a match, and counts each outcome.

**Unsigned frames** on a signed link: only the ids of :data:`PX4_UNSIGNED_ALLOWED` (HEARTBEAT,
RADIO_STATUS, ADSB_VEHICLE, COLLISION, PX4's ``mavlink_sign_control.cpp``) are accepted. As in
the MAVLink C library and pymavlink, the same callback is also asked about a signed frame whose
check failed: a wrongly signed HEARTBEAT is accepted like an unsigned one (``badsig_accepted``).
"""

from __future__ import annotations

import hashlib
import os
import stat
import struct
import time
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any

from companion.errors import ConfigError

KEY_BYTES = 32
"""Length of a MAVLink 2 secret key (bytes)."""

MSG_ID_HEARTBEAT = 0
MSG_ID_RADIO_STATUS = 109
MSG_ID_ADSB_VEHICLE = 246
MSG_ID_COLLISION = 247

PX4_UNSIGNED_ALLOWED: frozenset[int] = frozenset(
    {MSG_ID_HEARTBEAT, MSG_ID_RADIO_STATUS, MSG_ID_ADSB_VEHICLE, MSG_ID_COLLISION})
"""Message ids PX4 accepts unsigned once signing is on (flight-stacks.md, PX4's sign control)."""

EPOCH_2015_S = 1420070400
"""MAVLink signing epoch: 2015-01-01 00:00:00 UTC (Unix seconds)."""

NEW_STREAM_WINDOW = 6000 * 1000
"""A new stream's first timestamp may lag the receiver's by at most this (10 µs units: 60 s)."""

SIGNATURE_BLOCK_LEN = 13
"""``link_id`` (1) + timestamp (6) + signature (6) bytes at the end of a signed frame."""


class SigningKeyError(ConfigError):
    """A signing key file is missing, unreadable, of the wrong length or too widely readable."""


def load_signing_key(path: str | os.PathLike[str]) -> bytes:
    """Read a 32-byte MAVLink 2 key from ``path`` (32 raw bytes or 64 hex digits).

    Raises :class:`SigningKeyError` (one line naming the file and what was expected) if the
    file is missing or unreadable, is not a regular file, gives group/others any permission
    (mode looser than 0600), or does not hold exactly 32 bytes / 64 hex digits.
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise SigningKeyError(f"{p}: signing key file not found "
                              "(expected a file of 32 raw bytes or 64 hex digits, mode 0600)") from None
    except OSError as exc:
        raise SigningKeyError(f"{p}: cannot read the signing key: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SigningKeyError(f"{p}: signing key is not a regular file "
                              "(expected a file of 32 raw bytes or 64 hex digits, mode 0600)")
    mode = stat.S_IMODE(st.st_mode)
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SigningKeyError(f"{p}: signing key file mode {mode:04o} gives group/others access "
                              "(expected 0600 or stricter: chmod 600 the file)")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{p}: cannot read the signing key: {exc.strerror or exc}") from None
    return parse_signing_key(raw, str(p))


def parse_signing_key(raw: bytes, source: str = "signing key") -> bytes:
    """A key from the bytes of a key file: 32 raw bytes, or 64 hex digits with whitespace
    around them. Raises :class:`SigningKeyError` otherwise."""
    if len(raw) == KEY_BYTES:
        return bytes(raw)
    text = raw.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningKeyError(f"{source}: signing key of {len(raw)} bytes is neither 32 raw bytes "
                          "nor 64 hex digits (expected exactly one of them)")


def signing_timestamp(unix_s: float | None = None) -> int:
    """A MAVLink signing timestamp (10 µs units since 2015-01-01 UTC) for ``unix_s`` (now)."""
    t = time.time() if unix_s is None else float(unix_s)
    return int(max(t - EPOCH_2015_S, 0.0) * 100_000)


def make_allow_unsigned_callback(allowed: Collection[int] | None = PX4_UNSIGNED_ALLOWED,
                                 monitor: SigningMonitor | None = None) -> Callable[[Any, int], bool]:
    """An ``allow_unsigned_callback`` for pymavlink: True for the message ids in ``allowed``
    (default PX4's rule; None or empty: nothing unsigned). With a ``monitor`` each decision is
    counted (``unsigned_accepted`` / ``unsigned_rejected``, or ``badsig_accepted`` for a signed
    frame whose check failed but whose id is allowed)."""
    ids = frozenset(int(i) for i in (allowed or ()))

    def allow(_mav: Any, msg_id: int) -> bool:
        ok = int(msg_id) in ids
        if monitor is not None:
            monitor.note_unsigned(ok)
        return ok

    allow.allowed_ids = ids  # type: ignore[attr-defined]
    return allow


class SigningMonitor:
    """The signature check installed by :func:`setup_signing`, with counters.

    ``counts``: ``signed_ok``, ``bad_wrong_key``, ``bad_replay``, ``bad_stale`` (checks of
    signed frames), ``unsigned_accepted``, ``unsigned_rejected`` (unsigned frames),
    ``badsig_accepted`` (a failed signed frame accepted through the unsigned allow-list).
    Frames rejected in all: ``rejected`` = failed checks not accepted + unsigned rejected.
    """

    KEYS = ("signed_ok", "bad_wrong_key", "bad_replay", "bad_stale", "unsigned_accepted",
            "unsigned_rejected", "badsig_accepted")

    def __init__(self, secret_key: bytes) -> None:
        key = bytes(secret_key)
        if len(key) != KEY_BYTES:
            raise SigningKeyError(f"signing key of {len(key)} bytes: expected {KEY_BYTES} bytes")
        self.secret_key = key
        self.counts: dict[str, int] = dict.fromkeys(self.KEYS, 0)
        self.last_failure: str | None = None
        self._check_failed = False

    @property
    def rejected(self) -> int:
        c = self.counts
        return (c["bad_wrong_key"] + c["bad_replay"] + c["bad_stale"] - c["badsig_accepted"]
                + c["unsigned_rejected"])

    def check_signature(self, mav: Any, msgbuf: bytes | bytearray, src_system: int,
                        src_component: int) -> bool:
        """pymavlink's ``MAVLink.check_signature(msgbuf, srcSystem, srcComponent)``, done right:
        the signature first, then the stream's timestamp, updated only on success."""
        signing = mav.signing
        buf = bytes(msgbuf)
        self._check_failed = False
        if len(buf) < SIGNATURE_BLOCK_LEN + 12:
            return self._fail("bad_wrong_key")
        link_id = buf[-SIGNATURE_BLOCK_LEN]
        tlow, thigh = struct.unpack("<IH", buf[-12:-6])
        timestamp = tlow | (thigh << 32)
        digest = hashlib.sha256(self.secret_key + buf[:-6]).digest()[:6]
        if digest != buf[-6:]:
            return self._fail("bad_wrong_key")
        key = (link_id, int(src_system), int(src_component))
        last = signing.stream_timestamps.get(key)
        if last is not None:
            if timestamp <= last:
                return self._fail("bad_replay")
        elif timestamp + NEW_STREAM_WINDOW < signing.timestamp:
            return self._fail("bad_stale")
        signing.stream_timestamps[key] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
        self.counts["signed_ok"] += 1
        return True

    def _fail(self, reason: str) -> bool:
        self.counts[reason] += 1
        self.last_failure = reason
        self._check_failed = True
        return False

    def note_unsigned(self, accepted: bool) -> None:
        """The allow-list was asked (after a failed check, or for an unsigned frame)."""
        if self._check_failed:
            self._check_failed = False
            if accepted:
                self.counts["badsig_accepted"] += 1
            return
        self.counts["unsigned_accepted" if accepted else "unsigned_rejected"] += 1


def setup_signing(mav: Any, key: bytes, link_id: int = 0, *,
                  allow_unsigned: Collection[int] | Callable[[Any, int], bool] | None = PX4_UNSIGNED_ALLOWED,
                  sign_outgoing: bool = True,
                  initial_timestamp: int | None = None) -> SigningMonitor:
    """Turn MAVLink 2 signing on for a pymavlink ``MAVLink`` object (or a ``mavutil``
    connection: its ``.mav`` is used) and return the :class:`SigningMonitor` counting it.

    ``key`` 32 bytes; ``link_id`` 0-255 (the sender's link id in every signed frame);
    ``allow_unsigned``: message ids accepted unsigned (default PX4's rule), a ready callback
    ``(mav, msg_id) -> bool``, or None (nothing unsigned); ``sign_outgoing``: sign what this
    object sends; ``initial_timestamp``: 10 µs units since 2015 (default now, so that a
    recording older than 60 s is refused as a new stream).
    """
    m = getattr(mav, "mav", mav)
    signing = getattr(m, "signing", None)
    if signing is None:
        raise TypeError(f"{type(mav).__name__} has no MAVLink 2 signing state (expected a "
                        "pymavlink MAVLink object or mavutil connection)")
    if not 0 <= int(link_id) <= 255:
        raise SigningKeyError(f"signing link id {link_id!r}: expected an integer in 0..255")
    monitor = SigningMonitor(key)
    callback: Callable[[Any, int], bool]
    if callable(allow_unsigned):
        inner = allow_unsigned

        def counted(mv: Any, msg_id: int) -> bool:
            ok = bool(inner(mv, msg_id))
            monitor.note_unsigned(ok)
            return ok

        callback = counted
    else:
        callback = make_allow_unsigned_callback(allow_unsigned, monitor)
    signing.secret_key = monitor.secret_key
    signing.sign_outgoing = bool(sign_outgoing)
    signing.link_id = int(link_id)
    signing.timestamp = signing_timestamp() if initial_timestamp is None else int(initial_timestamp)
    signing.allow_unsigned_callback = callback
    signing.stream_timestamps = {}

    def check(msgbuf: Any, src_system: int, src_component: int) -> bool:
        return monitor.check_signature(m, msgbuf, src_system, src_component)

    m.check_signature = check
    return monitor


__all__ = ["KEY_BYTES", "PX4_UNSIGNED_ALLOWED", "SigningKeyError", "SigningMonitor",
           "load_signing_key", "make_allow_unsigned_callback", "parse_signing_key",
           "setup_signing", "signing_timestamp"]
