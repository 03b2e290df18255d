"""The landing pad and the landing gear: contact forces, touchdown, bounces, deck strikes, the sea.

Geometry
--------
The gear has four feet at ``r_f = (rho cos a, rho sin a, h_g)`` in body FRD, a = 45, 135, 225,
315 deg (under the quad-X arms), ``rho = foot_radius_m`` and ``h_g = landing_gear_height_m`` (the
vehicle's parameter: the centre of mass is h_g above the feet). The pad is a level disc of radius
``pad_radius_m`` centred at ``(x_c, y_c)`` whose surface is at ``z_pad(t)`` (NED, heaving with the
deck) and moves with ``v_pad`` (heave, plus an optional lateral ship velocity). Outside the disc
is the sea, whose surface is the heave surface of the deck, ``z = -d(t)`` (unit RAO, paper
Section IV.A), ``pad_above_deck_m`` below the pad.

Contact force (spring-damper with regularised Coulomb friction), per foot with penetration
``delta = z_foot - z_pad > 0`` while the centre of mass is over the disc (horizontal distance from
the centre at most ``pad_radius_m``)::

    N = max(0, k delta + c delta'),   delta' = v_foot,z - v_pad,z
    F_t = -mu N v_t / sqrt(|v_t|^2 + v_s^2),   v_t = v_foot,xy - v_pad,xy
    F = (F_t, -N) (NED) at the foot,  M = sum r_f x R^T F (body)

``v_foot = v + R (omega x r_f)``. The friction is regularised (no stiction state): a steady side
load F below mu N makes the gear creep at ``v_s F / sqrt((mu N)^2 - F^2)``, e.g. 1 cm/s under the
paper's 30-kt wind (3.2 N, 44 % of mu N) with ``v_s = 0.02 m/s``; ``v_s`` cannot be much smaller at
1 kHz: the friction acts at the feet, h_g below the centre of mass, and its pitch damping
``mu N / v_s h_g^2 / J`` must stay below 2 / dt for the explicit hold (v_s >= 0.015 m/s). The stiffness gives the static deflection
``static_deflection_m`` under the weight on four feet, ``k = m g / (4 delta_s)``, and the damping
the ratio ``damping_ratio`` of the vertical mode, ``c = 2 zeta sqrt(4 k m) / 4``. Defaults: 3 mm
(vertical mode 57 rad/s) and 1.5. With the force clamped at zero (the pad does not pull) the
coefficient of restitution of this law is 0.30 / 0.21 / 0.14 / 0.075 / 0.048 at zeta = 0.5 /
0.7 / 1 / 1.5 / 2 (without gravity); 1.5 makes a skid gear that barely bounces unless the rotors
lift it, so that the impulse below is m v_in to within a few % (the paper's measure, m |e_2|,
``../shared/docs/science.md``). An at-rest vehicle rides the heaving pad. The force and moment are evaluated
at the start of each physics step and held over it (stable for these stiffnesses at 1 kHz: the
explicit hold needs zeta > omega h / 4 = 0.014).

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

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.errors import ShipLandingError
from companion.frames import rotation_frd_to_ned
from companion.params import VehicleParams, param
from sitl_bridge.vehicle import _linear_expr, quadratic_form_table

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


class ContactError(ShipLandingError, ValueError):
    """Bad input to the contact model: the message names the value and its valid range."""


@dataclass(frozen=True)
class ContactParams:
    """The pad, the gear's contact law and the event thresholds (module docstring)."""

    pad_radius_m: float = param("m", default=2.5, gt=0.0, doc="radius of the landing pad disc")
    foot_radius_m: float = param("m", default=0.2, gt=0.0, doc="feet's distance from the body z axis")
    static_deflection_m: float = param("m", default=0.003, gt=0.0, lt=0.1,
                                       doc="gear compression under the weight on a level pad")
    damping_ratio: float = param("-", default=1.5, gt=0.0, le=3.0, doc="of the vertical contact mode")
    friction_coefficient: float = param("-", default=0.6, ge=0.0, doc="Coulomb friction of the feet")
    friction_slip_speed_m_s: float = param("m/s", default=0.02, ge=0.015,
                                           doc="regularisation speed of the friction law")
    release_gap_m: float = param("m", default=0.002, ge=0.0, doc="gap that ends a contact")
    impact_window_s: float = param("s", default=0.3, gt=0.0, doc="duration of an impact at most")
    strike_speed_m_s: float = param("m/s", default=2.0, gt=0.0,
                                    doc="closing speed from which a contact is a deck strike")
    landed_time_s: float = param("s", default=0.5, gt=0.0, doc="continuous contact that means landed")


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


class PadContact:
    """Contact forces and contact events for a batch of B vehicles and their pads.

    Call :meth:`forces` every physics step that may touch (it returns the force and moment to
    hold over the step), then :meth:`update_events` with the same inputs. Event and landed
    state live here; :meth:`events` drains the list of finished events.
    """

    def __init__(self, vehicle: VehicleParams, params: ContactParams | None = None, batch: int = 1,
                 pad_center_ne_m: ArrayLike = (0.0, 0.0)) -> None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ContactError(f"batch={batch!r} is out of range: expected an integer >= 1")
        self.vehicle = vehicle
        self.params = p = params or ContactParams()
        self.batch = b = int(batch)
        c = np.asarray(pad_center_ne_m, dtype=float)
        if c.shape not in ((2,), (b, 2)) or not np.all(np.isfinite(c)):
            raise ContactError(f"pad_center_ne_m has shape {c.shape}: expected (2,) or ({b}, 2) finite metres")
        self.pad_center_ne_m = np.array(np.broadcast_to(c, (b, 2)))
        m = vehicle.mass_kg
        self.stiffness_n_m = m * GRAVITY_M_S2 / (4.0 * p.static_deflection_m)
        self.damping_n_s_m = 2.0 * p.damping_ratio * math.sqrt(4.0 * self.stiffness_n_m * m) / 4.0
        ang = np.radians([45.0, 135.0, 225.0, 315.0])
        self.feet_frd_m = np.stack([p.foot_radius_m * np.cos(ang), p.foot_radius_m * np.sin(ang),
                                    np.full(4, vehicle.landing_gear_height_m)], axis=1)
        self.reach_m = float(np.linalg.norm(self.feet_frd_m[0]))
        self._inertia = np.array(vehicle.inertia_kg_m2)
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
        self.last_penetration_m = np.full((b, 4), -np.inf)
        self.last_max_penetration_m = np.full(b, -np.inf)
        self._build_cm(b)
        self._scalar_forces: Any = None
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

    # ------------------------------------------------------------------ forces
    def forces(self, pos_ned_m: Array, vel_ned_m_s: Array, q_ned_to_frd: Array, omega_frd_rad_s: Array,
               pad_z_ned_m: Array, pad_vel_ned_m_s: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
        """(force_ned_n (B, 3), moment_frd_n_m (B, 3), touching (B,)) of the pad on the gear.

        Inputs are (B, ...) row-major: position, velocity, attitude, body rates; the pad surface
        z (B,) and the pad velocity (B, 3), NED."""
        p = self.params
        r = rotation_frd_to_ned(q_ned_to_frd)  # (B, 3, 3)
        off = np.einsum("bij,fj->bfi", r, self.feet_frd_m)  # (B, 4, 3) feet offsets in NED
        foot = pos_ned_m[:, None, :] + off
        wxr = np.cross(omega_frd_rad_s[:, None, :], self.feet_frd_m[None, :, :])  # (B, 4, 3) body
        vfoot = vel_ned_m_s[:, None, :] + np.einsum("bij,bfj->bfi", r, wxr)
        dxy = pos_ned_m[:, 0:2] - self.pad_center_ne_m
        on_pad = np.broadcast_to(((dxy * dxy).sum(axis=1) <= p.pad_radius_m**2)[:, None], (self.batch, 4))
        delta = foot[:, :, 2] - pad_z_ned_m[:, None]
        self.last_penetration_m = np.where(on_pad, delta, -np.inf)
        self.last_max_penetration_m = self.last_penetration_m.max(axis=1)
        act = on_pad & (delta > 0.0)
        ddot = vfoot[:, :, 2] - pad_vel_ned_m_s[:, None, 2]
        n = np.where(act, np.maximum(self.stiffness_n_m * delta + self.damping_n_s_m * ddot, 0.0), 0.0)
        vt = vfoot[:, :, 0:2] - pad_vel_ned_m_s[:, None, 0:2]
        ft = (-p.friction_coefficient * n / np.sqrt((vt * vt).sum(axis=2) + p.friction_slip_speed_m_s**2))[:, :, None] * vt
        f = np.concatenate([ft, -n[:, :, None]], axis=2)  # (B, 4, 3) NED
        force = f.sum(axis=1)
        m_ned = np.cross(off, f).sum(axis=1)
        moment = np.einsum("bji,bj->bi", r, m_ned)
        return force, moment, act.any(axis=1)

    def _build_cm(self, b: int) -> None:
        """Tables and buffers of the component-major kernel :meth:`forces_cm`."""
        c = quadratic_form_table()  # (3, 3, 4, 4): R_ab = q^T C_ab q (from companion.frames)
        pairs = [(i, j) for i in range(4) for j in range(i, 4)]
        self._qq_idx = np.array([i for i, _ in pairs] + [j for _, j in pairs], dtype=np.intp)
        cmat = np.zeros((9, len(pairs)))
        for a in range(3):
            for bb in range(3):
                for k, (i, j) in enumerate(pairs):
                    cmat[3 * a + bb, k] = c[a, bb, i, j] * (1.0 if i == j else 2.0)
        self._cmat = cmat
        # feet offsets in NED: off[comp, foot] = sum_j R[comp, j] r_f[foot, j]
        g = np.zeros((12, 9))
        for comp in range(3):
            for f in range(4):
                for j in range(3):
                    g[4 * comp + f, 3 * comp + j] = self.feet_frd_m[f, j]
        self._gmat = g
        self._qq2 = np.empty((20, b))
        self._qq = np.empty((10, b))
        self._r9 = np.empty((9, b))
        self._off = np.empty((3, 4, b))
        self._wn = np.empty((3, b))
        self._r33w = np.empty((3, 3, b))
        self._vf = np.empty((3, 4, b))
        self._t4 = np.empty((4, b))
        self._u4 = np.empty((4, b))
        self._f = np.empty((3, 4, b))
        self._mf = np.empty((3, 4, b))
        self._mn = np.empty((3, b))
        self._on = np.empty(b, dtype=bool)
        self._b1 = np.empty(b)
        self._act = np.empty((4, b), dtype=bool)
        self._delta = np.empty((4, b))

    def forces_cm(self, x: Array, pad_z_ned_m: Array, pad_vel_ned_m_s: Array, force_out: Array,
                  moment_out: Array) -> tuple[NDArray[np.bool_], Array]:
        """Component-major :meth:`forces` for the world's hot loop (same law).

        ``x (17, B)`` state rows; ``pad_z_ned_m (B,)``; ``pad_vel_ned_m_s (3, B)``. Writes the
        force (3, B) N NED and the moment (3, B) N m FRD; returns (touching (B,), deepest
        penetration over the disc (B,), -inf if none)."""
        p = self.params
        mul, add, sub = np.multiply, np.add, np.subtract
        q = x[6:10]
        q.take(self._qq_idx, 0, self._qq2, "clip")
        mul(self._qq2[:10], self._qq2[10:], out=self._qq)
        np.matmul(self._cmat, self._qq, out=self._r9)
        off = self._off
        np.matmul(self._gmat, self._r9, out=off.reshape(12, -1))
        r33 = self._r9.reshape(3, 3, -1)
        mul(r33, x[10:13][None, :, :], out=self._r33w)
        add.reduce(self._r33w, axis=1, out=self._wn)  # omega in NED
        wn = self._wn
        vf = self._vf
        t4 = self._t4
        # v_foot = v + omega_ned x off
        for i, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
            mul(wn[j], off[k], out=vf[i])
            mul(wn[k], off[j], out=t4)
            sub(vf[i], t4, out=vf[i])
            add(vf[i], x[3 + i], out=vf[i])
            sub(vf[i], pad_vel_ned_m_s[i], out=vf[i])  # relative to the pad
        # on the disc (centre of mass), penetration of each foot
        b1 = self._b1
        sub(x[0], self.pad_center_ne_m[:, 0], out=b1)
        mul(b1, b1, out=b1)
        on = self._on
        dy = x[1] - self.pad_center_ne_m[:, 1]
        add(b1, dy * dy, out=b1)
        np.less_equal(b1, p.pad_radius_m**2, out=on)
        delta = self._delta
        add(off[2], x[2], out=delta)
        sub(delta, pad_z_ned_m, out=delta)
        act = self._act
        np.greater(delta, 0.0, out=act)
        np.logical_and(act, on, out=act)
        n = self._u4
        mul(delta, self.stiffness_n_m, out=n)
        mul(vf[2], self.damping_n_s_m, out=t4)
        add(n, t4, out=n)
        np.maximum(n, 0.0, out=n)
        mul(n, act, out=n)
        # friction
        f = self._f
        mul(vf[0], vf[0], out=t4)
        mul(vf[1], vf[1], out=f[2])
        add(t4, f[2], out=t4)
        add(t4, p.friction_slip_speed_m_s**2, out=t4)
        np.sqrt(t4, out=t4)
        np.divide(n, t4, out=t4)
        mul(t4, -p.friction_coefficient, out=t4)
        mul(t4, vf[0], out=f[0])
        mul(t4, vf[1], out=f[1])
        np.negative(n, out=f[2])
        add.reduce(f, axis=1, out=force_out)
        # moment about the centre of mass: off x F (NED), then into FRD: R^T m
        mf = self._mf
        for i, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
            mul(off[j], f[k], out=mf[i])
            mul(off[k], f[j], out=t4)
            sub(mf[i], t4, out=mf[i])
        add.reduce(mf, axis=1, out=self._mn)
        mul(r33, self._mn[:, None, :], out=self._r33w)
        add.reduce(self._r33w, axis=0, out=moment_out)
        pen = np.where(on, delta.max(axis=0), -np.inf)
        return act.any(axis=0), pen

    def _build_scalar(self) -> Any:
        """Generate the one-vehicle (Python floats) form of :meth:`forces_cm` (same law)."""
        p = self.params
        pairs = [(i, j) for i in range(4) for j in range(i, 4)]
        L = ["def _forces(xs, pz, pvx, pvy, pvz):",
             "    px, py, pzv, vx, vy, vz, q0, q1, q2, q3, w0, w1, w2 = xs[0:13]"]
        for k, (i, j) in enumerate(pairs):
            L.append(f"    p{k} = q{i} * q{j}")
        names = tuple(f"p{k}" for k in range(len(pairs)))
        for r in range(9):
            L.append(f"    R{r} = {_linear_expr(self._cmat[r], names)}")
        L.append("    wx = R0 * w0 + R1 * w1 + R2 * w2")
        L.append("    wy = R3 * w0 + R4 * w1 + R5 * w2")
        L.append("    wz = R6 * w0 + R7 * w1 + R8 * w2")
        cx, cy = (float(v) for v in self.pad_center_ne_m[0])
        L.append(f"    dx = px - {cx!r}")
        L.append(f"    dy = py - {cy!r}")
        L.append(f"    on = dx * dx + dy * dy <= {p.pad_radius_m**2!r}")
        L.append("    fx = fy = fz = mx = my = mz = 0.0")
        L.append("    pen = -1e300")
        L.append("    touching = False")
        L.append("    if not on:")
        L.append("        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, float('-inf')")
        k_, c_, mu, vs2 = self.stiffness_n_m, self.damping_n_s_m, p.friction_coefficient, p.friction_slip_speed_m_s**2
        for f in range(4):
            rx, ry, rz = (float(v) for v in self.feet_frd_m[f])
            L.append(f"    ox = R0 * {rx!r} + R1 * {ry!r} + R2 * {rz!r}")
            L.append(f"    oy = R3 * {rx!r} + R4 * {ry!r} + R5 * {rz!r}")
            L.append(f"    oz = R6 * {rx!r} + R7 * {ry!r} + R8 * {rz!r}")
            L.append("    d = (oz + pzv) - pz")
            L.append("    if d > pen:")
            L.append("        pen = d")
            L.append("    if d > 0.0:")
            L.append("        touching = True")
            L.append("        ux = ((wy * oz - wz * oy) + vx) - pvx")
            L.append("        uy = ((wz * ox - wx * oz) + vy) - pvy")
            L.append("        uz = ((wx * oy - wy * ox) + vz) - pvz")
            L.append(f"        n = d * {k_!r} + uz * {c_!r}")
            L.append("        if n > 0.0:")
            L.append(f"            s = (n / ((ux * ux + uy * uy) + {vs2!r}) ** 0.5) * {-mu!r}")
            L.append("            gx = s * ux")
            L.append("            gy = s * uy")
            L.append("            gz = -n")
            L.append("            fx += gx")
            L.append("            fy += gy")
            L.append("            fz += gz")
            L.append("            mx += oy * gz - oz * gy")
            L.append("            my += oz * gx - ox * gz")
            L.append("            mz += ox * gy - oy * gx")
        L.append("    bx = R0 * mx + R3 * my + R6 * mz")
        L.append("    by = R1 * mx + R4 * my + R7 * mz")
        L.append("    bz = R2 * mx + R5 * my + R8 * mz")
        L.append("    return fx, fy, fz, bx, by, bz, touching, pen")
        src = "\n".join(L) + "\n"
        ns: dict[str, Any] = {}
        exec(compile(src, "<sitl_bridge.contact scalar forces>", "exec"), ns)  # noqa: S102
        return ns["_forces"]

    def forces_scalar(self, xs: list[float], pad_z_ned_m: float, pad_vel_ned_m_s: tuple[float, float, float]
                      ) -> tuple[float, float, float, float, float, float, bool, float]:
        """One vehicle (member 0) on Python floats: (force NED x3, moment FRD x3, touching,
        deepest penetration). Same law as :meth:`forces_cm`."""
        if self._scalar_forces is None:
            self._scalar_forces = self._build_scalar()
        return self._scalar_forces(xs, pad_z_ned_m, pad_vel_ned_m_s[0], pad_vel_ned_m_s[1], pad_vel_ned_m_s[2])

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
