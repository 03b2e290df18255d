"""The landing procedure's per-tick bookkeeping, link-free and batch-capable.

One :class:`LandingProcedure` holds, for B landings at once (state of shape ``(B,)``; the
``companion`` daemon runs B = 1, ``tools.campaign`` B = N), everything the landing needs
between the controller (:class:`companion.control.law.LandingController`) and the state machine
(:func:`companion.statemachine.transition`) that is not the MAVLink link:

* the deck the controller flies on (:meth:`measurement`): the live deck in CLIMB, TRACK, DESCEND,
  TOUCHDOWN and WAVE_OFF while its data are fresh, else the frozen mean pad (low-passed deck height,
  :meth:`update_deck_mean`: ``d <- d + (d_s - d) min(1, dt / tau)``);
* the reference per phase (:meth:`reference`): CLIMB / WAVE_OFF the smooth climb from the entry height
  and rate above the deck to the hover (safe) height over ``climb_duration_s`` (a wave-off climbs above
  the live deck while its data are fresh, so that a vehicle that followed a falling deck climbs away
  from it when it comes back up; above the frozen mean deck only when they are stale); TRACK, DESCEND,
  TOUCHDOWN the sigmoid descent of eq. 33 (H0, Hf, t0 = the track duration, dt) followed by the final
  sink; HOLD the safe height; before the companion flies (and in the terminal phases) the height and
  place held at STREAM; the lateral transfer (a quintic from the entry offset to the pad, or the
  approach from the stern sector, :mod:`companion.approach`) on top; the yaw held;
* the timers the state machine reads (:meth:`accumulate`, :meth:`update_invalid`,
  :meth:`inputs`): invalid-input time, the contact observer (low-passed height above the pad
  inside the touchdown zone and the pad's push, ``h_ddot - (T c / m - g)``), the time outside
  the certified ellipsoid (V > 1 + margin), the climb's completion, the track time and the
  attraction time of eq. 28 taken at TRACK entry;
* the phase-entry set-up (:meth:`enter`): climb, transfer, track, wave-off, link loss.

numpy only: no MAVLink, no I/O, no logging of per-tick data. Missing data are NaN (a
measurement's pad when no deck was ever received, its position when no telemetry).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from companion import frames
from companion.approach import ShipSide
from companion.control import reference as refs
from companion.control import touchdown as tdr
from companion.control.law import Measurement, Reference
from companion.procedure_contact import ContactObserver
from companion.procedure_math import (
    _CLIMBING,
    _CODE,
    _HOLD,
    _LIVE,
    _PREFLIGHT_TRANSFER_OFF,
    _TOUCHDOWN,
    _TRACKING,
    PHASES,
    _deck_mean_one,
    _descent_one,
    _mask,
    _quintic_one,
)
from companion.statemachine import Phase

if TYPE_CHECKING:
    from companion.control._num import Array

    def _f64(x: Any, /) -> Array:
        """``np.float64``: a numpy scalar for an unbatched Reference's 0-d array (:func:`companion.control._num.arr`)."""
        ...
else:
    _f64 = np.float64

class LandingProcedure(ContactObserver):
    """The landing procedure of B landings (see the module notes); ``profile`` a
    :class:`companion.profile.LandingProfile`, ``vehicle`` a :class:`companion.params.VehicleParams`."""

    def __init__(self, profile: Any, vehicle: Any, batch: int = 1, phase: Phase = Phase.WAIT_LINK) -> None:
        self.p = profile
        self.vehicle = vehicle
        self.b = b = int(batch)
        self.phase: list[Phase] = [phase] * b
        self.codes = np.full(b, _CODE[phase], dtype=np.int8)
        self.attempts = np.zeros(b, dtype=np.int64)
        self.wave_offs = np.zeros(b, dtype=np.int64)
        self.deck_mean = np.full(b, np.nan)
        self.deck_mean_t = np.full(b, np.nan)
        self.pad_xy = np.full((b, 2), np.nan)
        self.hold_pos = np.full((b, 3), np.nan)
        self.yaw_hold = np.full(b, np.nan)
        self.ship = ShipSide.make(profile, b)  # issue 13: heading to the ship's, the approach, the accel lead (approach.py)
        self.climb = np.full((b, 5), np.nan)  # t0, T, H0, rate0, H1
        self.climb_done = np.zeros(b, dtype=bool)
        self.transfer_t0 = np.full(b, np.nan)
        self.transfer_dur = np.ones(b)
        self.transfer_off0 = np.zeros((b, 2))
        self.track_t0 = np.full(b, np.nan)
        self.track_duration = np.full(b, float(profile.track_duration_s))
        self._descent: refs.LandingDescent | None = None  # eq. 33 + sink for track_duration, built once
        self.attraction_s = np.zeros(b)
        self.invalid_s = np.zeros(b)
        self.contact_s = np.zeros(b)
        self.v_excess_s = np.zeros(b)
        self.last_v_noise = np.zeros(b)
        self._prev_vz = np.full(b, np.nan)
        self._prev_thrust = np.full(b, np.nan)
        self._prev_tilt = np.ones(b)
        self._prev_integral = np.zeros(b)  # the integral action's share of the previous command (m/s^2)
        self.law: Any = None  # the controller of the last enter(): its integral feeds the contact detector
        self._push_f = np.full(b, np.nan)
        self._rel_h_f = np.full(b, np.nan)
        self.td = (tdr.TouchdownProcedure(tdr.TouchdownParams.from_profile(profile, vehicle), b)
                   if getattr(profile, "touchdown_rule", "sink") == "predicted" else None)

    # -- phase masks ------------------------------------------------------------------------------
    def in_phase(self, *phases: Phase) -> np.ndarray:
        """Members in one of ``phases``, shape (B,)."""
        return _mask(*phases)[self.codes]

    def set_phase(self, i: int, phase: Phase) -> None:
        """Set member ``i``'s phase without any entry set-up (see :meth:`enter`)."""
        self.phase[i] = phase
        self.codes[i] = _CODE[phase]

    # -- deck ---------------------------------------------------------------------------------------
    def update_deck_mean(self, t: float, pad_pos_ned_m: np.ndarray, deck_ok: np.ndarray) -> None:
        """Low-pass the deck height where the deck data are fresh: d_s = -z_pad - pad_above_deck,
        d <- d_s at first, then d + (d_s - d) min(1, dt / tau), dt clipped to [0, 1] s."""
        if self.td is not None:  # the deck predictor's samples (companion.control.touchdown)
            self.td.feed(t, np.asarray(pad_pos_ned_m, dtype=float).reshape(self.b, 3)[:, 2], deck_ok)
        if self.b == 1 and self.single_path:
            _deck_mean_one(self, t, pad_pos_ned_m, deck_ok)
            return
        ok = np.asarray(deck_ok, dtype=bool)
        if not ok.any():
            return
        pad = np.asarray(pad_pos_ned_m, dtype=float).reshape(self.b, 3)
        ds = -pad[:, 2] - self.p.pad_above_deck_m
        new = np.isnan(self.deck_mean)
        dt = np.clip(t - np.where(new, t, self.deck_mean_t), 0.0, 1.0)
        gain = np.minimum(1.0, dt / self.p.deck_mean_time_constant_s)
        mean = np.where(new, ds, self.deck_mean + (ds - self.deck_mean) * gain)
        self.deck_mean = np.where(ok, mean, self.deck_mean)
        self.deck_mean_t = np.where(ok, t, self.deck_mean_t)
        self.pad_xy = np.where(ok[:, None], pad[:, :2], self.pad_xy)

    def frozen_pad(self) -> tuple[np.ndarray, np.ndarray]:
        """The frozen pad (B, 3) at the mean deck (0 before any deck) and its zero velocity; its
        north-east at the last fresh pad, else the held position, else the origin."""
        d_mean = np.where(np.isnan(self.deck_mean), 0.0, self.deck_mean)
        xy = np.where(np.isnan(self.pad_xy), np.where(np.isnan(self.hold_pos[:, :2]), 0.0, self.hold_pos[:, :2]),
                      self.pad_xy)
        pad = np.concatenate([xy, -(d_mean + self.p.pad_above_deck_m)[:, None]], axis=1)
        return pad, np.zeros((self.b, 3))

    def live(self, deck_ok: np.ndarray) -> np.ndarray:
        """Members flying on the live deck: a live-deck phase and fresh deck data."""
        live: np.ndarray = _LIVE[self.codes] & np.asarray(deck_ok, dtype=bool).reshape(self.b)
        return live

    def measurement(self, meas: Measurement, deck_ok: np.ndarray) -> tuple[Measurement, np.ndarray]:
        """The controller's measurement (the live pad, or the frozen one) and the live mask."""
        live = self.live(deck_ok)
        if live.all():
            return meas, live
        fpad, fvel = self.frozen_pad()
        pad = np.where(live[:, None], np.asarray(meas.pad_pos_ned_m, dtype=float).reshape(self.b, 3), fpad)
        pad_v = np.where(live[:, None], np.asarray(meas.pad_vel_ned_m_s, dtype=float).reshape(self.b, 3), fvel)
        shape = np.shape(meas.pad_pos_ned_m)
        return Measurement(meas.pos_ned_m, meas.vel_ned_m_s, meas.q_ned_to_frd, pad.reshape(shape),
                           pad_v.reshape(shape)), live

    # -- references ---------------------------------------------------------------------------------
    def hold_yaw(self, q_ned_to_frd: np.ndarray) -> None:
        """Hold the current yaw where none is held yet."""
        if not np.isnan(self.yaw_hold).any():
            return  # all held (every tick after the first): nothing to compute
        yaw = np.asarray(frames.yaw_of(np.asarray(q_ned_to_frd, dtype=float).reshape(self.b, 4)), dtype=float)
        self.yaw_hold = np.where(np.isnan(self.yaw_hold), yaw, self.yaw_hold)

    def reference(self, t: float, meas: Measurement) -> Reference:
        """The phase's reference (see the module notes); ``meas`` is :meth:`measurement`'s.
        Shapes follow ``meas`` (B = 1 with unbatched arrays gives scalars; that case, the
        daemon's, goes through :meth:`_reference_one` in plain floats, this array code being the
        reference)."""
        if self.ship is not None:  # issue 13: the held heading turned to the ship's; the ship's heading tracked
            self.ship.observe(self, t, meas)
        if self.b == 1 and self.single_path and np.ndim(meas.pos_ned_m) == 1:
            return self._reference_one(t, meas)
        p = self.p
        b = self.b
        c = self.codes
        pos = np.asarray(meas.pos_ned_m, dtype=float).reshape(b, 3)
        pad = np.asarray(meas.pad_pos_ned_m, dtype=float).reshape(b, 3)
        track = _TRACKING[c] & ~np.isnan(self.track_t0)
        climb = _CLIMBING[c] & ~np.isnan(self.climb[:, 0])
        hold = c == _CODE[Phase.HOLD]
        other = ~(track | climb | hold)
        # the lateral transfer; over the pad (t - t0 >= T): no offset any more
        over = ~np.isnan(self.transfer_t0) & (t - self.transfer_t0 >= self.transfer_dur)
        self.transfer_t0 = np.where(over, np.nan, self.transfer_t0)
        has_tr = ~np.isnan(self.transfer_t0) & ~_PREFLIGHT_TRANSFER_OFF[c]
        off = np.zeros((b, 2))
        off_v = np.zeros((b, 2))
        off_a = np.zeros((b, 2))
        if has_tr.any():
            tt = np.where(has_tr, t - self.transfer_t0, 0.0)[:, None]
            z2 = np.zeros((b, 2))
            o, ov, oa = refs.quintic(tt, self.transfer_dur[:, None], self.transfer_off0, z2, z2, z2)
            off = np.where(has_tr[:, None], o, 0.0)
            off_v = np.where(has_tr[:, None], ov, 0.0)
            off_a = np.where(has_tr[:, None], oa, 0.0)
        if self.ship is not None:  # the approach from the stern sector (its path for the transfer's), the pad's accel led
            off, off_v, off_a = self.ship.offsets(t, has_tr, off, off_v, off_a)
        h = np.full(b, float(p.safe_height_m))
        hr = np.zeros(b)
        ha = np.zeros(b)
        if track.any():
            s = self._landing_descent()(np.where(track, t - self.track_t0, 0.0))
            h, hr, ha = (np.where(track, s.height_m, h), np.where(track, s.rate_m_s, hr),
                         np.where(track, s.accel_m_s2, ha))
            if self.td is not None:  # the hold and the committed sink after t_c
                h, hr, ha = self.td.reference(t - self.track_t0, track, h, hr, ha, self._landing_descent())
        if climb.any():
            cl = np.where(np.isnan(self.climb), 1.0, self.climb)
            q = refs.smooth_climb(t - cl[:, 0], cl[:, 1], cl[:, 2], cl[:, 3], cl[:, 4])
            h, hr, ha = (np.where(climb, q.height_m, h), np.where(climb, q.rate_m_s, hr),
                         np.where(climb, q.accel_m_s2, ha))
        if other.any():
            # before the companion flies (and once it no longer does): the height and place held
            # where streaming began, relative to the (frozen) deck
            hp = np.where(np.isnan(self.hold_pos), pos, self.hold_pos)
            deck = -pad[:, 2] - p.pad_above_deck_m
            h = np.where(other, -hp[:, 2] - deck, h)
            hr = np.where(other, 0.0, hr)
            ha = np.where(other, 0.0, ha)
            off = np.where(other[:, None], hp[:, :2] - pad[:, :2], off)
            off_v = np.where(other[:, None], 0.0, off_v)
            off_a = np.where(other[:, None], 0.0, off_a)
        idle = c == _CODE[Phase.TOUCHDOWN]
        yaw = np.where(np.isnan(self.yaw_hold), 0.0, self.yaw_hold)
        if np.ndim(meas.pos_ned_m) == 1:  # one landing, unbatched
            return Reference(_f64(h[0]), _f64(hr[0]), _f64(ha[0]), _f64(yaw[0]),
                             off[0], off_v[0], off_a[0], bool(idle[0]))
        return Reference(h, hr, ha, yaw, off, off_v, off_a, idle)

    def _reference_one(self, t: float, meas: Measurement) -> Reference:
        """:meth:`reference` at B = 1 with an unbatched measurement, in floats (the same
        operations: :func:`_quintic_one`, :func:`_descent_one`)."""
        p = self.p
        c = int(self.codes[0])
        pos = np.asarray(meas.pos_ned_m, dtype=float).tolist()
        pad = np.asarray(meas.pad_pos_ned_m, dtype=float).tolist()
        track = bool(_TRACKING[c]) and not math.isnan(float(self.track_t0[0]))
        climb = bool(_CLIMBING[c]) and not math.isnan(float(self.climb[0, 0]))
        hold = c == _HOLD
        other = not (track or climb or hold)
        tr_t0 = float(self.transfer_t0[0])
        tr_dur = float(self.transfer_dur[0])
        if not math.isnan(tr_t0) and t - tr_t0 >= tr_dur:
            self.transfer_t0[0] = tr_t0 = math.nan
        o_n = o_e = ov_n = ov_e = oa_n = oa_e = 0.0
        if not math.isnan(tr_t0) and not _PREFLIGHT_TRANSFER_OFF[c]:
            tt = t - tr_t0
            o0n, o0e = self.transfer_off0[0].tolist()
            o_n, ov_n, oa_n = _quintic_one(tt, tr_dur, o0n, 0.0, 0.0, 0.0)
            o_e, ov_e, oa_e = _quintic_one(tt, tr_dur, o0e, 0.0, 0.0, 0.0)
        if self.ship is not None:  # the approach from the stern sector, the pad's acceleration led (as in reference())
            o_n, o_e, ov_n, ov_e, oa_n, oa_e = self.ship.offsets_one(t, (o_n, o_e, ov_n, ov_e, oa_n, oa_e), tr_t0, c)
        h, hr, ha = float(p.safe_height_m), 0.0, 0.0
        if track:
            h, hr, ha = _descent_one(self._landing_descent(), t - float(self.track_t0[0]))
            if self.td is not None:
                h, hr, ha = self.td.reference_one(t - float(self.track_t0[0]), h, hr, ha, self._landing_descent())
        if climb:
            cl = [1.0 if math.isnan(v) else v for v in self.climb[0].tolist()]
            h, hr, ha = _quintic_one(t - cl[0], cl[1], cl[2], cl[3], 0.0, cl[4])
        if other:
            hp = [x if math.isnan(y) else y for x, y in zip(pos, self.hold_pos[0].tolist(), strict=True)]
            deck = -pad[2] - p.pad_above_deck_m
            h, hr, ha = -hp[2] - deck, 0.0, 0.0
            o_n, o_e = hp[0] - pad[0], hp[1] - pad[1]
            ov_n = ov_e = oa_n = oa_e = 0.0
        yaw = float(self.yaw_hold[0])
        return Reference(_f64(h), _f64(hr), _f64(ha), _f64(0.0 if math.isnan(yaw) else yaw),
                         np.array([o_n, o_e]), np.array([ov_n, ov_e]), np.array([oa_n, oa_e]), c == _TOUCHDOWN)

    # -- timers -------------------------------------------------------------------------------------
    def update_invalid(self, valid: np.ndarray, dt: float) -> None:
        """Time with invalid input (no fresh attitude, or a non-finite command): 0 when valid."""
        if self.b == 1 and self.single_path:
            self.invalid_s[0] = 0.0 if bool(np.ravel(valid)[0]) else float(self.invalid_s[0]) + dt
            return
        v = np.asarray(valid, dtype=bool).reshape(self.b)
        self.invalid_s = np.where(v, 0.0, self.invalid_s + dt)

    single_path = True
    """B = 1 through the plain-float methods (:meth:`_accumulate_one`, :meth:`_reference_one`);
    False: the array code, the reference, which the tests compare them with."""

    def inputs(self, i: int, t: float) -> dict[str, Any]:
        """The procedure's fields of :class:`companion.statemachine.Inputs` for member ``i``."""
        tt = float(self.track_t0[i])
        tracking = not math.isnan(tt)
        return {"invalid_s": float(self.invalid_s[i]), "climb_done": bool(self.climb_done[i]),
                "track_time_s": (t - tt) if tracking else 0.0, "track_duration_s": float(self.track_duration[i]),
                "attracted": tracking and t - tt >= float(self.attraction_s[i]),
                "v_noise": float(self.last_v_noise[i]), "v_excess_s": float(self.v_excess_s[i]),
                "contact_s": float(self.contact_s[i]), "attempts": max(int(self.attempts[i]), 1),
                **(self.td.inputs(i) if self.td is not None else {})}

    # -- phase entry ----------------------------------------------------------------------------------
    def enter(self, i: int, phase: Phase, t: float, meas: Measurement, deck_ok: bool, controller: Any) -> None:
        """Member ``i`` enters ``phase`` at ``t``: its set-up. ``meas`` is the raw measurement
        (the received deck, NaN where missing), ``deck_ok`` whether its deck data are fresh,
        ``controller`` the law whose ``monitor.attraction_time_s`` gives eq. 28's time."""
        self.set_phase(i, phase)
        self.law = controller
        p = self.p
        if self.td is not None and phase in (Phase.CLIMB, Phase.TRACK, Phase.WAVE_OFF, Phase.LINK_LOST):
            self.td.restart(i, tdr.law_gains(controller) if phase is Phase.TRACK else None)
        if phase is Phase.CLIMB:
            self.attempts[i] += 1
            self._start_climb(i, t, p.hover_height_m, meas, live=bool(deck_ok))
            self._start_transfer(i, t, meas, live=bool(deck_ok))
        elif phase is Phase.TRACK:
            self.track_t0[i] = t
            base = p.track_duration_s if self.attempts[i] <= 1 else p.retry_track_duration_s
            # the descent waits for the lateral transfer to end (over the pad) and settle
            left = float(self.transfer_t0[i] + self.transfer_dur[i] - t) if not math.isnan(self.transfer_t0[i]) else 0.0
            self.track_duration[i] = max(base, left + p.transfer_settle_s) if left > 0.0 else base
            self._descent = None  # its t0 may have changed
            e0 = np.nan_to_num(self.track_error(i, meas), nan=0.0)
            self.attraction_s[i] = float(controller.monitor.attraction_time_s(e0))
        elif phase is Phase.WAVE_OFF:
            self.wave_offs[i] += 1
            self.track_t0[i] = np.nan
            # above the live deck while its data are fresh (the controller flies on it too),
            # else above the frozen mean deck
            self._start_climb(i, t, p.safe_height_m, meas, live=bool(deck_ok))
            self._start_transfer(i, t, meas, live=bool(deck_ok))
        elif phase is Phase.LINK_LOST:
            self.track_t0[i] = np.nan
            self.climb[i] = np.nan
            self.transfer_t0[i] = np.nan
        if self.ship is not None:  # the approach from the stern sector: planned at CLIMB, ended by a wave-off, link loss
            self.ship.enter(self, i, phase, t, meas, bool(deck_ok))

    def _landing_descent(self) -> refs.LandingDescent:
        """The descent reference of every member (eq. 33 with t0 = its tracking time, then the
        sink), built when a member enters TRACK and evaluated at every tick."""
        if self._descent is None:
            p = self.p
            self._descent = refs.LandingDescent(p.hover_height_m, p.final_height_m, self.track_duration.copy(),
                                                p.descent_duration_s, p.pad_above_deck_m + p.final_sink_height_m,
                                                p.final_sink_rate_m_s, p.final_sink_accel_m_s2)
        return self._descent

    def track_error(self, i: int, meas: Measurement) -> np.ndarray:
        """(e1, e2) of member ``i`` against the descent's start (eq. 33 at t = 0), on the raw deck."""
        p = self.p
        pos, vel, pad, pad_v = self._member(i, meas)
        h = refs.sigmoid_descent(0.0, p.hover_height_m, p.final_height_m, float(self.track_duration[i]),
                                 p.descent_duration_s)
        ds = -pad[2] - p.pad_above_deck_m
        return np.array([-pos[2] - ds - float(h.height_m), -vel[2] + pad_v[2] - float(h.rate_m_s)])

    def _member(self, i: int, meas: Measurement) -> tuple[np.ndarray, ...]:
        b = self.b
        return tuple(np.asarray(x, dtype=float).reshape(b, 3)[i]
                     for x in (meas.pos_ned_m, meas.vel_ned_m_s, meas.pad_pos_ned_m, meas.pad_vel_ned_m_s))

    def _start_climb(self, i: int, t: float, target_h: float, meas: Measurement, live: bool) -> None:
        """Climb from the entry height and rate above the deck (live, else the frozen mean)."""
        p = self.p
        pos, vel, pad, pad_v = self._member(i, meas)
        if np.isnan(pos).any():
            return
        if live:
            ds = -pad[2] - p.pad_above_deck_m
            dsdot = -pad_v[2]
        else:
            ds = 0.0 if math.isnan(self.deck_mean[i]) else float(self.deck_mean[i])
            dsdot = 0.0
        h0 = -pos[2] - ds
        r0 = -vel[2] - dsdot
        dur = float(refs.climb_duration_s(h0, target_h, p.climb_speed_m_s, p.climb_min_duration_s))
        self.climb[i] = (t, dur, h0, r0, float(target_h))
        self.climb_done[i] = False

    def _start_transfer(self, i: int, t: float, meas: Measurement, live: bool) -> None:
        """The lateral transfer from the entry offset to the pad (live, else the frozen pad)."""
        pos, _, pad, _ = self._member(i, meas)
        if np.isnan(pos).any():
            return
        pad_xy = pad[:2] if live else self.frozen_pad()[0][i, :2]
        off0 = pos[:2] - pad_xy
        speed = self.p.lateral_transfer_speed_m_s
        dur = float(np.hypot(*off0)) / speed if speed > 0 else 0.0
        if dur <= 1e-3:
            self.transfer_t0[i] = np.nan
            return
        self.transfer_t0[i] = t
        self.transfer_dur[i] = max(dur, 1.0)
        self.transfer_off0[i] = off0


__all__ = ["PHASES", "LandingProcedure"]
