"""MAVLink I/O of the companion: the wire contract of ``docs/mavlink.md``, with every wait bounded.

Layers:

* :class:`Transport` wraps one injected pymavlink-like connection (``conn.mav.send(msg)``,
  ``conn.recv_match(blocking=False)``, ``conn.fd``): it sends, drains without blocking (never
  ``recv_match(timeout=0)``, which returns without reading, see ../shared/docs/flight-stacks.md),
  writes every frame in both directions to the telemetry log, counts, and carries the MAVLink 2
  signing hook (:meth:`Transport.enable_signing`).
* Validators (:func:`parse_local_position`, ...) turn a message into a typed sample or a reason
  for rejecting it: NaN, infinity and out-of-range values are rejected and counted, never raised.
* :class:`CommandTransaction` and :class:`ParamTransaction`: COMMAND_LONG with retries and the
  COMMAND_ACK check, PARAM_REQUEST_READ / PARAM_SET -> PARAM_VALUE with set-and-verify. They are
  non-blocking state machines serviced by :meth:`CompanionLink.service`, so the control loop
  keeps answering telemetry while a command is in flight.
* :class:`CompanionLink` is the companion's side: the autopilot (and optionally a separate ship
  link), the latest valid samples, the companion's HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER,
  MAV_AUTOPILOT_INVALID, component 191, the vehicle's system id), the autopilot's HEARTBEAT with
  its type detection, MAV_CMD_SET_MESSAGE_INTERVAL requests, STATUSTEXT and NAMED_VALUE_FLOAT.

No I/O happens in constructors: connections are injected, and nothing is sent before the first
call to :meth:`CompanionLink.service` or a ``send_*`` method.
"""

from __future__ import annotations

import errno
import logging
import math
import select
import socket
import struct
import time
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from companion.autopilot import MAV_AUTOPILOT_INVALID, AutopilotKind
from companion.errors import ConfigError, LinkError
from companion.signing import PX4_UNSIGNED_ALLOWED, SigningMonitor, load_signing_key, setup_signing

log = logging.getLogger(__name__)

# MAVLink numbers (common.xml / minimal.xml), written out so that this module's maths and tests
# do not depend on a dialect object.
MSG_HEARTBEAT = 0
MSG_RADIO_STATUS = 109
MSG_ADSB_VEHICLE = 246
MSG_COLLISION = 247
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_TYPE_GCS = 6
MAV_STATE_ACTIVE = 4
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_FRAME_LOCAL_NED = 1
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                    4: "FAILED", 5: "IN_PROGRESS", 6: "CANCELLED"}
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_INFO = 6
MAV_PARAM_TYPE_REAL32 = 9
MAV_LANDED_STATE_ON_GROUND = 1

MSG_ID = {"LOCAL_POSITION_NED": 32, "ATTITUDE_QUATERNION": 31, "EXTENDED_SYS_STATE": 245,
          "SYS_STATUS": 1, "ODOMETRY": 331}

UNSIGNED_ACCEPTED_IDS = PX4_UNSIGNED_ALLOWED
"""Unsigned messages accepted on a signed link: PX4's rule (../shared/docs/flight-stacks.md),
:data:`companion.signing.PX4_UNSIGNED_ALLOWED`."""

MAVLINK1_ACCEPTED_IDS = frozenset({MSG_HEARTBEAT})
"""MAVLink 1 frames accepted (a PX4 link may start in MAVLink 1 until it hears MAVLink 2); every
other MAVLink 1 frame is counted as ``mavlink1`` and ignored: the contract is MAVLink 2."""

RX_BUDGET_FRAMES = 2000
"""Most frames one :meth:`Transport.drain` reads (with the time budget of the call)."""

BAD_DATA_REASONS = (("Bad prefix", "bad_prefix"), ("invalid MAVLink CRC", "bad_crc"),
                    ("Invalid signature", "bad_signature"), ("message length", "bad_length"),
                    ("incompat_flags", "bad_flags"))
"""pymavlink's BAD_DATA reasons and the counter key of each (anything else: ``bad_other``)."""

# Plausibility limits of the validators.
MAX_POSITION_M = 1.0e5
MAX_SPEED_M_S = 150.0
MAX_RATE_RAD_S = 40.0
QUAT_NORM_TOLERANCE = 0.05
TIME_RESET_BACKWARDS_S = 5.0
"""A telemetry clock that jumps back more than this is a reboot: accepted, and the clock restarts."""


# ==============================================================================================
# Samples and validators


@dataclass(frozen=True)
class PositionSample:
    """LOCAL_POSITION_NED: ``time_boot_ms`` and NED position (m) / velocity (m/s)."""

    time_boot_ms: int
    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    rx_wall_s: float

    @property
    def time_s(self) -> float:
        return self.time_boot_ms * 1e-3


@dataclass(frozen=True)
class AttitudeSample:
    """ATTITUDE_QUATERNION: ``q_ned_to_frd`` (w, x, y, z), normalised, and FRD body rates."""

    time_boot_ms: int
    q_ned_to_frd: np.ndarray
    rates_frd_rad_s: np.ndarray
    rx_wall_s: float


@dataclass(frozen=True)
class DeckSample:
    """Ship ODOMETRY: the pad's position / velocity in the vehicle's local NED frame.

    ``rx_telemetry_s`` is the autopilot's telemetry time (latest LOCAL_POSITION_NED) when the
    sample arrived: deck age is measured on the telemetry clock (lockstep-safe).
    """

    time_usec: int
    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    q_ned_to_frd: np.ndarray
    quality: int
    rx_wall_s: float
    rx_telemetry_s: float


@dataclass(frozen=True)
class HeartbeatInfo:
    """The autopilot's HEARTBEAT."""

    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    rx_wall_s: float

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & 128)

    @property
    def kind(self) -> AutopilotKind | None:
        return AutopilotKind.from_heartbeat(self.autopilot)


class Rejected(Exception):
    """A telemetry message failed validation; ``str`` is the counter key (e.g. ``nan``)."""


def _finite(values: Iterable[float]) -> list[float]:
    out = [float(v) for v in values]
    # NaN and infinity propagate through a sum, and plausible values cannot overflow it
    if not math.isfinite(sum(out)):
        raise Rejected("not_finite")
    return out


def _max_abs(values: list[float]) -> float:
    return max(abs(v) for v in values)


def parse_local_position(msg: Any, now_wall_s: float) -> PositionSample:
    """Validate LOCAL_POSITION_NED; :class:`Rejected` for non-finite or implausible fields."""
    x, y, z, vx, vy, vz = (float(msg.x), float(msg.y), float(msg.z), float(msg.vx), float(msg.vy), float(msg.vz))
    if not math.isfinite(x + y + z + vx + vy + vz):
        raise Rejected("not_finite")
    if max(abs(x), abs(y), abs(z)) > MAX_POSITION_M or max(abs(vx), abs(vy), abs(vz)) > MAX_SPEED_M_S:
        raise Rejected("out_of_range")
    return PositionSample(int(msg.time_boot_ms), np.array((x, y, z)), np.array((vx, vy, vz)), now_wall_s)


def parse_attitude_quaternion(msg: Any, now_wall_s: float) -> AttitudeSample:
    """Validate ATTITUDE_QUATERNION (unit within 5 %, rates below 40 rad/s); normalises ``q``."""
    w, x, y, z = float(msg.q1), float(msg.q2), float(msg.q3), float(msg.q4)
    p, q, r = float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)
    if not math.isfinite(w + x + y + z + p + q + r):
        raise Rejected("not_finite")
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if abs(n - 1.0) > QUAT_NORM_TOLERANCE:
        raise Rejected("bad_quaternion")
    if max(abs(p), abs(q), abs(r)) > MAX_RATE_RAD_S:
        raise Rejected("out_of_range")
    k = (-1.0 if w < 0.0 else 1.0) / n
    return AttitudeSample(int(msg.time_boot_ms), np.array((k * w, k * x, k * y, k * z)), np.array((p, q, r)),
                          now_wall_s)


def parse_odometry(msg: Any, now_wall_s: float, telemetry_s: float) -> DeckSample:
    """Validate the ship's ODOMETRY: local NED frames, finite, plausible, ``quality`` > 0."""
    if int(msg.frame_id) != MAV_FRAME_LOCAL_NED or int(msg.child_frame_id) != MAV_FRAME_LOCAL_NED:
        raise Rejected("bad_frame")
    if int(msg.quality) <= 0:
        raise Rejected("quality_zero")
    p = _finite((msg.x, msg.y, msg.z))
    v = _finite((msg.vx, msg.vy, msg.vz))
    q = _finite(msg.q)
    if _max_abs(p) > MAX_POSITION_M or _max_abs(v) > MAX_SPEED_M_S:
        raise Rejected("out_of_range")
    n = math.sqrt(sum(c * c for c in q))
    qn = [c / n for c in q] if abs(n - 1.0) <= QUAT_NORM_TOLERANCE else [1.0, 0.0, 0.0, 0.0]
    return DeckSample(int(msg.time_usec), np.array(p), np.array(v), np.array(qn), int(msg.quality), now_wall_s,
                      telemetry_s)


def parse_heartbeat(msg: Any, now_wall_s: float) -> HeartbeatInfo:
    return HeartbeatInfo(int(msg.type), int(msg.autopilot), int(msg.base_mode), int(msg.custom_mode),
                         int(msg.system_status), now_wall_s)


# ==============================================================================================
# Signing


# The key file loader is the shared one, :func:`companion.signing.load_signing_key` (re-exported
# here): 32 raw bytes or 64 hex digits, mode 0600 or stricter, else a one-line SigningKeyError.


def px4_allow_unsigned(mav: Any, msg_id: int) -> bool:
    """``allow_unsigned_callback`` with PX4's rule: only HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE and
    COLLISION may arrive unsigned on a signed link."""
    return int(msg_id) in UNSIGNED_ACCEPTED_IDS


# ==============================================================================================
# Transport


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
        self._header = struct.Struct("<BBBBBBBHB")

    def pack(self, mav: Any, time_boot_ms: int, target_system: int, target_component: int, type_mask: int,
             q: list[float], rates: list[float], thrust: float) -> bytes:
        payload = self._payload.pack(time_boot_ms, q[0], q[1], q[2], q[3], rates[0], rates[1], rates[2], thrust,
                                     target_system, target_component, type_mask)
        payload = payload.rstrip(b"\x00") or payload[:1]
        head = self._header.pack(0xFD, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                                 self._msgid & 0xFFFF, self._msgid >> 16)
        body = head + payload
        crc = self._x25(body[1:])
        crc.accumulate(self._crc_extra)
        return body + struct.pack("<H", crc.crc)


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

    @property
    def mav(self) -> Any:
        return self.conn.mav

    def fileno(self) -> int | None:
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
        if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM and hasattr(self.conn, "clients"):
            return port
        return None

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
        mav = conn.mav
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

    def drain(self, deadline_s: float | None = None) -> list[Any]:
        """The messages available now, BAD_DATA dropped and counted by reason.

        Reads at most ``max_drain`` frames, and stops at ``deadline_s`` (``time.monotonic``) if
        given: the budget that keeps a flood from stalling the control loop (what is left stays
        in the socket for the next call; counted as ``budget_exhausted``).
        """
        out: list[Any] = []
        sock = self._udp_socket()
        pending: list[Any] = []
        n = 0
        while True:
            # between datagrams only (a datagram's frames are parsed together)
            if not pending and (n >= self.max_drain or (deadline_s is not None and n
                                                        and time.monotonic() >= deadline_s)):
                self.counters["budget_exhausted"] += 1
                break
            try:
                if sock is not None:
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
            self.counters["rx"] += 1
            if self.tlog is not None:
                try:
                    self.tlog.write(msg.get_msgbuf())
                except Exception:  # noqa: BLE001
                    pass
            out.append(msg)
        return out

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


# ==============================================================================================
# Transactions


class TxState(Enum):
    PENDING = "pending"
    DONE = "done"
    FAILED = "failed"


class _Transaction:
    """What a command and a parameter transaction share: ``done`` and ``ok`` from ``state``."""

    state: TxState

    @property
    def done(self) -> bool:
        return self.state is not TxState.PENDING

    @property
    def ok(self) -> bool:
        return self.state is TxState.DONE


@dataclass
class CommandTransaction(_Transaction):
    """A COMMAND_LONG until its COMMAND_ACK: resent on timeout (``confirmation`` counts up), done
    on MAV_RESULT_ACCEPTED, failed on any other result or after the last attempt."""

    command: int
    params: tuple[float, ...]
    label: str
    timeout_s: float
    max_attempts: int
    attempts: int = 0
    deadline_s: float = 0.0
    state: TxState = TxState.PENDING
    result: int | None = None
    error: str = ""
    on_done: Callable[[CommandTransaction], None] | None = None


@dataclass
class ParamTransaction(_Transaction):
    """PARAM_REQUEST_READ (``value`` None) or PARAM_SET (``value`` set) until a matching PARAM_VALUE;
    a set is done only when the PARAM_VALUE echoes the value (set-and-verify)."""

    name: str
    value: float | None
    param_type: int
    timeout_s: float
    max_attempts: int
    attempts: int = 0
    deadline_s: float = 0.0
    state: TxState = TxState.PENDING
    result: float | None = None
    result_type: int | None = None
    error: str = ""


def decode_param_value(value: float, param_type: int, kind: AutopilotKind | None) -> float:
    """The value a PARAM_VALUE carries: PX4 sends integer parameters bytewise (the int32's bytes
    in the float field); ArduPilot casts them to float."""
    if kind is AutopilotKind.PX4 and param_type != MAV_PARAM_TYPE_REAL32 and param_type in (1, 2, 3, 4, 5, 6):
        return float(struct.unpack("<i", struct.pack("<f", float(value)))[0])
    return float(value)


def encode_param_value(value: float, param_type: int, kind: AutopilotKind | None) -> float:
    """The float field of a PARAM_SET for ``value`` (inverse of :func:`decode_param_value`)."""
    if kind is AutopilotKind.PX4 and param_type != MAV_PARAM_TYPE_REAL32 and param_type in (1, 2, 3, 4, 5, 6):
        return float(struct.unpack("<f", struct.pack("<i", int(round(value))))[0])
    return float(value)


# ==============================================================================================
# The companion's link


@dataclass
class LinkConfig:
    """Identities and timeouts of :class:`CompanionLink`."""

    vehicle_system_id: int = 1
    autopilot_component_id: int = MAV_COMP_ID_AUTOPILOT1
    companion_component_id: int = MAV_COMP_ID_ONBOARD_COMPUTER
    ship_system_id: int = 2
    heartbeat_period_s: float = 1.0
    command_timeout_s: float = 0.5
    command_retries: int = 3
    forced_kind: AutopilotKind | None = None


@dataclass
class LinkEvent:
    """What :meth:`CompanionLink.poll` reports, in arrival order."""

    kind: str
    """``position`` (a valid LOCAL_POSITION_NED: a control tick), ``heartbeat`` (the autopilot's
    first one), ``statustext``."""
    sample: Any = None


class CompanionLink:
    """The companion's MAVLink side: autopilot (and ship) transports, samples, transactions.

    ``clock`` is the wall clock used for heartbeats, timeouts and sample receive times.
    """

    def __init__(self, autopilot: Transport, ship: Transport | None = None, config: LinkConfig | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.ap = autopilot
        self.ship = ship if ship is not None and ship is not autopilot else None
        self.cfg = config or LinkConfig()
        self.clock = clock
        self.position: PositionSample | None = None
        self.attitude: AttitudeSample | None = None
        self.deck: DeckSample | None = None
        self.heartbeat: HeartbeatInfo | None = None
        self.ship_heartbeat: HeartbeatInfo | None = None
        self.landed_state: int | None = None
        self.landed_state_rx_s: float | None = None
        self.last_autopilot_rx_s: float | None = None
        self.heartbeat_rx_telemetry_s: float | None = None
        """The telemetry clock (latest LOCAL_POSITION_NED) when the latest autopilot HEARTBEAT came."""
        self.kind: AutopilotKind | None = self.cfg.forced_kind
        self.status_texts: list[tuple[int, str]] = []
        self.rejected: dict[str, int] = {}
        self.counters: dict[str, int] = {"foreign": 0, "unknown_id": 0, "mavlink1": 0, "ticks_skipped": 0,
                                         "acks_unmatched": 0}
        self._commands: dict[int, CommandTransaction] = {}
        self._queued: dict[int, list[CommandTransaction]] = {}
        self._params: dict[str, ParamTransaction] = {}
        self._next_heartbeat_s: float | None = None
        self._telemetry_s: float = 0.0
        self._packer = self._make_packer()
        self.defer_replies = False
        """Frame-driven (a lockstep simulator): what the link would send on its own when an answer
        arrives (the next queued command, a PARAM_SET repeated after a wrong read-back) waits for
        :meth:`send_deferred`, which the daemon calls at each frame before its setpoint; sent at
        once, it would act at a frame that depends on how the datagrams batched."""
        self._deferred: list[Callable[[], None]] = []

    # -- transports ----------------------------------------------------------------------------

    def _make_packer(self) -> SetpointPacker | None:
        try:
            from companion.mav import mavlink2

            if isinstance(self.ap.mav, mavlink2.MAVLink):
                return SetpointPacker(mavlink2)
        except Exception:  # noqa: BLE001 - no fast path, pymavlink's encoder is used
            pass
        return None

    @property
    def transports(self) -> list[Transport]:
        return [self.ap] + ([self.ship] if self.ship is not None else [])

    @property
    def factory(self) -> Any:
        """The pymavlink MAVLink object used to build messages."""
        return self.ap.mav

    def fileno_list(self) -> list[int]:
        return [fd for t in self.transports if (fd := t.fileno()) is not None]

    def wait_readable(self, timeout_s: float) -> bool:
        """Block until a transport is readable or ``timeout_s`` passes (never longer)."""
        fds = self.fileno_list()
        timeout_s = max(0.0, float(timeout_s))
        if not fds:
            if timeout_s > 0:
                time.sleep(min(timeout_s, 0.001))
            return True
        try:
            r, _, _ = select.select(fds, [], [], timeout_s)
        except (OSError, ValueError):
            return False
        return bool(r)

    # -- receive -------------------------------------------------------------------------------

    def _reject(self, mtype: str, why: str) -> None:
        key = f"{mtype}:{why}"
        n = self.rejected.get(key, 0) + 1
        self.rejected[key] = n
        if n == 1:
            log.warning("rejected %s: %s (counted from now on)", mtype, why)

    def poll(self, budget_s: float | None = None) -> list[LinkEvent]:
        """Drain every transport without blocking, validate, update the samples.

        ``budget_s`` bounds the time spent reading (wall): under a flood the loop reads that much,
        ticks on what it has, and reads on at its next iteration, so the ticks keep their rate.
        Returns the events in arrival order; of several LOCAL_POSITION_NED in one drain only the
        last becomes a ``position`` event (the others are stale: counted as ``ticks_skipped``).
        """
        deadline = None if budget_s is None else time.monotonic() + float(budget_s)
        msgs: list[Any] = []
        for t in self.transports:
            msgs.extend(t.drain(deadline))
        now = self.clock()
        events: list[LinkEvent] = []
        last_pos_index = -1
        for msg in msgs:
            ev = self._dispatch(msg, now)
            if ev is not None:
                if ev.kind == "position":
                    if last_pos_index >= 0:
                        events[last_pos_index] = LinkEvent("skipped")
                        self.counters["ticks_skipped"] += 1
                    last_pos_index = len(events)
                events.append(ev)
        return [e for e in events if e.kind != "skipped"]

    def _dispatch(self, msg: Any, now: float) -> LinkEvent | None:
        try:
            mtype = msg.get_type()
            src_sys = msg.get_srcSystem()
            src_comp = msg.get_srcComponent()
        except Exception:  # noqa: BLE001
            self._reject("?", "malformed")
            return None
        if mtype.startswith("UNKNOWN"):
            # an id outside the dialect (pymavlink cannot check its CRC): counted, ignored
            self.counters["unknown_id"] += 1
            return None
        buf = getattr(msg, "_msgbuf", None)
        if buf and buf[0] == 0xFE and msg.get_msgId() not in MAVLINK1_ACCEPTED_IDS:
            self.counters["mavlink1"] += 1
            if self.counters["mavlink1"] == 1:
                log.warning("rejected a MAVLink 1 %s from system %s (counted from now on): the "
                            "contract is MAVLink 2, set the autopilot's link to MAVLink 2", mtype, src_sys)
            return None
        cfg = self.cfg
        try:
            if src_sys == cfg.vehicle_system_id and src_comp == cfg.autopilot_component_id:
                self.last_autopilot_rx_s = now
                return self._from_autopilot(mtype, msg, now)
            if src_sys == cfg.ship_system_id:
                return self._from_ship(mtype, msg, now)
        except Rejected as r:
            self._reject(mtype, str(r))
            return None
        except (AttributeError, TypeError, ValueError, OverflowError):
            self._reject(mtype, "malformed")
            return None
        if src_sys == cfg.vehicle_system_id and src_comp == cfg.companion_component_id:
            return None  # our own echo (a loopback or a router)
        self.counters["foreign"] += 1
        return None

    def _from_autopilot(self, mtype: str, msg: Any, now: float) -> LinkEvent | None:
        if mtype == "LOCAL_POSITION_NED":
            s = parse_local_position(msg, now)
            if self.position is not None:
                dt_ms = s.time_boot_ms - self.position.time_boot_ms
                if dt_ms <= 0 and -dt_ms < TIME_RESET_BACKWARDS_S * 1e3:
                    raise Rejected("stale_time")
            self.position = s
            self._telemetry_s = s.time_s
            return LinkEvent("position", s)
        if mtype == "ATTITUDE_QUATERNION":
            self.attitude = parse_attitude_quaternion(msg, now)
            return None
        if mtype == "HEARTBEAT":
            hb = parse_heartbeat(msg, now)
            if hb.autopilot == MAV_AUTOPILOT_INVALID:
                raise Rejected("not_an_autopilot")
            first = self.heartbeat is None
            self.heartbeat = hb
            self.heartbeat_rx_telemetry_s = self._telemetry_s
            detected = hb.kind
            if self.cfg.forced_kind is None:
                if detected is not None and self.kind is None:
                    self.kind = detected
            elif detected is not None and detected is not self.cfg.forced_kind and first:
                log.warning("autopilot reports %s but %s was forced", detected.value, self.cfg.forced_kind.value)
            return LinkEvent("heartbeat", hb) if first else None
        if mtype == "EXTENDED_SYS_STATE":
            ls = int(msg.landed_state)
            if not 0 <= ls <= 4:
                raise Rejected("out_of_range")
            self.landed_state = ls
            self.landed_state_rx_s = now
            return None
        if mtype == "COMMAND_ACK":
            self._on_command_ack(msg)
            return None
        if mtype == "PARAM_VALUE":
            self._on_param_value(msg)
            return None
        if mtype == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
            text = text.rstrip("\x00")
            self.status_texts.append((int(msg.severity), text))
            del self.status_texts[:-100]
            log.info("autopilot: %s", text)
            return LinkEvent("statustext", (int(msg.severity), text))
        return None

    def _from_ship(self, mtype: str, msg: Any, now: float) -> LinkEvent | None:
        if mtype == "ODOMETRY":
            s = parse_odometry(msg, now, self._telemetry_s)
            if self.deck is not None and s.time_usec < self.deck.time_usec and \
                    self.deck.time_usec - s.time_usec < TIME_RESET_BACKWARDS_S * 1e6:
                raise Rejected("stale_time")
            self.deck = s
            return None
        if mtype == "HEARTBEAT":
            self.ship_heartbeat = parse_heartbeat(msg, now)
            return None
        return None

    # -- freshness -----------------------------------------------------------------------------

    @property
    def telemetry_s(self) -> float:
        """The autopilot's telemetry clock: the latest LOCAL_POSITION_NED time (s)."""
        return self._telemetry_s

    def autopilot_age_s(self, now: float | None = None) -> float:
        """Wall seconds since any message from the autopilot (inf before the first)."""
        if self.last_autopilot_rx_s is None:
            return math.inf
        return (self.clock() if now is None else now) - self.last_autopilot_rx_s

    def deck_age_s(self) -> float:
        """Telemetry-clock seconds since the latest valid deck sample arrived (inf if none)."""
        if self.deck is None:
            return math.inf
        return max(0.0, self._telemetry_s - self.deck.rx_telemetry_s)

    def attitude_age_s(self) -> float:
        """Telemetry-clock age of the attitude relative to the latest position (inf if none)."""
        if self.attitude is None or self.position is None:
            return math.inf
        return abs(self.position.time_boot_ms - self.attitude.time_boot_ms) * 1e-3

    # -- send ----------------------------------------------------------------------------------

    def _send(self, msg: Any, ship_too: bool = False) -> None:
        self.ap.send(msg)
        if ship_too and self.ship is not None:
            self.ship.send(msg)

    def send_heartbeat(self, system_status: int = MAV_STATE_ACTIVE) -> None:
        """The companion's HEARTBEAT: onboard controller, MAV_AUTOPILOT_INVALID (minimal.xml)."""
        self._send(self.factory.heartbeat_encode(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0,
                                                 system_status), ship_too=True)

    def send_setpoint(self, time_boot_ms: int, q: Iterable[float], body_rates: Iterable[float], thrust: float,
                      type_mask: int) -> None:
        """SET_ATTITUDE_TARGET to the autopilot (target component 1)."""
        r = [float(v) for v in body_rates]
        qq = [float(v) for v in q]
        tb = int(time_boot_ms) & 0xFFFFFFFF
        mav = self.ap.mav
        signing = getattr(getattr(mav, "signing", None), "sign_outgoing", False)
        if self._packer is not None and not signing and hasattr(self.ap.conn, "write"):
            self.ap.send_raw(self._packer.pack(mav, tb, self.cfg.vehicle_system_id, self.cfg.autopilot_component_id,
                                               int(type_mask), qq, r, float(thrust)))
            return
        self._send(self.factory.set_attitude_target_encode(
            tb, self.cfg.vehicle_system_id, self.cfg.autopilot_component_id, int(type_mask), qq, r[0], r[1], r[2],
            float(thrust)))

    def send_named_value_float(self, time_boot_ms: int, name: str, value: float) -> None:
        self._send(self.factory.named_value_float_encode(int(time_boot_ms) & 0xFFFFFFFF, name.encode("ascii")[:10],
                                                         float(value)))

    def send_named_value_int(self, time_boot_ms: int, name: str, value: int) -> None:
        self._send(self.factory.named_value_int_encode(int(time_boot_ms) & 0xFFFFFFFF, name.encode("ascii")[:10],
                                                       max(-2**31, min(2**31 - 1, int(value)))))

    def send_statustext(self, text: str, severity: int = MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT (50 characters; a longer text is cut)."""
        self._send(self.factory.statustext_encode(int(severity), text.encode("utf-8")[:50]))

    # -- transactions --------------------------------------------------------------------------

    def command(self, command: int, params: Iterable[float], label: str = "", *,
                timeout_s: float | None = None, attempts: int | None = None, replace: bool = False,
                on_done: Callable[[CommandTransaction], None] | None = None) -> CommandTransaction:
        """Start a COMMAND_LONG to the autopilot.

        A COMMAND_ACK names only the command id, so one command per id is in flight: a second
        one with the same id waits in a queue until the first finishes (``replace``: the pending
        one and the queue are dropped instead, failed as ``superseded``).
        """
        p = tuple(float(v) for v in params) + (0.0,) * 7
        tx = CommandTransaction(int(command), p[:7], label or f"command {command}",
                                timeout_s if timeout_s is not None else self.cfg.command_timeout_s,
                                attempts if attempts is not None else self.cfg.command_retries + 1,
                                on_done=on_done)
        old = self._commands.get(tx.command)
        queue = self._queued.setdefault(tx.command, [])
        if replace:
            for o in ([old] if old is not None else []) + queue:
                if not o.done:
                    o.state, o.error = TxState.FAILED, "superseded"
            queue.clear()
        elif old is not None and not old.done:
            queue.append(tx)
            return tx
        self._commands[tx.command] = tx
        self._send_command(tx, self.clock())
        return tx

    def _next_queued(self, command: int) -> None:
        queue = self._queued.get(command)
        while queue:
            nxt = queue.pop(0)
            if not nxt.done:
                self._commands[command] = nxt
                self._send_or_defer(lambda tx=nxt: None if tx.done else self._send_command(tx, self.clock()), nxt)
                return

    def _send_or_defer(self, send: Callable[[], None], tx: CommandTransaction | ParamTransaction) -> None:
        if not self.defer_replies:
            send()
            return
        tx.deadline_s = math.inf  # not due for a retry before it has been sent
        self._deferred.append(send)

    def send_deferred(self) -> int:
        """Send what :attr:`defer_replies` held back, in order; returns how many."""
        todo, self._deferred = self._deferred, []
        for send in todo:
            send()
        return len(todo)

    def _send_command(self, tx: CommandTransaction, now: float) -> None:
        tx.attempts += 1
        tx.deadline_s = now + tx.timeout_s
        self._send(self.factory.command_long_encode(self.cfg.vehicle_system_id, self.cfg.autopilot_component_id,
                                                    tx.command, tx.attempts - 1, *tx.params))

    def _finish(self, tx: CommandTransaction, state: TxState, error: str = "") -> None:
        tx.state, tx.error = state, error
        if state is TxState.FAILED:
            log.warning("%s failed: %s", tx.label, error)
        if tx.on_done is not None:
            try:
                tx.on_done(tx)
            except Exception:  # noqa: BLE001
                log.exception("on_done of %s", tx.label)
        if self._commands.get(tx.command) is tx:
            self._next_queued(tx.command)

    def _on_command_ack(self, msg: Any) -> None:
        cmd, result = int(msg.command), int(msg.result)
        tx = self._commands.get(cmd)
        if tx is None or tx.done:
            self.counters["acks_unmatched"] += 1
            return
        tx.result = result
        if result == MAV_RESULT_ACCEPTED:
            self._finish(tx, TxState.DONE)
        elif result == MAV_RESULT_IN_PROGRESS:
            tx.deadline_s = self.clock() + tx.timeout_s
        else:
            self._finish(tx, TxState.FAILED, f"{tx.label}: {MAV_RESULT_NAMES.get(result, result)}")

    def set_message_interval(self, message_id: int, rate_hz: float) -> CommandTransaction:
        """MAV_CMD_SET_MESSAGE_INTERVAL (511): param1 message id, param2 interval in microseconds."""
        interval = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        return self.command(MAV_CMD_SET_MESSAGE_INTERVAL, (message_id, interval),
                            f"SET_MESSAGE_INTERVAL {message_id} {rate_hz:g} Hz")

    def read_param(self, name: str, *, timeout_s: float | None = None, attempts: int | None = None) -> ParamTransaction:
        tx = ParamTransaction(name, None, MAV_PARAM_TYPE_REAL32,
                              timeout_s if timeout_s is not None else self.cfg.command_timeout_s,
                              attempts if attempts is not None else self.cfg.command_retries + 1)
        self._start_param(tx)
        return tx

    def set_param(self, name: str, value: float, param_type: int = MAV_PARAM_TYPE_REAL32, *,
                  timeout_s: float | None = None, attempts: int | None = None) -> ParamTransaction:
        tx = ParamTransaction(name, float(value), int(param_type),
                              timeout_s if timeout_s is not None else self.cfg.command_timeout_s,
                              attempts if attempts is not None else self.cfg.command_retries + 1)
        self._start_param(tx)
        return tx

    def _start_param(self, tx: ParamTransaction) -> None:
        old = self._params.get(tx.name)
        if old is not None and not old.done:
            old.state, old.error = TxState.FAILED, "superseded"
        self._params[tx.name] = tx
        self._send_param(tx, self.clock())

    def _send_param(self, tx: ParamTransaction, now: float) -> None:
        tx.attempts += 1
        tx.deadline_s = now + tx.timeout_s
        f = self.factory
        if tx.value is None:
            self._send(f.param_request_read_encode(self.cfg.vehicle_system_id, self.cfg.autopilot_component_id,
                                                   tx.name.encode("ascii"), -1))
        else:
            wire = encode_param_value(tx.value, tx.param_type, self.kind)
            self._send(f.param_set_encode(self.cfg.vehicle_system_id, self.cfg.autopilot_component_id,
                                          tx.name.encode("ascii"), wire, tx.param_type))

    def _on_param_value(self, msg: Any) -> None:
        pid = msg.param_id
        if isinstance(pid, bytes):
            pid = pid.decode("ascii", "replace")
        name = str(pid).rstrip("\x00")
        tx = self._params.get(name)
        if tx is None or tx.done:
            return
        ptype = int(msg.param_type)
        value = decode_param_value(float(msg.param_value), ptype, self.kind)
        if not math.isfinite(value):
            self._reject("PARAM_VALUE", "not_finite")
            return
        tx.result, tx.result_type = value, ptype
        if tx.value is None:
            tx.state = TxState.DONE
            return
        if math.isclose(value, tx.value, rel_tol=1e-6, abs_tol=1e-6):
            tx.state = TxState.DONE
        elif tx.attempts >= tx.max_attempts:
            tx.state, tx.error = TxState.FAILED, f"{name} reads back {value:g}, expected {tx.value:g}"
            log.warning("PARAM_SET %s failed: %s", name, tx.error)
        else:
            self._send_or_defer(lambda: None if tx.done else self._send_param(tx, self.clock()), tx)

    def service(self, now: float | None = None) -> None:
        """Heartbeat at its period; resend or time out pending commands and parameters."""
        now = self.clock() if now is None else now
        if self._next_heartbeat_s is None or now >= self._next_heartbeat_s:
            self.send_heartbeat()
            self._next_heartbeat_s = now + self.cfg.heartbeat_period_s
        for tx in list(self._commands.values()):
            if tx.done or now < tx.deadline_s:
                continue
            if tx.attempts >= tx.max_attempts:
                self._finish(tx, TxState.FAILED, f"{tx.label}: no COMMAND_ACK after {tx.attempts} attempts")
            else:
                self._send_command(tx, now)
        for ptx in list(self._params.values()):
            if ptx.done or now < ptx.deadline_s:
                continue
            if ptx.attempts >= ptx.max_attempts:
                ptx.state = TxState.FAILED
                ptx.error = f"{ptx.name}: no PARAM_VALUE after {ptx.attempts} attempts"
                log.warning("parameter %s", ptx.error)
            else:
                self._send_param(ptx, now)

    # -- blocking helpers (every wait has a deadline) -------------------------------------------

    def wait_heartbeat(self, timeout_s: float) -> HeartbeatInfo:
        """Block until the autopilot's HEARTBEAT arrives; :class:`LinkError` after ``timeout_s``."""
        deadline = self.clock() + float(timeout_s)
        hard = time.monotonic() + float(timeout_s)  # also on the real clock: an injected clock may stand still
        while self.heartbeat is None:
            now = self.clock()
            if now >= deadline or time.monotonic() >= hard:
                raise LinkError(f"no HEARTBEAT from the autopilot (system {self.cfg.vehicle_system_id}) "
                                f"within {timeout_s:g} s")
            self.service(now)
            self.wait_readable(min(0.05, deadline - now))
            self.poll()
        return self.heartbeat

    def wait(self, tx: CommandTransaction | ParamTransaction, max_wait_s: float | None = None) -> bool:
        """Block until a transaction finishes (its own retries bound the wait); returns ``tx.ok``."""
        limit = (tx.timeout_s * (tx.max_attempts + 1)) if max_wait_s is None else max_wait_s
        deadline = self.clock() + limit
        hard = time.monotonic() + limit  # also on the real clock: an injected clock may stand still
        while not tx.done:
            now = self.clock()
            if now >= deadline or time.monotonic() >= hard:
                tx.state, tx.error = TxState.FAILED, "wait deadline passed"
                break
            self.service(now)
            self.wait_readable(min(0.02, max(0.0, deadline - now)))
            self.poll()
        return tx.ok

    # -- health --------------------------------------------------------------------------------

    def rejections(self) -> dict[str, int]:
        """Every rejected input by kind (non-zero only): frames that did not parse (by reason,
        signature failures included), ids outside the dialect, MAVLink 1 frames, messages from
        other systems, and validator rejections (``<MESSAGE>:<reason>``)."""
        out: dict[str, int] = {}
        for t in self.transports:
            for k, v in t.bad_data.items():
                out[k] = out.get(k, 0) + v
            if t.counters.get("truncated"):
                out["truncated"] = out.get("truncated", 0) + t.counters["truncated"]
        for k in ("unknown_id", "mavlink1", "foreign"):
            if self.counters[k]:
                out[k] = self.counters[k]
        out.update({k: v for k, v in self.rejected.items() if v})
        return out

    def rx_bad(self) -> int:
        """Total rejected input (the health message's ``rx_bad``)."""
        return sum(self.rejections().values())

    def health(self) -> dict[str, Any]:
        """All counters, for the log and the periodic health message."""
        out: dict[str, Any] = dict(self.counters)
        for t in self.transports:
            for k, v in t.counters.items():
                out[f"{t.name}.{k}"] = v
            for k, v in t.bad_data.items():
                out[f"{t.name}.bad_data.{k}"] = v
            for k, v in t.signing_counters().items():
                out[f"{t.name}.signing.{k}"] = v
        out["rejected"] = dict(self.rejected)
        out["rx_bad"] = self.rx_bad()
        return out


__all__ = [
    "AttitudeSample", "CommandTransaction", "CompanionLink", "DeckSample", "HeartbeatInfo", "LinkConfig",
    "LinkEvent", "ParamTransaction", "PositionSample", "Rejected", "Transport", "TxState",
    "decode_param_value", "encode_param_value", "load_signing_key", "parse_attitude_quaternion",
    "parse_heartbeat", "parse_local_position", "parse_odometry", "px4_allow_unsigned",
]
