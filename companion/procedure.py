"""The landing procedure's per-tick bookkeeping, link-free and batch-capable.

One :class:`LandingProcedure` holds, for B landings at once (state of shape ``(B,)``; the
``companion`` daemon runs B = 1, ``tools/campaign.py`` B = N), everything the landing needs
between the controller (:class:`companion.control.law.LandingController`) and the state machine
(:func:`companion.statemachine.transition`) that is not the MAVLink link:

* the deck the controller flies on (:meth:`measurement`): the live deck in CLIMB, TRACK, DESCEND,
  TOUCHDOWN and WAVE_OFF while its data are fresh, else the frozen mean pad (low-passed deck height,
  :meth:`update_deck_mean`: ``d <- d + (d_s - d) min(1, dt / tau)``);
* the reference per phase (:meth:`reference`): CLIMB / WAVE_OFF the smooth climb from the
  entry height and rate above the deck to the hover (safe) height over ``climb_duration_s`` (a
  wave-off climbs above the live deck while its data are fresh, so that a vehicle that followed a
  falling deck climbs away from it when it comes back up; above the frozen mean deck only when
  they are stale); TRACK, DESCEND,
  TOUCHDOWN the sigmoid descent of eq. 33 (H0, Hf, t0 = the track duration, dt) followed by the
  final sink; HOLD the safe height; before the companion flies (and in the terminal phases) the
  height and place held at STREAM; the lateral transfer (a quintic from the entry offset to the
  pad) on top; the yaw held;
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
from companion.constants import GRAVITY_M_S2
from companion.control import reference as refs
from companion.control.law import Command, Measurement, Reference
from companion.statemachine import Phase

if TYPE_CHECKING:
    from companion.control._num import Array

    def _f64(x: Any, /) -> Array:
        """``np.float64``: a numpy scalar stands for the 0-d array of an unbatched Reference
        (see :func:`companion.control._num.arr`)."""
        ...
else:
    _f64 = np.float64

PHASES: tuple[Phase, ...] = tuple(Phase)
"""Phase of each code in :attr:`LandingProcedure.codes` (the enum's order)."""
_CODE = {ph: i for i, ph in enumerate(PHASES)}


def _mask(*phases: Phase) -> np.ndarray:
    """A lookup table over the codes: ``_mask(...)[codes]`` is "in one of ``phases``" (B,), a
    gather (np.isin costs some 20 us a call, which the daemon's tick paid five times)."""
    m = np.zeros(len(PHASES), dtype=bool)
    m[[_CODE[p] for p in phases]] = True
    return m


_LIVE = _mask(Phase.CLIMB, Phase.TRACK, Phase.DESCEND, Phase.TOUCHDOWN, Phase.WAVE_OFF)
_TRACKING = _mask(Phase.TRACK, Phase.DESCEND, Phase.TOUCHDOWN)
_CLIMBING = _mask(Phase.CLIMB, Phase.WAVE_OFF)
_PREFLIGHT_TRANSFER_OFF = _mask(Phase.WAIT_LINK, Phase.STREAM, Phase.ENGAGE)


class LandingProcedure:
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
        self._push_f = np.full(b, np.nan)
        self._rel_h_f = np.full(b, np.nan)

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
        yaw = np.asarray(frames.yaw_of(np.asarray(q_ned_to_frd, dtype=float).reshape(self.b, 4)), dtype=float)
        self.yaw_hold = np.where(np.isnan(self.yaw_hold), yaw, self.yaw_hold)

    def reference(self, t: float, meas: Measurement) -> Reference:
        """The phase's reference (see the module notes); ``meas`` is :meth:`measurement`'s.
        Shapes follow ``meas`` (B = 1 with unbatched arrays gives scalars)."""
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
        h = np.full(b, float(p.safe_height_m))
        hr = np.zeros(b)
        ha = np.zeros(b)
        if track.any():
            s = self._landing_descent()(np.where(track, t - self.track_t0, 0.0))
            h, hr, ha = (np.where(track, s.height_m, h), np.where(track, s.rate_m_s, hr),
                         np.where(track, s.accel_m_s2, ha))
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

    # -- timers -------------------------------------------------------------------------------------
    def update_invalid(self, valid: np.ndarray, dt: float) -> None:
        """Time with invalid input (no fresh attitude, or a non-finite command): 0 when valid."""
        v = np.asarray(valid, dtype=bool).reshape(self.b)
        self.invalid_s = np.where(v, 0.0, self.invalid_s + dt)

    def accumulate(self, t: float, dt: float, meas: Measurement, cmd: Command, live: np.ndarray) -> None:
        """After a command: the contact observer, the ellipsoid timer, the climb's completion.

        Contact: the low-passed height above the pad (DESCEND, live deck) is at most
        ``touchdown_height_m`` and the low-passed push ``h_ddot - (T_prev c_prev / m - g)``
        (h_ddot from the telemetry's vz, T c the previous command's vertical thrust) is at least
        ``touchdown_force_m_s2``; both filters ``x <- x + k (x_new - x)``, k = min(1, dt / tau)."""
        p = self.p
        b = self.b
        c = self.codes
        pos = np.asarray(meas.pos_ned_m, dtype=float).reshape(b, 3)
        vel = np.asarray(meas.vel_ned_m_s, dtype=float).reshape(b, 3)
        pad = np.asarray(meas.pad_pos_ned_m, dtype=float).reshape(b, 3)
        live = np.asarray(live, dtype=bool).reshape(b)
        e1 = np.asarray(cmd.e1_m, dtype=float).reshape(b)
        v = np.asarray(cmd.v_noise, dtype=float).reshape(b)
        rel_h = np.where(live, pad[:, 2] - pos[:, 2], np.inf)
        desc = c == _CODE[Phase.DESCEND]
        k = 1.0 if p.touchdown_filter_s <= 0 else min(1.0, dt / p.touchdown_filter_s)
        vz = vel[:, 2]
        if dt > 0:
            upd = ~np.isnan(self._prev_vz) & ~np.isnan(self._prev_thrust)
            if upd.any():
                with np.errstate(invalid="ignore"):
                    h_ddot = -(vz - self._prev_vz) / dt
                    push = h_ddot - (self._prev_thrust * self._prev_tilt / self.vehicle.mass_kg - GRAVITY_M_S2)
                    first = upd & np.isnan(self._push_f)
                    self._push_f = np.where(first, push,
                                            np.where(upd, self._push_f + k * (push - self._push_f), self._push_f))
        self._prev_vz = vz.copy()
        td = c == _CODE[Phase.TOUCHDOWN]
        self._prev_thrust = np.where(td, np.nan, np.asarray(cmd.thrust_n, dtype=float).reshape(b))
        self._prev_tilt = np.asarray(cmd.tilt_cos, dtype=float).reshape(b).copy()
        zone = desc & np.isfinite(rel_h)
        with np.errstate(invalid="ignore"):
            self._rel_h_f = np.where(zone, np.where(np.isnan(self._rel_h_f), rel_h,
                                                    self._rel_h_f + k * (rel_h - self._rel_h_f)), np.nan)
            contact = (self._rel_h_f <= p.touchdown_height_m) & (self._push_f >= p.touchdown_force_m_s2)
        self.contact_s = np.where(contact, self.contact_s + dt, 0.0)
        self.v_excess_s = np.where(desc & (v > 1.0 + p.wave_off_v_margin), self.v_excess_s + dt, 0.0)
        climbing = _CLIMBING[c] & ~np.isnan(self.climb[:, 0])
        if climbing.any():
            tc = t - self.climb[:, 0]
            dur = self.climb[:, 1]
            done = (tc >= dur) & ((np.abs(e1) <= p.climb_tolerance_m) | (tc >= dur + p.climb_timeout_s))
            self.climb_done = np.where(climbing, done, self.climb_done)
        self.last_v_noise = v.copy()

    def inputs(self, i: int, t: float) -> dict[str, Any]:
        """The procedure's fields of :class:`companion.statemachine.Inputs` for member ``i``."""
        tt = float(self.track_t0[i])
        tracking = not math.isnan(tt)
        return {"invalid_s": float(self.invalid_s[i]), "climb_done": bool(self.climb_done[i]),
                "track_time_s": (t - tt) if tracking else 0.0, "track_duration_s": float(self.track_duration[i]),
                "attracted": tracking and t - tt >= float(self.attraction_s[i]),
                "v_noise": float(self.last_v_noise[i]), "v_excess_s": float(self.v_excess_s[i]),
                "contact_s": float(self.contact_s[i]), "attempts": max(int(self.attempts[i]), 1)}

    # -- phase entry ----------------------------------------------------------------------------------
    def enter(self, i: int, phase: Phase, t: float, meas: Measurement, deck_ok: bool, controller: Any) -> None:
        """Member ``i`` enters ``phase`` at ``t``: its set-up. ``meas`` is the raw measurement
        (the received deck, NaN where missing), ``deck_ok`` whether its deck data are fresh,
        ``controller`` the law whose ``monitor.attraction_time_s`` gives eq. 28's time."""
        self.set_phase(i, phase)
        p = self.p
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
