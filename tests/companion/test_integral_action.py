"""Integral action in the heave law (schema-2 gain files): the anti-windup rules, the float path
bit-equal to the batch path with an integrator, the hover-thrust error removed in a closed loop,
schema-2 loading (projections, tampering) and the loader's refusal of gain files outside the limits."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from companion import ellipsoid
from companion.autopilot import AutopilotKind
from companion.constants import GRAVITY_M_S2
from companion.control.altitude import IntegralAction
from companion.control.law import LandingController, Measurement, Reference
from companion.control.thrust import ThrustMapping
from companion.errors import GainFileError
from companion.gain_fit import OVERRIDE_OPTION, check_gain_limits, limits_refusal
from companion.gainfile import load_gain_file
from companion.params import load_vehicle
from companion.profile import load_profile

ROOT = Path(__file__).resolve().parents[2]
SS6_INTEGRAL = ROOT / "gains" / "files" / "ss6_integral.yaml"
VEH = load_vehicle()
PROF = load_profile()

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")


@pytest.fixture(scope="module")
def gains():
    return load_gain_file(SS6_INTEGRAL)


def test_schema2_file_loads_with_its_augmented_certificates(gains):
    assert gains.schema == "shipdeck-gains/2" and gains.has_integral and gains.k_integral < 0
    assert gains.k.shape == (2,) and gains.p_augmented is not None
    for name, p2 in (("nominal", gains.p_nominal), ("noise", gains.p_noise), ("noise_tight", gains.p_noise_tight)):
        p3 = gains.p_augmented[name]
        assert p3.shape == (3, 3)
        np.testing.assert_array_equal(p2, ellipsoid.project(p3))
    # the bounds are the projections' and the impulse bound m sqrt(P[1, 1])
    assert gains.e2_max_m_s == pytest.approx(math.sqrt(min(gains.p_noise[1, 1], gains.p_noise_tight[1, 1])))
    assert gains.u_feedback_m_s2 + gains.integral_limit_m_s2 <= gains.u_max_m_s2
    assert gains.control_rate_hz == 50.0


def test_schema1_files_still_load_as_the_papers_law():
    g = load_gain_file(ROOT / "gains" / "paper_ss6.yaml")
    assert not g.has_integral and g.p_augmented is None
    ctl = LandingController(g, VEH, PROF, ThrustMapping(AutopilotKind.PX4, 0.5, VEH.mass_kg))
    assert ctl.integral is None


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.__setitem__("K_integral", 0.5), "K_integral: expected a number < 0"),
    (lambda d: d.__setitem__("K_integral", d["K_integral"] * 3), "augmented certificate does not hold"),
    (lambda d: d["design"].__setitem__("integral_limit_m_s2", 5.0), "exceed design.u_max_m_s2"),
    (lambda d: d.__setitem__("P_noise", [r[:2] for r in d["P_noise"][:2]]), "expected a 3x3"),
    (lambda d: d["design"].pop("u_feedback_m_s2"), "design.u_feedback_m_s2 is missing"),
])
def test_tampered_schema2_files_are_refused_with_one_line(tmp_path, mutate, match):
    doc = yaml.safe_load(SS6_INTEGRAL.read_text())
    mutate(doc)
    p = tmp_path / "g.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    with pytest.raises(GainFileError, match=match) as info:
        load_gain_file(p)
    assert "\n" not in str(info.value)


def test_anti_windup_clamp_freeze_and_hold():
    ia = IntegralAction.from_gains(-10.0, 1.25, 2.0, 20.0)
    assert ia is not None and IntegralAction.from_gains(0.0, 1.25, 2.0, 20.0) is None
    assert ia.lo_m_s2 == pytest.approx(2.0 / 1.25 - GRAVITY_M_S2) and ia.hi_m_s2 == pytest.approx(16.0 - GRAVITY_M_S2)
    # integrates K_3 e_1 dt
    assert ia.step(0.0, -0.1, 0.02, False) == pytest.approx(0.02)
    # clamped to the thrust margin, either way
    assert ia.step(0.0, -1e6, 1.0, False) == pytest.approx(ia.hi_m_s2)
    assert ia.step(0.0, 1e6, 1.0, False) == pytest.approx(ia.lo_m_s2)
    # frozen (held) while saturated / idle / not finite, per member of a batch
    out = ia.step(np.array([1.0, 1.0, 1.0]), np.array([-0.1, -0.1, np.nan]), 0.02, np.array([True, False, False]))
    np.testing.assert_array_equal(out, [1.0, 1.0 + 0.02, 1.0])
    # the float path equals the array path
    for i0, e1, dt, fr in ((0.3, -0.2, 0.02, False), (0.3, 5e5, 0.1, False), (0.3, math.nan, 0.02, False),
                           (0.3, -0.2, 0.02, True)):
        assert ia.step_one(i0, e1, dt, fr) == float(ia.step(i0, e1, dt, fr))


def _random_tick(rng):
    from companion import frames

    big = rng.random() < 0.1
    s = 5.0 if big else 1.0
    q = frames.quat_from_euler(rng.normal() * 0.2 * s, rng.normal() * 0.2 * s, rng.uniform(-4, 4))
    z = rng.normal(size=3) * s + [0, 0, -10]
    if rng.random() < 0.03:
        z[2] = np.nan
    meas = Measurement(z, rng.normal(size=3) * s, q, rng.normal(size=3) * 0.2 * s + [0, 0, -1], rng.normal(size=3) * 0.5 * s)
    ref = Reference(np.float64(rng.uniform(0, 10)), np.float64(rng.normal() * 0.2 * s), np.float64(rng.normal() * 0.1 * s),
                    np.float64(rng.uniform(-3, 3)), 0.0, 0.0, 0.0, bool(rng.random() < 0.1))
    return meas, ref


@pytest.mark.parametrize("kind", list(AutopilotKind))
def test_float_path_is_bit_equal_to_the_batch_path_with_an_integrator(gains, kind):
    rng = np.random.default_rng(17)
    tm = ThrustMapping(kind, 0.45, VEH.mass_kg)
    fast = LandingController(gains, VEH, PROF, tm)
    ref_ctl = LandingController(gains, VEH, PROF, tm)
    ref_ctl.single_path = False
    t = 0.0
    moved = 0
    for i in range(800):
        t += float(rng.choice([0.02, 0.02, 0.0, 0.5]))
        meas, ref = _random_tick(rng)
        a = fast.update(t, meas, ref)
        b = ref_ctl.update(t, meas, ref)
        for name in ("thrust", "u_m_s2", "thrust_n", "e1_m", "v_noise"):
            assert np.array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), equal_nan=True), (i, name)
        x, y = float(fast.state.heave_integral_m_s2), float(ref_ctl.state.heave_integral_m_s2)
        assert x == y, i
        moved += x != 0.0
    assert moved > 100 and fast.counters.as_dict() == ref_ctl.counters.as_dict()
    assert fast.counters.thrust_saturated > 0


@pytest.mark.parametrize("error", [-0.3, 0.3])
def test_hover_thrust_error_is_removed_in_a_closed_loop(gains, error):
    """The vertical channel flown through the PX4 mapping with MPC_THR_HOVER = true * (1 + error):
    the paper's law keeps a steady offset, the integral law none (hover at 1 m above a still deck)."""
    hover_true = VEH.hover_thrust_norm
    tm = ThrustMapping(AutopilotKind.PX4, hover_true * (1 + error), VEH.mass_kg)
    t_max_n = VEH.max_thrust_n
    out = {}
    for integral in (True, False):
        ctl = LandingController(gains, VEH, PROF, tm)
        if not integral:
            ctl.integral = None
        h, vh, dt = 1.0, 0.0, 0.02
        for i in range(1500):
            meas = Measurement(np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, -vh]), np.array([1.0, 0, 0, 0]),
                               np.array([0.0, 0.0, PROF.pad_above_deck_m]), np.zeros(3))
            cmd = ctl.update(i * dt, meas, Reference(np.float64(1.0), np.float64(0.0), np.float64(0.0), np.float64(0.0)))
            acc = float(cmd.thrust) * t_max_n / VEH.mass_kg - GRAVITY_M_S2  # the true thrust
            vh += acc * dt
            h += vh * dt
        out[integral] = float(cmd.e1_m)
    k1 = gains.k[0]
    # without the integrator the offset is the hover error's: u = (1/(1+err) - 1) g = K_1 e_1
    assert out[False] == pytest.approx(GRAVITY_M_S2 * (1 / (1 + error) - 1) / k1, rel=0.05)
    assert abs(out[True]) < 1e-3


def _nominal_file(tmp_path):
    """The file ``synth-gains --sea-state 6 --objective nominal`` writes: K = (-200, -54), the
    issue's 50 rad/s design (certified, and its noise-driven command 29 m/s^2)."""
    pytest.importorskip("cvxpy")
    out = tmp_path / "fast.yaml"
    code = subprocess.run([sys.executable, "-m", "tools.synth_gains", "--sea-state", "6", "--objective", "nominal",
                           "--output", str(out), "-q"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert code.returncode == 0, code.stderr
    return out


@pytest.mark.slow
def test_loader_refuses_gains_outside_the_limits_with_one_line(tmp_path):
    path = _nominal_file(tmp_path)
    g = load_gain_file(path)
    why = limits_refusal(g, VEH, 50.0)
    assert why is not None and "noise-driven command" in why and OVERRIDE_OPTION in why and "\n" not in why
    with pytest.raises(GainFileError, match="exceeds the thrust margin"):
        check_gain_limits(g, VEH, 50.0)
    assert check_gain_limits(g, VEH, 50.0, accept_outside_limits=True) is g
    # the companion: exit 2, one line on stderr; the override lets it past the check (then no link: 3)
    base = [sys.executable, "-m", "companion", "--gains", str(path), "--no-log", "--link-timeout", "0.5",
            "--autopilot", "udpin:127.0.0.1:1"]
    r = subprocess.run(base, capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2 and "noise-driven command" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run(base + [OVERRIDE_OPTION], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode != 2, r.stderr


@pytest.mark.slow
def test_shipped_files_are_within_the_limits():
    for p in sorted((ROOT / "gains" / "files").glob("*.yaml")) + [ROOT / "gains" / "paper_ss6.yaml"]:
        assert limits_refusal(load_gain_file(p), VEH, PROF.control_rate_hz) is None, p


def test_refusal_names_a_loop_the_control_rate_cannot_carry(gains):
    import dataclasses

    fast = dataclasses.replace(gains, k=np.array([-2500.0, -70.0]), noise_bound=np.array([1e-4, 1e-4]))
    why = limits_refusal(fast, VEH, 50.0)
    assert why is not None and "closed loop" in why and "Hz" in why
