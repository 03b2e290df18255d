"""The pad and the gear (sitl_bridge.contact): drop tests against sqrt(2 g h) and m v, the three
implementations of the contact law agree, bounces, deck strikes, the sea, riding the deck."""

import dataclasses
import math

import numpy as np
import pytest

from companion.constants import GRAVITY_M_S2
from companion.params import load_vehicle
from sitl_bridge.contact import ContactParams, PadContact
from sitl_bridge.flight_control import InnerSetpoint
from sitl_bridge.sea import paper_sea, sea_state
from sitl_bridge.world import LANDED_STATE_IN_AIR, LANDED_STATE_ON_GROUND, World, WorldConfig

P = load_vehicle()
CALM = dict(sea=sea_state(0), wind_mean_m_s=0.0, wind_random_bound_m_s=1e-9)
PAD_Z = -1.0  # calm sea: the pad is pad_above_deck_m = 1 m above the sea


def _drop(height_m, backend="auto", contact=None, seconds=1.5, batch=1, **kw):
    z0 = PAD_Z - P.landing_gear_height_m - height_m
    cfg = WorldConfig(initial_pos_ned_m=(0.0, 0.0, z0), backend=backend,
                      contact=contact or ContactParams(), **{**CALM, **kw})
    w = World(cfg, batch)
    s = w.state
    s[:, 13:17] = 0.0
    w.set_state(s)
    w.set_armed(False)
    sp = InnerSetpoint.level(batch, thrust_n=0.0)
    for _ in range(int(seconds * 50)):
        w.step(sp, 20)
    return w


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["scalar", "numpy"])
@pytest.mark.parametrize("height", [0.05, 0.1])
def test_drop_gives_free_fall_speed_and_impulse_m_v(height, backend):
    w = _drop(height, backend)
    ev = w.finish()
    assert [e.kind for e in ev] == ["touchdown"]
    v = math.sqrt(2.0 * GRAVITY_M_S2 * height)
    assert ev[0].rel_vertical_speed_m_s == pytest.approx(v, rel=0.02)
    assert ev[0].impulse_n_s == pytest.approx(P.mass_kg * v, rel=0.06)
    assert ev[0].impulse_n_s >= P.mass_kg * ev[0].rel_vertical_speed_m_s * 0.999
    t_fall = math.sqrt(2.0 * height / GRAVITY_M_S2)
    assert ev[0].time_s == pytest.approx(t_fall, abs=2e-3)
    assert w.landed[0] and w.landed_state[0] == LANDED_STATE_ON_GROUND
    # at rest: the centre of mass sits gear height above the pad, less the static deflection
    z = w.truth().pos_ned_m[0, 2]
    assert z == pytest.approx(PAD_Z - P.landing_gear_height_m + w.config.contact.static_deflection_m, abs=1e-4)
    assert np.abs(w.truth().vel_ned_m_s).max() < 1e-3


def test_three_implementations_of_the_contact_law_agree():
    rng = np.random.default_rng(4)
    b = 16
    c = PadContact(P, ContactParams(), b)
    x = np.zeros((17, b))
    x[0:2] = rng.normal(size=(2, b))
    x[0, 0] = 3.0  # one member off the pad
    x[2] = PAD_Z - 0.15 + 0.03 * rng.normal(size=b)
    x[3:6] = rng.normal(size=(3, b))
    q = rng.normal(size=(4, b)) * np.array([[6.0], [1.0], [1.0], [1.0]])
    x[6:10] = q / np.linalg.norm(q, axis=0)
    x[10:13] = rng.normal(size=(3, b))
    pz = np.full(b, PAD_Z)
    pv = rng.normal(size=(b, 3))
    f_ref, m_ref, t_ref = c.forces(x[0:3].T, x[3:6].T, x[6:10].T, x[10:13].T, pz, pv)
    f_cm, m_cm = np.zeros((3, b)), np.zeros((3, b))
    t_cm, pen = c.forces_cm(x, pz, np.ascontiguousarray(pv.T), f_cm, m_cm)
    np.testing.assert_allclose(f_cm.T, f_ref, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(m_cm.T, m_ref, rtol=1e-12, atol=1e-10)
    np.testing.assert_array_equal(t_cm, t_ref)
    np.testing.assert_allclose(pen, c.last_max_penetration_m)
    assert t_ref.sum() >= 5 and not t_ref[0]
    c1 = PadContact(P, ContactParams(), 1)
    for i in range(b):
        c1.pad_center_ne_m[:] = c.pad_center_ne_m[i]
        c1._scalar_forces = None
        got = c1.forces_scalar(x[:, i].tolist(), float(pz[i]), tuple(pv[i].tolist()))
        np.testing.assert_allclose(got[0:3], f_ref[i], rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(got[3:6], m_ref[i], rtol=1e-12, atol=1e-10)
        assert got[6] == t_ref[i]


def test_weight_is_carried_by_four_feet_with_the_static_deflection():
    c = PadContact(P, ContactParams(), 1)
    x = np.zeros((17, 1))
    x[6] = 1.0
    x[2] = PAD_Z - P.landing_gear_height_m + ContactParams().static_deflection_m
    f, m = np.zeros((3, 1)), np.zeros((3, 1))
    touching, _ = c.forces_cm(x, np.array([PAD_Z]), np.zeros((3, 1)), f, m)
    assert touching[0]
    assert -f[2, 0] == pytest.approx(P.weight_n, rel=1e-12)
    assert np.abs(m).max() < 1e-12


@pytest.mark.slow
def test_low_damping_gear_bounces():
    soft = ContactParams(damping_ratio=0.2, strike_speed_m_s=10.0)
    w = _drop(0.3, "numpy", contact=soft, seconds=2.0)
    kinds = [e.kind for e in w.finish()]
    assert kinds[0] == "touchdown"
    assert "bounce" in kinds
    ev = w.contact_events()
    assert ev[0].impulse_n_s > 1.3 * P.mass_kg * ev[0].rel_vertical_speed_m_s  # the rebound counts


def test_fast_contact_and_hover_phase_contact_are_deck_strikes():
    w = _drop(0.5, "scalar")  # 3.1 m/s > strike_speed_m_s = 2 m/s
    assert w.finish()[0].kind == "deck_strike"
    cfg = WorldConfig(initial_pos_ned_m=(0.0, 0.0, PAD_Z - 0.15 - 0.05), **CALM)
    w = World(cfg, 2)
    w.set_hover_phase([True, False])
    s = w.state
    s[:, 13:17] = 0.0
    w.set_state(s)
    w.set_armed(False)
    for _ in range(40):
        w.step(InnerSetpoint.level(2), 20)
    kinds = {e.index: e.kind for e in w.finish()}
    assert kinds == {0: "deck_strike", 1: "touchdown"}


def test_fall_into_the_sea_off_the_pad():
    cfg = WorldConfig(initial_pos_ned_m=(4.0, 0.0, -3.0), **CALM)
    w = World(cfg, 1)
    w.set_armed(False)
    for _ in range(60):
        w.step(InnerSetpoint.level(1), 20)
    ev = w.contact_events()
    assert [e.kind for e in ev] == ["sea"]
    assert w.in_sea[0] and not w.armed[0]
    assert w.landed_state[0] == 0
    assert ev[0].time_s == pytest.approx(math.sqrt(2 * 3.0 / GRAVITY_M_S2), abs=0.03)
    z = w.truth().pos_ned_m[0, 2]
    w.step(InnerSetpoint.level(1), 20)
    assert w.truth().pos_ned_m[0, 2] == z  # frozen at the surface
    w.set_armed(True)
    assert not w.armed[0]


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["scalar", "numpy"])
def test_vehicle_rides_the_heaving_deck_at_rest(backend):
    # paper's sea state 6 (heave RMS 1.27 m, rate 0.97 m/s), 30 kt wind: disarmed, then idle
    cfg = WorldConfig(sea=paper_sea(), start="landed", backend=backend, seed=3)
    w = World(cfg, 1)
    assert w.landed[0]
    gap = []
    sp = InnerSetpoint.level(1, thrust_n=0.0)
    for k in range(500):  # 10 s
        if k == 250:
            w.set_armed(True)  # idle rotors
        w.step(sp, 20)
        tr, d = w.truth(), w.deck_truth()
        gap.append(d.pad_pos_ned_m[0, 2] - tr.pos_ned_m[0, 2])
    assert w.contact_events() == []
    assert w.landed[0]
    gap = np.array(gap)
    assert np.abs(gap - P.landing_gear_height_m).max() < 0.01
    assert w.truth().tilt_cos[0] > math.cos(math.radians(1.0))
    # friction holds it against the 30-kt wind but for the regularised law's creep (~1 cm/s)
    assert np.hypot(*w.truth().pos_ned_m[0, 0:2]) < 0.15


def test_resting_vehicle_does_not_move_without_wind():
    w = World(WorldConfig(start="landed", **CALM), 1)
    x0 = w.truth().pos_ned_m
    for _ in range(100):
        w.step(InnerSetpoint.level(1), 20)
    np.testing.assert_allclose(w.truth().pos_ned_m, x0, atol=1e-6)
    assert w.contact_events() == [] and w.landed[0]


def test_take_off_ends_the_contact_and_the_next_landing_is_a_touchdown():
    cfg = WorldConfig(start="landed", **CALM)
    w = World(cfg, 1)
    w.set_armed(True)
    for _ in range(25):  # 0.5 s at 1.3 g
        w.step(InnerSetpoint.level(1, thrust_n=1.3 * P.weight_n), 20)
    assert w.landed_state[0] == LANDED_STATE_IN_AIR
    for _ in range(150):
        w.step(InnerSetpoint.level(1, thrust_n=0.8 * P.weight_n), 20)
    ev = w.finish()
    assert ev and ev[0].kind == "touchdown"


def test_contact_params_validate_on_load(tmp_path):
    from companion.errors import ConfigError
    from companion.params import from_mapping

    with pytest.raises(ConfigError, match="damping_ratio"):
        from_mapping(ContactParams, {"damping_ratio": -1.0})
    assert dataclasses.replace(ContactParams(), pad_radius_m=3.0).pad_radius_m == 3.0
