"""MAVLink 2 frames packed directly with :mod:`struct` and the X.25 CRC (the telemetry's fast path).

pymavlink's ``MAVLink.send(msg)`` builds a message object, packs its payload, builds a header
object, packs it, computes the CRC through a wrapper class and copies the frame three times;
for the telemetry sent at every frame (ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED,
ODOMETRY, ...) that is most of the cost of a lockstep event. :class:`FramePacker` produces the
same bytes from the field values: the payload by the message's own ``struct.Struct`` (the
dialect's ``unpacker``, fields in wire order), MAVLink 2's truncation of trailing zero bytes
(at least one byte is kept), the 10-byte header and the CRC-16/MCRF4XX (X.25) of header and
payload followed by the message's ``CRC_EXTRA`` (pymavlink's own ``fastcrc`` routine, or the
dialect's pure-Python ``x25crc`` without it).

Unsigned only: :func:`fast_ok` is False when the encoder signs (or has a send callback), and
the caller then takes pymavlink's path (signing needs the link id, the timestamp and the
SHA-256 of the frame, which stay pymavlink's). :func:`send_fast` writes a frame to the encoder's
file and does what ``MAVLink.send`` does after the write (sequence number modulo 256, the
packet and byte totals). ``tests/sitl_bridge/test_fastpack.py`` holds the bytes equal to
pymavlink's ``pack()`` for random field values, sequence numbers and ids.
"""

from __future__ import annotations

import struct
from typing import Any

from companion.mav import mavlink2

M = mavlink2

__all__ = ["ATTITUDE", "ATTITUDE_QUATERNION", "ATTITUDE_TARGET", "EXTENDED_SYS_STATE",
           "FramePacker", "GLOBAL_POSITION_INT", "HEARTBEAT", "LOCAL_POSITION_NED", "ODOMETRY", "SYS_STATUS",
           "TIMESYNC", "fast_ok", "send_fast"]

_HEADER = struct.Struct("<BBBBBBBHB")
_STX = 253
_mcrf4xx = getattr(M, "mcrf4xx", None)


def _crc(data: bytes) -> int:
    """CRC-16/MCRF4XX of ``data`` (initial 0xFFFF), as pymavlink's ``x25crc`` computes it."""
    if _mcrf4xx is not None:
        return int(_mcrf4xx(data, 0xFFFF))
    return int(M.x25crc(data).crc)


class FramePacker:
    """The MAVLink 2 frame (unsigned) of one message type of the dialect.

    ``cls`` is the dialect's message class (``mavlink2.MAVLink_attitude_message``, ...);
    :meth:`frame` takes the payload fields in **wire order** (the dialect's
    ``ordered_fieldnames``, arrays flattened), the order of ``cls.unpacker``."""

    __slots__ = ("msg_id", "crc_extra", "_payload", "_extra", "_id_lo", "_id_hi")

    def __init__(self, cls: Any) -> None:
        self.msg_id = int(cls.id)
        self.crc_extra = int(cls.crc_extra)
        self._payload = cls.unpacker.pack
        self._extra = bytes((self.crc_extra,))
        self._id_lo = self.msg_id & 0xFFFF
        self._id_hi = self.msg_id >> 16

    def frame(self, seq: int, sysid: int, compid: int, *fields: Any) -> bytes:
        """The frame's bytes: header, payload without its trailing zeros, CRC."""
        payload = self._payload(*fields).rstrip(b"\x00") or b"\x00"
        body = _HEADER.pack(_STX, len(payload), 0, 0, seq, sysid, compid, self._id_lo,
                            self._id_hi) + payload
        crc = _crc(body[1:] + self._extra)
        return body + bytes((crc & 0xFF, crc >> 8))


def fast_ok(mav: Any) -> bool:
    """Whether ``mav`` (a pymavlink ``MAVLink`` encoder) may be bypassed: MAVLink 2, unsigned,
    no send callback."""
    return (not mav.signing.sign_outgoing and mav.send_callback is None
            and float(M.WIRE_PROTOCOL_VERSION) == 2.0)


def send_fast(mav: Any, packer: FramePacker, *fields: Any) -> None:
    """Send one frame through ``mav`` as ``mav.send(msg)`` would (requires :func:`fast_ok`):
    packed with ``mav``'s sequence number and ids, written to its file, then the sequence
    number and the totals advanced."""
    buf = packer.frame(mav.seq, mav.srcSystem, mav.srcComponent, *fields)
    mav.file.write(buf)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(buf)


ATTITUDE = FramePacker(M.MAVLink_attitude_message)
"""time_boot_ms, roll, pitch, yaw, rollspeed, pitchspeed, yawspeed."""
ATTITUDE_QUATERNION = FramePacker(M.MAVLink_attitude_quaternion_message)
"""time_boot_ms, q1..q4, rollspeed, pitchspeed, yawspeed, repr_offset_q[4]."""
LOCAL_POSITION_NED = FramePacker(M.MAVLink_local_position_ned_message)
"""time_boot_ms, x, y, z, vx, vy, vz."""
ODOMETRY = FramePacker(M.MAVLink_odometry_message)
"""time_usec, x, y, z, q[4], vx, vy, vz, rollspeed, pitchspeed, yawspeed,
pose_covariance[21], velocity_covariance[21], frame_id, child_frame_id, reset_counter,
estimator_type, quality."""
HEARTBEAT = FramePacker(M.MAVLink_heartbeat_message)
"""custom_mode, type, autopilot, base_mode, system_status, mavlink_version."""
TIMESYNC = FramePacker(M.MAVLink_timesync_message)
"""tc1, ts1."""
ATTITUDE_TARGET = FramePacker(M.MAVLink_attitude_target_message)
"""time_boot_ms, q[4], body_roll_rate, body_pitch_rate, body_yaw_rate, thrust, type_mask."""
EXTENDED_SYS_STATE = FramePacker(M.MAVLink_extended_sys_state_message)
"""vtol_state, landed_state."""
SYS_STATUS = FramePacker(M.MAVLink_sys_status_message)
"""present, enabled, health, load, voltage_battery, current_battery, drop_rate_comm,
errors_comm, errors_count1..4, battery_remaining, present/enabled/health_extended."""
GLOBAL_POSITION_INT = FramePacker(M.MAVLink_global_position_int_message)
"""time_boot_ms, lat, lon, alt, relative_alt, vx, vy, vz, hdg."""
