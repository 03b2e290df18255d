"""Input validation: telemetry messages to typed samples or a reason to reject them.

NaN, infinity and out-of-range values are rejected (:class:`Rejected`, its ``str`` the counter
key) and counted by the link, never raised past it. Also the acceptance rules of the frames
themselves: which MAVLink 1 and which unsigned frames pass, and the counter key of each of
pymavlink's BAD_DATA reasons.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from companion.link.protocol import MAV_FRAME_LOCAL_NED, MSG_HEARTBEAT
from companion.link.samples import AttitudeSample, DeckSample, HeartbeatInfo, PositionSample
from companion.signing import PX4_UNSIGNED_ALLOWED

UNSIGNED_ACCEPTED_IDS = PX4_UNSIGNED_ALLOWED
"""Unsigned messages accepted on a signed link: PX4's rule (../shared/docs/flight-stacks.md),
:data:`companion.signing.PX4_UNSIGNED_ALLOWED`."""

MAVLINK1_ACCEPTED_IDS = frozenset({MSG_HEARTBEAT})
"""MAVLink 1 frames accepted (a PX4 link may start in MAVLink 1 until it hears MAVLink 2); every
other MAVLink 1 frame is counted as ``mavlink1`` and ignored: the contract is MAVLink 2."""

BAD_DATA_REASONS = (("Bad prefix", "bad_prefix"), ("invalid MAVLink CRC", "bad_crc"),
                    ("Invalid signature", "bad_signature"), ("message length", "bad_length"),
                    ("incompat_flags", "bad_flags"))
"""pymavlink's BAD_DATA reasons and the counter key of each (anything else: ``bad_other``)."""

IGNORED_KINDS = ("unknown_id", "unhandled", "foreign", "not_for_us", "own_echo", "repeat")
"""Well-formed input that is not for the companion: counted as ``rx_ignored`` by kind, never as
bad input (``rx_bad``) and never warned about (docs/mavlink.md, "Traffic the companion ignores"):

* ``unknown_id``: a MAVLink 2 frame with valid framing whose id is outside the dialect (PX4's
  8, 380, 410, 411, 436 ...). Its CRC cannot be checked (CRC_EXTRA is per message); on a signed
  link its signature is (:meth:`companion.link.Transport.drain`), and a failure is bad.
* ``repeat``: a LOCAL_POSITION_NED with the same ``time_boot_ms`` as the last one: the same
  frame again (a lockstep simulator re-sends its start instant while it holds the world; a router
  may duplicate). It is not ticked on again (the daemon answers a frame once); one with an
  earlier time is ``stale_time``, bad.
* ``unhandled``: a message of the dialect from the autopilot or the ship that the companion does
  not use (ATTITUDE, SYS_STATUS, ...).
* ``foreign``: any message from another system or another component (a ground station's
  HEARTBEAT from system 255 that ArduPilot forwards, a camera's traffic), MAVLink 1 included.
* ``not_for_us``: a COMMAND_ACK from the autopilot addressed to another system or component
  (the answer to a ground station's command): never matched against the companion's commands.
* ``own_echo``: the companion's own frames coming back (a loopback or a router)."""

MAX_ASSIGNED_MSG_ID = 0xFFFF
"""The largest message id any MAVLink dialect assigns (all.xml: storm32's 60000-60049 are the
highest). MAVLink 2 ids are 24 bits; a frame with an id above this one is line noise or garbage
that happened to parse (nothing can check it), so it is bad input (``unassigned_id``), not a
message from a newer dialect."""

# Plausibility limits of the validators.
MAX_POSITION_M = 1.0e5
MAX_SPEED_M_S = 150.0
MAX_RATE_RAD_S = 40.0
QUAT_NORM_TOLERANCE = 0.05
TIME_RESET_BACKWARDS_S = 5.0
"""A telemetry clock that jumps back more than this is a reboot: accepted, and the clock restarts."""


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
    # the checks of _finite and _max_abs written out on the three components (the same sums,
    # in the same order: this runs at every frame)
    x, y, z = float(msg.x), float(msg.y), float(msg.z)
    if not math.isfinite(x + y + z):
        raise Rejected("not_finite")
    vx, vy, vz = float(msg.vx), float(msg.vy), float(msg.vz)
    if not math.isfinite(vx + vy + vz):
        raise Rejected("not_finite")
    q = _finite(msg.q)
    if max(abs(x), abs(y), abs(z)) > MAX_POSITION_M or max(abs(vx), abs(vy), abs(vz)) > MAX_SPEED_M_S:
        raise Rejected("out_of_range")
    n = math.sqrt(sum(c * c for c in q))
    qn = [c / n for c in q] if abs(n - 1.0) <= QUAT_NORM_TOLERANCE else [1.0, 0.0, 0.0, 0.0]
    wx, wy, wz = float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)
    ok = math.isfinite(wx + wy + wz) and max(abs(wx), abs(wy), abs(wz)) <= MAX_RATE_RAD_S
    rates = np.array((wx, wy, wz)) if ok else np.zeros(3)
    return DeckSample(int(msg.time_usec), np.array((x, y, z)), np.array((vx, vy, vz)), np.array(qn), int(msg.quality),
                      now_wall_s, telemetry_s, rates_frd_rad_s=rates)


def parse_heartbeat(msg: Any, now_wall_s: float) -> HeartbeatInfo:
    return HeartbeatInfo(int(msg.type), int(msg.autopilot), int(msg.base_mode), int(msg.custom_mode),
                         int(msg.system_status), now_wall_s)


def frame_msg_id(buf: bytes | bytearray) -> int:
    """The message id in the header of a raw MAVLink frame (2: 24 bits at bytes 7-9; 1: byte 5)."""
    if buf[0] == 0xFD:
        return int(buf[7] | (buf[8] << 8) | (buf[9] << 16))
    return int(buf[5])


def px4_allow_unsigned(mav: Any, msg_id: int) -> bool:
    """``allow_unsigned_callback`` with PX4's rule: only HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE and
    COLLISION may arrive unsigned on a signed link."""
    return int(msg_id) in UNSIGNED_ACCEPTED_IDS
