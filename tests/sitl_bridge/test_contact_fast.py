"""PadContact's one-vehicle float paths (may_touch_scalar, check_sea_scalar) agree with the
numpy reference (may_touch, check_sea) on random states, near their thresholds included, and the
world's scalar backend falls into the sea as the numpy backend does (same events, same place)."""

import numpy as np
import pytest

from companion.params import load_vehicle
from sitl_bridge.contact import PadContact
from sitl_bridge.flight_control import InnerSetpoint
from sitl_bridge.sea import sea_state
from sitl_bridge.world import World, WorldConfig

P = load_vehicle()


def test_may_touch_scalar_equals_may_touch():
    rng = np.random.default_rng(3)
    c = PadContact(P, None, 1, (0.5, -0.25))
    hits = 0
    for k in range(4000):
        z, vz = float(rng.normal(-2.0, 1.5)), float(rng.normal(0.0, 2.0))
        if k % 5 == 0:
            vz = -0.0 if k % 10 == 0 else 0.0
        pad = float(rng.normal(-1.0, 0.3))
        t = float(rng.choice([0.001, 0.02, 0.1]))
        c.in_contact[0] = k % 13 == 0
        c.impact_open[0] = k % 17 == 0
        pos = np.array([[0.0, 0.0, z]])
        vel = np.array([[0.0, 0.0, vz]])
        want = c.may_touch(pos, vel, np.array([pad]), t)
        assert c.may_touch_scalar(z, vz, pad, t) is want
        hits += want
    assert 0 < hits < 4000


@pytest.mark.slow
@pytest.mark.parametrize("center", [(0.0, 0.0), (1.5, -2.0)])
def test_check_sea_scalar_equals_check_sea(center):
    rng = np.random.default_rng(4)
    r = PadContact(P, None, 1, center)
    fallen = 0
    for k in range(3000):
        a = PadContact(P, None, 1, center)
        b = PadContact(P, None, 1, center)
        pos = np.array([rng.normal(center[0], 2.5), rng.normal(center[1], 2.5), rng.normal(0.0, 0.5)])
        if k % 7 == 0:  # on the pad's rim
            ang = rng.uniform(0.0, 2 * np.pi)
            pos[0:2] = np.asarray(center) + a.params.pad_radius_m * np.array([np.cos(ang), np.sin(ang)])
        vz, sea = float(rng.normal(0.0, 2.0)), float(rng.normal(0.0, 0.2))
        if k % 11 == 0:
            a.in_sea[0] = b.in_sea[0] = True
        new = a.check_sea(0.25 * k, pos[None, :], np.array([[0.0, 0.0, vz]]), np.array([sea]))
        got = b.check_sea_scalar(0.25 * k, (float(pos[0]), float(pos[1]), float(pos[2])), vz, sea)
        assert got is bool(new[0])
        assert np.array_equal(a.in_sea, b.in_sea)
        assert a.events() == b.events()
        fallen += got
    assert fallen > 0
    assert not r.in_sea[0]


@pytest.mark.slow
@pytest.mark.parametrize("start_z", [-1.5, 3.0])  # above the calm sea off the pad; below it
def test_scalar_world_falls_into_the_sea_like_the_numpy_world(start_z):
    calm = dict(sea=sea_state(0), wind_mean_m_s=0.0, wind_random_bound_m_s=1e-9)
    out = []
    for backend in ("scalar", "numpy"):
        w = World(WorldConfig(initial_pos_ned_m=(6.0, 0.0, start_z), backend=backend, **calm))
        w.set_armed(np.array([True]))
        for _ in range(40):
            w.step(InnerSetpoint.level(1, thrust_n=0.0), 50)
        out.append((w.state, w.in_sea, w.armed, [e for e in w.finish()], w.truth().accel_ned_m_s2))
    (s1, sea1, arm1, ev1, a1), (s2, sea2, arm2, ev2, a2) = out
    assert sea1[0] and sea2[0] and not arm1[0] and not arm2[0]
    assert ev1 == ev2
    # the two backends agree to rounding (not bit for bit); frozen in the same place
    np.testing.assert_allclose(s1, s2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a1, a2, rtol=1e-12, atol=1e-12)
