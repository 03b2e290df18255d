"""The gear on the ship's pad: stick-slip friction against the closed form of a block on an
inclined plane, and the generated one-vehicle contact held to the batch (numpy) reference."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.constants import GRAVITY_M_S2
from companion.frames import quat_from_euler, quat_multiply
from companion.params import load_vehicle
from sitl_bridge.gear import ContactParams
from sitl_bridge.ship import ShipTrack, ship_preset
from sitl_bridge.ship_gear import build_one_contact, stick_constants
from sitl_bridge.ship_pad import ShipContact, pad_pose
from sitl_bridge.vehicle import scalar_stepper

DT = 1e-3


def _rest_on_slope(alpha: float, seconds: float, stick: bool, gear_height_m: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """A disarmed vehicle set down on a pad rolled by ``alpha`` (static ship, pad at the centre
    of motion): its position and velocity along the slope's downhill direction (NED east rotated
    into the pad plane) at every step, by the one-vehicle contact (stick) or by the regularised
    law through the reference transform. ``gear_height_m``: the centre of mass that far above
    the feet (a low gear: no load moves between the feet, the block of the closed form)."""
    v = load_vehicle()
    if gear_height_m is not None:
        v = dataclasses.replace(v, landing_gear_height_m=gear_height_m)
    p = ContactParams()
    track = ShipTrack(0.0, 0.0, 0.0, (0.0, 0.0))
    sc = ShipContact(v, p, 1, stick_dt_s=DT if stick else None)
    one = build_one_contact(v, p, sc.gear.feet_frd_m, track, (0.0, 0.0, 0.0), 0.0, DT)
    val = [0.0, 0.0, 0.0, alpha, 0.0, 0.0, 0.0]
    der = [0.0] * 7
    t = np.array([0.0])
    mot = tuple(np.array(x, float).reshape(1, 7, 1) for x in (val, der, der))
    sc.set_pose(pad_pose(track, t, mot, np.zeros(3), 0.0))  # type: ignore[arg-type]
    step = scalar_stepper(v, DT)
    # the vehicle level with the pad at its centre, the gear at its static compression there
    q = quat_from_euler(alpha, 0.0, 0.0)
    normal = np.array([0.0, -math.sin(alpha), math.cos(alpha)])  # the pad's z axis in NED
    down_slope = np.array([0.0, math.cos(alpha), math.sin(alpha)])  # pad y axis in NED
    pos = -normal * (v.landing_gear_height_m - p.static_deflection_m * math.cos(alpha))
    xs = [*pos, 0.0, 0.0, 0.0, *q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    ij = [1.0 / j for j in v.inertia_kg_m2]
    m = v.mass_kg
    s_out, u_out = [], []
    for _ in range(int(round(seconds / DT))):
        if stick:
            fx, fy, fz, bx, by, bz, *_ = one(xs, 0.0, val, der, sc.one_state)
        else:
            fx, fy, fz, bx, by, bz, *_ = sc.forces_scalar(xs, 0)
        xs = step(xs, (0.0, 0.0, 0.0, 0.0), (fx / m, fy / m, fz / m), (bx * ij[0], by * ij[1], bz * ij[2]))
        s_out.append(float(np.dot(xs[0:3], down_slope)))
        u_out.append(float(np.dot(xs[3:6], down_slope)))
    return np.array(s_out), np.array(u_out)


def test_a_vehicle_on_a_slope_below_the_static_limit_stays_put() -> None:
    # tan(alpha) = 0.5 < mu_s = 0.7: a block sticks; the gear's elastic deflection is
    # m g sin(alpha) / (4 k_t) = sin(alpha) * stick_deflection_m (1.3 mm)
    alpha = math.atan(0.5)
    s, u = _rest_on_slope(alpha, 3.0, stick=True)
    p = ContactParams()
    bound = math.sin(alpha) * p.stick_deflection_m
    settled = s[1000:]
    assert abs(settled[-1] - settled[0]) < 1e-5  # no creep over the last 2 s
    assert np.abs(u[1000:]).max() < 1e-4
    # held within a few mm: the tangential deflection plus the lean of the gear on its
    # compressed downhill feet (the centre of mass h_g above them)
    assert abs(settled[-1] - s[0]) < 4.0 * bound
    # the regularised law (no stiction) creeps on the same slope: the test can tell them apart
    s_reg, _ = _rest_on_slope(alpha, 3.0, stick=False)
    assert s_reg[-1] - s_reg[1000] > 0.01


def test_a_vehicle_on_a_slope_above_the_static_limit_slides_with_the_kinetic_coefficient() -> None:
    # tan(alpha) = 0.8 > mu_s: it slides, accelerating at g (sin(alpha) - mu_k cos(alpha))
    alpha = math.atan(0.8)
    _, u = _rest_on_slope(alpha, 1.5, stick=True, gear_height_m=0.02)
    mu_k = ContactParams().friction_coefficient
    want = GRAVITY_M_S2 * (math.sin(alpha) - mu_k * math.cos(alpha))
    got = (u[1499] - u[499]) / 1.0
    assert got == pytest.approx(want, rel=1e-3)


def test_between_the_kinetic_and_the_static_coefficient_it_sticks_above_it_slides() -> None:
    # the block of the closed form (a low gear: the feet share the load evenly): with
    # mu_k < tan(alpha) < mu_s it sticks (a regularised law would slide there: mu_k N is below
    # the load), above mu_s it slides at g (sin(alpha) - mu_k cos(alpha)). The set-down loads the
    # feet's springs from zero with the normal force rocking a few %, so the margin below mu_s
    # is 0.06 (a set-down at tan(alpha) = 0.67 still sticks, at 0.68 it breaks away)
    p = ContactParams()
    mu_s, mu_k = p.static_friction_coefficient, p.friction_coefficient
    _, u_stick = _rest_on_slope(math.atan(mu_s - 0.06), 1.0, stick=True, gear_height_m=0.02)
    assert mu_s - 0.06 > mu_k and np.abs(u_stick[500:]).max() < 1e-4
    alpha = math.atan(mu_s + 0.02)
    _, u_slide = _rest_on_slope(alpha, 1.5, stick=True, gear_height_m=0.02)
    want = GRAVITY_M_S2 * (math.sin(alpha) - mu_k * math.cos(alpha))
    assert (u_slide[1499] - u_slide[499]) == pytest.approx(want, rel=1e-3)


def test_the_real_gear_holds_above_the_kinetic_coefficient() -> None:
    # the vehicle's own gear (the centre of mass 0.15 m above the feet, the downhill feet taking
    # more of the load) holds at tan(alpha) = 0.62 > mu_k too (the apparent-wind drag on a ship at
    # 15 kn is about half of mu_k N)
    _, u = _rest_on_slope(math.atan(0.62), 1.5, stick=True)
    assert np.abs(u[500:]).max() < 1e-4


def test_the_one_vehicle_contact_equals_the_batch_reference_through_stick_and_slip() -> None:
    """A vehicle pushed across a tilted, turning, heaving pad (sliding, then held): the generated
    one-vehicle contact and the numpy ShipContact (the reference) give the same force, moment,
    closing speed and stick-slip state at every step."""
    v = load_vehicle()
    p = ContactParams()
    track = ShipTrack.make(10.0, 20.0, 2.0, (0.0, 0.0), ship_preset("frigate"))
    lever = (-40.0, 2.0, -3.0)
    ref = ShipContact(v, p, 1, stick_dt_s=DT)
    one = build_one_contact(v, p, ref.gear.feet_frd_m, track, lever, 1.5, DT)
    state = [0.0] * 12
    n = 400
    t = 3.0 + DT * np.arange(n)
    amp = np.array([0.3, 0.2, 0.5, 0.05, 0.03, 0.01, 0.5])
    fr = np.array([0.6, 0.5, 0.7, 0.45, 0.8, 0.3, 0.7])
    val = (amp * np.sin(np.outer(t, fr)))[:, :, None]
    der = (amp * fr * np.cos(np.outer(t, fr)))[:, :, None]
    pose = pad_pose(track, t, (val, der, np.zeros_like(val)), np.array(lever), 1.5)
    ref.set_pose(pose)
    x = np.zeros((17, 1))
    f, mo = np.zeros((3, 1)), np.zeros((3, 1))
    kinds = set()
    for k in range(n):
        # the vehicle 4 mm into the pad, sliding across it at a speed that falls to zero
        r = pose.rot_deck_to_ned[k, :, :, 0]
        slide = max(0.0, 0.3 * (1.0 - k / 200.0))
        rel = np.array([0.2, -0.1, v.landing_gear_height_m - 0.004])
        x[0:3, 0] = pose.pos_ned_m[k, :, 0] - r @ np.array([0.0, 0.0, rel[2]]) + r @ np.array([rel[0] + 0.001 * k * slide, rel[1], 0.0])
        x[3:6, 0] = pose.vel_ned_m_s[k, :, 0] + np.cross(pose.omega_ned_rad_s[k, :, 0], x[0:3, 0] - pose.pos_ned_m[k, :, 0]) + r @ np.array([slide, 0.05 * slide, 0.0])
        q_deck = pose.q_ned_to_deck[k, :, 0]
        x[6:10, 0] = quat_multiply(q_deck, quat_from_euler(0.01, -0.02, 0.3))
        x[10:13, 0] = (0.02, -0.01, 0.03)
        touching, pen, vrel = ref.forces_cm(x, k, f, mo)
        got = one(x[:, 0].tolist(), float(t[0] + DT * k), val[k, :, 0].tolist(), der[k, :, 0].tolist(), state)
        assert got[6] == bool(touching[0])
        np.testing.assert_allclose(got[0:3], f[:, 0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(got[3:6], mo[:, 0], rtol=1e-9, atol=1e-9)
        assert got[7] == pytest.approx(pen[0], abs=1e-9) and got[8] == pytest.approx(vrel[0], abs=1e-9)
        assert ref.stick is not None
        np.testing.assert_allclose(state[0:8], ref.stick.s.transpose(1, 0, 2).reshape(8), atol=1e-12)
        assert [bool(b) for b in state[8:12]] == ref.stick.slipping[:, 0].tolist()
        kinds.add(tuple(ref.stick.slipping[:, 0].tolist()))
    assert any(any(k) for k in kinds) and (False,) * 4 in kinds  # both regimes were exercised


def test_the_stick_constants() -> None:
    v = load_vehicle()
    kt, ct, mu_s, mu_k = stick_constants(v, ContactParams())
    assert kt == pytest.approx(v.mass_kg * GRAVITY_M_S2 / (4 * 0.003))
    assert ct == pytest.approx(2.0 * 1.0 * math.sqrt(4.0 * kt * v.mass_kg) / 4.0)
    assert mu_s > mu_k


@pytest.mark.parametrize("wave_from_deg", [0.0, 90.0])
def test_an_idle_vehicle_on_the_deck_of_a_ship_at_15_kn_stays_put(wave_from_deg: float) -> None:
    """The creep of the regularised law (about 1 cm/s aft under the apparent wind at 15 kn) is
    gone: resting disarmed on the frigate's pad, head or beam seas, it moves < 2 mm in 3 s."""
    from companion.frames import rotation_frd_to_ned
    from sitl_bridge.flight_control import InnerSetpoint
    from sitl_bridge.world import World, WorldConfig

    w = World(WorldConfig(ship="frigate", ship_speed_kn=15.0, start="landed", wave_from_deg=wave_from_deg,
                          seed=1), 1)
    sp = InnerSetpoint.level(1, thrust_n=0.0)

    def rel() -> np.ndarray:
        d, tr = w.deck_truth(), w.truth()
        r = rotation_frd_to_ned(d.q_ned_to_deck[0])
        out: np.ndarray = r.T @ (tr.pos_ned_m[0] - d.pad_pos_ned_m[0])
        return out

    w.step(sp, 500)
    r0 = rel()
    w.step(sp, 3000)
    assert np.abs(rel() - r0).max() < 2e-3
    assert w.landed[0] and not w.contact_events()
