"""Contact events of the gear on the pad: touchdown, bounces, deck strikes, the sea, landed.

The contact force law (geometry, spring-damper, friction) is :mod:`sitl_bridge.gear`
(:class:`~sitl_bridge.gear.GearContact`, :class:`ContactParams`); :class:`PadContact` adds the
contact state machine on top of it. Both are importable from here.

Events (:class:`ContactEvent`)
------------------------------
The relative vertical speed is the closing speed ``v_rel = v_z - v_pad,z`` of the centre of mass
(positive when the vehicle approaches the pad). A *contact* starts when a foot first penetrates
the pad and ends when every foot is more than ``release_gap_m`` above it (or off the disc). At
each contact start the closing speed ``v_in`` is recorded; the impact lasts until the contact ends
or ``impact_window_s`` has passed, and its impulse is ``m (v_in - min v_rel)`` over the impact: m
times the relative speed change (for a landing that stays down it is m v_in to within the few %
of the rebound; for a bounce it includes the rebound speed). One event per contact, emitted when
the impact closes, stamped with the contact's start time:

* ``deck_strike`` if the member's hover flag was set at the contact start (the server or the
  campaign sets it while the vehicle is meant to hover or track the deck, :meth:`PadContact.set_hover_phase`),
  or if ``v_in >= strike_speed_m_s`` (default 2 m/s, the helicopter deck-operations limit of
  ``../shared/docs/science.md``);
* otherwise ``touchdown`` for the member's first contact and ``bounce`` for every later one.

``sea``: once, when the centre of mass goes below the sea surface off the pad (impulse = m times
the vertical speed then). ``landed``: in contact continuously for ``landed_time_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.params import VehicleParams
from sitl_bridge.gear import ContactError, ContactParams, GearContact

__all__ = [
    "ContactError",
    "ContactParams",
    "ContactEvent",
    "ContactKind",
    "PadContact",
    "EVENT_KINDS",
]

Array = NDArray[np.float64]

EVENT_KINDS = ("touchdown", "bounce", "deck_strike", "sea")
"""The event kinds, in this order as integers in records."""


class ContactKind:
    """Integer codes of :data:`EVENT_KINDS` (for arrays in records)."""

    TOUCHDOWN = 0
    BOUNCE = 1
    DECK_STRIKE = 2
    SEA = 3


@dataclass(frozen=True)
class ContactEvent:
    """A contact event (module docstring). ``index`` is the member of the batch."""

    time_s: float
    kind: str
    index: int
    rel_vertical_speed_m_s: float
    impulse_n_s: float

    def as_dict(self) -> dict[str, Any]:
        return {"time_s": self.time_s, "kind": self.kind, "index": self.index,
                "rel_vertical_speed_m_s": self.rel_vertical_speed_m_s, "impulse_n_s": self.impulse_n_s}


class PadContact(GearContact):
    """Contact forces and contact events for a batch of B vehicles and their pads.

    Call :meth:`forces` every physics step that may touch (it returns the force and moment to
    hold over the step), then :meth:`update_events` with the same inputs. Event and landed
    state live here; :meth:`events` drains the list of finished events. The force law is
    :class:`~sitl_bridge.gear.GearContact`'s.
    """

    def __init__(self, vehicle: VehicleParams, params: ContactParams | None = None, batch: int = 1,
                 pad_center_ne_m: ArrayLike = (0.0, 0.0)) -> None:
        super().__init__(vehicle, params, batch, pad_center_ne_m)
        b = self.batch
        # event state
        self.in_contact = np.zeros(b, dtype=bool)
        self.n_contacts = np.zeros(b, dtype=np.int64)
        self.contact_since_s = np.full(b, np.nan)
        self.impact_open = np.zeros(b, dtype=bool)
        self.impact_t0_s = np.zeros(b)
        self.impact_v_in = np.zeros(b)
        self.impact_v_min = np.zeros(b)
        self.impact_strike = np.zeros(b, dtype=bool)
        self.hover_phase = np.zeros(b, dtype=bool)
        self.in_sea = np.zeros(b, dtype=bool)
        self.first_touchdown_speed_m_s = np.full(b, np.nan)
        self.first_touchdown_impulse_n_s = np.full(b, np.nan)
        self._events: list[ContactEvent] = []
        self._landed = np.zeros(b, dtype=bool)

    # ------------------------------------------------------------------ flags
    def set_hover_phase(self, mask: ArrayLike) -> None:
        """Members in the hover/track phase (a contact then is a deck strike)."""
        self.hover_phase[:] = np.broadcast_to(np.asarray(mask, dtype=bool), (self.batch,))

    @property
    def landed(self) -> NDArray[np.bool_]:
        """In contact continuously for ``landed_time_s`` (as of the last :meth:`update_events`)."""
        return self._landed

    def start_landed(self, mask: ArrayLike, time_s: float = 0.0) -> None:
        """Mark members as resting on their pad since long (a run that starts on the deck): in
        contact and landed, with no contact counted (their next landing is a touchdown)."""
        mk = np.broadcast_to(np.asarray(mask, dtype=bool), (self.batch,))
        self.in_contact[mk] = True
        self.contact_since_s[mk] = time_s - self.params.landed_time_s
        self._landed = self._landed | mk

    # ------------------------------------------------------------------ events
    def update_events(self, time_s: float, v_rel_m_s: Array, touching: NDArray[np.bool_],
                      max_penetration_m: Array) -> None:
        """Advance the contact / impact state machines after a force evaluation at ``time_s``.

        ``v_rel_m_s`` (B,) closing speed v_z - v_pad,z; ``touching`` (B,) any foot pushing;
        ``max_penetration_m`` (B,) deepest foot penetration over the disc (-inf if none)."""
        p = self.params
        m = self.vehicle.mass_kg
        v_rel = v_rel_m_s
        gap_ok = max_penetration_m < -p.release_gap_m
        start = touching & ~self.in_contact
        end = self.in_contact & ~touching & gap_ok
        # open impacts: track the minimum closing speed
        np.minimum(self.impact_v_min, np.where(self.impact_open, v_rel, np.inf), out=self.impact_v_min)
        close = self.impact_open & (end | (time_s - self.impact_t0_s >= p.impact_window_s) | start)
        if close.any():
            self._emit(close, m)
        if start.any():
            self.impact_open[start] = True
            self.impact_t0_s[start] = time_s
            self.impact_v_in[start] = v_rel[start]
            self.impact_v_min[start] = v_rel[start]
            self.impact_strike[start] = self.hover_phase[start] | (v_rel[start] >= p.strike_speed_m_s)
            self.n_contacts[start] += 1
            self.contact_since_s[start] = time_s
        self.in_contact = (self.in_contact | start) & ~end
        self.contact_since_s[end] = np.nan
        with np.errstate(invalid="ignore"):
            self._landed = self.in_contact & (time_s - self.contact_since_s >= p.landed_time_s)

    def update_events_scalar(self, time_s: float, v_rel_m_s: float, touching: bool,
                             max_penetration_m: float) -> None:
        """:meth:`update_events` for a batch of one on Python scalars (same logic)."""
        p = self.params
        in_c = bool(self.in_contact[0])
        start = touching and not in_c
        end = in_c and not touching and max_penetration_m < -p.release_gap_m
        if self.impact_open[0]:
            if v_rel_m_s < self.impact_v_min[0]:
                self.impact_v_min[0] = v_rel_m_s
            if end or start or time_s - self.impact_t0_s[0] >= p.impact_window_s:
                self._emit(self.impact_open.copy(), self.vehicle.mass_kg)
        if start:
            self.impact_open[0] = True
            self.impact_t0_s[0] = time_s
            self.impact_v_in[0] = v_rel_m_s
            self.impact_v_min[0] = v_rel_m_s
            self.impact_strike[0] = bool(self.hover_phase[0]) or v_rel_m_s >= p.strike_speed_m_s
            self.n_contacts[0] += 1
            self.contact_since_s[0] = time_s
        if start or end:
            in_c = (in_c or start) and not end
            self.in_contact[0] = in_c
            if end:
                self.contact_since_s[0] = np.nan
        self._landed[0] = in_c and time_s - float(self.contact_since_s[0]) >= p.landed_time_s

    def _emit(self, close: NDArray[np.bool_], m: float) -> None:
        idx = np.flatnonzero(close)
        for i in idx:
            v_in = float(self.impact_v_in[i])
            imp = m * (v_in - float(self.impact_v_min[i]))
            if self.impact_strike[i]:
                kind = "deck_strike"
            elif self.n_contacts[i] == 1:
                kind = "touchdown"
            else:
                kind = "bounce"
            if self.n_contacts[i] == 1:
                self.first_touchdown_speed_m_s[i] = v_in
                self.first_touchdown_impulse_n_s[i] = imp
            self._events.append(ContactEvent(float(self.impact_t0_s[i]), kind, int(i), v_in, imp))
        self.impact_open[idx] = False

    def check_sea(self, time_s: float, pos_ned_m: Array, vel_ned_m_s: Array, sea_z_ned_m: Array) -> NDArray[np.bool_]:
        """Flag (and report once) members whose centre of mass is below the sea surface off the pad.

        Returns the members that fell in at this call."""
        dxy = pos_ned_m[:, 0:2] - self.pad_center_ne_m
        off_pad = (dxy * dxy).sum(axis=1) > self.params.pad_radius_m**2
        new = off_pad & (pos_ned_m[:, 2] > sea_z_ned_m) & ~self.in_sea
        if new.any():
            m = self.vehicle.mass_kg
            for i in np.flatnonzero(new):
                vz = float(vel_ned_m_s[i, 2])
                self._events.append(ContactEvent(float(time_s), "sea", int(i), vz, m * abs(vz)))
            self.in_sea |= new
        return new

    def check_sea_scalar(self, time_s: float, pos_ned_m: tuple[float, float, float], vz_m_s: float,
                         sea_z_ned_m: float) -> bool:
        """:meth:`check_sea` for a batch of one on Python floats (the same arithmetic): True when
        member 0 fell in at this call."""
        if self.in_sea[0]:
            return False
        n, e, d = pos_ned_m
        c = self.pad_center_ne_m
        dn, de = n - float(c[0, 0]), e - float(c[0, 1])
        if not (dn * dn + de * de > self.params.pad_radius_m**2 and d > sea_z_ned_m):
            return False
        self._events.append(ContactEvent(float(time_s), "sea", 0, vz_m_s, self.vehicle.mass_kg * abs(vz_m_s)))
        self.in_sea[0] = True
        return True

    def flush(self, time_s: float) -> None:
        """Close every open impact now (end of a run)."""
        if self.impact_open.any():
            self._emit(self.impact_open.copy(), self.vehicle.mass_kg)

    def events(self) -> list[ContactEvent]:
        """Drain and return the finished events (in time order of emission)."""
        ev, self._events = self._events, []
        return ev

    def may_touch(self, pos_ned_m: Array, vel_ned_m_s: Array, pad_z_min_ned_m: Array, horizon_s: float) -> bool:
        """False when no member can reach its pad within ``horizon_s`` and none is in contact
        or in an open impact (then :meth:`forces` can be skipped). Conservative: the lowest
        point of the vehicle is within ``reach_m`` of the centre of mass and it cannot fall
        faster than 3 g."""
        if self.in_contact.any() or self.impact_open.any():
            return True
        t = horizon_s
        lowest = pos_ned_m[:, 2] + self.reach_m + np.maximum(vel_ned_m_s[:, 2], 0.0) * t + 1.5 * GRAVITY_M_S2 * t * t
        return bool(np.any(lowest >= pad_z_min_ned_m - 0.01))

    def may_touch_scalar(self, z_ned_m: float, vz_m_s: float, pad_z_min_ned_m: float, horizon_s: float) -> bool:
        """:meth:`may_touch` for a batch of one on Python floats (the same arithmetic)."""
        if self.in_contact[0] or self.impact_open[0]:
            return True
        t = horizon_s
        lowest = z_ned_m + self.reach_m + (0.0 if vz_m_s < 0.0 else vz_m_s) * t + 1.5 * GRAVITY_M_S2 * t * t
        return lowest >= pad_z_min_ned_m - 0.01
