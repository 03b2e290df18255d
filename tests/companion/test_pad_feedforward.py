"""The lateral law tracks a moving pad: its velocity (in ``x2 = v - v_pad``) and its acceleration
(``Measurement.pad_accel_ned_m_s2``, added to ``a_r``) fed forward (issue 13).

Closed loop on a point mass (``p_dot = v``, ``v_dot = g tau``), the pad ``p_r(t)``; the inner
loop either ideal (the tilt is the setpoint at each control step: the error dynamics are then
exactly the backstepping's linear ones, whatever the pad does, when its acceleration is fed
forward) or the first-order attitude lag of tests/companion/test_lateral.py.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from companion import frames
from companion.autopilot import AutopilotKind
from companion.constants import GRAVITY_M_S2
from companion.control import lateral
from companion.control.law import LandingController, Measurement, Reference
from companion.control.thrust import ThrustMapping
from companion.params import load_vehicle
from companion.profile import load_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from companion_fakes import paper_gains  # noqa: E402

G = GRAVITY_M_S2
KN = 1852.0 / 3600.0


def _pad_const(t):
    v = np.array([15.0 * KN, 0.0])
    return v * t, v, np.zeros(2)


def _pad_sway(t, a=0.6, w=0.7):
    """The ship at 15 kn with a sway of the pad (roll at the lever arm): x = U t, y = A sin(w t)."""
    amp = a / (w * w)
    return (np.array([15.0 * KN * t, amp * np.sin(w * t)]), np.array([15.0 * KN, amp * w * np.cos(w * t)]),
            np.array([0.0, -a * np.sin(w * t)]))


def simulate(pad, *, feed_forward, inner="ideal", seconds=40.0, dt=0.002, ctrl_dt=0.02, w_a=6.5):
    g = lateral.LateralGains.from_profile(load_profile())
    p0, v0, _ = pad(0.0)
    p, v = p0 + np.array([1.0, 1.0]), v0.copy()  # the paper's (1, 1) m offset, moving with the ship
    tau, tau_sp = np.zeros(2), np.zeros(2)
    d_hat = np.zeros(2)
    n_ctrl = int(round(ctrl_dt / dt))
    errs = []
    for i in range(int(seconds / dt)):
        t = i * dt
        if i % n_ctrl == 0:
            pr, vr, ar = pad(t)
            o = lateral.lateral_law(g, p - pr, v - vr, ar if feed_forward else np.zeros(2), d_hat, tau, 0.0, 0.0)
            tau_sp = o.accel_cmd_ned_m_s2 / G
            d_hat = lateral.step_wind_estimate(d_hat, o.d_hat_rate_m_s3, ctrl_dt, g.max_tilt_rad)
            if inner == "ideal":
                tau = tau_sp.copy()
            errs.append((t, *(p - pr)))
        if inner != "ideal":
            tau = tau + dt * (w_a * (tau_sp - tau))
        v = v + dt * (G * tau)
        p = p + dt * v
    e = np.array(errs)
    return e[:, 0], np.hypot(e[:, 1], e[:, 2])


@pytest.mark.parametrize("inner", ["ideal", "lag"])
def test_a_pad_at_constant_velocity_leaves_no_steady_error(inner) -> None:
    t, err = simulate(_pad_const, feed_forward=True, inner=inner)
    assert err[0] == pytest.approx(np.sqrt(2.0), abs=1e-9)
    assert np.max(err[t > 30.0]) < 1e-3  # 15 kn, no offset left


def test_the_pad_acceleration_fed_forward_cancels_a_sway() -> None:
    t, with_ff = simulate(_pad_sway, feed_forward=True)
    _, without = simulate(_pad_sway, feed_forward=False)
    late = t > 25.0
    # oracle: with an ideal inner loop the error dynamics do not see the pad at all (zero error
    # left, only the integration's); without, the wind estimate and the backstepping chase it
    assert np.max(with_ff[late]) < 2e-3
    assert np.max(without[late]) > 0.05
    t, lag_ff = simulate(_pad_sway, feed_forward=True, inner="lag")
    _, lag_no = simulate(_pad_sway, feed_forward=False, inner="lag")
    assert np.max(lag_ff[late]) < 0.5 * np.max(lag_no[late])


def test_the_controller_feeds_the_pad_acceleration_forward_on_both_paths() -> None:
    veh, prof = load_vehicle(), load_profile()
    tm = ThrustMapping(AutopilotKind.PX4, 0.5, veh.mass_kg)
    rng = np.random.default_rng(3)
    q = frames.quat_from_euler(0.05, -0.1, 0.3)
    base = Measurement(np.array([0.5, -0.3, -6.0]), np.array([7.7, 0.2, 0.1]), q, np.array([0.0, 0.0, -1.0]),
                       np.array([7.6, 0.0, 0.3]))
    ref = Reference(np.float64(6.0), np.float64(0.0), np.float64(0.0), np.float64(0.3))
    for _ in range(20):
        acc = rng.normal(size=3)
        outs = []
        for single_path in (True, False):
            for a in (None, acc):
                ctl = LandingController(paper_gains(), veh, prof, tm)
                ctl.single_path = single_path
                outs.append(ctl.update(0.0, dataclasses.replace(base, pad_accel_ned_m_s2=a), ref))
        s_none, s_acc, b_none, b_acc = outs
        for f in ("q_ned_to_frd", "body_rates_frd_rad_s", "thrust"):
            assert np.array_equal(getattr(s_acc, f), getattr(b_acc, f)), f  # the float path is the reference's
            assert np.array_equal(getattr(s_none, f), getattr(b_none, f)), f
        # alpha2 moves by the pad's horizontal acceleration: the roll / pitch setpoints change
        assert not np.allclose(s_acc.q_ned_to_frd, s_none.q_ned_to_frd)
        ctl = LandingController(paper_gains(), veh, prof, tm)
        zero = ctl.update(0.0, dataclasses.replace(base, pad_accel_ned_m_s2=np.array([0.0, 0.0, acc[2]])), ref)
        assert np.array_equal(zero.q_ned_to_frd, s_none.q_ned_to_frd)  # only the horizontal part is used
