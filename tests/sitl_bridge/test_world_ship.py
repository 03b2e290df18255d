"""The world with a ship underway: the pad's track, its six motions, riding the moving deck."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.constants import KNOT_M_S
from companion.errors import ConfigError
from companion.frames import euler_from_quat
from sitl_bridge.flight_control import InnerSetpoint
from sitl_bridge.sea import sea_state
from sitl_bridge.world import World, WorldConfig


def _cfg(**kw) -> WorldConfig:
    base = dict(ship="frigate", ship_speed_kn=10.0, ship_course_deg=45.0, wave_from_deg=45.0,
                sea=sea_state(4), wind_mean_m_s=5.0)
    base.update(kw)
    return WorldConfig(**base)


@pytest.mark.parametrize("kw, what", [
    (dict(ship="tanker"), "ship"), (dict(ship_speed_kn=16.0), "ship_speed_kn"),
    (dict(ship_speed_kn=float("nan")), "ship_speed_kn"), (dict(ship_turn_rate_deg_s=20.0), "ship_turn_rate"),
    (dict(ship="paper"), "ship"), (dict(deck_mode="stochastic"), "deck_mode"),
])
def test_bad_ship_fields_are_one_line(kw, what) -> None:
    with pytest.raises(ConfigError, match=what) as ei:
        _cfg(**kw)
    assert "\n" not in str(ei.value)


@pytest.mark.slow
def test_the_pad_starts_at_its_centre_and_makes_way_along_the_course() -> None:
    w = World(_cfg(pad_center_ne_m=(2.0, -1.0)), batch=1)
    d0 = w.deck_truth()
    assert np.allclose(d0.pad_pos_ned_m[0, 0:2], (2.0, -1.0), atol=0.5)  # + the surge/sway/yaw of t = 0
    sp = InnerSetpoint.level(1, thrust_n=w.hover_thrust_n)
    w.step(sp, 20000)  # 20 s
    d1 = w.deck_truth()
    u = 10.0 * KNOT_M_S
    expect = np.array([2.0, -1.0]) + u * 20.0 * np.array([math.cos(math.radians(45)), math.sin(math.radians(45))])
    assert np.allclose(d1.pad_pos_ned_m[0, 0:2], expect, atol=0.6)
    assert np.linalg.norm(d1.pad_vel_ned_m_s[0, 0:2]) == pytest.approx(u, abs=0.6)
    assert np.degrees(d1.ship_heading_rad[0]) == pytest.approx(45.0, abs=3.0)
    # the heave the world reports is the pad's own vertical motion about its mean height
    assert d1.heave_m[0] == pytest.approx(-d1.pad_pos_ned_m[0, 2] - 5.0)
    assert d1.heave_rate_m_s[0] == pytest.approx(-d1.pad_vel_ned_m_s[0, 2])
    # the deck attitude: head seas pitch the ship, they barely roll it
    roll, pitch, yaw = (float(a[0]) for a in euler_from_quat(d1.q_ned_to_deck))
    assert abs(roll) < math.radians(1.0) and abs(pitch) < math.radians(5.0)
    assert yaw == pytest.approx(d1.ship_heading_rad[0], abs=1e-9)
    m = w.measured_deck()
    assert np.array_equal(m.q_ned_to_deck, d1.q_ned_to_deck)


def _motion(wave_from_deg: float) -> tuple[list[float], list[float], list[float]]:
    w = World(_cfg(wave_from_deg=wave_from_deg, sea=sea_state(5)), batch=1)
    sp = InnerSetpoint.level(1, thrust_n=w.hover_thrust_n)
    rolls, pad_z, ship_z = [], [], []
    for _ in range(120):
        w.step(sp, 100)
        d = w.deck_truth()
        rolls.append(float(euler_from_quat(d.q_ned_to_deck)[0][0]))
        pad_z.append(float(d.pad_pos_ned_m[0, 2]))
        ship_z.append(float(d.ship_pos_ned_m[0, 2]))
    return rolls, pad_z, ship_z


@pytest.mark.slow
def test_head_seas_pitch_the_pad_aft_and_beam_seas_roll_the_ship() -> None:
    # the same seed and waves; course 45 deg: from 45 deg head seas, from 135 deg beam seas
    rolls_h, pad_h, ship_h = _motion(45.0)
    rolls_b, _, _ = _motion(135.0)
    assert np.std(pad_h) > 1.2 * np.std(ship_h)  # pitch through the 45 m lever arm
    assert np.std(rolls_b) > 3.0 * np.std(rolls_h)
    assert np.std(rolls_b) > math.radians(0.5)


@pytest.mark.parametrize("backend, batch", [("scalar", 1), ("numpy", 2)])
def test_a_landed_vehicle_rides_the_moving_tilting_deck(backend: str, batch: int) -> None:
    w = World(_cfg(start="landed", backend=backend, wave_from_deg=80.0), batch=batch)
    sp = InnerSetpoint.level(batch, thrust_n=0.0)
    for _ in range(150):
        w.step(sp, 20)  # 3 s
    tr, d = w.truth(), w.deck_truth()
    assert w.landed.all() and not w.in_sea.any()
    assert not [e for e in w.contact_events() if e.kind != "touchdown"]
    rel = tr.vel_ned_m_s - d.pad_vel_ned_m_s
    assert np.all(np.linalg.norm(rel, axis=1) < 0.2)
    assert np.all(np.linalg.norm(tr.pos_ned_m - d.pad_pos_ned_m, axis=1) < 0.5)


def test_one_vehicle_on_the_deck_floats_and_numpy_agree() -> None:
    """B = 1: the scalar backend (the pad's rows on floats, the reference) against the numpy
    backend (the array pose), a vehicle riding the rolling deck for 1 s."""
    out = []
    for backend in ("scalar", "numpy"):
        w = World(_cfg(start="landed", backend=backend, wave_from_deg=80.0, ship_turn_rate_deg_s=1.0), batch=1)
        sp = InnerSetpoint.level(1, thrust_n=0.0)
        for _ in range(50):
            w.step(sp, 20)
        out.append(w.truth().pos_ned_m.copy())
    assert np.abs(out[0] - out[1]).max() < 1e-7


def test_the_cheap_top_bound_is_the_pose_s_top_and_vertical_speed() -> None:
    # the chunk's may_touch bound comes from the heave, roll and pitch alone: equal to the pose's
    for batch in (3, 1):  # the array form and the float form
        _check_top(World(_cfg(wave_from_deg=100.0, sea=sea_state(6)), batch=batch))


def _check_top(w: World) -> None:
    ship = w.ship
    assert ship is not None
    for k in (0, 1234, 5000):
        row = ship._series.deck_series(k, k * w.dt_s, 0)
        top, speed = ship._top(row)
        pose = ship.pose_at(k * w.dt_s, row)
        assert np.allclose(top, pose.top_z_ned_m(ship.radius_m)[0], atol=1e-9)
        assert np.all(speed >= np.abs(pose.vel_ned_m_s[0, 2]) - 1e-9)


def test_sitl_bridge_options_build_the_ship() -> None:
    from sitl_bridge.cli import build, build_parser

    args = build_parser().parse_args(["--ship", "patrol", "--ship-speed-kn", "8", "--ship-course-deg", "90",
                                      "--log-level", "warning"])
    server, world = build(args, links={"autopilot": object()})
    assert world.config.ship == "patrol" and world.config.ship_speed_kn == 8.0
    assert world.config.wave_from_deg == 90.0  # head seas by default
    assert world.ship is not None
