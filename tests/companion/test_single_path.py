"""The daemon's single-landing paths in plain floats equal the batched numpy reference.

:func:`companion.control.single.update_one` (``LandingController.update`` at batch shape ``()``),
``LandingProcedure.reference`` / ``accumulate`` at B = 1 and the fast frame helpers do the same
operations in the same order as the numpy code the campaign runs: the results must be equal bit
for bit, over seeded random ticks that cross every phase and include NaN, idle, saturated,
tilt-limited and time-gap inputs.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from companion import frames
from companion.autopilot import AutopilotKind
from companion.control.baseline import PIDGains, make_controller
from companion.control.law import Command, LandingController, Measurement, Reference
from companion.control.thrust import ThrustMapping
from companion.params import load_vehicle
from companion.procedure import PHASES, LandingProcedure
from companion.profile import load_profile
from companion.statemachine import Phase

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from companion_fakes import paper_gains  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")  # NaN inputs on the numpy side

VEH = load_vehicle()
PROF = load_profile()


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def _maybe_nan(rng, x, p=0.03):
    x = np.array(x, dtype=float)
    if rng.random() < p:
        x[rng.integers(x.size)] = rng.choice([np.nan, np.inf, -np.inf])
    return x


def _random_tick(rng, i):
    big = rng.random() < 0.1  # saturations and tilt limits
    s = 5.0 if big else 1.0
    q = frames.quat_from_euler(rng.normal() * 0.2 * s, rng.normal() * 0.2 * s, rng.uniform(-4, 4))
    meas = Measurement(_maybe_nan(rng, rng.normal(size=3) * s + [0, 0, -10]), _maybe_nan(rng, rng.normal(size=3) * s),
                       _maybe_nan(rng, q), _maybe_nan(rng, rng.normal(size=3) * 0.2 * s + [0, 0, -1]),
                       _maybe_nan(rng, rng.normal(size=3) * 0.5 * s))
    off = _maybe_nan(rng, rng.normal(size=2)) if rng.random() < 0.5 else 0.0
    ref = Reference(np.float64(rng.uniform(0, 10)), np.float64(rng.normal() * 0.2 * s), np.float64(rng.normal() * 0.1 * s),
                    np.float64(_maybe_nan(rng, [rng.uniform(-4, 4)])[0]), off,
                    rng.normal(size=2) * 0.1 if rng.random() < 0.5 else 0.0,
                    rng.normal(size=2) * 0.1 if rng.random() < 0.5 else 0.0, bool(rng.random() < 0.1))
    return meas, ref


def _assert_commands_equal(a: Command, b: Command, where) -> None:
    for f in dataclasses.fields(Command):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True) and np.shape(x) == np.shape(y), \
            (where, f.name, x, y)


@pytest.mark.parametrize("controller", ["ie", "pid"])
@pytest.mark.parametrize("kind", list(AutopilotKind))
def test_controller_single_path_is_bit_equal_to_the_numpy_reference(controller, kind):
    rng = np.random.default_rng(11)
    tm = ThrustMapping(kind, 0.45, VEH.mass_kg)
    pid = PIDGains(kp=6.12, ki=0.204, kd=3.69)
    fast = make_controller(controller, paper_gains(), VEH, PROF, tm, pid=pid)
    ref_ctl = make_controller(controller, paper_gains(), VEH, PROF, tm, pid=pid)
    ref_ctl.single_path = False
    assert fast.single_path and not ref_ctl.single_path
    t = 0.0
    for i in range(1500):
        if i % 500 == 0:
            q0 = frames.quat_from_euler(rng.normal() * 0.1, rng.normal() * 0.1, rng.uniform(-3, 3))
            fast.reset(q0)
            ref_ctl.reset(q0)
        t += float(rng.choice([0.02, 0.02, 0.0, -0.01, 0.5, 0.021]))
        meas, ref = _random_tick(rng, i)
        a = fast.update(t, meas, ref)
        b = ref_ctl.update(t, meas, ref)
        _assert_commands_equal(a, b, i)
        assert _same(fast.state.wind_estimate_ned_m_s2, ref_ctl.state.wind_estimate_ned_m_s2), i
        assert _same(fast.state.specific_force_m_s2, ref_ctl.state.specific_force_m_s2), i
        assert _same(fast.state.t_prev_s, ref_ctl.state.t_prev_s), i
    assert fast.counters.as_dict() == ref_ctl.counters.as_dict()
    assert fast.counters.non_finite > 0 and fast.counters.tilt_limited > 0 and fast.counters.thrust_saturated > 0


def test_controller_single_path_is_taken_only_for_one_landing():
    ctl = LandingController(paper_gains(), VEH, PROF, ThrustMapping(AutopilotKind.PX4, 0.5, VEH.mass_kg), (3,))
    meas = Measurement(np.zeros((3, 3)) + [0, 0, -5], np.zeros((3, 3)), np.tile([1.0, 0, 0, 0], (3, 1)),
                       np.zeros((3, 3)), np.zeros((3, 3)))
    c = ctl.update(0.0, meas, Reference(np.full(3, 5.0), np.zeros(3), np.zeros(3), np.zeros(3)))
    assert c.q_ned_to_frd.shape == (3, 4)


def test_math_functions_give_numpy_float64_results():
    """The single path's premise: math's sin, cos, tan, atan, atan2, asin, sqrt and float ``%``
    give numpy's float64 results bit for bit on this platform (numpy's square is ``x * x``)."""
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.normal(size=20000) * 3, rng.uniform(-1, 1, 20000), [0.0, -0.0, 1e-300, 1e300]])
    y = rng.normal(size=x.size)
    xs, ys = x.tolist(), y.tolist()
    for nf, mf in ((np.sin, math.sin), (np.cos, math.cos), (np.tan, math.tan), (np.arctan, math.atan)):
        assert np.array_equal(nf(x), [mf(v) for v in xs]), nf
    assert np.array_equal(np.arcsin(np.clip(x, -1, 1)), [math.asin(min(max(v, -1.0), 1.0)) for v in xs])
    assert np.array_equal(np.arctan2(x, y), [math.atan2(u, v) for u, v in zip(xs, ys, strict=True)])
    assert np.array_equal(np.sqrt(np.abs(x)), [math.sqrt(abs(v)) for v in xs])
    assert np.array_equal((x + np.pi) % (2.0 * np.pi) - np.pi, [(v + np.pi) % (2.0 * np.pi) - np.pi for v in xs])
    assert np.array_equal(x ** 2, [v * v for v in xs])


_STATE = ("codes", "attempts", "wave_offs", "deck_mean", "deck_mean_t", "pad_xy", "hold_pos", "yaw_hold", "climb",
          "climb_done", "transfer_t0", "transfer_dur", "transfer_off0", "track_t0", "track_duration", "attraction_s",
          "invalid_s", "contact_s", "v_excess_s", "last_v_noise", "_prev_vz", "_prev_thrust", "_prev_tilt",
          "_push_f", "_rel_h_f")


def _assert_procs_equal(a: LandingProcedure, b: LandingProcedure, where) -> None:
    for k in _STATE:
        x, y = getattr(a, k), getattr(b, k)
        assert x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), (where, k, x, y)
    assert a.phase == b.phase


def _assert_refs_equal(a: Reference, b: Reference, where) -> None:
    for f in dataclasses.fields(Reference):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert np.shape(x) == np.shape(y) and np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True), \
            (where, f.name, x, y)
        assert type(np.asarray(x)[()]) is type(np.asarray(y)[()]), (where, f.name, type(x), type(y))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_procedure_single_path_is_bit_equal_to_the_array_reference(seed):
    """reference, accumulate, update_deck_mean, update_invalid, hold_yaw at B = 1 in floats equal
    the array code over random ticks through every phase entry (climb, track, wave-off, link
    loss), NaN measurements, stale decks, time gaps and sink-phase descents."""
    rng = np.random.default_rng(100 + seed)
    ctl = LandingController(paper_gains(), VEH, PROF, ThrustMapping(AutopilotKind.PX4, 0.5, VEH.mass_kg))
    fast = LandingProcedure(PROF, VEH, 1, Phase.WAIT_LINK)
    ref_p = LandingProcedure(PROF, VEH, 1, Phase.WAIT_LINK)
    ref_p.single_path = False
    t = 0.0
    entries = (Phase.CLIMB, Phase.TRACK, Phase.WAVE_OFF, Phase.LINK_LOST)
    seen: set = set()
    for i in range(1500):
        t += float(rng.choice([0.02, 0.02, 0.02, 0.0, 0.3, 7.0]))
        meas, _ = _random_tick(rng, i)
        ok = np.array([bool(rng.random() < 0.85)])
        if rng.random() < 0.04:
            ph = entries[rng.integers(len(entries))]
            fast.enter(0, ph, t, meas, bool(ok[0]), ctl)
            ref_p.enter(0, ph, t, meas, bool(ok[0]), ctl)
        elif rng.random() < 0.03:
            ph = PHASES[rng.integers(len(PHASES))]
            fast.set_phase(0, ph)
            ref_p.set_phase(0, ph)
        if rng.random() < 0.01:
            fast.yaw_hold[0] = ref_p.yaw_hold[0] = np.nan
        for p in (fast, ref_p):
            p.hold_yaw(meas.q_ned_to_frd)
            p.update_deck_mean(t, meas.pad_pos_ned_m, ok)
        m_a, live_a = fast.measurement(meas, ok)
        m_b, live_b = ref_p.measurement(meas, ok)
        assert np.array_equal(live_a, live_b)
        ra = fast.reference(t, m_a)
        rb = ref_p.reference(t, m_b)
        _assert_refs_equal(ra, rb, i)
        cmd = ctl.update(t, m_a, ra)
        valid = np.array([bool(cmd.finite) and rng.random() < 0.95])
        dt = float(rng.choice([0.02, 0.0, 0.1]))
        for p, m, lv in ((fast, m_a, live_a), (ref_p, m_b, live_b)):
            p.update_invalid(valid, dt)
            p.accumulate(t, dt, m, cmd, lv)
        _assert_procs_equal(fast, ref_p, i)
        ia, ib = fast.inputs(0, t), ref_p.inputs(0, t)
        assert ia.keys() == ib.keys() and all(ia[k] == ib[k] or (ia[k] != ia[k] and ib[k] != ib[k]) for k in ia), i
        seen.add((fast.phase[0], bool(np.isnan(fast.transfer_t0[0])), float(ra.height_rate_m_s) < -0.2))
    # the test went through the phases' references: climbs, transfers, descents down to the sink
    assert {Phase.CLIMB, Phase.TRACK, Phase.WAVE_OFF, Phase.LINK_LOST} <= {s[0] for s in seen}
    assert any(not s[1] for s in seen)


@pytest.mark.parametrize("first", [Phase.CLIMB, Phase.WAVE_OFF])
def test_procedure_single_path_references_through_a_whole_landing(first):
    """A climb with its lateral transfer, then TRACK from the sigmoid's start through its sink
    ramp to the steady sink, DESCEND and TOUCHDOWN: every reference equal."""
    rng = np.random.default_rng(7)
    ctl = LandingController(paper_gains(), VEH, PROF, ThrustMapping(AutopilotKind.PX4, 0.5, VEH.mass_kg))
    procs = [LandingProcedure(PROF, VEH, 1, Phase.STREAM) for _ in range(2)]
    procs[1].single_path = False
    q = frames.quat_from_euler(0.0, 0.0, 0.3)
    meas = Measurement(np.array([6.0, -4.0, -3.0]), np.array([0.1, 0.0, -0.5]), q, np.array([0.0, 0.0, -1.0]),
                       np.array([0.0, 0.0, 0.2]))
    ok = np.array([True])
    for p in procs:
        p.hold_pos[0] = meas.pos_ned_m
        p.hold_yaw(q)
        p.enter(0, first, 0.0, meas, True, ctl)
    t, phases, sinking = 0.0, [first, Phase.TRACK, Phase.DESCEND, Phase.TOUCHDOWN], False
    tc = None
    while t < 200.0:
        t = round(t + 0.05, 10)
        if t == 30.0:
            for p in procs:
                p.enter(0, Phase.TRACK, t, meas, True, ctl)
            tc = 30.0 + float(np.ravel(procs[1]._landing_descent().sink_start_s)[0])
        elif t in (60.0, 190.0):
            for p in procs:
                p.set_phase(0, phases[2 if t == 60.0 else 3])
        m = Measurement(meas.pos_ned_m + rng.normal(size=3) * 0.1, meas.vel_ned_m_s, q, meas.pad_pos_ned_m,
                        meas.pad_vel_ned_m_s)
        (ma, _), (mb, _) = procs[0].measurement(m, ok), procs[1].measurement(m, ok)
        _assert_refs_equal(procs[0].reference(t, ma), procs[1].reference(t, mb), t)
        sinking = sinking or (tc is not None and t > tc)
    assert sinking


def test_euler_from_quat_of_one_attitude_equals_the_batched_code():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(4000, 4))
    q[::7] /= np.linalg.norm(q[::7], axis=1, keepdims=True)
    q[5, 1] = np.nan
    q[9, 2] = np.inf
    batch = frames.euler_from_quat(q)
    for i in range(q.shape[0]):
        one = frames.euler_from_quat(q[i])
        for k in range(3):
            assert type(one[k]) is np.float64 and np.array_equal(one[k], batch[k][i], equal_nan=True), (i, k)
