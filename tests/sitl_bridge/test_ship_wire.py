"""The ship on the wire: deck ODOMETRY with attitude and rates, the beacon (GLOBAL_POSITION_INT,
ATTITUDE, FOLLOW_TARGET) and the personas' GPS_GLOBAL_ORIGIN and GLOBAL_POSITION_INT."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from server_fakes import VEH, LoopLink, make_server  # noqa: E402

from companion.frames import euler_from_quat, ned_from_geodetic  # noqa: E402
from sitl_bridge.clock import ClockMode  # noqa: E402
from sitl_bridge.personas import AutopilotType  # noqa: E402
from sitl_bridge.plant import WorldPlant  # noqa: E402
from sitl_bridge.sea import sea_state  # noqa: E402
from sitl_bridge.world import World, WorldConfig  # noqa: E402


def _run(ship: str, autopilot: AutopilotType, seconds: float = 1.0):
    kw = dict(ship_speed_kn=12.0, ship_course_deg=30.0, wave_from_deg=60.0) if ship != "paper" else {}
    world = World(WorldConfig(vehicle=VEH, seed=2, ship=ship, sea=sea_state(5), **kw))
    link = LoopLink()
    srv = make_server(link, plant=WorldPlant(world), mode=ClockMode.SELFSTEP, autopilot=autopilot)
    srv.start()
    while srv.time_s < seconds:
        srv.run(max_iterations=1)
    return srv, world, link.decoded()


def _by(msgs, name: str, sysid: int):
    return [m for m in msgs if m.get_type() == name and m.get_srcSystem() == sysid]


def test_a_ship_underway_sends_the_deck_attitude_and_the_beacon() -> None:
    srv, world, msgs = _run("frigate", AutopilotType.PX4)
    cfg = srv.config
    odo = _by(msgs, "ODOMETRY", cfg.ship_sysid)
    assert odo
    d = world.deck_truth()
    last = odo[-1]
    q = np.array(last.q)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-6 and not np.allclose(q, [1, 0, 0, 0])
    assert np.degrees(euler_from_quat(q)[2]) == pytest.approx(30.0, abs=5.0)  # the ship's heading
    assert max(abs(last.rollspeed), abs(last.pitchspeed)) > 0.0
    gpi = _by(msgs, "GLOBAL_POSITION_INT", cfg.ship_sysid)
    att = _by(msgs, "ATTITUDE", cfg.ship_sysid)
    ft = _by(msgs, "FOLLOW_TARGET", cfg.ship_sysid)
    assert len(gpi) >= 9 and len(att) >= 9 and len(ft) >= 9  # 10 Hz over 1 s
    # the beacon's global position is the pad's local position (WGS-84, to the message's 1e-7 deg)
    g = gpi[-1]
    ned = ned_from_geodetic(g.lat * 1e-7, g.lon * 1e-7, g.alt * 1e-3, cfg.home_lat_deg, cfg.home_lon_deg,
                            cfg.home_alt_m)
    lag_s = srv.time_s - g.time_boot_ms / 1000.0  # the world has moved on since it was sent
    assert 0.0 <= lag_s < 0.11
    expect = d.pad_pos_ned_m[0, 0:2] - lag_s * d.pad_vel_ned_m_s[0, 0:2]
    assert np.allclose(ned[0:2], expect, atol=0.1)
    assert np.hypot(g.vx, g.vy) / 100.0 == pytest.approx(12.0 * 0.514444, abs=0.8)
    assert g.hdg == pytest.approx(3000, abs=500)
    f = ft[-1]
    assert f.est_capabilities == 0b1111 and np.hypot(*f.vel[0:2]) == pytest.approx(6.17, abs=0.8)
    assert abs(np.linalg.norm(f.attitude_q) - 1.0) < 1e-6


@pytest.mark.parametrize("autopilot", [AutopilotType.PX4, AutopilotType.ARDUPILOT])
def test_the_personas_send_their_global_origin_and_position(autopilot: AutopilotType) -> None:
    srv, world, msgs = _run("paper", autopilot)
    cfg = srv.config
    origin = _by(msgs, "GPS_GLOBAL_ORIGIN", cfg.sysid)
    assert origin and origin[0].latitude == round(cfg.home_lat_deg * 1e7)
    assert origin[0].altitude == round(cfg.home_alt_m * 1000)
    # the paper's deck has no beacon
    assert not _by(msgs, "GLOBAL_POSITION_INT", cfg.ship_sysid)
    if autopilot is AutopilotType.PX4:  # PX4 streams GLOBAL_POSITION_INT by default (50 Hz onboard)
        gpi = _by(msgs, "GLOBAL_POSITION_INT", cfg.sysid)
        assert len(gpi) >= 45
        v = world.truth()
        ned = ned_from_geodetic(gpi[-1].lat * 1e-7, gpi[-1].lon * 1e-7, gpi[-1].alt * 1e-3,
                                cfg.home_lat_deg, cfg.home_lon_deg, cfg.home_alt_m)
        assert np.allclose(ned, v.pos_ned_m[0], atol=0.3)  # + the planar noise
    else:  # ArduPilot: once, when its origin is set; positions only when asked (stream 6)
        assert len(origin) == 1
