"""The pad sensor on the companion: a downward camera's MAVLink LANDING_TARGET, validated, turned
into the pad's position relative to the vehicle in NED and handed to the relative-state
estimator (:class:`companion.control.estimator.PadBias`, profile ``pad_sensor``).

On a real aircraft the camera and its marker detector run on the companion computer itself and
send LANDING_TARGET over a local UDP socket (ArduPilot's and PX4's precision landing read the
same message from the autopilot link: ``docs/mavlink.md`` "The pad sensor"). ``companion
--pad-sensor udpin:127.0.0.1:14590`` binds that socket (:class:`PadSensorReceiver`).

Validation (:func:`parse_landing_target`; a bad message never reaches the estimator, it is
counted in the link's ``rx_bad`` as ``LANDING_TARGET:<kind>`` with one log line at its first; a
datagram that is no MAVLink frame as ``pad_sensor:bad_data``):
``frame`` (MAV_FRAME_BODY_FRD or MAV_FRAME_LOCAL_FRD, what ArduPilot's AC_PrecLand_MAVLink
accepts), ``not_finite``, ``no_time`` (``time_usec`` 0), ``no_range`` (angles only, without a
positive ``distance``), ``angle`` (beyond +-89 deg), ``range`` (beyond 100 m or not below the
vehicle: ``z <= 0``), ``inconsistent`` (``position_valid`` with ``x, y, z`` whose length is
not ``distance``), ``quaternion`` (``position_valid`` with a ``q`` neither unit nor zero), then at
the fusion ``future`` / ``stale`` (captured after the latest telemetry, or more than
``pad_sensor_max_age_s`` before it).

Conversion (:func:`fix_ned`): ``position_valid`` 1 uses ``x, y, z``; 0 the angles and the
range with ArduPilot's convention, unit vector ``(-tan(angle_y), tan(angle_x), 1)``. A
MAV_FRAME_BODY_FRD vector is turned into NED with the autopilot's attitude nearest the capture
time (a short history kept at each poll), MAV_FRAME_LOCAL_FRD with its heading only; the frames
through :mod:`companion.frames` only. The live pad (the deck data) is interpolated at the
capture time from the same history, as is the estimator's position (``PadBias``).

Timing: ``time_usec`` is the capture on the autopilot's clock (LOCAL_POSITION_NED
``time_boot_ms``; in the simulator both count simulation time; on an aircraft the camera
process stamps with the companion's clock mapped by TIMESYNC). The receiver is polled at the
start of each tick (``companion.daemon_inputs.raw_measurement``), so a lockstep run repeats bit
for bit: what the world sent before a frame is read before that frame's tick.
"""

from __future__ import annotations

import logging
import math
import socket
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from companion import frames
from companion.errors import ConfigError, LinkError

if TYPE_CHECKING:
    from companion.control.estimator import PadBias, PadSensorParams, RelativeEstimator
    from companion.link import CompanionLink

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

MAV_FRAME_BODY_FRD = 12
MAV_FRAME_LOCAL_FRD = 20
MAX_RANGE_M = 100.0
MAX_ANGLE_RAD = math.radians(89.0)
ATTITUDE_HISTORY = 64
"""Attitude and live-pad samples kept (one per tick: 1.3 s at 50 Hz)."""


class BadFix(Exception):
    """A LANDING_TARGET failed validation; ``str`` is the counter kind (e.g. ``frame``)."""


@dataclass(frozen=True)
class PadFix:
    """A valid LANDING_TARGET: capture time (s, the autopilot's clock), the pad relative to the
    camera in ``frame`` (m), its distance (m)."""

    time_s: float
    frame: int
    rel_m: tuple[float, float, float]
    distance_m: float


def parse_landing_target(msg: Any) -> PadFix:
    """Validate one LANDING_TARGET (module notes); raises :class:`BadFix`."""
    frame = int(msg.frame)
    if frame not in (MAV_FRAME_BODY_FRD, MAV_FRAME_LOCAL_FRD):
        raise BadFix("frame")
    t_us = int(msg.time_usec)
    if t_us <= 0:
        raise BadFix("no_time")
    nums = [float(msg.angle_x), float(msg.angle_y), float(msg.distance), float(msg.x), float(msg.y), float(msg.z)]
    if int(msg.position_valid) == 1:
        x, y, z, d = nums[3], nums[4], nums[5], nums[2]
        if not math.isfinite(x + y + z + d):
            raise BadFix("not_finite")
        r = math.sqrt(x * x + y * y + z * z)
        if not 0.0 < r <= MAX_RANGE_M or z <= 0.0:
            raise BadFix("range")
        if d > 0.0 and abs(r - d) > 0.05 + 0.05 * d:
            raise BadFix("inconsistent")
        q = [float(v) for v in msg.q]
        if not math.isfinite(sum(q)):
            raise BadFix("not_finite")
        nq = math.sqrt(sum(v * v for v in q))
        if nq != 0.0 and abs(nq - 1.0) > 0.01:
            raise BadFix("quaternion")
        return PadFix(t_us * 1e-6, frame, (x, y, z), r)
    ax, ay, d = nums[0], nums[1], nums[2]
    if not math.isfinite(ax + ay + d):
        raise BadFix("not_finite")
    if not d > 0.0:
        raise BadFix("no_range")
    if abs(ax) > MAX_ANGLE_RAD or abs(ay) > MAX_ANGLE_RAD:
        raise BadFix("angle")
    if d > MAX_RANGE_M:
        raise BadFix("range")
    u = np.array([-math.tan(ay), math.tan(ax), 1.0])
    v = u / float(np.linalg.norm(u)) * d
    return PadFix(t_us * 1e-6, frame, (float(v[0]), float(v[1]), float(v[2])), d)


def fix_ned(fix: PadFix, q_ned_to_frd: Array) -> Array:
    """The fix's vector in NED (m) with the vehicle's attitude at its capture (module notes)."""
    q = np.asarray(q_ned_to_frd, dtype=float)
    if fix.frame == MAV_FRAME_LOCAL_FRD:
        q = frames.quat_from_euler(0.0, 0.0, float(frames.yaw_of(q)))
    return frames.frd_to_ned(q, np.asarray(fix.rel_m, dtype=float))


class PadSensorReceiver:
    """The pad sensor's socket and its feed into the estimator (module notes).

    ``url``: ``udpin:HOST:PORT`` (loopback; port 0: ephemeral, :attr:`local_address`);
    ``link``: the companion's :class:`~companion.link.CompanionLink` (telemetry, attitude, deck,
    and its rejection counters); ``estimator``: returns the controller's estimator now (the
    daemon may rebuild its controller), or None; ``params``: the profile's
    :class:`~companion.control.estimator.PadSensorParams`. No I/O before :meth:`open`."""

    def __init__(self, url: str, link: CompanionLink, estimator: Callable[[], RelativeEstimator | None],
                 params: PadSensorParams, deck_timeout_s: float) -> None:
        kind, _, rest = str(url).partition(":")
        host, _, port = rest.rpartition(":")
        if kind != "udpin" or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ConfigError(f"--pad-sensor {url!r}: expected udpin:HOST:PORT (the camera's LANDING_TARGET)")
        self.url = url
        self._addr = (host, int(port))
        self.link = link
        self.estimator = estimator
        self.params = params
        self.deck_timeout_s = float(deck_timeout_s)
        self._sock: socket.socket | None = None
        self._mav: Any = None
        self._att_t: list[float] = []
        self._att_q: list[Any] = []
        self._pad: list[Any] = []
        self.counts = {"rx": 0, "valid": 0}

    def open(self) -> None:
        from companion.mav import mavlink2

        try:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(self._addr)
            s.setblocking(False)
        except OSError as exc:
            raise LinkError(f"--pad-sensor {self.url}: cannot bind: {exc.strerror or exc}") from None
        self._sock = s
        self._mav = mavlink2

    def _new_parser(self) -> Any:
        mav = self._mav.MAVLink(None)
        mav.robust_parsing = True
        return mav

    @property
    def local_address(self) -> tuple[str, int]:
        if self._sock is None:
            raise LinkError("the pad sensor's socket is not open")
        addr: tuple[str, int] = self._sock.getsockname()
        return addr

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        log.info("pad sensor: %s", ", ".join(f"{k} {v}" for k, v in self.counts.items()))

    def _bad(self, kind: str) -> None:
        self.link._reject("LANDING_TARGET", kind)  # noqa: SLF001 - the link's one rx_bad ledger

    def _history_at(self, t: float) -> tuple[Array, Array] | None:
        """The attitude nearest ``t`` and the live pad interpolated at ``t`` (None: outside the history)."""
        ts = self._att_t
        if not ts or t < ts[0] - 1e-6 or t > ts[-1] + 1e-6:
            return None
        i = len(ts) - 1
        while i > 0 and ts[i - 1] > t:  # the capture is a few ticks back: search from the end
            i -= 1
        if i == 0 or t >= ts[i]:
            return np.asarray(self._att_q[i], dtype=float), np.asarray(self._pad[i], dtype=float)
        t0, t1 = ts[i - 1], ts[i]
        w = (t - t0) / (t1 - t0)
        q = self._att_q[i] if w >= 0.5 else self._att_q[i - 1]
        a, b = np.asarray(self._pad[i - 1], dtype=float), np.asarray(self._pad[i], dtype=float)
        return np.asarray(q, dtype=float), a + (b - a) * w

    def poll(self) -> None:
        """Note the tick's telemetry time and attitude, read every datagram waiting, fuse the valid
        fixes (at the estimator's next step). Never raises on bad input."""
        est = self.estimator()
        pos, att = self.link.position, self.link.attitude
        if est is None or pos is None or self._sock is None:
            self._drain(None, math.nan)
            return
        pad = est.pad if est.pad is not None else est.enable_pad_sensor(self.params)
        t = float(pos.time_s)
        pad.clock(t)
        deck = self.link.deck
        if att is not None and deck is not None and self.link.deck_age_s() <= self.deck_timeout_s:
            if self._att_t and t < self._att_t[-1]:
                self._att_t, self._att_q, self._pad = [], [], []  # the clock went back: a new run
            if not self._att_t or t > self._att_t[-1]:
                self._att_t.append(t)
                self._att_q.append(np.asarray(att.q_ned_to_frd).tolist())  # copies: a sample may be reused
                self._pad.append(np.asarray(deck.pos_ned_m).tolist())
                if len(self._att_t) > ATTITUDE_HISTORY:
                    del self._att_t[0], self._att_q[0], self._pad[0]
        self._drain(pad, t)

    def _drain(self, pad: PadBias | None, t: float) -> None:
        sock = self._sock
        if sock is None:
            return
        for _ in range(256):
            try:
                data = sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            try:  # a datagram holds whole frames: a fresh parser each, so garbage cannot swallow the next
                mav = self._new_parser()
                msgs = mav.parse_buffer(data) or []
                if mav.buf_len() > 0:  # a frame cut short (or garbage left over): counted, what parsed is kept
                    self.link._reject("pad_sensor", "bad_data")  # noqa: SLF001
            except Exception:  # noqa: BLE001 - a bad datagram never stops the tick
                self.link._reject("pad_sensor", "bad_data")  # noqa: SLF001
                continue
            for msg in msgs:
                mtype = msg.get_type()
                if mtype == "BAD_DATA":
                    self.link._reject("pad_sensor", "bad_data")  # noqa: SLF001
                    continue
                if mtype != "LANDING_TARGET":
                    continue  # another message on the camera's link: not for the fusion, not bad
                self.counts["rx"] += 1
                if pad is not None:
                    self._fuse(pad, msg, t)

    def _fuse(self, pad: PadBias, msg: Any, t: float) -> None:
        try:
            fix = parse_landing_target(msg)
        except BadFix as exc:
            self._bad(str(exc))
            return
        if fix.time_s > t + 1e-6:
            self._bad("future")
            return
        if fix.time_s < t - self.params.history_s:
            self._bad("stale")
            return
        h = self._history_at(fix.time_s)
        if h is None:
            return  # no fresh attitude and deck around its capture to refer it to: not bad input
        q, pad_ned = h
        pad.add_fix(fix.time_s, fix_ned(fix, q), pad_ned, self.params.variance(fix.distance_m))
        self.counts["valid"] += 1


def check_pad_sensor_options(url: str | None, profile: Any, mode: str = "once") -> None:
    """``--pad-sensor`` and the profile's ``pad_sensor`` go together, in ``--mode once`` (the
    service does not read the camera yet); raises ConfigError."""
    if url is not None and mode != "once":
        raise ConfigError(f"--pad-sensor {url}: read in --mode once only (the service does not read the camera yet)")
    if url is not None and not profile.pad_sensor:
        raise ConfigError(f"--pad-sensor {url}: the profile's pad_sensor is false (expected a profile that fuses it, "
                          "e.g. companion/data/profile_beyond_pad.yaml)")
    if url is None and profile.pad_sensor:
        raise ConfigError("the profile's pad_sensor is true: expected --pad-sensor udpin:HOST:PORT (the camera's link)")


def attach_pad_sensor(url: str, profile: Any, link: CompanionLink,
                      estimator: Callable[[], RelativeEstimator | None]) -> PadSensorReceiver:
    """The receiver of ``url`` opened and polled at each tick (``link.pad_sensor_poll``, read by
    ``companion.daemon_inputs.raw_measurement``); raises ConfigError / LinkError."""
    from companion.control.estimator import PadSensorParams

    rx = PadSensorReceiver(url, link, estimator, PadSensorParams.from_profile(profile), profile.deck_timeout_s)
    rx.open()
    setattr(link, "pad_sensor_poll", rx.poll)  # noqa: B010 - a hook the link itself never reads
    return rx


__all__ = ["BadFix", "MAV_FRAME_BODY_FRD", "MAV_FRAME_LOCAL_FRD", "PadFix", "PadSensorReceiver", "attach_pad_sensor",
           "check_pad_sensor_options", "fix_ned", "parse_landing_target"]
