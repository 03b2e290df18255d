"""Deck sources (companion/deck_source.py): the ship beacon turned into the deck sample ODOMETRY
gives, against the ODOMETRY of the same simulated world; the validators; the source selection."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sitl_bridge"))
from server_fakes import VEH, LoopLink, make_server  # noqa: E402

from companion import frames  # noqa: E402
from companion.deck_source import (  # noqa: E402
    BeaconDeck,
    ClockOffset,
    DeckSourceSelector,
    parse_beacon_attitude,
    parse_beacon_position,
    parse_follow_target_accel,
    parse_global_origin,
)
from companion.link.validate import Rejected  # noqa: E402
from sitl_bridge.clock import ClockMode  # noqa: E402
from sitl_bridge.personas import AutopilotType  # noqa: E402
from sitl_bridge.plant import WorldPlant  # noqa: E402
from sitl_bridge.sea import sea_state  # noqa: E402
from sitl_bridge.world import World, WorldConfig  # noqa: E402


def _world_messages(autopilot: AutopilotType, seconds: float):
    world = World(WorldConfig(vehicle=VEH, seed=4, ship="frigate", sea=sea_state(5), ship_speed_kn=10.0,
                              ship_course_deg=40.0, wave_from_deg=40.0))
    link = LoopLink()
    srv = make_server(link, plant=WorldPlant(world), mode=ClockMode.SELFSTEP, autopilot=autopilot)
    srv.start()
    while srv.time_s < seconds:
        srv.run(max_iterations=1)
    return srv, link.decoded()


def test_the_beacon_gives_the_odometry_deck_of_the_same_world() -> None:
    """At every tick (LOCAL_POSITION_NED, 50 Hz) the beacon's 10 Hz fix carried forward to it is
    the deck ODOMETRY of that frame: horizontally to 2 cm and 2 cm/s (the fix's 1e-7 deg and
    cm/s, the extrapolation's residual), the deck attitude to 0.01 rad; vertically the two carry
    different draws of the deck noise (|n| <= E) except on the frame of a fresh fix."""
    srv, msgs = _world_messages(AutopilotType.PX4, 2.5)
    ship, ap = srv.config.ship_sysid, srv.config.sysid
    b = BeaconDeck()
    odo = None
    n_cmp = n_fresh = 0
    for m in msgs:
        typ, sysid = m.get_type(), m.get_srcSystem()
        if sysid == ship and typ == "ODOMETRY":
            odo = m
        elif sysid == ship and typ == "GLOBAL_POSITION_INT":
            b.on_position(m)
        elif sysid == ship and typ == "ATTITUDE":
            b.on_attitude(m)
        elif sysid == ship and typ == "FOLLOW_TARGET":
            b.on_follow_target(m)
        elif sysid == ap and typ == "GPS_GLOBAL_ORIGIN":
            b.on_origin(m)
        elif sysid == ap and typ == "LOCAL_POSITION_NED":
            t = m.time_boot_ms * 1e-3
            fresh = b.fix is not None and abs(b.fix.ship_time_s - t) < 1e-9
            b.on_tick(t)
            s = b.sample_at(t, 0.0)
            if s is None or odo is None or abs(odo.time_usec * 1e-6 - t) > 1e-9:
                continue
            n_cmp += 1
            assert np.allclose(s.pos_ned_m[:2], [odo.x, odo.y], atol=0.02), (t, s.pos_ned_m, odo)
            assert np.allclose(s.vel_ned_m_s[:2], [odo.vx, odo.vy], atol=0.02), (t, s.vel_ned_m_s, odo)
            dq = frames.quat_multiply(frames.quat_conjugate(s.q_ned_to_frd), np.array(odo.q))
            assert np.linalg.norm(frames.rotvec_from_quat(dq)) < 0.01
            assert s.accel_ned_m_s2 is not None and s.rx_telemetry_s <= t
            assert t - s.rx_telemetry_s <= 0.1 + 1e-9
            if fresh:
                n_fresh += 1
                assert s.pos_ned_m[2] == pytest.approx(odo.z, abs=0.002)
                assert s.vel_ned_m_s[2] == pytest.approx(odo.vz, abs=0.006)
    assert b.clock.offset_s == pytest.approx(0.0, abs=1e-9)  # the simulator's clocks are one
    assert n_cmp >= 20 and n_fresh >= 4  # LOCAL_POSITION_NED 30 Hz against ODOMETRY 50 Hz: 10 common frames a second


def test_the_extrapolation_is_exact_for_a_constant_acceleration() -> None:
    """Oracle: a pad at constant acceleration, p = p0 + v0 t + a t^2 / 2, sent at 10 Hz, read at 50 Hz."""
    lat0, lon0, alt0 = 47.397742, 8.545594, 488.0
    p0, v0, a = np.array([100.0, -50.0, -5.0]), np.array([5.0, 2.0, 0.3]), np.array([0.2, -0.1, 0.05])
    b = BeaconDeck()
    b.on_origin(SimpleNamespace(latitude=round(lat0 * 1e7), longitude=round(lon0 * 1e7), altitude=round(alt0 * 1e3)))
    worst_p = worst_v = 0.0
    for k in range(0, 100):
        t = 0.02 * k
        if k % 5 == 0:
            p, v = p0 + v0 * t + 0.5 * a * t * t, v0 + a * t
            lat, lon, alt = frames.geodetic_from_ned(p, lat0, lon0, alt0)
            ms = round(t * 1e3)
            b.on_position(SimpleNamespace(time_boot_ms=ms, lat=round(float(lat) * 1e7), lon=round(float(lon) * 1e7),
                                          alt=round(float(alt) * 1e3), vx=round(v[0] * 100), vy=round(v[1] * 100),
                                          vz=round(v[2] * 100)))
            b.on_follow_target(SimpleNamespace(timestamp=ms, est_capabilities=0b0111, lat=1, lon=1,
                                               acc=list(a), attitude_q=[1.0, 0, 0, 0]))
        b.on_tick(t)
        s = b.sample_at(t, 0.0)
        assert s is not None
        truth_p, truth_v = p0 + v0 * t + 0.5 * a * t * t, v0 + a * t
        worst_p = max(worst_p, float(np.max(np.abs(s.pos_ned_m - truth_p))))
        worst_v = max(worst_v, float(np.max(np.abs(s.vel_ned_m_s - truth_v))))
    assert worst_p < 0.012  # 1e-7 deg is 1.1 cm; mm in altitude; the cm/s of the velocity times 0.08 s
    assert worst_v < 0.006  # the cm/s rounding


def test_the_clock_offset_is_the_earliest_arrival_bound() -> None:
    c = ClockOffset()
    # ship clock 100 s ahead; arrivals 5-25 ms before the next tick; the bound is the smallest delay
    for k, delay in enumerate([0.015, 0.005, 0.025, 0.010]):
        t = 1.0 + 0.1 * k
        c.observe(100.0 + t - delay, t)
    assert c.offset_s == pytest.approx(100.0 - 0.005, abs=1e-3)
    c.observe(3.0, 2.0)  # a reboot of the ship: its clock starts again
    assert c.offset_s == pytest.approx(1.0)


def _gpi(**kw):
    d = dict(time_boot_ms=10, lat=473977420, lon=85455940, alt=488000, vx=0, vy=0, vz=0)
    d.update(kw)
    return SimpleNamespace(**d)


def test_the_validators_reject_by_kind() -> None:
    with pytest.raises(Rejected, match="out_of_range"):
        parse_beacon_position(_gpi(lat=910000000))
    with pytest.raises(Rejected, match="out_of_range"):
        parse_global_origin(SimpleNamespace(latitude=0, longitude=1810000000, altitude=0))
    att = dict(time_boot_ms=1, roll=0.1, pitch=0.05, yaw=1.0, rollspeed=0.0, pitchspeed=0.0, yawspeed=0.0)
    q = parse_beacon_attitude(SimpleNamespace(**att)).q_ned_to_frd
    assert np.allclose(frames.euler_from_quat(np.array(q)), (0.1, 0.05, 1.0))
    with pytest.raises(Rejected, match="not_finite"):
        parse_beacon_attitude(SimpleNamespace(**{**att, "roll": math.nan}))
    with pytest.raises(Rejected, match="out_of_range"):
        parse_beacon_attitude(SimpleNamespace(**{**att, "pitch": 2.0}))
    ft = dict(timestamp=5, est_capabilities=0b1111, lat=1, lon=1, acc=[0.1, 0.0, 0.0], attitude_q=[1, 0, 0, 0])
    assert parse_follow_target_accel(SimpleNamespace(**ft)) == (0.005, (0.1, 0.0, 0.0))
    assert parse_follow_target_accel(SimpleNamespace(**{**ft, "est_capabilities": 0b0011})) is None
    with pytest.raises(Rejected, match="no_position"):
        parse_follow_target_accel(SimpleNamespace(**{**ft, "est_capabilities": 0b0110}))
    with pytest.raises(Rejected, match="not_finite"):
        parse_follow_target_accel(SimpleNamespace(**{**ft, "acc": [math.inf, 0.0, 0.0]}))
    # a fix 200 km from the origin is not a pad we can land on
    b = BeaconDeck()
    b.on_origin(SimpleNamespace(latitude=473977420, longitude=85455940, altitude=488000))
    with pytest.raises(Rejected, match="out_of_range"):
        b.on_position(_gpi(lat=493977420))
    assert b.fix is None  # the last good sample is kept (none yet)


def test_the_selector_latches_the_first_valid_source_under_auto() -> None:
    s = DeckSourceSelector("auto")
    assert s.wants("odometry") and s.wants("beacon") and s.active is None
    assert s.accepts("beacon") and s.active == "beacon"
    assert not s.wants("odometry") and not s.accepts("odometry")
    o = DeckSourceSelector("odometry")
    assert not o.uses_beacon and o.wants("odometry") and not o.wants("beacon")
    with pytest.raises(ValueError, match="expected one of"):
        DeckSourceSelector("gps")


def test_the_odometry_acceleration_estimate_is_the_low_passed_derivative() -> None:
    """Oracle: a pad swaying as v = A w cos(w t) (50 Hz ODOMETRY): the estimate is the first-order
    low-pass of a = -A w^2 sin(w t): gain 1 / sqrt(1 + (w tau)^2), lag atan(w tau) (plus half a
    sample of the difference quotient)."""
    from companion.deck_source import VelocityDerivative

    amp, w, tau, dt = 0.5, 0.7, 0.1, 0.02
    est = VelocityDerivative(tau)
    assert est.update(0, [1.0, amp * w, 0.0]) is None  # one sample: no derivative yet
    worst = 0.0
    for k in range(1, 1500):
        t = k * dt
        a = est.update(int(round(t * 1e6)), [1.0, amp * w * math.cos(w * t), 0.3 * math.sin(t)])
        assert a is not None and a[0] == 0.0 and a[2] == 0.0  # constant north speed; no vertical
        if t > 10.0:
            lag = math.atan(w * tau) + w * dt / 2.0
            expect = -amp * w * w * math.sin(w * t - lag) / math.sqrt(1.0 + (w * tau) ** 2)
            worst = max(worst, abs(a[1] - expect))
    assert worst < 0.01 * amp * w * w
    assert est.update(int(40.0e6), [0.0, 0.0, 0.0]) is None  # a gap restarts it
    sel = DeckSourceSelector("odometry", odometry_accel_filter_s=tau)
    assert sel.odometry_accel is not None and DeckSourceSelector("odometry").odometry_accel is None
