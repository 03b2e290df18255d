"""A downward camera on the vehicle that sees a marker on the landing pad (the precision-landing
sensor): what it measures, from the TRUE states, and the MAVLink LANDING_TARGET it sends.

On a real aircraft the camera hangs under the vehicle and its image processing runs on the
companion computer, which reads the marker's pose (an ArUco / AprilTag board: bearing and
range) and hands it to whatever lands the vehicle. Here the world computes it and sends it, like
that camera process would, on its own UDP link to the companion (``sitl-bridge
--pad-sensor-url``, off by default; ``docs/mavlink.md`` "The pad sensor").

Geometry (:func:`relative_frd`): the pad's centre relative to the camera, in the vehicle's body
FRD frame, ``r = R(q)^T (p_pad - p_vehicle - R(q) c)``, ``R(q)`` the FRD-to-NED rotation of the
TRUE attitude, ``c`` the camera's offset in FRD. The camera looks along body +z (down); the
marker is seen when its bearing off the optical axis, ``acos(r_z / |r|)``, is within the
half field of view, ``|r|`` within ``[min_range_m, max_range_m]``, and the detection is not
dropped (probability ``dropout``, a missed frame).

Measurement (:func:`measure`): the camera measures angles and the marker's size gives the range.
ArduPilot's LANDING_TARGET reader (``libraries/AC_PrecLand/AC_PrecLand_MAVLink.cpp``) turns the
angles into the body-FRD unit vector ``(-tan(angle_y), tan(angle_x), 1)``: so
``angle_x = atan2(r_y, r_z)``, ``angle_y = atan2(-r_x, r_z)``. Each gets white noise of sigma
``angle_sigma_rad``, the range ``range_sigma_m + range_sigma_frac |r|``; the noisy ``x, y, z``
are rebuilt from the noisy angles and range, so the two sets of fields agree.

Timing (:class:`PadCamera`): a frame is captured every ``1 / rate_hz`` s of simulation time
(at the first world instant at or after it: the server samples at its autopilot rate, 100 Hz),
stamped ``time_usec`` = the capture instant (the autopilot's clock: ``time_boot_ms`` of its
LOCAL_POSITION_NED counts the same simulation time), and sent ``latency_s`` later (at the first
instant at or after it). Every capture draws four numbers from its own Generator (three normals,
one uniform) whether the marker is seen or not, so a seed repeats bit for bit and the world's
own streams (deck, wind, noise, estimator error) are untouched.

The message (:meth:`PadCamera.encode`): LANDING_TARGET, ``frame`` MAV_FRAME_BODY_FRD,
``position_valid`` 1, ``x, y, z`` and ``distance`` (m), ``angle_x, angle_y`` (rad),
``size_x, size_y`` the marker's angular size, ``q`` the marker's orientation relative to the
body FRD frame (from the true deck attitude), ``type`` LANDING_TARGET_TYPE_VISION_FIDUCIAL; sent
by the vehicle's system as component MAV_COMP_ID_CAMERA (100).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion import frames
from companion.errors import ConfigError

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

MAV_FRAME_BODY_FRD = 12
LANDING_TARGET_TYPE_VISION_FIDUCIAL = 2
MAV_COMP_ID_CAMERA = 100
SEED_TAG = 0x9AD5E7
"""Mixed with the world's seed: the camera's own Generator (``SeedSequence([seed, SEED_TAG])``)."""


@dataclass(frozen=True)
class PadCameraParams:
    """The camera (module notes); validated on creation.

    Attributes:
        rate_hz: capture rate (Hz).
        latency_s: capture to send (s).
        half_fov_rad: half the field of view, a cone about body +z (rad).
        min_range_m, max_range_m: the marker is read between these distances (m).
        angle_sigma_rad: white noise of each angle (rad).
        range_sigma_m, range_sigma_frac: white noise of the range, ``a + b |r|`` (m, -).
        dropout: probability of a missed detection of a visible marker (-).
        marker_size_m: the marker's side (m; its angular size in ``size_x``, ``size_y``).
        camera_offset_frd_m: the camera's position in the body FRD frame (m).
    """

    rate_hz: float = 25.0
    latency_s: float = 0.04
    half_fov_rad: float = math.radians(40.0)
    min_range_m: float = 0.05
    max_range_m: float = 12.0
    angle_sigma_rad: float = 0.002
    range_sigma_m: float = 0.005
    range_sigma_frac: float = 0.005
    dropout: float = 0.02
    marker_size_m: float = 0.4
    camera_offset_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise ConfigError(f"PadCameraParams.{f.name}={v!r}: expected finite numbers")
        if not self.rate_hz > 0.0 or not self.max_range_m > self.min_range_m >= 0.0:
            raise ConfigError(f"PadCameraParams: expected rate_hz > 0 and max_range_m > min_range_m >= 0, got "
                              f"{self.rate_hz!r}, {self.max_range_m!r}, {self.min_range_m!r}")
        if not 0.0 < self.half_fov_rad < math.pi / 2 or not 0.0 <= self.dropout < 1.0 or self.latency_s < 0.0:
            raise ConfigError("PadCameraParams: expected 0 < half_fov_rad < pi/2, 0 <= dropout < 1, latency_s >= 0")
        if min(self.angle_sigma_rad, self.range_sigma_m, self.range_sigma_frac) < 0.0 or self.marker_size_m <= 0.0:
            raise ConfigError("PadCameraParams: expected sigmas >= 0 and marker_size_m > 0")


@dataclass(frozen=True)
class PadReading:
    """One detection: capture time (s), the noisy pad position in body FRD (m), its distance (m),
    the angles (rad) and the marker's orientation relative to the body (w, x, y, z)."""

    time_s: float
    rel_frd_m: tuple[float, float, float]
    distance_m: float
    angle_x_rad: float
    angle_y_rad: float
    size_rad: float
    q_frd_to_pad: tuple[float, float, float, float]


def relative_frd(pad_pos_ned_m: Array, vehicle_pos_ned_m: Array, q_ned_to_frd: Array,
                 camera_offset_frd_m: Array | tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Array:
    """The pad's centre relative to the camera in body FRD (m), ``(..., 3)`` (module notes)."""
    off = np.asarray(camera_offset_frd_m, dtype=float)
    cam = np.asarray(vehicle_pos_ned_m, dtype=float) + frames.frd_to_ned(q_ned_to_frd, off)
    return frames.ned_to_frd(q_ned_to_frd, np.asarray(pad_pos_ned_m, dtype=float) - cam)


def visible(rel_frd_m: Array, params: PadCameraParams) -> bool:
    """The marker is in the view and in range (the dropout not counted)."""
    r = np.asarray(rel_frd_m, dtype=float)
    d = float(np.linalg.norm(r))
    if not params.min_range_m <= d <= params.max_range_m or r[2] <= 0.0:
        return False
    return math.acos(min(1.0, r[2] / d)) <= params.half_fov_rad


def angles(rel_frd_m: Array) -> tuple[float, float]:
    """``(angle_x, angle_y)`` of a body-FRD vector (ArduPilot's convention, module notes)."""
    x, y, z = (float(v) for v in rel_frd_m)
    return math.atan2(y, z), math.atan2(-x, z)


def from_angles(angle_x_rad: float, angle_y_rad: float, distance_m: float) -> tuple[float, float, float]:
    """The body-FRD vector of two angles and a range (the inverse of :func:`angles`)."""
    u = np.array([-math.tan(angle_y_rad), math.tan(angle_x_rad), 1.0])
    v = u / np.linalg.norm(u) * distance_m
    return float(v[0]), float(v[1]), float(v[2])


def measure(rel_frd_m: Array, draws: Array, params: PadCameraParams) -> tuple[float, float, float]:
    """The noisy ``(angle_x, angle_y, distance)`` of a true body-FRD vector; ``draws`` three N(0, 1)."""
    ax, ay = angles(rel_frd_m)
    d = float(np.linalg.norm(rel_frd_m))
    ax += params.angle_sigma_rad * float(draws[0])
    ay += params.angle_sigma_rad * float(draws[1])
    d = max(d + (params.range_sigma_m + params.range_sigma_frac * d) * float(draws[2]), 1e-3)
    return ax, ay, d


class PadCamera:
    """The camera's schedule and its messages (module notes). ``truth`` is called at a capture
    with no argument and returns ``(vehicle_pos_ned (3,), q_ned_to_frd (4,), pad_pos_ned (3,),
    q_ned_to_deck (4,))``, the TRUE states now; no I/O."""

    def __init__(self, params: PadCameraParams, seed: int) -> None:
        self.params = params
        self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), SEED_TAG]))
        self._period_us = max(1, int(round(1e6 / params.rate_hz)))
        self._latency_us = int(round(params.latency_s * 1e6))
        self._next_capture_us = self._period_us  # the first frame one period in (time_usec 0 means "none")
        self._queue: deque[tuple[int, PadReading]] = deque()
        self.counts = {"captures": 0, "detections": 0, "out_of_view": 0, "dropped": 0, "sent": 0}

    def step(self, time_us: int, truth: Any) -> list[PadReading]:
        """Capture if one is due at ``time_us``; return the readings due to be sent by then."""
        p = self.params
        if time_us >= self._next_capture_us:
            self._next_capture_us = (time_us // self._period_us + 1) * self._period_us
            self.counts["captures"] += 1
            draws = self._rng.standard_normal(3)
            miss = float(self._rng.random()) < p.dropout
            veh, q, pad, q_deck = truth()
            rel = relative_frd(pad, veh, q, p.camera_offset_frd_m)
            if not visible(rel, p):
                self.counts["out_of_view"] += 1
            elif miss:
                self.counts["dropped"] += 1
            else:
                ax, ay, d = measure(rel, draws, p)
                qrel = frames.quat_multiply(frames.quat_conjugate(q), q_deck)  # body FRD -> deck axes
                qrel = qrel if qrel[0] >= 0.0 else -qrel
                size = 2.0 * math.atan2(0.5 * p.marker_size_m, d)
                reading = PadReading(time_us * 1e-6, from_angles(ax, ay, d), d, ax, ay, size,
                                     tuple(float(v) for v in qrel))  # type: ignore[arg-type]
                self._queue.append((time_us + self._latency_us, reading))
                self.counts["detections"] += 1
        out: list[PadReading] = []
        while self._queue and self._queue[0][0] <= time_us:
            out.append(self._queue.popleft()[1])
        return out

    @staticmethod
    def encode(mav: Any, reading: PadReading) -> bytes:
        """The LANDING_TARGET frame of one reading (``mav``: a pymavlink MAVLink 2 codec)."""
        x, y, z = reading.rel_frd_m
        msg = mav.landing_target_encode(int(round(reading.time_s * 1e6)), 0, MAV_FRAME_BODY_FRD,
                                        reading.angle_x_rad, reading.angle_y_rad, reading.distance_m,
                                        reading.size_rad, reading.size_rad, x, y, z, list(reading.q_frd_to_pad),
                                        LANDING_TARGET_TYPE_VISION_FIDUCIAL, 1)
        data: bytes = msg.pack(mav)
        return data


class PadSensorTap:
    """The server's recorder hook with the camera in it: every world sample (the autopilot's
    rate and each setpoint's instant) steps the camera on the world's truth and sends the
    readings due on ``link``; the wrapped recorder (or None) is sampled as before.

    ``world``: a :class:`sitl_bridge.world.World` of batch 1; ``link``: a
    :class:`sitl_bridge.links.Link` to the companion, opened at the first sample."""

    def __init__(self, inner: Any, camera: PadCamera, world: Any, link: Any, sysid: int) -> None:
        self.inner = inner
        self.camera = camera
        self.world = world
        self.link = link
        self.sysid = int(sysid)
        self._mav: Any = None

    @property
    def recorder(self) -> Any:
        """The ground-truth recorder inside (what ``sitl_bridge.cli.main`` opens), or a no-op."""
        return self.inner.recorder if self.inner is not None else _NoRecorder()

    def _truth(self) -> tuple[Array, Array, Array, Array]:
        v, d = self.world.truth(), self.world.deck_truth()
        qd = d.q_ned_to_deck[0] if d.q_ned_to_deck is not None else np.array([1.0, 0.0, 0.0, 0.0])
        return v.pos_ned_m[0], v.q_ned_to_frd[0], d.pad_pos_ned_m[0], qd

    def sample(self, time_s: float, server: Any) -> None:
        if self.inner is not None:
            self.inner.sample(time_s, server)
        if self._mav is None:
            from companion.mav import mavlink2

            self.link.open()
            self._mav = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=MAV_COMP_ID_CAMERA)
        for reading in self.camera.step(int(round(time_s * 1e6)), self._truth):
            self.link.send(self.camera.encode(self._mav, reading))
            self.camera.counts["sent"] += 1

    def close(self) -> None:
        if self.inner is not None:
            self.inner.close()
        log.info("pad sensor: %s", ", ".join(f"{k} {v}" for k, v in self.camera.counts.items()))
        self.link.close()


def make_tap(url: str | None, inner: Any, world: Any, seed: int, sysid: int,
             params: PadCameraParams | None = None) -> Any:
    """``inner`` unchanged when ``url`` is None (the sensor off, the default); else the tap that
    sends the camera's LANDING_TARGET to ``url`` (e.g. ``udpout:127.0.0.1:14590``). No I/O."""
    if url is None:
        return inner
    from sitl_bridge.links import UdpLink

    link = UdpLink(url, name="pad-sensor")  # raises ConfigError on a bad URL
    return PadSensorTap(inner, PadCamera(params or PadCameraParams(), seed), world, link, sysid)


class _NoRecorder:
    def open(self) -> None:
        return None


__all__ = ["LANDING_TARGET_TYPE_VISION_FIDUCIAL", "MAV_COMP_ID_CAMERA", "MAV_FRAME_BODY_FRD", "PadCamera",
           "PadCameraParams", "PadReading", "PadSensorTap", "angles", "from_angles", "make_tap", "measure",
           "relative_frd", "visible"]
