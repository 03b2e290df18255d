"""The PID baseline (companion/control/baseline.py): tuning oracle and the shared controller contract."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from companion.autopilot import AutopilotKind
from companion.control.baseline import (
    PIDGains,
    PIDLandingController,
    make_controller,
    step_figures,
    step_response,
    tune_pid,
)
from companion.control.law import LandingController, Measurement, Reference
from companion.control.thrust import ThrustMapping
from companion.errors import ConfigError
from companion.gainfile import default_gain_file_path, load_gain_file
from companion.params import load_vehicle
from companion.profile import load_profile


@pytest.fixture(scope="module")
def setup():
    gains = load_gain_file(default_gain_file_path())
    vehicle = load_vehicle()
    profile = load_profile()
    tmap = ThrustMapping(AutopilotKind.PX4, 0.5, vehicle.mass_kg)
    return gains, vehicle, profile, tmap


def test_step_response_is_the_exact_solution():
    kp, ki, kd = 6.0, 0.2, 3.7
    t, e1, u = step_response(kp, ki, kd, step_m=1.0, horizon_s=10.0, dt_s=0.01)
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-ki, -kp, -kd]])
    for k in (0, 1, 137, 999):
        x = expm(a * t[k]) @ np.array([0.0, -1.0, 0.0])
        assert e1[k] == pytest.approx(x[1], abs=1e-12)
        assert u[k] == pytest.approx(-(ki * x[0] + kp * x[1] + kd * x[2]), abs=1e-12)
    assert u[0] == pytest.approx(kp)  # D on the measurement: the step's control is kp dH


@pytest.mark.slow
def test_tuning_meets_the_specification_for_the_paper_budget(setup):
    gains = setup[0]
    p = tune_pid(float(gains.u_max_m_s2))
    assert p.kp == pytest.approx(gains.u_max_m_s2)
    assert p.ki == pytest.approx(p.kp / 30.0)
    ts, os_, pk = step_figures(p.kp, p.ki, p.kd)
    assert os_ <= 0.05 + 1e-12 and pk <= gains.u_max_m_s2 * (1 + 1e-9)
    assert ts == pytest.approx(p.settling_time_s)
    # a slightly larger damping would settle later (the search found the fastest admissible one)
    assert step_figures(p.kp, p.ki, p.kd * 1.05)[0] >= ts
    # and a smaller one overshoots more than allowed
    assert step_figures(p.kp, p.ki, p.kd * 0.95)[1] > 0.05
    # the closed loop is stable: s^3 + kd s^2 + kp s + ki
    assert np.all(np.roots([1.0, p.kd, p.kp, p.ki]).real < 0)


def test_bad_inputs_raise():
    with pytest.raises(ConfigError, match="u_max"):
        tune_pid(-1.0)
    with pytest.raises(ConfigError, match="overshoot"):
        tune_pid(6.0, overshoot_max=1.5)
    with pytest.raises(ConfigError, match="unstable"):
        PIDGains(kp=1.0, ki=10.0, kd=1.0)
    with pytest.raises(ConfigError, match="kd"):
        PIDGains(kp=1.0, ki=0.0, kd=-1.0)
    with pytest.raises(ConfigError, match="controller"):
        make_controller("lqr", *setup_args())


def setup_args():
    gains = load_gain_file(default_gain_file_path())
    vehicle = load_vehicle()
    return gains, vehicle, load_profile(), ThrustMapping(AutopilotKind.PX4, 0.5, vehicle.mass_kg)


def _meas_ref(b: int, rng: np.random.Generator) -> tuple[Measurement, Reference]:
    pos = np.column_stack([rng.normal(0, 0.3, b), rng.normal(0, 0.3, b), -11.0 + rng.normal(0, 0.2, b)])
    vel = rng.normal(0, 0.2, (b, 3))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (b, 1))
    pad = np.column_stack([np.zeros(b), np.zeros(b), -1.0 - rng.normal(0, 0.5, b)])
    pad_v = np.column_stack([np.zeros(b), np.zeros(b), rng.normal(0, 0.5, b)])
    ref = Reference(np.full(b, 10.0), np.zeros(b), np.zeros(b), np.zeros(b))
    return Measurement(pos, vel, q, pad, pad_v), ref


def test_pid_without_integral_is_the_state_feedback_law(setup):
    gains, vehicle, profile, tmap = setup
    p = PIDGains(kp=6.0, ki=0.0, kd=3.5)
    pid = PIDLandingController(p, gains, vehicle, profile, tmap, (5,))
    ref_gains = dataclasses.replace(gains, k=np.array([-6.0, -3.5]))
    sf = LandingController(ref_gains, vehicle, profile, tmap, (5,))
    rng = np.random.default_rng(3)
    for k in range(4):
        meas, ref = _meas_ref(5, rng)
        a, b = pid.update(0.02 * k, meas, ref), sf.update(0.02 * k, meas, ref)
        assert np.allclose(a.u_m_s2, b.u_m_s2) and np.allclose(a.thrust, b.thrust)
        assert np.allclose(a.q_ned_to_frd, b.q_ned_to_frd)


def test_integral_adds_minus_ki_times_the_integrated_error(setup):
    gains, vehicle, profile, tmap = setup
    p = PIDGains(kp=6.0, ki=0.5, kd=3.5, integral_limit_m_s2=100.0)
    pid = PIDLandingController(p, gains, vehicle, profile, tmap, ())
    meas, ref = _meas_ref(1, np.random.default_rng(1))
    meas = Measurement(*(np.asarray(getattr(meas, f.name))[0] for f in dataclasses.fields(meas)
                         if getattr(meas, f.name) is not None))  # the optional pad fields: None
    ref = Reference(10.0, 0.0, 0.0, 0.0)
    cmds = [pid.update(0.02 * k, meas, ref) for k in range(11)]
    e1 = float(cmds[0].e1_m)
    assert abs(e1) > 0.01
    # the same e1 every tick: z = 10 dt e1 after 11 ticks, u moves by -ki z
    assert float(cmds[-1].u_m_s2) - float(cmds[0].u_m_s2) == pytest.approx(-0.5 * 0.2 * e1, rel=1e-9)
    assert float(pid.integral_m_s) == pytest.approx(0.2 * e1)
    pid.reset()
    assert float(pid.integral_m_s) == 0.0


def test_integral_is_clamped(setup):
    gains, vehicle, profile, tmap = setup
    p = PIDGains(kp=6.0, ki=1.0, kd=3.5, integral_limit_m_s2=0.01)
    pid = PIDLandingController(p, gains, vehicle, profile, tmap, ())
    meas = Measurement(np.array([0.0, 0.0, -10.05]), np.zeros(3), np.array([1.0, 0, 0, 0]),
                       np.array([0.0, 0.0, -1.0]), np.zeros(3))
    for k in range(100):
        pid.update(0.02 * k, meas, Reference(10.0, 0.0, 0.0, 0.0))
    assert float(pid.integral_m_s) == pytest.approx(0.01)  # 99 ticks of 0.05 m x 0.02 s = 0.099 > 0.01


def test_integral_frozen_while_the_thrust_saturates(setup):
    gains, vehicle, profile, tmap = setup
    pid = PIDLandingController(PIDGains(kp=6.0, ki=1.0, kd=3.5), gains, vehicle, profile, tmap, ())
    meas = Measurement(np.array([0.0, 0.0, -13.0]), np.zeros(3), np.array([1.0, 0, 0, 0]),
                       np.array([0.0, 0.0, -1.0]), np.zeros(3))  # e1 = 3 m: u = -18 m/s^2, below -g
    cmds = [pid.update(0.02 * k, meas, Reference(10.0, 0.0, 0.0, 0.0)) for k in range(20)]
    assert all(bool(c.thrust_saturated) for c in cmds)
    assert float(pid.integral_m_s) == 0.0


@pytest.mark.slow
def test_make_controller_default_pid_is_tuned_to_the_gain_file(setup):
    c = make_controller("pid", *setup)
    assert isinstance(c, PIDLandingController)
    assert c.pid.kp == pytest.approx(setup[0].u_max_m_s2)
    assert type(make_controller("ie", *setup)) is LandingController
