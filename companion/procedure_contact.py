"""The landing procedure's contact observer: the pad's push and the height above the pad.

:class:`ContactObserver` is the part of :class:`companion.procedure.LandingProcedure` that, after
each command, updates the contact observer, the ellipsoid timer and the climb's completion
(:meth:`ContactObserver.accumulate`): the low-passed push ``h_ddot - (T c / m - g - i)`` of the
previous command and the low-passed height of the vehicle above the live pad, in DESCEND; contact
when the height is inside the zone and the push above ``touchdown_force_m_s2``.

The zone is ``touchdown_height_m + touchdown_height_bias_m`` above the pad. The second term (0 by
default, the paper's detector) is the vertical error of the autopilot's own position estimate,
which the deck's data (in the same local frame) cannot remove: PX4's estimate is biased by about
0.2 m (docs/world.md, "Estimator error"), so a vehicle resting on the pad can be reported 0.15-0.45 m
above its contact height, outside the paper's 0.25 m zone, and the landing then never ends
(docs/control.md section 10, "Contact with a biased height"). The push threshold is unchanged: in
free flight the push stays under 0.5 m/s^2 at sea state 6, and a resting vehicle's exceeds 2 m/s^2.

numpy only; B = 1 on plain floats (:meth:`ContactObserver._accumulate_one`, the same operations
as the array code, which the tests hold it equal to).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.constants import GRAVITY_M_S2
from companion.control.law import Command, Measurement
from companion.procedure_math import _CLIMBING, _CODE, _DESCEND, _TOUCHDOWN
from companion.statemachine import Phase


class ContactObserver:
    """Mixin of :class:`companion.procedure.LandingProcedure`: the state below is its own (set in
    its ``__init__``); this class only updates it."""

    p: Any
    vehicle: Any
    b: int
    codes: NDArray[np.int8]
    td: Any
    law: Any
    track_t0: np.ndarray
    _descent: Any
    single_path: bool
    climb: np.ndarray
    climb_done: np.ndarray
    contact_s: np.ndarray
    v_excess_s: np.ndarray
    last_v_noise: np.ndarray
    _prev_vz: np.ndarray
    _prev_thrust: np.ndarray
    _prev_tilt: np.ndarray
    _prev_integral: np.ndarray
    _push_f: np.ndarray
    _rel_h_f: np.ndarray

    def accumulate(self, t: float, dt: float, meas: Measurement, cmd: Command, live: np.ndarray) -> None:
        """After a command: the contact observer, the ellipsoid timer, the climb's completion.

        Contact: in DESCEND the low-passed height above the live pad is at most ``touchdown_height_m +
        touchdown_height_bias_m`` and the low-passed push ``h_ddot - (T c / m - g - i)`` of the previous command (h_ddot from vz;
        i: the integral action's share, ``law.state.heave_integral_m_s2``, an offset the vehicle does
        not feel such as a wrong hover parameter; 0 without) at least ``touchdown_force_m_s2``; filters
        ``x <- x + k (x_new - x)``, k = min(1, dt / tau). B = 1: :meth:`_accumulate_one`, floats."""
        hi = getattr(getattr(self.law, "state", None), "heave_integral_m_s2", 0.0)  # law: enter()'s
        if self.td is not None:  # the touchdown rule: wait in the hold, commit
            self.td.step(t, dt, self.codes == _DESCEND, t - self.track_t0, self._descent, cmd.e1_m, cmd.e2_m_s, self._push_f, hi)
        if self.b == 1 and self.single_path:
            self._accumulate_one(t, dt, meas, cmd, live, float(np.ravel(hi)[0]))
            return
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
                    push = h_ddot - (self._prev_thrust * self._prev_tilt / self.vehicle.mass_kg - GRAVITY_M_S2 - self._prev_integral)
                    first = upd & np.isnan(self._push_f)
                    self._push_f = np.where(first, push,
                                            np.where(upd, self._push_f + k * (push - self._push_f), self._push_f))
        self._prev_vz = vz.copy()
        td = c == _CODE[Phase.TOUCHDOWN]
        self._prev_thrust = np.where(td, np.nan, np.asarray(cmd.thrust_n, dtype=float).reshape(b))
        self._prev_tilt = np.asarray(cmd.tilt_cos, dtype=float).reshape(b).copy()
        self._prev_integral = np.broadcast_to(np.asarray(hi, dtype=float), (b,)).copy()
        zone = desc & np.isfinite(rel_h)
        with np.errstate(invalid="ignore"):
            self._rel_h_f = np.where(zone, np.where(np.isnan(self._rel_h_f), rel_h,
                                                    self._rel_h_f + k * (rel_h - self._rel_h_f)), np.nan)
            contact = (self._rel_h_f <= p.touchdown_height_m + p.touchdown_height_bias_m) & (self._push_f >= p.touchdown_force_m_s2)
        self.contact_s = np.where(contact, self.contact_s + dt, 0.0)
        self.v_excess_s = np.where(desc & (v > 1.0 + p.wave_off_v_margin), self.v_excess_s + dt, 0.0)
        climbing = _CLIMBING[c] & ~np.isnan(self.climb[:, 0])
        if climbing.any():
            tc = t - self.climb[:, 0]
            dur = self.climb[:, 1]
            done = (tc >= dur) & ((np.abs(e1) <= p.climb_tolerance_m) | (tc >= dur + p.climb_timeout_s))
            self.climb_done = np.where(climbing, done, self.climb_done)
        self.last_v_noise = v.copy()

    def _accumulate_one(self, t: float, dt: float, meas: Measurement, cmd: Command, live: np.ndarray, i_m_s2: float) -> None:
        """:meth:`accumulate` at B = 1 in floats (the same operations)."""
        p = self.p
        c = int(self.codes[0])
        pos_z = float(np.ravel(meas.pos_ned_m)[2])
        vz = float(np.ravel(meas.vel_ned_m_s)[2])
        pad_z = float(np.ravel(meas.pad_pos_ned_m)[2])
        live0 = bool(np.ravel(live)[0])
        e1 = float(np.ravel(cmd.e1_m)[0])
        v = float(np.ravel(cmd.v_noise)[0])
        rel_h = pad_z - pos_z if live0 else math.inf
        desc = c == _DESCEND
        k = 1.0 if p.touchdown_filter_s <= 0 else min(1.0, dt / p.touchdown_filter_s)
        if dt > 0:
            pvz, pth = float(self._prev_vz[0]), float(self._prev_thrust[0])
            if not (math.isnan(pvz) or math.isnan(pth)):
                h_ddot = -(vz - pvz) / dt
                push = h_ddot - (pth * float(self._prev_tilt[0]) / self.vehicle.mass_kg - GRAVITY_M_S2 - float(self._prev_integral[0]))
                push_f = float(self._push_f[0])
                self._push_f[0] = push if math.isnan(push_f) else push_f + k * (push - push_f)
        self._prev_vz[0] = vz
        self._prev_thrust[0] = math.nan if c == _TOUCHDOWN else float(np.ravel(cmd.thrust_n)[0])
        self._prev_tilt[0] = float(np.ravel(cmd.tilt_cos)[0])
        self._prev_integral[0] = i_m_s2
        if desc and math.isfinite(rel_h):
            rf = float(self._rel_h_f[0])
            rf = rel_h if math.isnan(rf) else rf + k * (rel_h - rf)
        else:
            rf = math.nan
        self._rel_h_f[0] = rf
        push_f = float(self._push_f[0])
        contact = rf <= p.touchdown_height_m + p.touchdown_height_bias_m and push_f >= p.touchdown_force_m_s2
        self.contact_s[0] = float(self.contact_s[0]) + dt if contact else 0.0
        self.v_excess_s[0] = float(self.v_excess_s[0]) + dt if desc and v > 1.0 + p.wave_off_v_margin else 0.0
        t0 = float(self.climb[0, 0])
        if _CLIMBING[c] and not math.isnan(t0):
            tc = t - t0
            dur = float(self.climb[0, 1])
            self.climb_done[0] = tc >= dur and (abs(e1) <= p.climb_tolerance_m or tc >= dur + p.climb_timeout_s)
        self.last_v_noise[0] = v
