"""LandingController: the typed contract, batch = one-by-one, idle, non-finite guard, heave tracking."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from companion import frames
from companion.autopilot import AutopilotKind
from companion.constants import GRAVITY_M_S2
from companion.control.law import LandingController, Measurement, Reference
from companion.control.reference import sigmoid_descent
from companion.control.thrust import ThrustMapping
from companion.params import load_vehicle
from companion.profile import load_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from companion_fakes import paper_gains  # noqa: E402

VEH = load_vehicle()
PROF = load_profile()


def make(kind=AutopilotKind.PX4, batch=()):
    return LandingController(paper_gains(), VEH, PROF, ThrustMapping(kind, 0.5, VEH.mass_kg), batch_shape=batch)


def random_inputs(rng, n):
    q = frames.quat_from_euler(rng.normal(size=n) * 0.2, rng.normal(size=n) * 0.2, rng.uniform(-3, 3, n))
    meas = Measurement(rng.normal(size=(n, 3)) + [0, 0, -10], rng.normal(size=(n, 3)), q,
                       rng.normal(size=(n, 3)) * 0.2 + [0, 0, -1], rng.normal(size=(n, 3)) * 0.5)
    ref = Reference(rng.uniform(5, 10, n), rng.normal(size=n) * 0.2, rng.normal(size=n) * 0.1, rng.uniform(-3, 3, n))
    return meas, ref


@pytest.mark.parametrize("kind", list(AutopilotKind))
def test_batch_of_500_equals_one_by_one(kind):
    rng = np.random.default_rng(2)
    n = 500
    ctl = make(kind, (n,))
    meas, ref = random_inputs(rng, n)
    ctl.reset(meas.q_ned_to_frd)
    ctl.update(0.0, meas, ref)
    batch = ctl.update(0.02, meas, ref)
    assert batch.q_ned_to_frd.shape == (n, 4) and batch.thrust.shape == (n,)
    for i in (0, 17, 499):
        one = make(kind)
        one.reset(meas.q_ned_to_frd[i])
        m_i = Measurement(*(getattr(meas, f)[i] for f in ("pos_ned_m", "vel_ned_m_s", "q_ned_to_frd",
                                                          "pad_pos_ned_m", "pad_vel_ned_m_s")))
        r_i = Reference(ref.height_m[i], ref.height_rate_m_s[i], ref.height_accel_m_s2[i], ref.yaw_rad[i])
        one.update(0.0, m_i, r_i)
        c = one.update(0.02, m_i, r_i)
        np.testing.assert_allclose(c.q_ned_to_frd, batch.q_ned_to_frd[i], atol=1e-12)
        np.testing.assert_allclose(c.thrust, batch.thrust[i], atol=1e-12)
        np.testing.assert_allclose(c.wind_estimate_ned_m_s2, batch.wind_estimate_ned_m_s2[i], atol=1e-12)
    assert ctl.counters.ticks == 2 * n


def test_command_values_at_hover_over_the_pad():
    ctl = make()
    q = frames.quat_from_euler(0.0, 0.0, 0.3)
    meas = Measurement(np.array([0.0, 0.0, -10.0]), np.zeros(3), q, np.array([0.0, 0.0, -1.0]), np.zeros(3))
    ref = Reference(np.float64(10.0), np.float64(0.0), np.float64(0.0), np.float64(0.3))
    c = ctl.update(0.0, meas, ref)
    assert float(c.e1_m) == pytest.approx(0.0) and float(c.u_m_s2) == pytest.approx(0.0)
    assert float(c.thrust_n) == pytest.approx(VEH.mass_kg * GRAVITY_M_S2)
    assert float(c.thrust) == pytest.approx(0.5)
    np.testing.assert_allclose(c.q_ned_to_frd, q, atol=1e-12)
    assert float(c.v_noise) == 0.0 and bool(c.finite)


def test_idle_and_non_finite_guard():
    ctl = make()
    q = frames.quat_from_euler(0.1, 0.0, 0.0)
    meas = Measurement(np.array([0.0, 0.0, -1.2]), np.zeros(3), q, np.array([0.0, 0.0, -1.0]), np.zeros(3))
    c = ctl.update(0.0, meas, Reference(np.float64(1.0), np.float64(0.0), np.float64(0.0), np.float64(0.0), idle=True))
    assert float(c.thrust) == 0.0 and np.allclose(c.body_rates_frd_rad_s, 0.0)
    bad = Measurement(np.array([math.nan, 0.0, -5.0]), np.zeros(3), q, np.array([0.0, 0.0, -1.0]), np.zeros(3))
    c2 = ctl.update(0.02, bad, Reference(np.float64(5.0), np.float64(0.0), np.float64(0.0), np.float64(0.0)))
    assert not bool(c2.finite)
    assert float(c2.thrust) == pytest.approx(0.5)  # hover, level: the safe command
    assert np.all(np.isfinite(c2.q_ned_to_frd)) and np.all(np.isfinite(ctl.state.wind_estimate_ned_m_s2))
    assert ctl.counters.non_finite == 1


@pytest.mark.slow
def test_heave_tracking_stays_in_the_certified_ellipsoid():
    """Point-mass heave with the true decoupling: e settles inside P_noise while the deck heaves."""
    ctl = make()
    dt = 0.02
    h, hd = 10.5, 0.0
    worst = 0.0
    rng = np.random.default_rng(4)
    for k in range(3000):
        t = k * dt
        ds, dsd = 1.5 * math.sin(0.6 * t), 0.9 * math.cos(0.6 * t)
        q = frames.quat_from_euler(0.0, -0.26, 0.0)
        meas = Measurement(np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, -hd]), q,
                           np.array([0.0, 0.0, -(ds + 1.0)]), np.array([0.0, 0.0, -dsd]))
        r = sigmoid_descent(t, 10.0, 1.0, 50.0, 30.0)
        c = ctl.update(t, meas, Reference(r.height_m, r.rate_m_s, r.accel_m_s2, np.float64(0.0)))
        acc = float(c.thrust_n) * float(frames.tilt_cosine(q)) / VEH.mass_kg - GRAVITY_M_S2 + rng.uniform(-0.08, 0.08)
        hd += acc * dt
        h += hd * dt
        if t > 5.0:
            worst = max(worst, float(c.v_noise))
    assert worst < 1.0
