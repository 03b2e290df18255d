"""The pad at a lever arm on a moving ship: kinematics against finite differences; tilted contact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.frames import quat_from_euler, rotation_frd_to_ned
from companion.params import load_vehicle
from sitl_bridge.gear import ContactParams, GearContact
from sitl_bridge.ship import ShipTrack, ship_preset
from sitl_bridge.ship_motion import N_CHANNELS, ShipWaves
from sitl_bridge.ship_pad import PadPose, ShipContact, pad_contact_rows_one, pad_pose, pad_pose_one
from sitl_bridge.ship_rao import load_rao_table, rao_table_path

LEVER = np.array([-45.0, 3.0, -3.5])
AMP = np.array([0.8, 0.5, 1.2, 0.09, 0.05, 0.03, 1.0])  # surge, sway, heave, roll, pitch, yaw, eta
FREQ = np.array([0.6, 0.5, 0.7, 0.45, 0.8, 0.3, 0.7])
PH = np.array([0.1, 1.0, 2.0, 0.3, 1.5, 2.5, 0.0])


def _synthetic(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sinusoidal motions with their exact derivatives, (K, 7, 1) each."""
    arg = np.outer(t, FREQ) + PH
    v = AMP * np.sin(arg)
    d = AMP * FREQ * np.cos(arg)
    a = -AMP * FREQ**2 * np.sin(arg)
    return v[:, :, None], d[:, :, None], a[:, :, None]


def _fd(f, t: float, h: float = 1e-4):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("turn_deg_s", [0.0, 2.0])
def test_pad_velocity_and_acceleration_are_the_derivatives_of_its_position(turn_deg_s: float) -> None:
    track = ShipTrack.make(12.0, 30.0, turn_deg_s, (5.0, -2.0), ship_preset("frigate"))

    def pose(t: float) -> PadPose:
        return pad_pose(track, np.array([t]), _synthetic(np.array([t])), LEVER, 1.5)

    for t in (0.0, 3.7, 11.2):
        p = pose(t)
        vel_fd = _fd(lambda s: pose(s).pos_ned_m[0, :, 0], t)
        acc_fd = _fd(lambda s: pose(s).vel_ned_m_s[0, :, 0], t)
        assert np.allclose(p.vel_ned_m_s[0, :, 0], vel_fd, atol=1e-6)
        assert np.allclose(p.accel_ned_m_s2[0, :, 0], acc_fd, atol=1e-6)
        # body rates: R^T dR/dt = [w]x; the quaternion is the rotation's
        r = p.rot_deck_to_ned[0, :, :, 0]
        rd = _fd(lambda s: pose(s).rot_deck_to_ned[0, :, :, 0], t)
        skew = r.T @ rd
        w = p.omega_frd_rad_s[0, :, 0]
        assert np.allclose([skew[2, 1], skew[0, 2], skew[1, 0]], w, atol=1e-7)
        assert np.allclose(rotation_frd_to_ned(p.q_ned_to_deck[0, :, 0]), r, atol=1e-12)
        ang_fd = _fd(lambda s: pose(s).omega_ned_rad_s[0, :, 0], t)
        # the lever-arm acceleration uses d(R w)/dt = R w': check it through the acceleration above,
        # and directly: the NED rate's derivative
        assert np.allclose(ang_fd, np.einsum("ij,j->i", r, _fd(lambda s: pose(s).omega_frd_rad_s[0, :, 0], t)),
                           atol=1e-7)


def test_the_pad_on_the_seeded_waves_has_consistent_derivatives() -> None:
    # the full chain (RAO table, encounter phases, lever arm) on a straight course
    table = load_rao_table(rao_table_path("patrol"))
    rng = np.random.default_rng(3)
    n = 60
    w = np.linspace(0.4, 2.5, n)
    track = ShipTrack.make(15.0, 10.0, 0.0, (0.0, 0.0), ship_preset("patrol"))
    waves = ShipWaves(w, 0.3 * np.ones(n), rng.uniform(0, 2 * math.pi, (2, n)), table, track,
                      math.radians(200.0), 2)

    def pose(t: float) -> PadPose:
        v, d, a = waves.evaluate(np.array([t]))
        sh = (1, N_CHANNELS, 2)
        return pad_pose(track, np.array([t]), (v.reshape(sh), d.reshape(sh), a.reshape(sh)), LEVER, 0.4)

    for t in (1.0, 7.3):
        p = pose(t)
        assert np.allclose(p.vel_ned_m_s[0], _fd(lambda s: pose(s).pos_ned_m[0], t, 1e-4), atol=1e-5)
        assert np.allclose(p.accel_ned_m_s2[0], _fd(lambda s: pose(s).vel_ned_m_s[0], t, 1e-4), atol=1e-4)


def test_the_float_pose_equals_the_array_pose() -> None:
    track = ShipTrack.make(8.0, -50.0, -1.5, (1.0, 2.0), ship_preset("workboat"))
    t = 4.2
    v, d, a = _synthetic(np.array([t]))
    ref = pad_pose(track, np.array([t]), (v, d, a), LEVER, 1.0)
    one = pad_pose_one(track, t, v[0, :, 0].tolist(), d[0, :, 0].tolist(), a[0, :, 0].tolist(),
                       tuple(LEVER.tolist()), 1.0)
    for f in ref.__dataclass_fields__:
        assert np.allclose(getattr(one, f), getattr(ref, f), rtol=0, atol=1e-12), f


def test_track_turns_about_a_circle_at_the_speed() -> None:
    tr = ShipTrack(5.0, 0.3, math.radians(3.0), (0.0, 0.0))
    t = np.linspace(0, 200, 5)
    pos, vel, acc, psi = tr.mean(t)
    radius = 5.0 / math.radians(3.0)
    centre = np.array([-radius * math.sin(0.3), radius * math.cos(0.3)])  # to starboard of the start
    assert np.allclose(np.linalg.norm(pos - centre, axis=1), radius)
    assert np.allclose(np.linalg.norm(vel, axis=1), 5.0)
    assert np.allclose(np.linalg.norm(acc, axis=1), 5.0 * math.radians(3.0))


def _pose_static(roll: float, pitch: float, pos=(0.0, 0.0, -2.0), vel=(0.0, 0.0, 0.0)) -> PadPose:
    q = quat_from_euler(roll, pitch, 0.0)
    r = rotation_frd_to_ned(q)

    def col(x) -> np.ndarray:
        return np.asarray(x, float).reshape(1, -1, 1)

    z3 = col((0.0, 0.0, 0.0))
    return PadPose(col(pos), col(vel), z3, r.reshape(1, 3, 3, 1), col(q), z3, z3,
                   col((roll, pitch, 0.0)), col(pos), col(vel), np.zeros((1, 1)))


def _state(z: float, vel=(0.0, 0.0, 0.0)) -> np.ndarray:
    x = np.zeros((17, 1))
    x[2, 0] = z
    x[3:6, 0] = vel
    x[6, 0] = 1.0
    return x


def test_on_a_rolled_pad_the_lowest_foot_touches_first() -> None:
    v = load_vehicle()
    sc = ShipContact(v, ContactParams(), 1)
    roll = math.radians(8.0)
    sc.set_pose(_pose_static(roll, 0.0))  # starboard down: the port side of the pad is higher
    h = v.landing_gear_height_m
    y_f = float(np.abs(sc.gear.feet_frd_m[0, 1]))
    # a level vehicle over the centre: a foot at (x, y, h) is sin(roll) (-y) + cos(roll) dz below
    # the pad plane (dz: its height difference to the centre), so the port feet (y < 0) touch when
    # dz > -y_f tan(roll) and the starboard feet only from dz > +y_f tan(roll)
    d0 = y_f * math.tan(roll)
    f, m = np.zeros((3, 1)), np.zeros((3, 1))
    touching, _, _ = sc.forces_cm(_state(-2.0 - h - 1.1 * d0), 0, f, m)
    assert not touching[0]
    touching, pen, _ = sc.forces_cm(_state(-2.0 - h), 0, f, m)
    assert touching[0]
    assert pen[0] == pytest.approx(y_f * math.sin(roll), rel=1e-9)
    penetrating = sc.gear._delta[:, 0] > 0  # the force law's per-foot penetration buffer
    assert np.array_equal(penetrating, sc.gear.feet_frd_m[:, 1] < 0)
    # the pad pushes the port feet up (along its normal) and rolls the vehicle onto the deck
    normal_ned = rotation_frd_to_ned(quat_from_euler(roll, 0.0, 0.0))[:, 2]
    assert np.allclose(np.cross(f[:, 0], normal_ned), 0.0, atol=1e-9 * abs(f).max())
    assert f[2, 0] < 0 and m[0, 0] > 0


def test_a_level_pad_in_the_pads_frame_is_the_level_law_with_a_moving_pad() -> None:
    # identity attitude, no rates: the transformed law equals the gear's own law on a pad at z
    # moving at v (the original level path), force and moment
    v = load_vehicle()
    p = ContactParams()
    sc = ShipContact(v, p, 1)
    pad_vel = (7.0, -1.0, 0.4)
    sc.set_pose(_pose_static(0.0, 0.0, pos=(3.0, 1.0, -2.0), vel=pad_vel))
    g = GearContact(v, p, 1, (3.0, 1.0))
    x = _state(-2.0 - v.landing_gear_height_m + 0.002, vel=(6.5, -0.7, 0.9))
    x[0, 0], x[1, 0] = 3.1, 0.9
    q = quat_from_euler(0.05, -0.03, 0.4)
    x[6:10, 0] = q
    x[10:13, 0] = (0.2, -0.1, 0.3)
    f1, m1 = np.zeros((3, 1)), np.zeros((3, 1))
    t1, _, vrel = sc.forces_cm(x, 0, f1, m1)
    f2, m2 = np.zeros((3, 1)), np.zeros((3, 1))
    t2, _ = g.forces_cm(x, np.array([-2.0]), np.array(pad_vel).reshape(3, 1), f2, m2)
    assert t1[0] and t2[0]
    assert np.allclose(f1, f2, atol=1e-9) and np.allclose(m1, m2, atol=1e-9)
    assert vrel[0] == pytest.approx(0.9 - 0.4)
    one = sc.forces_scalar(x[:, 0].tolist(), 0)
    assert np.allclose(one[0:3], f1[:, 0]) and np.allclose(one[3:6], m1[:, 0])


def test_the_float_contact_equals_the_array_contact_on_a_tilted_turning_pad() -> None:
    v = load_vehicle()
    sc = ShipContact(v, ContactParams(), 1)
    track = ShipTrack.make(10.0, 20.0, 2.0, (0.0, 0.0), ship_preset("frigate"))
    t = np.array([3.0])
    pose = pad_pose(track, t, _synthetic(t), LEVER, 1.5)
    sc.set_pose(pose)
    x = np.zeros((17, 1))
    x[0:3, 0] = pose.pos_ned_m[0, :, 0] + np.array([0.3, -0.2, -v.landing_gear_height_m + 0.01])
    x[3:6, 0] = pose.vel_ned_m_s[0, :, 0] + np.array([0.2, 0.1, 0.5])
    x[6:10, 0] = quat_from_euler(0.1, -0.05, 0.7)
    x[10:13, 0] = (0.3, -0.2, 0.1)
    f, m = np.zeros((3, 1)), np.zeros((3, 1))
    touching, pen, vrel = sc.forces_cm(x, 0, f, m)
    one = sc.forces_scalar(x[:, 0].tolist(), 0)
    assert touching[0] and one[6]
    assert np.allclose(one[0:3], f[:, 0], rtol=1e-12, atol=1e-9)
    assert np.allclose(one[3:6], m[:, 0], rtol=1e-12, atol=1e-9)
    assert one[7] == pytest.approx(pen[0]) and one[8] == pytest.approx(vrel[0])


@pytest.mark.parametrize("turn_deg_s", [0.0, -1.5])
def test_the_one_ship_contact_rows_are_the_array_pose(turn_deg_s: float) -> None:
    """The B = 1 reference (floats) against :func:`pad_pose` (numpy) at 21 steps of a chunk, to
    1e-12 (numpy's einsum and trig may differ from math in the last bit), and the contact's rows
    made from either."""
    track = ShipTrack.make(12.0, -50.0, turn_deg_s, (1.0, 2.0), ship_preset("frigate"))
    t0, dt = 7.3, 1e-3
    t = t0 + dt * np.arange(21, dtype=float)
    v, d, a = _synthetic(t)
    ref = pad_pose(track, t, (v, d, a), LEVER, 1.2)
    rows = np.array(pad_contact_rows_one(track, t0, dt, v[:, :, 0].tolist(), d[:, :, 0].tolist(),
                                         tuple(LEVER.tolist()), 1.2))
    want = np.concatenate([ref.pos_ned_m[..., 0], ref.vel_ned_m_s[..., 0], ref.rot_deck_to_ned[..., 0].reshape(21, 9),
                           ref.q_ned_to_deck[..., 0], ref.omega_ned_rad_s[..., 0]], axis=1)
    assert rows.shape == (21, 22)
    np.testing.assert_allclose(rows, want, rtol=0, atol=1e-12)
    assert np.linalg.norm(rows[:, 3:5], axis=1).min() > 5.0 and np.abs(rows[:, 19:22]).max() > 1e-3  # a moving, turning pad
    # the contact takes either: the same forces on a vehicle at the pad
    vp = load_vehicle()
    x = np.zeros(17)
    x[0:3] = rows[4, 0:3] + np.array([0.2, -0.1, -vp.landing_gear_height_m + 0.01])
    x[3:6] = rows[4, 3:6] + np.array([0.1, 0.0, 0.3])
    x[6:10] = quat_from_euler(0.05, -0.03, 0.4)
    out = []
    for src in ("pose", "rows"):
        sc = ShipContact(vp, ContactParams(), 1)
        if src == "pose":
            sc.set_pose(ref)
        else:
            sc.set_source(lambda: ref, lambda: [tuple(r) for r in rows.tolist()])
        out.append(sc.forces_scalar(x.tolist(), 4))
    assert out[0][6] and out[1][6]
    np.testing.assert_allclose(out[0][:6], out[1][:6], rtol=1e-9, atol=1e-9)


def test_the_contact_makes_the_pose_only_when_asked() -> None:
    sc = ShipContact(load_vehicle(), ContactParams(), 2)
    made: list[int] = []
    track = ShipTrack.make(10.0, 0.0, 0.0, (0.0, 0.0), ship_preset("frigate"))
    t = np.array([1.0, 1.001])
    pose = pad_pose(track, t, tuple(np.repeat(m, 2, axis=2) for m in _synthetic(t)), LEVER, 1.0)  # type: ignore[arg-type]

    def make() -> PadPose:
        made.append(1)
        return pose

    sc.set_source(make)
    assert not made
    x = np.zeros((17, 2))
    x[6] = 1.0
    x[2] = -50.0  # far above the pad
    f, m = np.zeros((3, 2)), np.zeros((3, 2))
    touching, _, _ = sc.forces_cm(x, 1, f, m)
    sc.forces_cm(x, 0, f, m)
    assert made == [1] and not touching.any() and not f.any()


@pytest.mark.parametrize("turn_deg_s", [0.0, 2.0])
def test_the_contact_pose_without_accelerations_is_the_full_pose(turn_deg_s: float) -> None:
    # the contact's lean pose (no acceleration, no quaternion) has the full pose's fields: the
    # rotation and rates bit for bit, the pad's position and velocity (the lever arm's rotation
    # summed by columns) within 1e-12
    track = ShipTrack.make(12.0, 30.0, turn_deg_s, (0.0, 0.0), ship_preset("frigate"))
    t = np.linspace(0.0, 3.0, 21)
    rng = np.random.default_rng(2)
    b = 3
    v, d, a = _synthetic(t)
    motion = tuple(m * rng.uniform(0.5, 1.5, (1, 1, b)) for m in (v, d, a))
    full = pad_pose(track, t, motion, LEVER, 1.0)
    lean = pad_pose(track, t, motion, LEVER, 1.0, accelerations=False)
    for f in full.__dataclass_fields__:
        got, ref = getattr(lean, f), getattr(full, f)
        assert got.shape == ref.shape, f
        if f in ("accel_ned_m_s2", "q_ned_to_deck"):
            assert np.all(np.isnan(got)), f
        elif f in ("pos_ned_m", "vel_ned_m_s"):
            assert np.allclose(got, ref, rtol=0.0, atol=1e-12), f
        else:
            assert np.array_equal(got, ref), f


def test_the_contact_on_the_lean_pose_equals_the_contact_on_the_full_pose() -> None:
    # the batch world's contact reads the lean pose (no quaternion): the same forces and moments
    # as on the full pose for vehicles resting tilted on a rolling, turning pad
    track = ShipTrack.make(10.0, 20.0, 1.5, (0.0, 0.0), ship_preset("frigate"))
    t = np.array([2.0, 2.001, 2.002])
    b = 3
    motion = tuple(np.repeat(m, b, axis=2) for m in _synthetic(t))
    full = pad_pose(track, t, motion, LEVER, 1.0)  # type: ignore[arg-type]
    lean = pad_pose(track, t, motion, LEVER, 1.0, accelerations=False)  # type: ignore[arg-type]
    veh = load_vehicle()
    rng = np.random.default_rng(5)
    x = np.zeros((17, b))
    k = 1
    x[0:3] = full.pos_ned_m[k] + full.rot_deck_to_ned[k][:, 2, :] * (-(veh.landing_gear_height_m - 0.002))
    x[3:6] = full.vel_ned_m_s[k] + rng.normal(0.0, 0.05, (3, b))
    x[6:10] = (full.q_ned_to_deck[k] + rng.normal(0.0, 0.02, (4, b)))
    x[6:10] /= np.linalg.norm(x[6:10], axis=0)
    x[10:13] = rng.normal(0.0, 0.1, (3, b))
    out = []
    for pose in (full, lean):
        sc = ShipContact(veh, ContactParams(), b, stick_dt_s=0.001)
        sc.set_pose(pose)
        f, m = np.zeros((3, b)), np.zeros((3, b))
        touching, pen, vrel = sc.forces_cm(x, k, f, m)
        out.append((f, m, touching, pen, vrel, sc.stick.s.copy()))  # type: ignore[union-attr]
    assert out[0][2].all() and np.abs(out[0][0]).max() > 1.0
    for a, c in zip(out[0], out[1], strict=True):
        np.testing.assert_allclose(a, c, rtol=1e-9, atol=1e-9)
