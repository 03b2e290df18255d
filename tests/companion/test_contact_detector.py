"""The contact detector's prediction leaves out the integral action's share of the command.

With the hover-thrust parameter 30 % high, the vehicle makes 1.3 times the thrust the companion
computes: in steady hover the command is ``T = m g / 1.3`` and the integrator holds
``i = T / m - g = -(0.3 / 1.3) g = -2.26 m/s^2``. The thrust alone predicts that acceleration,
the vehicle does not move, so the residual ``push`` was +2.26 of the 2.5 m/s^2 contact
threshold (issue 14); with the integrator's share subtracted it is 0 (closed form). A real
touchdown (the pad stops a 0.15 m/s sink) still trips it, and the plain-float path (B = 1)
equals the array code. The procedure reads ``i`` from the law it was last entered with
(``LandingProcedure.law``, set by ``enter``: the daemon's and the campaign's controller).
"""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

from companion.autopilot import AutopilotKind
from companion.constants import GRAVITY_M_S2
from companion.control.law import LandingController, Measurement
from companion.control.thrust import ThrustMapping
from companion.gainfile import load_gain_file, sea_state_gain_file_path
from companion.params import load_vehicle
from companion.procedure import LandingProcedure
from companion.profile import load_profile
from companion.statemachine import Phase

VEH = load_vehicle()
PROF = load_profile()
DT = 0.02
PAD_Z = -1.0  # pad 1 m up (NED z)


def _cmd(thrust_n: float) -> types.SimpleNamespace:
    f = np.float64
    return types.SimpleNamespace(e1_m=f(0.0), e2_m_s=f(0.0), v_noise=f(0.1), thrust_n=f(thrust_n), tilt_cos=f(1.0))


def _meas(height_above_pad_m: float, vz_m_s: float) -> Measurement:
    return Measurement(np.array([0.0, 0.0, PAD_Z - height_above_pad_m]), np.array([0.0, 0.0, vz_m_s]),
                       np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, PAD_Z]), np.zeros(3))


def _law(i_m_s2: float) -> types.SimpleNamespace:
    return types.SimpleNamespace(state=types.SimpleNamespace(heave_integral_m_s2=i_m_s2))


def _hover(proc: LandingProcedure, thrust_n: float, ticks: int = 100) -> None:
    """Steady hover 0.2 m above the pad (inside the contact zone), DESCEND, live deck."""
    for k in range(ticks):
        proc.accumulate(k * DT, DT, _meas(0.2, 0.0), _cmd(thrust_n), np.array([True]))


@pytest.mark.parametrize("single", [True, False])
@pytest.mark.parametrize("error", [0.3, -0.3])
def test_wrong_hover_parameter_leaves_the_residual_near_zero(single, error):
    m = VEH.mass_kg
    thrust = m * GRAVITY_M_S2 / (1.0 + error)  # what the vehicle needs, in the companion's newtons
    i_m_s2 = thrust / m - GRAVITY_M_S2  # the integrator's share (closed form)
    old = LandingProcedure(PROF, VEH, 1, Phase.DESCEND)
    new = LandingProcedure(PROF, VEH, 1, Phase.DESCEND)
    old.single_path = new.single_path = single
    new.law = _law(i_m_s2)
    _hover(old, thrust)  # no law: i = 0, the paper's prediction
    _hover(new, thrust)
    assert float(old._push_f[0]) == pytest.approx(-i_m_s2, abs=1e-9)  # the paper's prediction: +2.26 (+30 %)
    if error > 0:
        assert float(old._push_f[0]) > 2.2
    assert abs(float(new._push_f[0])) < 1e-9
    assert float(new.contact_s[0]) == 0.0


@pytest.mark.parametrize("single", [True, False])
def test_a_touchdown_still_trips_the_detector_with_the_integral(single):
    """Sinking at 0.15 m/s, then the pad stops the vehicle, which the law keeps pulling down
    (3 m/s^2 below what it needs to hover): the pad's push, 3 m/s^2, crosses 2.5 once low-passed."""
    m = VEH.mass_kg
    thrust = m * GRAVITY_M_S2 / 1.3
    i_m_s2 = thrust / m - GRAVITY_M_S2
    p = LandingProcedure(PROF, VEH, 1, Phase.DESCEND)
    p.single_path = single
    p.law = _law(i_m_s2)
    h, t = 0.2, 0.0
    for _ in range(20):
        p.accumulate(t, DT, _meas(h, 0.15), _cmd(thrust), np.array([True]))
        h -= 0.15 * DT
        t += DT
    assert float(p.contact_s[0]) == 0.0
    pulled = m * (GRAVITY_M_S2 + i_m_s2 - 3.0)
    for _ in range(25):
        p.accumulate(t, DT, _meas(h, 0.0), _cmd(pulled), np.array([True]))
        t += DT
    assert float(p.contact_s[0]) > 0.0


def test_single_path_equals_the_array_code_with_the_integral():
    rng = np.random.default_rng(7)
    a = LandingProcedure(PROF, VEH, 1, Phase.DESCEND)
    b = LandingProcedure(PROF, VEH, 1, Phase.DESCEND)
    b.single_path = False
    for k in range(300):
        meas = _meas(float(rng.uniform(0.0, 0.4)), float(rng.normal() * 0.3))
        cmd = _cmd(float(rng.uniform(5.0, 30.0)))
        a.law = b.law = _law(float(rng.normal() * 2.0))
        for p in (a, b):
            p.accumulate(k * DT, DT, meas, cmd, np.array([True]))
        for name in ("_push_f", "_prev_integral", "contact_s", "_rel_h_f"):
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), (k, name)


def test_enter_hands_the_detector_the_controllers_integral():
    """A real law with integral action (gains/files/ss6_integral.yaml): after ``enter`` the
    detector subtracts its integrator; the PID-like law without a ``state`` integral gives 0."""
    m = VEH.mass_kg
    ctl = LandingController(load_gain_file(sea_state_gain_file_path(6).with_name("ss6_integral.yaml")), VEH, PROF,
                            ThrustMapping(AutopilotKind.PX4, 0.5, m))
    assert ctl.integral is not None
    thrust = m * GRAVITY_M_S2 / 1.3
    ctl.state.heave_integral_m_s2 = thrust / m - GRAVITY_M_S2
    p = LandingProcedure(PROF, VEH, 1, Phase.WAIT_LINK)
    p.enter(0, Phase.CLIMB, 0.0, _meas(5.0, 0.0), True, ctl)
    assert p.law is ctl
    p.set_phase(0, Phase.DESCEND)
    _hover(p, thrust)
    assert abs(float(p._push_f[0])) < 1e-9


def _rest(proc: LandingProcedure, reported_height_m: float, push_m_s2: float, ticks: int = 50) -> None:
    """The vehicle held still (vz 0) at ``reported_height_m`` above the pad in its own estimate, the
    command ``push_m_s2`` short of hover: the pad (or nothing, push 0) makes up the difference."""
    thrust = VEH.mass_kg * (GRAVITY_M_S2 - push_m_s2)
    for k in range(ticks):
        proc.accumulate(k * DT, DT, _meas(reported_height_m, 0.0), _cmd(thrust), np.array([True]))


@pytest.mark.parametrize("single", [True, False])
def test_the_height_bias_allowance_finds_a_vehicle_resting_on_the_pad_reported_high(single):
    """PX4's estimate reports a vehicle resting on the pad up to ~0.45 m above its contact height
    (docs/control.md section 10): the paper's 0.25 m zone never sees it, the 0.4 m allowance does; the
    push condition still keeps a hovering vehicle (no push) at that height out, and the zone ends at
    0.25 + 0.4 m."""
    wide = dataclasses.replace(PROF, touchdown_height_bias_m=0.4)
    cases = [(PROF, 0.5, 3.0, False), (wide, 0.5, 3.0, True), (wide, 0.5, 0.0, False), (wide, 0.7, 3.0, False),
             (wide, 0.62, 3.0, True)]
    for prof, h, push, expect in cases:
        proc = LandingProcedure(prof, VEH, 1, Phase.DESCEND)
        proc.single_path = single
        _rest(proc, h, push)
        assert float(proc._push_f[0]) == pytest.approx(push, abs=1e-9)
        assert (float(proc.contact_s[0]) >= prof.touchdown_confirm_s) is expect, (prof.touchdown_height_bias_m, h, push)
