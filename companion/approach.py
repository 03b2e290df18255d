"""The approach from the ship's stern sector, the heading turned toward the ship's, and the lead of
the pad's fed-forward acceleration (issue 13).

A ship's flight deck is flown onto from astern (the hangar and the superstructure stand ahead of
it): the vehicle first goes to an **approach point** in the ship's stern sector, keeps station
there moving with the ship while its heading turns to the ship's, then closes in to station-keeping
over the pad, and only then descends. The profile sets the point (``docs/control.md``, "The
approach from the stern sector"):

* ``approach_distance_m`` ``D``: the point's horizontal distance from the pad (0: no approach,
  the paper's: the plain lateral transfer of :mod:`companion.procedure`);
* ``approach_bearing_deg`` ``beta``: its direction seen from the pad, relative to dead astern,
  positive to starboard, within the stern sector ``|beta| <= 90`` (0: dead astern, 90: the
  starboard beam);
* ``approach_speed_m_s``: the mean speed of each leg relative to the deck (0: the profile's
  ``lateral_transfer_speed_m_s``); ``approach_hold_s``: the station-keeping at the point.

Geometry. In the ship's frame (x forward along the ship's heading ``psi``, y to starboard) the
point is ``A = D (-cos beta, sin beta)``; in NED, relative to the pad,
``a = R(psi) A`` with ``R(psi) = [[cos psi, -sin psi], [sin psi, cos psi]]``, i.e. at the compass
bearing ``psi + 180 deg - beta`` from the pad, and it moves with the ship: with the pad's motion the
lateral law already feeds forward, and with the ship's turn ``r = psi_dot``:
``a_dot = R A_dot + r J R A``, ``a_ddot = R A_ddot + 2 r J R A_dot - r^2 R A`` (``J`` the
rotation by +90 deg; ``r_dot`` neglected).

The path (its offset from the pad in the ship's frame, planned at CLIMB entry of the first
attempt, with the deck data fresh and the ship's heading known): leg 1, a quintic from the entry
offset (at rest relative to the deck, as the plain transfer) to ``A`` in
``T1 = max(|A - o0| / v, 1 s)``; the hold at ``A`` for ``Th = max(approach_hold_s, turn / rate - T1)``
(``turn``: the angle from the held heading to the ship's, ``rate``: ``align_heading_rate_deg_s``, so
that the heading is aligned before leg 2 begins); leg 2, a quintic from ``A`` to the pad in
``T2 = max(D / v, 1 s)``. The procedure's transfer timer carries ``T1 + Th + T2``: tracking lasts at
least that plus ``transfer_settle_s`` (no descent before the vehicle is over the pad), and a
wave-off or a link loss ends the approach (a retry flies the plain transfer: the wave-off climbed
over the deck; a resumed landing too).

The ship's heading ``psi`` and rate ``r`` are tracked from the deck attitude's yaw (the ship's
heading plus its wave yaw) by a second-order loop (:class:`ShipHeading`, no lag on a steady turn),
fed by the live deck of each reference and started, if it has not been yet (the procedure flies on
the frozen deck before CLIMB), at the CLIMB entry's deck. Without a deck attitude
(``pad_q_ned_to_frd`` None) the approach is not flown.

The heading alignment (:func:`companion.deck_source_heading.align_heading`) is run from here too
(:meth:`ShipSide.observe`), in CLIMB and TRACK. With ``pad_accel_lead_s`` > 0 the pad's acceleration
the lateral law feeds forward is led by that times its rate of change (:class:`PadAccelLead`, added to
the reference's offset acceleration): it makes up for the lag between the feed-forward and the
vehicle's acceleration, which made beam seas worse than head seas (``docs/control.md`` section 11).
numpy only, batch-capable (the campaign's B).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from companion import frames
from companion.control import reference as refs
from companion.deck_source import MAX_EXTRAPOLATION_S
from companion.deck_source_heading import MAX_STEP_S, align_heading
from companion.procedure_math import _LIVE, _PREFLIGHT_TRANSFER_OFF, _mask
from companion.statemachine import Phase

log = logging.getLogger("companion.approach")

_ALIGNING = _mask(Phase.CLIMB, Phase.TRACK)
"""Phases in which the held heading turns toward the ship's (profile align_heading_rate_deg_s)."""

_KEEPS = frozenset({Phase.TRACK, Phase.DESCEND, Phase.TOUCHDOWN, Phase.DONE})
"""Phases whose entry keeps a running approach (the procedure's transfer timer ends it)."""

HEADING_LOOP_RAD_S = 0.4
"""Natural frequency of the ship-heading loop (critically damped): it passes the ship's turns and
smooths the faster wave yaw (a frigate's, at the encounter periods of 5-15 s, by 2-10x)."""
JERK_FILTER_S = 0.1
"""Low-pass of the pad acceleration's rate of change for :class:`PadAccelLead` (s)."""


def wrap(a: Any) -> Any:
    """Angle(s) wrapped into [-pi, pi)."""
    return (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def approach_point_ship(distance_m: float, bearing_deg: float) -> np.ndarray:
    """The approach point in the ship's frame (forward, starboard) relative to the pad (m)."""
    b = math.radians(bearing_deg)
    return np.array([-distance_m * math.cos(b), distance_m * math.sin(b)])


def ship_to_ned(vec_ship: Any, heading_rad: Any) -> np.ndarray:
    """Horizontal vectors (..., 2) from the ship's frame (forward, starboard) to NED (north, east)."""
    v = np.asarray(vec_ship, dtype=float)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def ned_to_ship(vec_ned: Any, heading_rad: Any) -> np.ndarray:
    """The inverse of :func:`ship_to_ned`."""
    v = np.asarray(vec_ned, dtype=float)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], axis=-1)


class ShipHeading:
    """The ship's heading ``psi`` and rate ``r`` of B members from the deck's yaw ``y``: the
    critically damped loop ``psi_dot = r + 2 w e``, ``r_dot = w^2 e``, ``e = wrap(y - psi)``
    (``w`` = :data:`HEADING_LOOP_RAD_S`), in steps of at most
    :data:`~companion.deck_source_heading.MAX_STEP_S` (``psi`` predicted with ``r``, then corrected
    by the error at the new time: no lag on a steady turn); started at the first finite yaw."""

    def __init__(self, batch: int) -> None:
        self.psi_rad = np.full(int(batch), np.nan)
        self.rate_rad_s = np.zeros(int(batch))
        self._t: float | None = None

    def update(self, t_s: float, yaw_rad: np.ndarray) -> None:
        y = np.asarray(yaw_rad, dtype=float).reshape(self.psi_rad.shape)
        ok = np.isfinite(y)
        new = ok & np.isnan(self.psi_rad)
        dt = 0.0 if self._t is None else min(max(t_s - self._t, 0.0), MAX_STEP_S)
        self._t = t_s
        w = HEADING_LOOP_RAD_S
        run = ok & ~new
        if dt > 0.0 and run.any():  # predicted to t_s, then corrected with the error there
            pred = self.psi_rad + self.rate_rad_s * dt
            e = wrap(np.where(run, y - pred, 0.0))
            psi = wrap(pred + 2.0 * w * e * dt)
            self.psi_rad = np.where(run, psi, self.psi_rad)
            self.rate_rad_s = np.where(run, self.rate_rad_s + w * w * e * dt, self.rate_rad_s)
        self.psi_rad = np.where(new, y, self.psi_rad)
        self.rate_rad_s = np.where(new, 0.0, self.rate_rad_s)


class SternApproach:
    """The approach paths of B members (module notes): :meth:`plan` at CLIMB entry,
    :meth:`offsets` per tick (NED offset from the pad, its rate and acceleration)."""

    def __init__(self, profile: Any, batch: int) -> None:
        b = int(batch)
        self.distance_m = float(profile.approach_distance_m)
        self.bearing_deg = float(profile.approach_bearing_deg)
        v = float(profile.approach_speed_m_s) or float(profile.lateral_transfer_speed_m_s)
        self.speed_m_s = v
        self.hold_s = float(profile.approach_hold_s)
        self.align_rate_deg_s = float(profile.align_heading_rate_deg_s)
        self.point_ship_m = approach_point_ship(self.distance_m, self.bearing_deg)
        self.heading = ShipHeading(b)
        self.active = np.zeros(b, dtype=bool)
        self.t0_s = np.zeros(b)
        self.legs_s = np.ones((b, 3))  # T1, Th, T2
        self.entry_ship_m = np.zeros((b, 2))

    def plan(self, i: int, t_s: float, rel_ned_m: np.ndarray, yaw_hold_rad: float) -> float | None:
        """Plan member ``i``'s approach from its offset ``rel_ned_m`` (vehicle minus pad, NED) at
        ``t_s``; returns its duration ``T1 + Th + T2``, or None (no heading yet: not flown)."""
        psi = float(self.heading.psi_rad[i])
        if not (math.isfinite(psi) and np.isfinite(rel_ned_m).all()) or self.speed_m_s <= 0.0:
            self.active[i] = False
            return None
        o0 = ned_to_ship(np.asarray(rel_ned_m, dtype=float)[:2], psi)
        t1 = max(float(np.hypot(*(self.point_ship_m - o0))) / self.speed_m_s, 1.0)
        turn = abs(float(wrap(psi - yaw_hold_rad))) if math.isfinite(yaw_hold_rad) else 0.0
        t_turn = math.degrees(turn) / self.align_rate_deg_s if self.align_rate_deg_s > 0.0 else 0.0
        th = max(self.hold_s, t_turn - t1, 0.0)
        t2 = max(self.distance_m / self.speed_m_s, 1.0)
        self.active[i] = True
        self.t0_s[i] = t_s
        self.legs_s[i] = (t1, th, t2)
        self.entry_ship_m[i] = o0
        if self.active.shape[0] == 1:
            log.info("approach from the stern sector: point %.1f m at %+.0f deg from astern, legs %.1f + %.1f + %.1f s",
                     self.distance_m, self.bearing_deg, t1, th, t2)
        return t1 + th + t2

    def path_ship(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The offset from the pad in the ship's frame (B, 2), its rate and acceleration."""
        tau = (t_s - self.t0_s)[:, None]
        t1, th, t2 = (self.legs_s[:, k:k + 1] for k in range(3))
        z = np.zeros_like(self.entry_ship_m)
        a = np.broadcast_to(self.point_ship_m, z.shape)
        p1, v1, a1 = refs.quintic(tau, t1, self.entry_ship_m, z, z, a)
        p2, v2, a2 = refs.quintic(tau - t1 - th, t2, a, z, z, z)  # before its start: A, at rest
        leg1 = tau < t1
        return np.where(leg1, p1, p2), np.where(leg1, v1, v2), np.where(leg1, a1, a2)

    def offsets(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The NED offset from the pad (B, 2), its rate and acceleration (module notes)."""
        psi, r = self.heading.psi_rad, self.heading.rate_rad_s[:, None]
        p, v, a = self.path_ship(t_s)
        rp, rv, ra = ship_to_ned(p, psi), ship_to_ned(v, psi), ship_to_ned(a, psi)
        jrp = np.stack([-rp[:, 1], rp[:, 0]], axis=-1)
        jrv = np.stack([-rv[:, 1], rv[:, 0]], axis=-1)
        return rp, rv + r * jrp, ra + 2.0 * r * jrv - r * r * rp


class PadAccelLead:
    """The pad's horizontal acceleration led by ``lead_s`` (issue 13, beam seas): ``lead_s`` times its
    rate of change, the difference quotient of the fed-forward accelerations between ticks
    low-passed over :data:`JERK_FILTER_S` (``j <- j + k (da/dt - j)``, ``k = dt / (tau + dt)``); zero
    without a pad acceleration (the deck source gives none, or the deck is not live), restarted by a
    gap over :data:`~companion.deck_source.MAX_EXTRAPOLATION_S`."""

    def __init__(self, lead_s: float, batch: int) -> None:
        self.lead_s = float(lead_s)
        self.jerk_m_s3 = np.zeros((int(batch), 2))
        self._a = np.full((int(batch), 2), np.nan)
        self._t: float | None = None

    def update(self, t_s: float, pad_accel_ned_m_s2: Any, live: np.ndarray | None = None) -> None:
        """The fed-forward accelerations (B, 3) at ``t_s`` (None: none at all, a restart); ``live``
        (B,): the members whose pad is live, the others restart (no feed-forward: the frozen pad)."""
        if pad_accel_ned_m_s2 is None:
            self.jerk_m_s3[:] = 0.0
            self._a[:] = np.nan
            self._t = None
            return
        a = np.asarray(pad_accel_ned_m_s2, dtype=float).reshape(self._a.shape[0], 3)[:, :2]
        if live is not None and not live.all():
            a = np.where(live[:, None], a, np.nan)  # a NaN rate: zero, and the next one starts afresh
        t0, self._t = self._t, t_s
        if t0 is not None and t_s == t0:
            return
        if t0 is not None and 0.0 < t_s - t0 <= MAX_EXTRAPOLATION_S:
            dt = t_s - t0
            raw = (a - self._a) / dt
            k = dt / (JERK_FILTER_S + dt)
            ok = np.isfinite(raw)
            self.jerk_m_s3 = np.where(ok, self.jerk_m_s3 + k * (np.where(ok, raw, 0.0) - self.jerk_m_s3), 0.0)
        else:
            self.jerk_m_s3[:] = 0.0
        self._a = a.copy()

    @property
    def accel_m_s2(self) -> np.ndarray:
        """The lead's share of the feed-forward (B, 2): ``lead_s`` times the low-passed rate."""
        out: np.ndarray = self.lead_s * self.jerk_m_s3
        return out


class ShipSide:
    """What the procedure does for a ship underway (issue 13): the heading turned toward the
    ship's, and the approach from the stern sector. :meth:`make` gives None when the profile
    asks for neither (the paper's)."""

    def __init__(self, profile: Any, batch: int) -> None:
        self.align_rate_deg_s = float(getattr(profile, "align_heading_rate_deg_s", 0.0))
        self._align_t: float | None = None
        self.approach = SternApproach(profile, batch) if getattr(profile, "approach_distance_m", 0.0) > 0.0 else None
        lead = float(getattr(profile, "pad_accel_lead_s", 0.0))
        self.lead = PadAccelLead(lead, batch) if lead > 0.0 else None

    @classmethod
    def make(cls, profile: Any, batch: int) -> ShipSide | None:
        if any(getattr(profile, k, 0.0) > 0.0 for k in ("align_heading_rate_deg_s", "approach_distance_m",
                                                        "pad_accel_lead_s")):
            return cls(profile, batch)
        return None

    def observe(self, proc: Any, t_s: float, meas: Any) -> None:
        """Each reference: the pad acceleration's rate (the lead), turn the held heading (CLIMB,
        TRACK) and track the ship's heading."""
        if self.lead is not None:
            self.lead.update(t_s, meas.pad_accel_ned_m_s2, _LIVE[proc.codes])
        q = meas.pad_q_ned_to_frd
        if q is None:
            return
        if self.align_rate_deg_s > 0.0:
            proc.yaw_hold, self._align_t = align_heading(proc.yaw_hold, _ALIGNING[proc.codes], q, t_s,
                                                         self._align_t, self.align_rate_deg_s)
        if self.approach is not None:
            yaw = frames.yaw_of(np.asarray(q, dtype=float).reshape(proc.b, 4))
            self.approach.heading.update(t_s, np.asarray(yaw, dtype=float))

    def enter(self, proc: Any, i: int, phase: Phase, t_s: float, meas: Any, deck_ok: bool) -> None:
        """Member ``i`` enters ``phase``: CLIMB of the first attempt with fresh deck data plans the
        approach (the procedure's transfer timer then carries it), TRACK and the later phases keep
        it, any other entry (a wave-off, a link loss, a later CLIMB) ends it."""
        ap = self.approach
        if ap is None or phase in _KEEPS:
            return
        ap.active[i] = False
        if phase is not Phase.CLIMB or int(proc.attempts[i]) != 1 or not deck_ok:
            return
        b = proc.b
        if math.isnan(float(ap.heading.psi_rad[i])) and meas.pad_q_ned_to_frd is not None:
            # the procedure's deck before CLIMB is the frozen one (no attitude): start from this one's
            yaw = np.asarray(frames.yaw_of(np.asarray(meas.pad_q_ned_to_frd, dtype=float).reshape(b, 4)), dtype=float)
            ap.heading.psi_rad[i] = yaw[i]
            ap.heading.rate_rad_s[i] = 0.0
        pos = np.asarray(meas.pos_ned_m, dtype=float).reshape(b, 3)[i]
        pad = np.asarray(meas.pad_pos_ned_m, dtype=float).reshape(b, 3)[i]
        rel = pos[:2] - pad[:2]
        dur = ap.plan(i, t_s, rel, float(proc.yaw_hold[i]))
        if dur is not None:
            proc.transfer_t0[i] = t_s
            proc.transfer_dur[i] = dur
            proc.transfer_off0[i] = rel

    def offsets(self, t_s: float, has_transfer: np.ndarray, off: np.ndarray, off_v: np.ndarray,
                off_a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The lateral offsets (B, 2): the approach's path where it is flown (and the procedure's
        transfer timer runs), the given ones elsewhere; the lead of the pad's acceleration added to
        the acceleration (the law feeds the offset's and the pad's acceleration forward as one)."""
        ap = self.approach
        if ap is not None:
            m = ap.active & np.asarray(has_transfer, dtype=bool)
            if m.any():
                o, ov, oa = ap.offsets(t_s)
                mm = m[:, None]
                off, off_v, off_a = np.where(mm, o, off), np.where(mm, ov, off_v), np.where(mm, oa, off_a)
        if self.lead is not None:
            off_a = off_a + self.lead.accel_m_s2
        return off, off_v, off_a

    def offsets_one(self, t_s: float, vals: tuple[float, ...], transfer_t0_s: float, code: int) -> tuple[float, ...]:
        """:meth:`offsets` at B = 1 in floats ``(o_n, o_e, ov_n, ov_e, oa_n, oa_e)``; the transfer
        timer runs where ``transfer_t0_s`` is set outside the pre-flight phases (phase ``code``)."""
        ap = self.approach
        if ap is not None and bool(ap.active[0]) and not math.isnan(transfer_t0_s) and not _PREFLIGHT_TRANSFER_OFF[code]:
            o, ov, oa = ap.offsets(t_s)
            vals = (float(o[0, 0]), float(o[0, 1]), float(ov[0, 0]), float(ov[0, 1]), float(oa[0, 0]), float(oa[0, 1]))
        if self.lead is not None:
            la = self.lead.accel_m_s2
            vals = (*vals[:4], vals[4] + float(la[0, 0]), vals[5] + float(la[0, 1]))
        return vals

__all__ = ["HEADING_LOOP_RAD_S", "JERK_FILTER_S", "PadAccelLead", "ShipHeading", "ShipSide", "SternApproach", "approach_point_ship", "ned_to_ship",
           "ship_to_ned", "wrap"]
