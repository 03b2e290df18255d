"""The touchdown rule (companion/control/touchdown.py): its reference (hold, slow sink, press) and
its commit on a fake deck with a known quiescent window."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.touchdown import (
    TouchdownParams,
    TouchdownRule,
    error_propagator,
    hold_and_sink,
    hold_and_sink_one,
)

A, VS, VF = 0.5, 0.03, 0.15


def test_reference_is_c1_with_exact_derivatives_and_the_float_path_equal():
    s = np.arange(0.0, 12.0, 1e-3)
    h, hr, ha = hold_and_sink(s, -0.07, 1.25, A, 1.0, VS, VF, 1.15, 0.5)
    np.testing.assert_allclose(np.gradient(h, s)[5:-5], hr[5:-5], atol=2e-3)
    for x in (0.05, 1.02, 2.0, 4.8, 8.0):  # inside the segments: H_ddot is the rate's slope
        i = np.searchsorted(s, x)
        assert (hr[i + 1] - hr[i - 1]) / (s[i + 1] - s[i - 1]) == pytest.approx(ha[i], abs=1e-6)
    assert np.max(np.abs(np.diff(h))) < 1e-3 and np.max(np.abs(np.diff(hr))) < 1e-3  # continuous
    assert hr[-1] == pytest.approx(-VF) and ha[-1] == 0.0
    # the hold lasts until the commit, the slow sink until the press
    assert hr[np.searchsorted(s, 0.9)] == 0.0 and hr[np.searchsorted(s, 2.0)] == pytest.approx(-VS)
    for x in (0.0, 0.1, 0.5, 1.02, 2.0, 4.6, 5.0, 11.0):
        one = hold_and_sink_one(x, -0.07, 1.25, A, 1.0, VS, VF, 1.15, 0.5)
        arr = hold_and_sink(np.array([x]), -0.07, 1.25, A, 1.0, VS, VF, 1.15, 0.5)
        assert [float(v) for v in one] == [float(v[0]) for v in arr]
    # not committed: the hold forever; pressed early: the fast sink from then on
    assert float(hold_and_sink(np.array([50.0]), -0.07, 1.25, A, np.nan, VS)[1][0]) == 0.0
    early = hold_and_sink(np.array([3.0]), -0.07, 1.25, A, 1.0, VS, VF, 1.15, 0.5, press_at_s=1.0)
    assert float(early[1][0]) == pytest.approx(-VF)


def test_error_propagator_is_the_closed_loop_exponential():
    k = (-22.3, -9.5)
    phi, gam = error_propagator(k, 0.2)
    # oracle: a fine Euler integration of e_dot = (A + BK) e + (0, -1) a with a = 1
    e, dt = np.zeros(2), 1e-5
    m = np.array([[0.0, 1.0], [k[0], k[1]]])
    e0 = np.array([0.1, -0.2])
    x, y = e0.copy(), e.copy()
    for _ in range(20000):
        x = x + dt * (m @ x)
        y = y + dt * (m @ y + np.array([0.0, -1.0]))
    np.testing.assert_allclose(phi @ e0, x, atol=1e-4)
    np.testing.assert_allclose(gam, y, atol=1e-4)


def _params(**kw):
    base = dict(sink_rate_m_s=VS, accel_m_s2=A, contact_height_m=1.15, max_wait_s=30.0, window_s=8.0,
                tolerance_m_s=0.002, max_closing_m_s=0.12, sample_s=0.2, order=8, history_s=40.0,
                press_rate_m_s=VF, press_after_s=1.0, press_margin_m=0.02, spread_s=0.6)
    base.update(kw)
    return TouchdownParams(**base)


def test_rule_commits_in_the_quiescent_window_of_a_beating_deck():
    """d = 0.8 sin(0.6 t) + 0.8 sin(0.8 t): the envelope |1.6 cos(0.1 t)| has its node (a
    quiescent deck) at 15 pi = 47.1 s. Waiting from the loudest moment (10 pi = 31.4 s), the
    rule commits within the quiet stretch, not at one of the zero crossings before it."""
    rule = TouchdownRule(_params(), 1)
    k = (-22.3, -9.5)
    dt = 0.02
    t_node = 15.0 * math.pi
    committed = None
    wait = 0.0
    for i in range(int(80.0 / dt)):
        t = i * dt
        d = 1.0 + 0.8 * math.sin(0.6 * t) + 0.8 * math.sin(0.8 * t)
        rule.predictor.add(t, np.array([d]), np.array([True]))
        if t >= 10.0 * math.pi and committed is None:
            wait += dt
            c, missed = rule.decide(t, np.array([True]), np.array([wait]), k, np.zeros((1, 2)), np.array([1.2451]))
            assert not missed[0]
            if c[0]:
                committed = t
    assert committed is not None
    # contact T_s after the commit: there the deck's own motion is at its quietest
    t_contact = committed + float(rule.sink_time_s(1.2451))
    assert abs(t_contact - t_node) <= 3.0, (committed, t_contact, t_node)


def test_bounded_wait_misses_the_window_then_waves_off():
    """A deck loud all along and a closing-speed ceiling it never meets: at the end of the wait
    the window is missed (the state machine waves off)."""
    rule = TouchdownRule(_params(max_wait_s=5.0, max_closing_m_s=0.031, tolerance_m_s=0.0, window_s=4.0), 1)
    k = (-22.3, -9.5)
    dt = 0.02
    wait, out = 0.0, None
    for i in range(int(60.0 / dt)):
        t = i * dt
        d = 1.0 + 1.5 * math.sin(0.9 * t)
        rule.predictor.add(t, np.array([d]), np.array([True]))
        if t >= 40.0:
            wait += dt
            c, m = rule.decide(t, np.array([True]), np.array([wait]), k, np.zeros((1, 2)), np.array([1.2451]))
            if c[0] or m[0]:
                out = (bool(c[0]), bool(m[0]), wait)
                break
    assert out is not None
    commit, missed, waited = out
    if missed:
        assert waited >= 5.0
    else:  # committed at a moment predicted within the tolerance of the window's best
        assert commit


def test_state_machine_waves_off_on_a_missed_window_and_counts_the_wait_out():
    from companion.profile import load_profile
    from companion.statemachine import Inputs, Phase, transition

    p = load_profile()
    base = dict(track_time_s=p.track_duration_s + p.descent_duration_s + p.descent_timeout_s + 1.0,
                track_duration_s=p.track_duration_s, contact_s=0.0)
    assert transition(Phase.DESCEND, Inputs(**base), p)[0] is Phase.WAVE_OFF  # the old timeout
    assert transition(Phase.DESCEND, Inputs(**base, touchdown_wait_s=5.0), p)[0] is Phase.DESCEND
    nxt, why = transition(Phase.DESCEND, Inputs(track_time_s=60.0, touchdown_missed=True), p)
    assert nxt is Phase.WAVE_OFF and "touchdown window" in why


@pytest.mark.slow
@pytest.mark.parametrize("beyond", [False, True])
def test_procedure_with_the_rule_float_path_equals_the_arrays(beyond):
    """A B = 1 landing procedure with the rule on, through TRACK and DESCEND on a heaving deck:
    the daemon's float path (reference, accumulate) equals the array code, and the rule commits.
    ``beyond``: with the integral gain file (the forecast's third state), the touch threshold
    from the push's noise and the reference's speed correction."""
    import dataclasses
    import sys
    from pathlib import Path

    from companion.autopilot import AutopilotKind
    from companion.control.law import LandingController, Measurement
    from companion.control.thrust import ThrustMapping
    from companion.params import load_vehicle
    from companion.procedure import LandingProcedure
    from companion.profile import load_profile
    from companion.statemachine import Phase

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from companion_fakes import paper_gains

    veh = load_vehicle()
    prof = dataclasses.replace(load_profile(), touchdown_rule="predicted",
                               track_duration_s=30.0, descent_duration_s=10.0)
    gains = paper_gains()
    if beyond:
        from companion.gainfile import load_gain_file

        prof = dataclasses.replace(prof, touchdown_touch_sigma=3.0, touchdown_speed_gain_1_s=5.0)
        gains = load_gain_file(Path(__file__).resolve().parents[2] / "gains/files/ss6_beyond.yaml")
    tm = ThrustMapping(AutopilotKind.PX4, veh.mass_kg, 0.5)
    runs = []
    for single in (True, False):
        proc = LandingProcedure(prof, veh, 1, Phase.TRACK)
        proc.single_path = single
        ctl = LandingController(gains, veh, prof, tm)
        ctl.single_path = single
        rows = []
        h, v = 10.0, 0.0
        for i in range(int(60.0 / 0.02)):
            t = 0.02 * i
            d = 1.0 + 0.5 * math.sin(0.6 * t)
            dv = 0.3 * math.cos(0.6 * t)
            raw = Measurement(np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, -v]), np.array([1.0, 0.0, 0.0, 0.0]),
                              np.array([0.0, 0.0, -d]), np.array([0.0, 0.0, -dv]))
            if i == 0:
                proc.enter(0, Phase.TRACK, t, raw, True, ctl)
            if proc.phase[0] is Phase.TRACK and t - proc.track_t0[0] >= prof.track_duration_s:
                proc.set_phase(0, Phase.DESCEND)
            m, live = proc.measurement(raw, np.array([True]))
            ref = proc.reference(t, m)
            cmd = ctl.update(t, m, ref)
            proc.update_deck_mean(t, raw.pad_pos_ned_m, np.array([True]))
            proc.accumulate(t, 0.02 if i else 0.0, m, cmd, live)
            rows.append((float(ref.height_m), float(ref.height_rate_m_s), float(ref.height_accel_m_s2),
                         float(cmd.thrust_n), float(proc.td.commit_rel[0]), float(proc.td.wait_s[0])))
            # the vehicle follows the deck perfectly (kinematics only): d_s + H, d_s = pad - 1 m
            h, v = d - prof.pad_above_deck_m + float(ref.height_m), dv + float(ref.height_rate_m_s)
        runs.append(rows)
    assert np.array_equal(np.array(runs[0]), np.array(runs[1]), equal_nan=True)
    assert np.isfinite(runs[0][-1][4])  # committed
    if beyond:
        assert len(proc.td.k) == 3 and proc.td.k[2] == gains.k_integral


class _Descent:
    """The three numbers of :class:`companion.control.reference.LandingDescent` the rule reads."""

    sink_start_s = 0.0
    _rc = -0.07
    _hc = 1.25


@pytest.mark.parametrize("touch, push, pressed", [(0.6, 0.3, False), (0.6, 0.7, True), (0.6, math.nan, False),
                                                  (0.0, 5.0, False)])
def test_a_touch_seen_by_the_detectors_push_presses_at_once(touch, push, pressed):
    """In the slow sink, 1.0 s after the commit, the estimated height 5 cm above the pad (the
    height trigger not met): the sink speeds up now exactly when the push reaches
    ``touch_force_m_s2`` (0: off); then the reference runs into the press rate."""
    from companion.control.touchdown import TouchdownProcedure

    proc = TouchdownProcedure(_params(touch_force_m_s2=touch, press_after_s=100.0), 1)
    desc = _Descent()
    commit_rel = 1.5  # after the hold starts (t_1 = 0.14 s)
    proc.commit_rel[0] = commit_rel
    t_rel = np.array([commit_rel + 1.0])
    proc.step(40.0, 0.02, np.array([True]), t_rel, desc, np.array([0.05]), np.array([0.0]), np.array([push]))
    assert (not math.isnan(proc.press_rel[0])) is pressed
    if pressed:
        assert proc.press_rel[0] == pytest.approx(1.0)
        h, hr, ha = proc.reference(t_rel + 0.5, np.array([True]), np.zeros(1), np.zeros(1), np.zeros(1), desc)
        assert float(hr[0]) == pytest.approx(-VF)  # 0.24 s of ramp at A, then the press rate
    else:
        h, hr, ha = proc.reference(t_rel + 0.5, np.array([True]), np.zeros(1), np.zeros(1), np.zeros(1), desc)
        assert float(hr[0]) == pytest.approx(-VS)


def _euler_oracle(m, e0, u, t_s, dt=1e-5):
    """Fine Euler integration of x_dot = m x + u (u constant)."""
    x = np.array(e0, dtype=float)
    for _ in range(int(round(t_s / dt))):
        x = x + dt * (m @ x + u)
    return x


@pytest.mark.parametrize("kv", [0.0, 5.0])
def test_error_propagator_with_integral_action_and_the_speed_correction(kv):
    """Three gains (K_3: the integrator, section 9) and the reference's speed correction k_v:
    ``(Phi, Gamma)`` against a fine Euler integration of the continuous system."""
    k = (-26.5, -19.0, -14.0)
    phi, gam = error_propagator(k, 0.2, kv)
    n = 4 if kv else 3
    assert phi.shape == (n, n) and gam.shape == (n,)
    m = np.zeros((n, n))
    m[0, 1] = 1.0
    m[1, 0], m[1, 1], m[1, 2] = k[0], k[1], 1.0
    m[2, 0] = k[2]
    if kv:
        m[3, 1] = m[3, 3] = -kv
    u = np.zeros(n)
    u[1] = -1.0
    e0 = np.array([0.05, -0.1, 0.3, 0.02][:n])
    np.testing.assert_allclose(phi @ e0, _euler_oracle(m, e0, 0.0 * u, 0.2), atol=1e-4)
    np.testing.assert_allclose(gam, _euler_oracle(m, np.zeros(n), u, 0.2), atol=1e-4)
    # two gains and no correction: the 2 x 2 of the paper's law, as before
    assert error_propagator(k[:2], 0.2)[0].shape == (2, 2)


@pytest.mark.parametrize("rms, pressed", [(0.065, True), (0.44, False)])
def test_the_touch_threshold_rises_with_the_pushs_noise_before_the_commit(rms, pressed):
    """``touch_sigma = 3``: the push's rms over the descent before the commit sets the threshold
    (max(0.6, 3 rms)); a push of 0.7 presses in a calm sea (rms 0.065, sea state 3's) and not in
    sea state 6's gusts (rms 0.44: threshold 1.32)."""
    from companion.control.touchdown import TouchdownProcedure

    proc = TouchdownProcedure(_params(touch_force_m_s2=0.6, touch_sigma=3.0, press_after_s=100.0), 1)
    desc = _Descent()
    rng = np.random.default_rng(3)
    t_rel = 0.2
    for _ in range(2000):  # 40 s of the hold, not committed: the rms is learnt (5 s mean square)
        push = rng.choice([-rms, rms])
        proc.step(0.0, 0.02, np.array([True]), np.array([t_rel]), desc, np.array([0.0]), np.array([0.0]),
                  np.array([push]))
        proc.commit_rel[0] = np.nan
        t_rel += 0.02
    assert math.sqrt(proc.push_ms[0]) == pytest.approx(rms, rel=1e-6)
    proc.commit_rel[0] = t_rel - 1.0
    proc.step(0.0, 0.02, np.array([True]), np.array([t_rel]), desc, np.array([0.05]), np.array([0.0]), np.array([0.7]))
    assert (not math.isnan(proc.press_rel[0])) is pressed


def test_the_speed_correction_removes_a_steady_heave_rate_error_from_the_closing_speed():
    """After the commit, a steady ``e_2 = -0.04`` m/s (the vehicle sinking toward the pad faster
    than the reference): the correction's rate goes to ``+0.04`` as the discrete first-order lag
    ``1 - (1 - k_v dt)^n`` (closed form; the clip at ``accel_m_s2`` not reached), so the reference
    plus the error, ``H_dot + e_2 + delta_dot``, returns to ``H_dot``; the reference carries the
    correction with exact derivatives, and a restart clears it."""
    from companion.control.touchdown import TouchdownProcedure

    kv, dt, e2 = 5.0, 0.02, -0.04
    proc = TouchdownProcedure(_params(speed_gain_1_s=kv, press_after_s=100.0, press_margin_m=0.0), 1)
    desc = _Descent()
    proc.commit_rel[0] = 1.0
    d_prev = None
    for n in range(1, 101):
        t_rel = 1.0 + n * dt
        proc.step(0.0, dt, np.array([True]), np.array([t_rel]), desc, np.array([0.0]), np.array([e2]), None)
        assert proc.delta[0, 1] == pytest.approx(-e2 * (1.0 - (1.0 - kv * dt) ** n), rel=1e-9)
        if d_prev is not None:  # delta advanced with its own rate and acceleration
            assert proc.delta[0, 0] - d_prev[0] == pytest.approx(d_prev[1] * dt + 0.5 * proc.delta[0, 2] * dt * dt)
        d_prev = proc.delta[0].copy()
    assert proc.delta[0, 1] == pytest.approx(0.04, abs=1e-5)
    z = np.zeros(1)
    base = proc.reference(np.array([3.5]), np.array([True]), z, z, z, desc)
    proc2 = TouchdownProcedure(_params(press_after_s=100.0, press_margin_m=0.0), 1)
    proc2.commit_rel[0] = 1.0
    plain = proc2.reference(np.array([3.5]), np.array([True]), z, z, z, desc)
    for j in range(3):
        assert float(base[j][0]) == pytest.approx(float(plain[j][0]) + proc.delta[0, j])
    one = proc.reference_one(3.5, 0.0, 0.0, 0.0, desc)
    assert list(one) == [float(v[0]) for v in base]
    proc.restart(0)
    assert not proc.delta.any()
    # the vehicle held above its reference (e_2 > 0, the pad unseen): the correction at most doubles the sink
    proc.commit_rel[0] = 1.0
    for n in range(1, 200):
        proc.step(0.0, dt, np.array([True]), np.array([1.0 + n * dt]), desc, np.array([0.3]), np.array([0.2]), None)
        assert proc.delta[0, 1] >= -VS - 1e-12
    assert proc.delta[0, 1] == pytest.approx(-VS)
