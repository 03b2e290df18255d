"""companion.procedure: batch = single, and the phase references and timers against oracles."""

import dataclasses
import math
import types

import numpy as np
import pytest

from companion import frames
from companion.autopilot import AutopilotKind
from companion.constants import GRAVITY_M_S2
from companion.control import reference as refs
from companion.control.law import LandingController, Measurement
from companion.control.thrust import ThrustMapping
from companion.gainfile import default_gain_file_path, load_gain_file
from companion.params import load_vehicle
from companion.procedure import LandingProcedure
from companion.profile import load_profile
from companion.statemachine import Inputs, Phase, transition

SHORT = dict(track_duration_s=3.0, descent_duration_s=8.0, retry_track_duration_s=2.0)


@pytest.fixture(scope="module")
def setup():
    vehicle = load_vehicle()
    profile = dataclasses.replace(load_profile(), **SHORT)
    gains = load_gain_file(default_gain_file_path())
    tm = ThrustMapping(AutopilotKind.PX4, float(vehicle.hover_thrust_norm), float(vehicle.mass_kg), "fallback")
    return vehicle, profile, gains, tm


def scripted(k: int, t: float) -> tuple[np.ndarray, ...]:
    """A vehicle sinking over a heaving pad (k: a deterministic 'noise' index)."""
    heave = 0.4 * math.sin(0.7 * t)
    pad = np.array([0.2, -0.1, -(heave + 1.0)])
    pad_v = np.array([0.0, 0.0, -0.28 * math.cos(0.7 * t)])
    h = max(10.0 - 0.12 * t, 1.6) + 0.01 * math.sin(3.1 * k)
    pos = np.array([1.0 - 0.01 * t, 1.0 - 0.01 * t, -h])
    vel = np.array([-0.01, -0.01, 0.12 if h > 1.6 else 0.0])
    q = frames.quat_from_euler(0.02 * math.sin(t), 0.1, 0.3)
    return pos, vel, np.asarray(q, dtype=float), pad, pad_v


def fly(setup, b: int, n_ticks: int = 900):
    """Run the procedure + controller + state machine on the script; B copies when b > 0, the
    daemon's unbatched B = 1 when b == 0."""
    vehicle, profile, gains, tm = setup
    ctrl = LandingController(gains, vehicle, profile, tm, () if b == 0 else (b,))
    proc = LandingProcedure(profile, vehicle, max(b, 1), Phase.CLIMB)
    bb = max(b, 1)
    ok = np.ones(bb, dtype=bool)
    rep = (lambda x: x) if b == 0 else (lambda x: np.broadcast_to(x, (b, *np.shape(x))).copy())
    out = []
    dt = 1.0 / profile.control_rate_hz
    phase_t0 = np.zeros(bb)
    for k in range(n_ticks):
        t = k * dt
        raw = Measurement(*(rep(x) for x in scripted(k, t)))
        if k == 0:
            proc.hold_yaw(raw.q_ned_to_frd)
            ctrl.reset(raw.q_ned_to_frd)
            proc.update_deck_mean(t, raw.pad_pos_ned_m, ok)
            for i in range(bb):
                proc.enter(i, Phase.CLIMB, t, raw, True, ctrl)
        meas, live = proc.measurement(raw, ok)
        ref = proc.reference(t, meas)
        cmd = ctrl.update(t, meas, ref)
        proc.update_invalid(np.asarray(cmd.finite, dtype=bool).reshape(bb), dt if k else 0.0)
        proc.update_deck_mean(t, raw.pad_pos_ned_m, ok)
        proc.accumulate(t, dt if k else 0.0, meas, cmd, live)
        for i in range(bb):
            for _ in range(3):
                ph = proc.phase[i]
                inp = Inputs(phase_time_s=t - phase_t0[i], deck_age_s=0.0, streamed_s=10.0, engaged=True,
                             armed=True, landed=False, **proc.inputs(i, t))
                nxt, _ = transition(ph, inp, profile)
                if nxt is ph:
                    break
                phase_t0[i] = t
                proc.enter(i, nxt, t, raw, True, ctrl)
        out.append((np.array(cmd.thrust, dtype=float).reshape(bb), np.array(cmd.q_ned_to_frd).reshape(bb, 4),
                    np.array(ref.height_m).reshape(bb), list(proc.phase)))
    return out, proc


@pytest.mark.slow
def test_batch_of_copies_equals_the_single_run(setup):
    single, p1 = fly(setup, 0)
    batch, p4 = fly(setup, 4)
    seen = {ph for *_, phs in single for ph in phs}
    assert {Phase.CLIMB, Phase.TRACK, Phase.DESCEND} <= seen  # the script crosses the phases
    for (th1, q1, h1, ph1), (th4, q4, h4, ph4) in zip(single, batch, strict=True):
        assert ph4 == ph1 * 4
        np.testing.assert_allclose(th4, np.repeat(th1, 4), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(q4, np.repeat(q1, 4, axis=0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(h4, np.repeat(h1, 4), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(p4.attempts, np.repeat(p1.attempts, 4))
    np.testing.assert_allclose(p4.contact_s, np.repeat(p1.contact_s, 4))


def _meas(b, z=-8.0, vz=0.3, pad_z=-1.5, pad_vz=0.2, xy=(2.0, 1.0), pad_xy=(0.0, 0.0)):
    pos = np.tile([xy[0], xy[1], z], (b, 1))
    vel = np.tile([0.0, 0.0, vz], (b, 1))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (b, 1))
    pad = np.tile([pad_xy[0], pad_xy[1], pad_z], (b, 1))
    return Measurement(pos, vel, q, pad, np.tile([0.0, 0.0, pad_vz], (b, 1)))


def test_climb_reference_starts_at_the_entry_state_above_the_live_deck(setup):
    vehicle, profile, gains, tm = setup
    ctrl = LandingController(gains, vehicle, profile, tm, (2,))
    proc = LandingProcedure(profile, vehicle, 2, Phase.ENGAGE)
    m = _meas(2)
    proc.enter(0, Phase.CLIMB, 5.0, m, True, ctrl)
    proc.enter(1, Phase.CLIMB, 5.0, m, True, ctrl)
    ds = 1.5 - profile.pad_above_deck_m
    h0, r0 = 8.0 - ds, -0.3 + 0.2
    dur = float(refs.climb_duration_s(h0, profile.hover_height_m, profile.climb_speed_m_s,
                                      profile.climb_min_duration_s))
    np.testing.assert_allclose(proc.climb[0], [5.0, dur, h0, r0, profile.hover_height_m])
    ref = proc.reference(5.0, proc.measurement(m, np.ones(2, bool))[0])
    np.testing.assert_allclose(ref.height_m, h0)
    np.testing.assert_allclose(ref.height_rate_m_s, r0, atol=1e-12)
    # the transfer starts at the entry offset, reaches the pad after max(|off| / v, 1 s)
    np.testing.assert_allclose(ref.lateral_offset_ned_m,
                               [[2.0, 1.0]] * 2)
    assert proc.attempts.tolist() == [1, 1]
    t_end = 5.0 + proc.transfer_dur[0] + 0.1
    np.testing.assert_allclose(proc.reference(t_end, m).lateral_offset_ned_m, 0.0)


def test_wave_off_climbs_above_the_live_deck_while_it_is_fresh(setup):
    vehicle, profile, gains, tm = setup
    ctrl = LandingController(gains, vehicle, profile, tm, (1,))
    proc = LandingProcedure(profile, vehicle, 1, Phase.DESCEND)
    proc.update_deck_mean(0.0, np.array([[0.5, 0.5, -1.0]]), np.ones(1, bool))
    # the vehicle follows a falling deck down (vz = +0.4 m/s), the deck comes back up (-0.3 m/s)
    m = _meas(1, z=-3.0, vz=0.4, pad_z=-1.6, pad_vz=-0.3)
    proc.enter(0, Phase.WAVE_OFF, 10.0, m, True, ctrl)
    ds = 1.6 - profile.pad_above_deck_m
    np.testing.assert_allclose(proc.climb[0, 2:4], [3.0 - ds, -0.4 - 0.3])
    assert proc.wave_offs[0] == 1 and math.isnan(proc.track_t0[0])
    cm, live = proc.measurement(m, np.ones(1, bool))
    assert live[0]
    np.testing.assert_allclose(cm.pad_pos_ned_m, m.pad_pos_ned_m)
    # the reference starts at the relative state: no jump in e1, e2 at the wave-off
    ref = proc.reference(10.0, cm)
    assert float(ref.height_m[0]) == pytest.approx(3.0 - ds)
    assert float(ref.height_rate_m_s[0]) == pytest.approx(-0.7)


def test_wave_off_climbs_above_the_frozen_mean_deck_when_the_deck_is_stale(setup):
    vehicle, profile, gains, tm = setup
    ctrl = LandingController(gains, vehicle, profile, tm, (1,))
    proc = LandingProcedure(profile, vehicle, 1, Phase.DESCEND)
    proc.update_deck_mean(0.0, np.array([[0.5, 0.5, -1.0]]), np.ones(1, bool))
    m = _meas(1, z=-3.0, vz=0.4, pad_z=-1.6)
    proc.enter(0, Phase.WAVE_OFF, 10.0, m, False, ctrl)
    mean = 1.0 - profile.pad_above_deck_m
    np.testing.assert_allclose(proc.climb[0, 2:4], [3.0 - mean, -0.4])
    # the controller flies on the frozen pad: at the mean deck, still, at the last fresh north-east
    cm, live = proc.measurement(m, np.zeros(1, bool))
    assert not live[0]
    np.testing.assert_allclose(cm.pad_pos_ned_m[0], [0.5, 0.5, -1.0])
    np.testing.assert_allclose(cm.pad_vel_ned_m_s[0], 0.0)


def test_track_reference_is_the_landing_descent_and_attraction_time_eq28(setup):
    vehicle, profile, gains, tm = setup
    ctrl = LandingController(gains, vehicle, profile, tm, (1,))
    proc = LandingProcedure(profile, vehicle, 1, Phase.CLIMB)
    m = _meas(1, z=-11.0, vz=0.0, pad_z=-1.0, pad_vz=0.0)
    proc.attempts[0] = 1
    proc.enter(0, Phase.TRACK, 20.0, m, True, ctrl)
    s0 = refs.sigmoid_descent(0.0, profile.hover_height_m, profile.final_height_m, profile.track_duration_s,
                              profile.descent_duration_s)
    e0 = np.array([11.0 - (1.0 - profile.pad_above_deck_m) - float(s0.height_m), -float(s0.rate_m_s)])
    assert proc.attraction_s[0] == pytest.approx(float(ctrl.monitor.attraction_time_s(e0)))
    for tt in (0.0, 2.0, 7.0):
        want = refs.landing_descent(tt, profile.hover_height_m, profile.final_height_m, profile.track_duration_s,
                                    profile.descent_duration_s, profile.pad_above_deck_m + profile.final_sink_height_m,
                                    profile.final_sink_rate_m_s, profile.final_sink_accel_m_s2)
        ref = proc.reference(20.0 + tt, m)
        assert float(ref.height_m[0]) == pytest.approx(float(want.height_m))
    inp = proc.inputs(0, 22.0)
    assert inp["track_time_s"] == pytest.approx(2.0) and inp["attempts"] == 1


def test_descent_waits_for_a_long_lateral_transfer(setup):
    """A retry that starts far from the pad (a drift in the autopilot's failsafe): tracking lasts
    the transfer's remaining time plus transfer_settle_s, so the descent starts over the pad; a
    short transfer leaves the nominal tracking time."""
    vehicle, profile, gains, tm = setup
    ctrl = LandingController(gains, vehicle, profile, tm, (1,))
    for off_m, want in ((28.0, None), (0.5, profile.retry_track_duration_s)):
        proc = LandingProcedure(profile, vehicle, 1, Phase.LINK_LOST)
        m = _meas(1, z=-9.0, vz=0.0, pad_z=-1.0, pad_vz=0.0, xy=(-off_m, 0.0))
        proc.attempts[0] = 1
        proc.enter(0, Phase.CLIMB, 10.0, m, True, ctrl)  # attempt 2: climb and transfer from here
        transfer_s = off_m / profile.lateral_transfer_speed_m_s
        proc.enter(0, Phase.TRACK, 14.0, m, True, ctrl)
        if want is None:
            want = 10.0 + transfer_s - 14.0 + profile.transfer_settle_s
            assert want > profile.retry_track_duration_s
        assert proc.track_duration[0] == pytest.approx(want)
        assert proc.inputs(0, 14.0)["track_duration_s"] == pytest.approx(want)
        # the reference is eq. 33 with t0 = the extended tracking time
        for tt in (profile.retry_track_duration_s, want, want + 5.0):
            oracle = refs.landing_descent(tt, profile.hover_height_m, profile.final_height_m, want,
                                          profile.descent_duration_s,
                                          profile.pad_above_deck_m + profile.final_sink_height_m,
                                          profile.final_sink_rate_m_s, profile.final_sink_accel_m_s2)
            ref = proc.reference(14.0 + tt, m)
            assert float(ref.height_m[0]) == pytest.approx(float(oracle.height_m))


def test_deck_mean_is_a_first_order_low_pass(setup):
    vehicle, profile, *_ = setup
    proc = LandingProcedure(profile, vehicle, 2)
    ok = np.array([True, False])
    proc.update_deck_mean(0.0, np.array([[0, 0, -1.0], [0, 0, -1.0]]), ok)
    proc.update_deck_mean(0.5, np.array([[0, 0, -2.0], [0, 0, -2.0]]), ok)
    d0 = 1.0 - profile.pad_above_deck_m
    want = d0 + (1.0 - 0.0) * min(1.0, 0.5 / profile.deck_mean_time_constant_s)
    assert proc.deck_mean[0] == pytest.approx(want)
    assert math.isnan(proc.deck_mean[1])  # stale deck data never feed the mean


def test_invalid_and_contact_timers(setup):
    vehicle, profile, gains, tm = setup
    proc = LandingProcedure(profile, vehicle, 2, Phase.DESCEND)
    proc.update_invalid(np.array([True, False]), 0.02)
    proc.update_invalid(np.array([True, False]), 0.02)
    np.testing.assert_allclose(proc.invalid_s, [0.0, 0.04])
    # resting on the pad: thrust far below the weight yet no acceleration -> the pad pushes
    cmd = types.SimpleNamespace(e1_m=np.zeros(2), v_noise=np.array([0.1, 2.0 + profile.wave_off_v_margin]),
                                thrust_n=np.full(2, 0.5), tilt_cos=np.ones(2))
    z = -(1.0 + vehicle.landing_gear_height_m)
    m = _meas(2, z=z, vz=0.0, pad_z=-1.0, pad_vz=0.0)
    live = np.ones(2, bool)
    for _ in range(60):
        proc.accumulate(1.0, 0.02, m, cmd, live)
    push = GRAVITY_M_S2 - 0.5 / vehicle.mass_kg  # h_ddot = 0 minus (T c / m - g)
    np.testing.assert_allclose(proc._push_f, push)  # noqa: SLF001 (white-box oracle)
    assert push > profile.touchdown_force_m_s2
    np.testing.assert_allclose(proc.contact_s, 59 * 0.02)  # the first tick has no previous command
    np.testing.assert_allclose(proc.v_excess_s, [0.0, 60 * 0.02])
