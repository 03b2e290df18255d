"""companion.approach: the approach from the stern sector against independent geometry.

The oracle of the approach point is the compass bearing from the pad, ``psi + 180 deg - beta``, at
the distance D, of a ship whose track (a steady turn, the pad at its lever arm) is integrated here
in closed form; the procedure only sees the deck samples (the pad's position, velocity and the
deck's attitude) and must put its lateral target (the pad plus the reference's offset) there.
"""

from __future__ import annotations

import dataclasses
import math
import types

import numpy as np
import pytest

from companion import approach as ap
from companion import frames
from companion.control.law import Measurement
from companion.params import load_vehicle
from companion.procedure import LandingProcedure
from companion.profile import LandingProfile, load_profile
from companion.statemachine import Phase

APPROACH = dict(approach_distance_m=30.0, approach_bearing_deg=25.0, approach_speed_m_s=2.0, approach_hold_s=4.0,
                align_heading_rate_deg_s=10.0, track_duration_s=5.0)
DT = 0.05
"""The tick (s): the procedure's references do not depend on it; a lean test."""
STUB_LAW = types.SimpleNamespace(monitor=types.SimpleNamespace(attraction_time_s=lambda e: 0.0), k=None)


def profile(**kw: object) -> LandingProfile:
    return dataclasses.replace(load_profile(), **{**APPROACH, **kw})  # type: ignore[arg-type]


def compass_point(pad_ne: np.ndarray, heading_rad: float, distance_m: float, bearing_deg: float) -> np.ndarray:
    """The oracle: the point at compass bearing heading + 180 deg - beta from the pad."""
    brg = heading_rad + math.pi - math.radians(bearing_deg)
    return pad_ne + distance_m * np.array([math.cos(brg), math.sin(brg)])


class TurningShip:
    """A ship at speed U on a steady turn r from heading psi0, the pad ``lever`` m aft of its centre
    (closed form: the centre on a circle of radius U / r)."""

    def __init__(self, speed_m_s: float = 7.7, rate_deg_s: float = 2.0, psi0_deg: float = 30.0,
                 lever_m: float = 45.0) -> None:
        self.u, self.r, self.psi0, self.lever = speed_m_s, math.radians(rate_deg_s), math.radians(psi0_deg), lever_m

    def heading(self, t: float) -> float:
        return self.psi0 + self.r * t

    def pad(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        psi = self.heading(t)
        rad = self.u / self.r
        centre = rad * np.array([math.sin(psi) - math.sin(self.psi0), -(math.cos(psi) - math.cos(self.psi0))])
        fwd = np.array([math.cos(psi), math.sin(psi)])
        left = np.array([-math.sin(psi), math.cos(psi)])
        pos = centre - self.lever * fwd
        vel = self.u * fwd - self.lever * self.r * left
        return pos, vel

    def measurement(self, t: float, vehicle_ne: np.ndarray) -> Measurement:
        p, v = self.pad(t)
        q = np.asarray(frames.quat_from_euler(0.0, 0.0, self.heading(t)), dtype=float)
        return Measurement(np.array([vehicle_ne[0], vehicle_ne[1], -12.0]), np.zeros(3), q.copy(),
                           np.array([p[0], p[1], -2.0]), np.array([v[0], v[1], 0.0]), q)


@pytest.mark.parametrize("bearing", [-90.0, -30.0, 0.0, 25.0, 90.0])
@pytest.mark.parametrize("heading_deg", [0.0, 30.0, 135.0, -100.0])
def test_the_approach_point_is_at_the_compass_bearing_from_the_pad(bearing: float, heading_deg: float) -> None:
    psi = math.radians(heading_deg)
    pt = ap.ship_to_ned(ap.approach_point_ship(40.0, bearing), psi)
    assert np.allclose(pt, compass_point(np.zeros(2), psi, 40.0, bearing), atol=1e-9)
    assert np.allclose(ap.ned_to_ship(pt, psi), ap.approach_point_ship(40.0, bearing), atol=1e-9)
    # dead astern is behind the ship: against the heading
    back = ap.ship_to_ned(ap.approach_point_ship(1.0, 0.0), psi)
    assert np.allclose(back, [-math.cos(psi), -math.sin(psi)], atol=1e-12)
    if bearing == 90.0:  # to starboard: 90 deg clockwise of the heading
        assert np.allclose(pt / 40.0, [math.cos(psi + math.pi / 2), math.sin(psi + math.pi / 2)], atol=1e-12)


def test_the_heading_loop_follows_a_steady_turn_without_lag() -> None:
    ship = TurningShip(rate_deg_s=3.0, psi0_deg=170.0)  # through +-180 deg
    h = ap.ShipHeading(1)
    for k in range(3001):
        t = 0.02 * k
        h.update(t, np.array([float(ap.wrap(ship.heading(t)))]))
    err = float(ap.wrap(h.psi_rad[0] - ship.heading(60.0)))
    assert abs(err) < 1e-4
    assert abs(h.rate_rad_s[0] - math.radians(3.0)) < 1e-5


def fly_approach(prof: LandingProfile, ship: TurningShip, vehicle_ne_at: object, t_climb: float,
                 t_end: float, batch: int = 1, single: bool = True) -> dict[str, np.ndarray]:
    """The procedure from STREAM (the heading loop running) into CLIMB at ``t_climb`` and TRACK
    5 s later; per tick the lateral target (pad + offset), its velocity and the offset."""
    proc = LandingProcedure(prof, load_vehicle(), batch, Phase.STREAM)
    proc.single_path = single
    dt = DT
    out: dict[str, list] = {"t": [], "target": [], "target_v": [], "target_a": [], "off": [], "yaw": []}
    rep = (lambda x: x) if batch == 1 else (lambda x: np.broadcast_to(x, (batch, *np.shape(x))).copy())
    for k in range(int(round(t_end / dt)) + 1):
        t = k * dt
        m1 = ship.measurement(t, vehicle_ne_at(t))  # type: ignore[operator]
        meas = Measurement(*(rep(x) for x in (m1.pos_ned_m, m1.vel_ned_m_s, m1.q_ned_to_frd, m1.pad_pos_ned_m,
                                              m1.pad_vel_ned_m_s, m1.pad_q_ned_to_frd)))
        proc.hold_yaw(meas.q_ned_to_frd)
        if abs(t - t_climb) < 1e-9:
            for i in range(batch):
                proc.enter(i, Phase.CLIMB, t, meas, True, STUB_LAW)
        if abs(t - t_climb - 5.0) < 1e-9:
            for i in range(batch):
                proc.enter(i, Phase.TRACK, t, meas, True, STUB_LAW)
        ref = proc.reference(t, meas)
        off = np.asarray(ref.lateral_offset_ned_m, dtype=float).reshape(batch, 2)[0]
        pad = np.asarray(meas.pad_pos_ned_m, dtype=float).reshape(batch, 3)[0, :2]
        pad_v = np.asarray(meas.pad_vel_ned_m_s, dtype=float).reshape(batch, 3)[0, :2]
        out["t"].append(t)
        out["off"].append(off)
        out["target"].append(pad + off)
        out["target_v"].append(pad_v + np.asarray(ref.lateral_offset_rate_m_s, dtype=float).reshape(batch, 2)[0])
        out["target_a"].append(np.asarray(ref.lateral_offset_accel_m_s2, dtype=float).reshape(batch, 2)[0])
        out["yaw"].append(float(np.ravel(ref.yaw_rad)[0]))
    res = {k: np.asarray(v) for k, v in out.items()}
    res["proc"] = proc  # type: ignore[assignment]
    return res


def test_the_approach_point_moves_with_a_turning_ship() -> None:
    """During the hold the target is the oracle's point, moving with the ship (its position, and its
    velocity and acceleration against finite differences of the oracle)."""
    prof = profile()
    ship = TurningShip()
    t_climb = 30.0  # the heading loop has settled on the turn
    res = fly_approach(prof, ship, lambda t: ship.pad(t)[0] + np.array([-15.0, -5.0]), t_climb, t_climb + 26.0)
    t1, th, t2 = res["proc"].ship.approach.legs_s[0]  # type: ignore[attr-defined]
    t = res["t"]
    hold = (t > t_climb + t1 + 0.2) & (t < t_climb + t1 + th - 0.2)
    assert hold.sum() > 50
    oracle = np.array([compass_point(ship.pad(tt)[0], ship.heading(tt), 30.0, 25.0) for tt in t])
    assert np.max(np.abs(res["target"][hold] - oracle[hold])) < 0.01
    h = 1e-3
    ov = np.array([(compass_point(ship.pad(tt + h)[0], ship.heading(tt + h), 30.0, 25.0)
                    - compass_point(ship.pad(tt - h)[0], ship.heading(tt - h), 30.0, 25.0)) / (2 * h) for tt in t])
    assert np.max(np.abs(res["target_v"][hold] - ov[hold])) < 0.01
    # the offset's acceleration: the point's minus the pad's (the pad's own is fed forward apart)
    def rel(tt: float) -> np.ndarray:
        return compass_point(ship.pad(tt)[0], ship.heading(tt), 30.0, 25.0) - ship.pad(tt)[0]
    oa = np.array([(rel(tt + 0.01) - 2 * rel(tt) + rel(tt - 0.01)) / 1e-4 for tt in t])
    assert np.max(np.abs(res["target_a"][hold] - oa[hold])) < 0.01


def test_the_path_from_the_entry_to_the_point_to_the_pad() -> None:
    """Continuous from the entry offset, at the point after leg 1, over the pad at the end; the
    legs as planned (T1 = |A - o0| / v, Th from the heading's turn, T2 = D / v); the descent waits."""
    prof = profile()
    ship = TurningShip(rate_deg_s=1e-9, psi0_deg=90.0, lever_m=0.0)  # straight, due east
    entry = np.array([-3.0, -12.0])  # 12 m astern (west), 3 m to starboard (south)
    t_climb = 2.0
    res = fly_approach(prof, ship, lambda t: ship.pad(t)[0] + entry, t_climb, t_climb + 27.0)
    proc = res["proc"]
    t1, th, t2 = proc.ship.approach.legs_s[0]  # type: ignore[attr-defined]
    a_ship = ap.approach_point_ship(30.0, 25.0)
    o0_ship = np.array([-12.0, 3.0])  # forward, starboard: heading east
    assert t1 == pytest.approx(float(np.hypot(*(a_ship - o0_ship))) / 2.0)
    assert th == pytest.approx(max(4.0, 90.0 / 10.0 - t1))  # the heading turns from north (0) to east
    assert t2 == pytest.approx(15.0)
    t = res["t"]
    k0 = int(np.argmin(np.abs(t - t_climb)))
    assert np.allclose(res["off"][k0], entry, atol=1e-6)
    assert np.max(np.abs(np.diff(res["off"], axis=0))) < 2.0 * DT * 2.0  # no jump (speed <= 2 x mean)
    at_point = int(np.argmin(np.abs(t - (t_climb + t1 + th / 2))))
    assert np.allclose(res["off"][at_point], compass_point(np.zeros(2), math.pi / 2, 30.0, 25.0), atol=1e-6)
    done = t > t_climb + t1 + th + t2 + 0.05
    assert np.allclose(res["off"][done], 0.0, atol=1e-12)
    # tracking lasts until the approach ends plus the settling time
    assert proc.track_duration[0] == pytest.approx(t1 + th + t2 - 5.0 + prof.transfer_settle_s)
    # the heading is the ship's before the close-in starts
    k2 = int(np.argmin(np.abs(t - (t_climb + t1 + th))))
    assert abs(res["yaw"][k2] - math.pi / 2) < 1e-6


def test_the_batch_and_the_single_path_agree() -> None:
    prof = profile()
    ship = TurningShip(rate_deg_s=1.5)
    kw = dict(vehicle_ne_at=lambda t: ship.pad(t)[0] + np.array([-10.0, 2.0]), t_climb=10.0, t_end=28.0)
    one = fly_approach(prof, ship, batch=1, single=True, **kw)
    arr = fly_approach(prof, ship, batch=3, single=False, **kw)
    for k in ("off", "target_v", "target_a", "yaw"):
        assert np.allclose(one[k], arr[k], rtol=0, atol=1e-12), k


def test_a_wave_off_ends_the_approach_and_a_retry_flies_the_plain_transfer() -> None:
    prof = profile()
    ship = TurningShip(rate_deg_s=1e-9, psi0_deg=0.0, lever_m=0.0)
    proc = LandingProcedure(prof, load_vehicle(), 1, Phase.STREAM)
    meas = ship.measurement(0.0, np.array([-10.0, 0.0]))
    proc.hold_yaw(meas.q_ned_to_frd)
    proc.reference(0.0, meas)
    proc.enter(0, Phase.CLIMB, 0.0, meas, True, STUB_LAW)
    assert proc.ship.approach.active[0]  # type: ignore[union-attr]
    proc.enter(0, Phase.WAVE_OFF, 1.0, meas, True, STUB_LAW)
    assert not proc.ship.approach.active[0]  # type: ignore[union-attr]
    proc.enter(0, Phase.CLIMB, 2.0, meas, True, STUB_LAW)  # attempt 2
    assert not proc.ship.approach.active[0]  # type: ignore[union-attr]
    assert proc.transfer_dur[0] == pytest.approx(10.0 / prof.lateral_transfer_speed_m_s)


def test_no_deck_attitude_no_approach() -> None:
    proc = LandingProcedure(profile(), load_vehicle(), 1, Phase.STREAM)
    m = TurningShip().measurement(0.0, np.array([-10.0, 0.0]))
    meas = dataclasses.replace(m, pad_q_ned_to_frd=None)
    proc.reference(0.0, meas)
    proc.enter(0, Phase.CLIMB, 0.0, meas, True, STUB_LAW)
    assert not proc.ship.approach.active[0]  # type: ignore[union-attr]


def test_off_in_the_paper_profile_and_checked_in_a_profile() -> None:
    p = load_profile()
    assert p.approach_distance_m == 0.0 and ap.ShipSide.make(p, 1) is None
    bad = dataclasses.replace(p, approach_distance_m=30.0)
    msg = bad.validate()
    assert msg is not None and "align_heading_rate_deg_s" in msg
    assert profile().validate() is None


def test_the_pad_acceleration_lead_against_the_low_passed_derivative() -> None:
    """A pad accelerating as A sin(w t) (east): the lead is lead_s times the rate A w cos(w t)
    through the first-order low-pass (gain 1 / sqrt(1 + (w tau)^2), lag atan(w tau))."""
    amp, w, lead, dt = 1.2, 0.9, 0.3, 0.02
    pl = ap.PadAccelLead(lead, 1)
    tau = ap.JERK_FILTER_S
    errs = []
    for k in range(1501):
        t = k * dt
        pl.update(t, np.array([0.0, amp * math.sin(w * t), 0.0]))
        if t > 10.0:  # the filter's start has died out
            # the difference quotient is the rate half a step back
            phase = w * (t - 0.5 * dt) - math.atan(w * tau)
            want = lead * amp * w * math.cos(phase) / math.sqrt(1.0 + (w * tau) ** 2)
            errs.append(float(pl.accel_m_s2[0, 1]) - want)
    assert max(abs(e) for e in errs) < 0.01 * lead * amp * w
    assert pl.accel_m_s2[0, 0] == 0.0
    pl.update(31.0, None)  # no pad acceleration: no lead
    assert np.all(pl.accel_m_s2 == 0.0)


def test_the_lead_is_added_to_the_reference_acceleration_on_both_paths() -> None:
    prof = profile(pad_accel_lead_s=0.3, approach_distance_m=0.0)
    outs = []
    for b, single in ((1, True), (2, False)):
        proc = LandingProcedure(prof, load_vehicle(), b, Phase.CLIMB)
        proc.single_path = single
        rep = (lambda x: x) if b == 1 else (lambda x, b=b: np.broadcast_to(x, (b, *np.shape(x))).copy())
        accs = []
        for k in range(200):
            t = k * 0.02
            ship = TurningShip(rate_deg_s=1e-9)
            m = ship.measurement(t, ship.pad(t)[0])  # over the pad: no transfer
            acc = np.array([0.5 * math.sin(t), 0.2 * math.cos(2 * t), 0.0])
            meas = Measurement(*(rep(x) for x in (m.pos_ned_m, m.vel_ned_m_s, m.q_ned_to_frd, m.pad_pos_ned_m,
                                                  m.pad_vel_ned_m_s, m.pad_q_ned_to_frd, acc)))
            if k == 0:
                for i in range(b):
                    proc.enter(i, Phase.CLIMB, t, meas, True, STUB_LAW)
            ref = proc.reference(t, meas)
            accs.append(np.asarray(ref.lateral_offset_accel_m_s2, dtype=float).reshape(b, 2)[0].copy())
        outs.append(np.asarray(accs))
    assert np.allclose(outs[0], outs[1], rtol=0, atol=1e-12)
    # lead times the rate (0.5 cos t, -0.4 sin 2t) through the low-pass, once it has settled
    t_end = 199 * 0.02 - 0.01
    tau = ap.JERK_FILTER_S
    want = [0.3 * 0.5 * math.cos(t_end - math.atan(tau)) / math.hypot(1.0, tau),
            -0.3 * 0.4 * math.sin(2 * t_end - math.atan(2 * tau)) / math.hypot(1.0, 2 * tau)]
    assert outs[0][-1] == pytest.approx(want, abs=0.003)


def test_the_heading_starts_at_the_climb_entry_when_the_procedure_flew_on_the_frozen_deck() -> None:
    """The daemon's order: before CLIMB the procedure's measurement is the frozen deck (no attitude);
    the approach starts from the raw measurement of the CLIMB entry."""
    prof = profile()
    ship = TurningShip(rate_deg_s=1e-9, psi0_deg=30.0, lever_m=0.0)
    proc = LandingProcedure(prof, load_vehicle(), 1, Phase.STREAM)
    raw = ship.measurement(0.0, np.array([-10.0, 0.0]))
    proc.hold_yaw(raw.q_ned_to_frd)
    meas, _ = proc.measurement(raw, np.array([True]))
    assert meas.pad_q_ned_to_frd is None  # STREAM is not a live-deck phase
    proc.reference(0.0, meas)
    proc.enter(0, Phase.CLIMB, 0.0, raw, True, STUB_LAW)
    assert proc.ship.approach.active[0]  # type: ignore[union-attr]
    assert proc.ship.approach.heading.psi_rad[0] == pytest.approx(math.radians(30.0))  # type: ignore[union-attr]
