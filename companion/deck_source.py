"""Deck sources: where the pad's state comes from, and the ship beacon turned into a deck sample.

Two sources give the controller the same :class:`companion.link.samples.DeckSample` (the pad's
position and velocity in the vehicle's local NED frame, the deck attitude ``q_ned_to_frd`` and
body rates), chosen by the profile's ``deck_source`` (docs/mavlink.md, "Deck sources"):

* ``odometry``: our contract, the ship's ODOMETRY (331) at 50 Hz, already in the local frame
  (:func:`companion.link.validate.parse_odometry`); the default, the paper's.
* ``beacon``: what a GNSS beacon on a ship sends to ArduPilot's follow and ship-landing features:
  GLOBAL_POSITION_INT (33: WGS-84 lat/lon degE7, alt mm AMSL, NED velocity cm/s) and ATTITUDE
  (30: the deck's roll, pitch, yaw and body rates), 10 Hz, plus FOLLOW_TARGET (144) when the
  beacon sends it (its ``acc``, bit 2 of ``est_capabilities``: the pad's acceleration). The
  global position becomes local NED with the autopilot's GPS_GLOBAL_ORIGIN (49) through
  :func:`companion.frames.ned_from_geodetic` (exact WGS-84, through ECEF).
* ``auto``: the first source that gives a valid sample, kept for the rest of the run (a source
  that goes stale is a stale deck, as with one source: no silent switch in mid-landing).

The beacon's 10 Hz is below the 50 Hz tick, and the altitude law needs the deck's height *and*
heave rate at every tick: at each tick (:meth:`BeaconDeck.sample_at`) the latest beacon sample is
carried forward to the tick's time with its velocity and, when FOLLOW_TARGET gives it, its
acceleration (``p + v a + a age^2 / 2``, ``v + a age``; without FOLLOW_TARGET the acceleration
is taken as zero: the velocity is held and the height extrapolated linearly). The age is on the
telemetry clock: the offset between the beacon's ``time_boot_ms`` and the autopilot's telemetry
clock is estimated as the largest ``ship time - time of the first tick after its arrival`` seen
(a sample cannot be sent after the tick it arrived before), allowed to drift by 100 ppm, and
restarted on a jump of more than :data:`CLOCK_JUMP_S` (a reboot of either side).

Validation as in :mod:`companion.link.validate`: a message that fails raises
:class:`~companion.link.validate.Rejected` whose ``str`` is the ``rx_bad`` kind (``not_finite``,
``out_of_range``, ``bad_quaternion``, ``no_position``); the link counts it and keeps the last good
sample. No I/O here.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion import frames
from companion.link.samples import DeckSample
from companion.link.validate import MAX_POSITION_M, MAX_RATE_RAD_S, QUAT_NORM_TOLERANCE, Rejected

log = logging.getLogger("companion.deck_source")

DECK_SOURCES = ("odometry", "beacon", "auto")
"""The profile's ``deck_source`` values."""

MAX_ACCEL_M_S2 = 50.0
"""Plausibility limit of a beacon's acceleration (FOLLOW_TARGET ``acc``)."""
MAX_ALT_M = 1.0e5
"""Plausibility limit of a global altitude (m)."""
MAX_EXTRAPOLATION_S = 0.5
"""A beacon sample is carried forward by at most this (an older one is stale anyway)."""
CLOCK_DRIFT = 1.0e-4
"""Drift allowed to the beacon-to-telemetry clock offset estimate (s/s)."""
CLOCK_JUMP_S = 1.0
"""A beacon time this far behind the offset estimate restarts it (a reboot)."""
FT_CAP_POS, FT_CAP_VEL, FT_CAP_ACCEL, FT_CAP_ATT_RATES = 1, 2, 4, 8
"""FOLLOW_TARGET ``est_capabilities`` bits (common.xml)."""


@dataclass(frozen=True)
class GlobalOrigin:
    """GPS_GLOBAL_ORIGIN: the autopilot's local NED origin (deg, deg, m AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class BeaconFix:
    """The beacon's GLOBAL_POSITION_INT: WGS-84 position, NED velocity, its ``time_boot_ms`` (s)."""

    ship_time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    vel_ned_m_s: tuple[float, float, float]


@dataclass(frozen=True)
class BeaconAttitude:
    """The beacon's ATTITUDE: the deck's ``q_ned_to_frd`` (from roll, pitch, yaw) and body rates."""

    ship_time_s: float
    q_ned_to_frd: tuple[float, float, float, float]
    rates_frd_rad_s: tuple[float, float, float]


def _finite(*values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise Rejected("not_finite")


def _lat_lon(lat_e7: Any, lon_e7: Any) -> tuple[float, float]:
    lat, lon = int(lat_e7) * 1e-7, int(lon_e7) * 1e-7
    if abs(lat) > 90.0 or abs(lon) > 180.0:
        raise Rejected("out_of_range")
    return lat, lon


def parse_global_origin(msg: Any) -> GlobalOrigin:
    """Validate GPS_GLOBAL_ORIGIN (latitude within +-90 deg, longitude +-180, altitude plausible)."""
    lat, lon = _lat_lon(msg.latitude, msg.longitude)
    alt = int(msg.altitude) * 1e-3
    if abs(alt) > MAX_ALT_M:
        raise Rejected("out_of_range")
    return GlobalOrigin(lat, lon, alt)


def parse_beacon_position(msg: Any) -> BeaconFix:
    """Validate the beacon's GLOBAL_POSITION_INT (integers: only ranges can be wrong)."""
    lat, lon = _lat_lon(msg.lat, msg.lon)
    alt = int(msg.alt) * 1e-3
    if abs(alt) > MAX_ALT_M:
        raise Rejected("out_of_range")
    v = (int(msg.vx) * 0.01, int(msg.vy) * 0.01, int(msg.vz) * 0.01)
    return BeaconFix(int(msg.time_boot_ms) * 1e-3, lat, lon, alt, v)


def parse_beacon_attitude(msg: Any) -> BeaconAttitude:
    """Validate the beacon's ATTITUDE: finite, roll and yaw within +-pi, pitch within +-pi/2,
    rates below :data:`~companion.link.validate.MAX_RATE_RAD_S`."""
    r, p, y = float(msg.roll), float(msg.pitch), float(msg.yaw)
    w = (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed))
    _finite(r, p, y, *w)
    if abs(r) > math.pi + 1e-6 or abs(p) > math.pi / 2 + 1e-6 or abs(y) > 2.0 * math.pi + 1e-6 \
            or max(abs(c) for c in w) > MAX_RATE_RAD_S:
        raise Rejected("out_of_range")
    q = np.asarray(frames.quat_from_euler(r, p, y), dtype=float)
    return BeaconAttitude(int(msg.time_boot_ms) * 1e-3, (float(q[0]), float(q[1]), float(q[2]), float(q[3])), w)


def parse_follow_target_accel(msg: Any) -> tuple[float, tuple[float, float, float]] | None:
    """The pad's acceleration of a FOLLOW_TARGET (``timestamp`` s, NED m/s^2), None if it does not
    carry one (bit 2 of ``est_capabilities`` clear); :class:`Rejected` if it is not finite or
    implausible, or the message claims no position (bit 0, which every FOLLOW_TARGET needs)."""
    caps = int(msg.est_capabilities)
    if not caps & FT_CAP_POS:
        raise Rejected("no_position")
    _lat_lon(msg.lat, msg.lon)
    if not caps & FT_CAP_ACCEL:
        return None
    a = tuple(float(c) for c in msg.acc[:3])
    _finite(*a)
    if max(abs(c) for c in a) > MAX_ACCEL_M_S2:
        raise Rejected("out_of_range")
    return int(msg.timestamp) * 1e-3, (a[0], a[1], a[2])


def parse_follow_target_attitude(msg: Any) -> None:
    """Check a FOLLOW_TARGET's attitude when it claims one (bit 3): a unit quaternion within 5 %."""
    if int(msg.est_capabilities) & FT_CAP_ATT_RATES:
        q = [float(c) for c in msg.attitude_q[:4]]
        _finite(*q)
        if abs(math.sqrt(sum(c * c for c in q)) - 1.0) > QUAT_NORM_TOLERANCE:
            raise Rejected("bad_quaternion")


class ClockOffset:
    """The beacon's clock minus the autopilot's telemetry clock (s), by the earliest-arrival bound.

    A sample stamped ``s`` (beacon clock) that arrived before the tick at telemetry time ``t`` was
    sent at ``s - offset <= t``, so ``offset >= s - t``: the estimate is the largest such bound,
    lowered by :data:`CLOCK_DRIFT` per second, restarted when a bound falls :data:`CLOCK_JUMP_S`
    below it (a reboot)."""

    def __init__(self) -> None:
        self.offset_s: float | None = None
        self._t_s: float = 0.0

    def observe(self, ship_time_s: float, tick_telemetry_s: float) -> None:
        bound = ship_time_s - tick_telemetry_s
        if self.offset_s is None or bound < self.offset_s - CLOCK_JUMP_S:
            self.offset_s = bound
        else:
            decayed = self.offset_s - CLOCK_DRIFT * max(0.0, tick_telemetry_s - self._t_s)
            self.offset_s = max(decayed, bound)
        self._t_s = tick_telemetry_s


class BeaconDeck:
    """The beacon's latest fix, attitude, acceleration and the autopilot's origin; the deck sample
    at a tick (:meth:`sample_at`)."""

    def __init__(self) -> None:
        self.origin: GlobalOrigin | None = None
        self.fix: BeaconFix | None = None
        self.attitude: BeaconAttitude | None = None
        self.accel: tuple[float, tuple[float, float, float]] | None = None
        self.clock = ClockOffset()
        self._pending: list[float] = []
        self._fix_ned: tuple[BeaconFix, GlobalOrigin, np.ndarray] | None = None

    # -- messages ---------------------------------------------------------------------------------
    def on_origin(self, msg: Any) -> None:
        self.origin = parse_global_origin(msg)

    def on_position(self, msg: Any) -> None:
        fix = parse_beacon_position(msg)
        if self.origin is not None:
            ned = self._ned(fix, self.origin)
            if float(np.max(np.abs(ned))) > MAX_POSITION_M:
                raise Rejected("out_of_range")
        self.fix = fix
        self._pending.append(fix.ship_time_s)
        del self._pending[:-16]

    def on_attitude(self, msg: Any) -> None:
        self.attitude = parse_beacon_attitude(msg)

    def on_follow_target(self, msg: Any) -> None:
        parse_follow_target_attitude(msg)
        acc = parse_follow_target_accel(msg)
        if acc is not None:
            self.accel = acc

    # -- the tick -----------------------------------------------------------------------------------
    def _ned(self, fix: BeaconFix, origin: GlobalOrigin) -> np.ndarray:
        c = self._fix_ned
        if c is not None and c[0] is fix and c[1] is origin:
            return c[2]
        ned = np.asarray(frames.ned_from_geodetic(fix.lat_deg, fix.lon_deg, fix.alt_m, origin.lat_deg,
                                                  origin.lon_deg, origin.alt_m), dtype=float).reshape(3)
        self._fix_ned = (fix, origin, ned)
        return ned

    def on_tick(self, telemetry_s: float) -> None:
        """A LOCAL_POSITION_NED at ``telemetry_s``: the fixes that arrived since the last one bound
        the clock offset."""
        for s in self._pending:
            self.clock.observe(s, telemetry_s)
        self._pending.clear()

    def sample_at(self, telemetry_s: float, rx_wall_s: float) -> DeckSample | None:
        """The deck at telemetry time ``telemetry_s``: the latest fix carried forward (module
        docstring), with the deck attitude and rates of the latest ATTITUDE (identity and zero
        before the first); None before a fix, the origin and the clock offset."""
        fix, origin, off = self.fix, self.origin, self.clock.offset_s
        if fix is None or origin is None or off is None:
            return None
        p0 = self._ned(fix, origin)
        fix_tel_s = fix.ship_time_s - off  # the fix's time on the telemetry clock
        age = min(max(telemetry_s - fix_tel_s, 0.0), MAX_EXTRAPOLATION_S)
        v0 = np.array(fix.vel_ned_m_s)
        acc = np.zeros(3)
        if self.accel is not None and abs(self.accel[0] - fix.ship_time_s) <= MAX_EXTRAPOLATION_S:
            acc = np.array(self.accel[1])
        pos = p0 + v0 * age + 0.5 * acc * age * age
        vel = v0 + acc * age
        att = self.attitude
        q = np.array(att.q_ned_to_frd) if att is not None else np.array([1.0, 0.0, 0.0, 0.0])
        rates = np.array(att.rates_frd_rad_s) if att is not None else np.zeros(3)
        return DeckSample(int(round(fix.ship_time_s * 1e6)), pos, vel, q, 100, rx_wall_s, fix_tel_s,
                          rates_frd_rad_s=rates, accel_ned_m_s2=acc if self.accel is not None else None)


class VelocityDerivative:
    """The pad's horizontal acceleration from successive ODOMETRY velocities (which carry none):
    the difference quotient on the samples' own time, low-passed with ``tau_s``
    (``a <- a + k (dv/dt - a)``, ``k = dt / (tau + dt)``); the vertical component is 0 (the
    lateral law uses the horizontal part only). A gap over :data:`MAX_EXTRAPOLATION_S` or a time
    going back restarts it (None until two samples).

    One implementation for ``batch`` members sampled together: the daemon's one pad (B = 1,
    :meth:`update` on ODOMETRY's ``time_usec``) and the campaign's B pads (:meth:`update_batch`,
    ``tools/campaign/batch.py``)."""

    def __init__(self, tau_s: float, batch: int = 1) -> None:
        self.tau_s = float(tau_s)
        self._t: float | None = None
        self._v = np.zeros((int(batch), 3))
        self.accel_ned_m_s2 = np.zeros((int(batch), 3))
        """The latest estimate (B, 3)."""

    def update_batch(self, t_s: float, vel_ned_m_s: Any) -> np.ndarray | None:
        """The B pads' velocities (B, 3) sampled at ``t_s``: their accelerations (B, 3), None
        until two samples and after a restart."""
        v = np.asarray(vel_ned_m_s, dtype=float).reshape(self._v.shape)
        t0, self._t = self._t, float(t_s)
        v0, self._v = self._v, v.copy()
        if t0 is None or not 0.0 < t_s - t0 <= MAX_EXTRAPOLATION_S:
            self.accel_ned_m_s2 = np.zeros_like(v)
            return None
        dt = t_s - t0
        k = dt / (self.tau_s + dt)
        a = self.accel_ned_m_s2.copy()
        a[:, :2] += k * ((v[:, :2] - v0[:, :2]) / dt - a[:, :2])
        self.accel_ned_m_s2 = a
        out: np.ndarray = a.copy()
        return out

    def update(self, time_usec: int, vel_ned_m_s: Any) -> np.ndarray | None:
        """One pad (B = 1): the ODOMETRY sample's ``time_usec`` and velocity (3,); the acceleration (3,)."""
        a = self.update_batch(int(time_usec) * 1e-6, np.asarray(vel_ned_m_s, dtype=float).reshape(1, 3))
        return None if a is None else a[0]


class DeckSourceSelector:
    """Which source feeds the link's deck sample (the profile's ``deck_source``); with
    ``odometry_accel_filter_s`` > 0 an ODOMETRY sample gains the pad acceleration of
    :class:`VelocityDerivative` (fed forward like the beacon's)."""

    def __init__(self, mode: str = "odometry", odometry_accel_filter_s: float = 0.0) -> None:
        if mode not in DECK_SOURCES:
            raise ValueError(f"deck source {mode!r}: expected one of {', '.join(DECK_SOURCES)}")
        self.mode = mode
        self.odometry_accel = VelocityDerivative(odometry_accel_filter_s) if odometry_accel_filter_s > 0.0 else None
        self.active: str | None = None if mode == "auto" else mode
        """The source in use: the mode, or under ``auto`` the first that gave a valid sample."""
        self.beacon = BeaconDeck()
        self.tilt = DeckTiltMonitor()
        """The deck's roll and pitch peaks, fed by every deck sample taken (the deck limits)."""

    @property
    def uses_beacon(self) -> bool:
        return self.mode != "odometry"

    def odometry_sample(self, s: DeckSample) -> DeckSample:
        """An accepted ODOMETRY sample, with the pad's acceleration where it is estimated."""
        if self.odometry_accel is None:
            return s
        acc = self.odometry_accel.update(s.time_usec, s.vel_ned_m_s)
        return s if acc is None else dataclasses.replace(s, accel_ned_m_s2=acc)

    def wants(self, source: str) -> bool:
        """Whether messages of ``source`` are read (validated) at all: the mode's source, or under
        auto any until one is in use, then that one (the other's messages are ``unhandled``)."""
        if self.mode == "auto":
            return self.active is None or self.active == source
        return self.mode == source

    def accepts(self, source: str) -> bool:
        """Whether a valid sample of ``source`` becomes the deck (and, under auto, latch it)."""
        if self.active is None:
            self.active = source
            log.info("deck source: %s (the first valid, deck_source auto)", source)
            return True
        return self.active == source


class DeckTiltMonitor:
    """The deck's roll and pitch (deg, the Z-Y-X angles of the deck's ``q_ned_to_frd``) kept as
    peaks per :data:`TILT_BIN_S` bin of the telemetry clock over :data:`TILT_HISTORY_S`, for the
    deck limits (:func:`deck_limits_reason`): the largest |roll| and |pitch| over a window.

    One implementation for ``batch`` decks sampled together: the daemon's one deck (B = 1,
    :meth:`update`, :meth:`peak`, :func:`deck_limits_reason`) and the campaign's B decks
    (:meth:`update_batch`, :meth:`peaks`, :func:`deck_limits_reasons`). ``bins`` maps a bin to
    its peaks ``(roll (B,), pitch (B,))``, -inf where a member had no finite attitude in it."""

    def __init__(self, batch: int = 1) -> None:
        self.batch = int(batch)
        self.bins: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.latest: tuple[float, float] | None = None
        """B = 1: the latest finite |roll|, |pitch| (deg)."""

    def update(self, telemetry_s: float, q_ned_to_frd: Any) -> None:
        """One deck (B = 1): its attitude (4,) at ``telemetry_s``; a non-finite one is left out."""
        roll, pitch, _ = frames.euler_from_quat(np.asarray(q_ned_to_frd, dtype=float))
        r, p = abs(math.degrees(float(roll))), abs(math.degrees(float(pitch)))
        if not math.isfinite(r + p):
            return
        self.latest = (r, p)
        self._add(telemetry_s, np.array([r]), np.array([p]))

    def update_batch(self, telemetry_s: float, q_ned_to_frd: Any) -> None:
        """B decks: their attitudes (B, 4) at ``telemetry_s``; a member's non-finite one is left out."""
        roll, pitch, _ = frames.euler_from_quat(np.asarray(q_ned_to_frd, dtype=float).reshape(self.batch, 4))
        r, p = np.abs(np.degrees(roll)), np.abs(np.degrees(pitch))
        ok = np.isfinite(r + p)
        if not ok.all():
            r, p = np.where(ok, r, -np.inf), np.where(ok, p, -np.inf)
        self._add(telemetry_s, r, p)

    def _add(self, telemetry_s: float, r: np.ndarray, p: np.ndarray) -> None:
        k = int(math.floor(telemetry_s / TILT_BIN_S))
        old = self.bins.get(k)
        self.bins[k] = (r, p) if old is None else (np.maximum(old[0], r), np.maximum(old[1], p))
        if len(self.bins) > TILT_HISTORY_S / TILT_BIN_S:
            for j in [j for j in self.bins if j < k - TILT_HISTORY_S / TILT_BIN_S]:
                del self.bins[j]

    def peaks(self, telemetry_s: float, window_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The largest |roll| and |pitch| (deg, (B,) each) over the last ``window_s`` (whole
        bins; -inf for a member with none), None if no bin."""
        k0 = int(math.floor((telemetry_s - window_s) / TILT_BIN_S))
        vals = [v for j, v in self.bins.items() if j >= k0]
        if not vals:
            return None
        if len(vals) == 1:
            return vals[0]
        return np.max([v[0] for v in vals], axis=0), np.max([v[1] for v in vals], axis=0)

    def peak(self, telemetry_s: float, window_s: float) -> tuple[float, float] | None:
        """One deck (B = 1): the largest |roll| and |pitch| (deg) over the last ``window_s``
        (whole bins), None if none."""
        pk = self.peaks(telemetry_s, window_s)
        if pk is None or not math.isfinite(float(pk[0][0])):
            return None
        return float(pk[0][0]), float(pk[1][0])


TILT_BIN_S = 0.5
"""Bin of the deck tilt's peaks (s)."""
TILT_HISTORY_S = 60.0
"""History of the deck tilt's peaks kept (s): the longest ``deck_limit_window_s``."""


def _limits_text(roll_deg: float, pitch_deg: float, max_roll_deg: float, max_pitch_deg: float) -> str:
    out = []
    if 0.0 < max_roll_deg < roll_deg:
        out.append(f"roll {roll_deg:.1f} deg > {max_roll_deg:g}")
    if 0.0 < max_pitch_deg < pitch_deg:
        out.append(f"pitch {pitch_deg:.1f} deg > {max_pitch_deg:g}")
    return ", ".join(out)


def deck_limits_reasons(monitor: DeckTiltMonitor, telemetry_s: float, max_roll_deg: float, max_pitch_deg: float,
                        window_s: float) -> list[str]:
    """The deck limits (ship-helicopter operating limits' style) of the monitor's B decks: per
    member a non-empty reason when the deck's largest |roll| over the last ``window_s`` exceeds
    ``max_roll_deg`` or its |pitch| ``max_pitch_deg`` (0: that limit is off); empty while within
    them or with no deck attitude."""
    b = monitor.batch
    if max_roll_deg <= 0.0 and max_pitch_deg <= 0.0:
        return [""] * b
    pk = monitor.peaks(telemetry_s, window_s)
    if pk is None:
        return [""] * b
    over = np.zeros(b, dtype=bool)
    if max_roll_deg > 0.0:
        over |= pk[0] > max_roll_deg
    if max_pitch_deg > 0.0:
        over |= pk[1] > max_pitch_deg
    out = [""] * b
    for i in np.flatnonzero(over):
        out[i] = _limits_text(float(pk[0][i]), float(pk[1][i]), max_roll_deg, max_pitch_deg)
    return out


def deck_limits_reason(monitor: DeckTiltMonitor, telemetry_s: float, max_roll_deg: float, max_pitch_deg: float,
                       window_s: float) -> str:
    """:func:`deck_limits_reasons` of one deck (the daemon's, B = 1)."""
    return deck_limits_reasons(monitor, telemetry_s, max_roll_deg, max_pitch_deg, window_s)[0]
