"""The fused ship contact (kernel and pose) against the staged reference (forces_cm_reference, pad_pose)."""

from __future__ import annotations

import numpy as np

from companion.params import load_vehicle
from sitl_bridge.gear import ContactParams
from sitl_bridge.ship import ShipTrack, ship_preset
from sitl_bridge.ship_contact_pose import SMALL_ANGLE_RAD, _n_terms, _sin_cos, contact_pose
from sitl_bridge.ship_pad import ShipContact, pad_pose

LEVER = np.array([-45.0, 3.0, -3.5])
AMP = np.array([0.8, 0.5, 1.2, 0.09, 0.05, 0.03, 1.0])
FREQ = np.array([0.6, 0.5, 0.7, 0.45, 0.8, 0.3, 0.7])
PH = np.array([0.1, 1.0, 2.0, 0.3, 1.5, 2.5, 0.0])


def _motion(t: np.ndarray, b: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sinusoidal motions with their derivatives (K, 7, B), each member's amplitudes scaled."""
    scale = rng.uniform(0.5, 1.5, (1, 7, b))
    arg = np.outer(t, FREQ)[:, :, None] + PH[None, :, None] + rng.uniform(0.0, 1.0, (1, 7, b))
    v = AMP[None, :, None] * scale * np.sin(arg)
    d = AMP[None, :, None] * scale * FREQ[None, :, None] * np.cos(arg)
    return v, d, -AMP[None, :, None] * scale * FREQ[None, :, None] ** 2 * np.sin(arg)


def test_the_fused_kernel_is_the_reference_over_sticking_slipping_and_lifting_feet() -> None:
    veh = load_vehicle()
    b, steps, dt = 96, 300, 0.001
    rng = np.random.default_rng(11)
    track = ShipTrack.make(10.0, 20.0, 1.5, (3.0, -1.0), ship_preset("frigate"))
    t = 40.0 + dt * np.arange(steps)
    val, der, dd = _motion(t, b, rng)
    pose = pad_pose(track, t, (val, der, dd), LEVER, 1.0)  # the reference reads the full pose
    fused = ShipContact(veh, ContactParams(), b, stick_dt_s=dt)
    ref = ShipContact(veh, ContactParams(), b, stick_dt_s=dt)
    fused.set_pose(contact_pose(track, t, (val, der), LEVER, 1.0))  # the world's batch contact
    ref.set_pose(pose)
    # members resting on the tilted pad (a few mm deep), some lifting off, some off the disc;
    # side velocities from creeping to sliding; tilted attitudes and body rates
    k0 = 0
    r0 = pose.rot_deck_to_ned[k0]
    depth = rng.uniform(-0.004, 0.006, b)
    lateral = rng.uniform(-1.0, 1.0, (2, b)) * np.where(np.arange(b) % 8 == 0, 4.0, 1.5)
    local = np.stack([lateral[0], lateral[1], -(veh.landing_gear_height_m - depth)])
    x = np.zeros((17, b))
    x[0:3] = pose.pos_ned_m[k0] + np.einsum("ijb,jb->ib", r0, local)
    q = rng.normal(0.0, 0.03, (4, b))
    q[0] += 1.0
    x[6:10] = q / np.linalg.norm(q, axis=0)
    v_side = rng.normal(0.0, 1.0, (3, b)) * np.where(np.arange(b) % 3 == 0, 0.3, 0.003)
    seen = {"slip": 0, "stick": 0, "free": 0}
    for k in range(steps):
        # the vehicles ride the pad with their own small drifts (the same input to both kernels)
        x[3:6] = pose.vel_ned_m_s[k] + v_side + rng.normal(0.0, 0.01, (3, b))
        x[10:13] = rng.normal(0.0, 0.2, (3, b))
        x[0:3] += dt * x[3:6]
        f1, m1, f2, m2 = (np.zeros((3, b)) for _ in range(4))
        t1, p1, v1 = fused.forces_cm(x, k, f1, m1)
        t2, p2, v2 = ref.forces_cm_reference(x, k, f2, m2)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_allclose(f1, f2, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(m1, m2, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(p1, p2, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(v1, v2, rtol=1e-9, atol=1e-12)
        assert fused.stick is not None and ref.stick is not None
        np.testing.assert_array_equal(fused.stick.slipping, ref.stick.slipping)
        np.testing.assert_allclose(fused.stick.s, ref.stick.s, rtol=1e-9, atol=1e-12)
        seen["slip"] += int(ref.stick.slipping.sum())
        seen["stick"] += int((t2 & ~ref.stick.slipping.any(axis=0)).sum())
        seen["free"] += int((~t2).sum())
    # the case covers each regime
    assert min(seen.values()) > 100, seen


def test_the_contact_pose_is_the_full_pose_within_1e12_where_made() -> None:
    rng = np.random.default_rng(4)
    b = 7
    for turn in (0.0, 2.0):
        track = ShipTrack.make(12.0, 30.0, turn, (5.0, -2.0), ship_preset("frigate"))
        t = 100.0 + 0.001 * np.arange(21)
        v, d, a = _motion(t, b, rng)
        full = pad_pose(track, t, (v, d, a), LEVER, 1.5)
        lean = contact_pose(track, t, (v, d), LEVER, 1.5)
        for f in full.__dataclass_fields__:
            got, ref = getattr(lean, f), getattr(full, f)
            assert got.shape == ref.shape, f
            if f in ("accel_ned_m_s2", "q_ned_to_deck", "pos_ned_m", "vel_ned_m_s", "omega_ned_rad_s"):
                assert np.all(np.isnan(got)), f  # not made: the kernel works from the centre of motion
            else:
                np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-12, err_msg=f)
    # head seas: no roll, no wave yaw (their sines are the angles themselves), pitch only
    v1 = v.copy()
    v1[:, 3] *= 1e-12
    v1[:, 5] = 0.0
    lean = contact_pose(track, t, (v1, d), LEVER, 1.5)
    full = pad_pose(track, t, (v1, d, a), LEVER, 1.5)
    for f in ("rot_deck_to_ned", "omega_frd_rad_s", "ship_pos_ned_m", "ship_vel_ned_m_s", "euler_rad"):
        np.testing.assert_allclose(getattr(lean, f), getattr(full, f), rtol=0.0, atol=1e-12, err_msg=f)
    # beyond the small-angle bound the cosines are the cosines (a capsizing roll of 1.5 rad)
    v2 = v.copy()
    v2[:, 3] = 1.5
    np.testing.assert_allclose(contact_pose(track, t, (v2, d), LEVER, 1.5).rot_deck_to_ned,
                               pad_pose(track, t, (v2, d, a), LEVER, 1.5).rot_deck_to_ned, rtol=0.0, atol=1e-12)


def test_the_small_angle_sine_and_cosine_are_numpys() -> None:
    a = np.linspace(-SMALL_ANGLE_RAD, SMALL_ANGLE_RAD, 20001).reshape(1, -1)
    s, c = _sin_cos(a)
    np.testing.assert_allclose(s, np.sin(a), rtol=0.0, atol=3e-16)
    np.testing.assert_allclose(c, np.cos(a), rtol=0.0, atol=3e-16)
    # the fewer terms of smaller angles (the largest |angle| sets how many): the same accuracy
    for a_max in (0.3, 0.06, 1e-3, 5e-6, 1e-9, 1e-16, 0.0):
        a = np.linspace(-a_max, a_max, 2001).reshape(1, -1)
        s, c = _sin_cos(a)
        np.testing.assert_allclose(s, np.sin(a), rtol=0.0, atol=3e-16, err_msg=str(a_max))
        np.testing.assert_allclose(c, np.cos(a), rtol=0.0, atol=3e-16, err_msg=str(a_max))
    assert [_n_terms(a) for a in (SMALL_ANGLE_RAD, 0.06, 1e-9)] == [8, 4, 1]
    big = np.array([[0.1, SMALL_ANGLE_RAD + 0.5, -3.0]])  # beyond the bound: numpy's own
    s, c = _sin_cos(big)
    assert np.array_equal(s, np.sin(big)) and np.array_equal(c, np.cos(big))
