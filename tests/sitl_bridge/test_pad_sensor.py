"""The pad camera of the world (sitl_bridge/pad_sensor.py): geometry against an independent rotation
(scipy's Euler Z-Y-X), the field of view and the range, ArduPilot's angle convention, the schedule
(rate, latency, dropouts, seeds) and the LANDING_TARGET it encodes, read back by the companion's
validator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion import frames
from companion.errors import ConfigError
from companion.mav import mavlink2
from companion.pad_sensor import parse_landing_target
from sitl_bridge.pad_sensor import (
    MAV_FRAME_BODY_FRD,
    PadCamera,
    PadCameraParams,
    angles,
    from_angles,
    measure,
    relative_frd,
    visible,
)


def _oracle(pad, veh, roll, pitch, yaw, offset):
    r = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()  # body FRD -> NED (aerospace Z-Y-X)
    return r.T @ (np.asarray(pad) - np.asarray(veh) - r @ np.asarray(offset))


@pytest.mark.parametrize("seed", range(5))
def test_relative_position_matches_an_independent_rotation(seed):
    rng = np.random.default_rng(seed)
    roll, pitch, yaw = rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-math.pi, math.pi)
    q = frames.quat_from_euler(roll, pitch, yaw)
    veh, pad, off = rng.normal(size=3) * 3, rng.normal(size=3) * 3, rng.normal(size=3) * 0.1
    got = relative_frd(pad, veh, q, off)
    np.testing.assert_allclose(got, _oracle(pad, veh, roll, pitch, yaw, off), atol=1e-12)


def test_field_of_view_and_range():
    p = PadCameraParams(half_fov_rad=math.radians(30.0), min_range_m=0.1, max_range_m=10.0)
    assert visible(np.array([0.0, 0.0, 5.0]), p)
    inside = 5.0 * np.array([math.sin(math.radians(29.0)), 0.0, math.cos(math.radians(29.0))])
    outside = 5.0 * np.array([0.0, math.sin(math.radians(31.0)), math.cos(math.radians(31.0))])
    assert visible(inside, p) and not visible(outside, p)
    assert not visible(np.array([0.0, 0.0, 10.5]), p)  # beyond the range
    assert not visible(np.array([0.0, 0.0, 0.05]), p)  # too close
    assert not visible(np.array([0.0, 0.0, -3.0]), p)  # above the camera


def test_angles_follow_ardupilots_reading():
    # AC_PrecLand_MAVLink: unit vector (-tan(angle_y), tan(angle_x), 1) normalised, in body FRD
    r = np.array([0.7, -0.4, 3.0])
    ax, ay = angles(r)
    u = np.array([-math.tan(ay), math.tan(ax), 1.0])
    np.testing.assert_allclose(u / np.linalg.norm(u), r / np.linalg.norm(r), atol=1e-12)
    np.testing.assert_allclose(from_angles(ax, ay, float(np.linalg.norm(r))), r, atol=1e-12)


def test_noise_has_the_stated_sigmas():
    p = PadCameraParams(angle_sigma_rad=0.01, range_sigma_m=0.02, range_sigma_frac=0.01)
    r = np.array([0.0, 0.0, 4.0])
    draws = np.random.default_rng(3).standard_normal((4000, 3))
    out = np.array([measure(r, d, p) for d in draws])
    assert np.std(out[:, 0]) == pytest.approx(0.01, rel=0.05)
    assert np.std(out[:, 2]) == pytest.approx(0.02 + 0.01 * 4.0, rel=0.05)
    assert abs(np.mean(out[:, 2]) - 4.0) < 0.005


def _truth(veh, pad):
    q = np.array([1.0, 0.0, 0.0, 0.0])
    return lambda: (np.asarray(veh, float), q, np.asarray(pad, float), q)


def _run(cam, truth, seconds=1.0, step_us=10_000):
    sent = []
    for t_us in range(0, int(seconds * 1e6) + 1, step_us):
        for r in cam.step(t_us, truth):
            sent.append((t_us, r))
    return sent


def test_rate_latency_and_seed():
    p = PadCameraParams(rate_hz=25.0, latency_s=0.04, dropout=0.0)
    sent = _run(PadCamera(p, seed=1), _truth([0, 0, -5], [0.2, 0.1, 0.0]))
    assert len(sent) == 24  # captures at 40, 80, ... 960 ms; sent 40 ms later (the last at 1000 ms)
    for t_us, r in sent:
        assert t_us * 1e-6 >= r.time_s + 0.04 - 1e-9 and r.time_s > 0.0
    again = _run(PadCamera(p, seed=1), _truth([0, 0, -5], [0.2, 0.1, 0.0]))
    other = _run(PadCamera(p, seed=2), _truth([0, 0, -5], [0.2, 0.1, 0.0]))
    assert [r for _, r in sent] == [r for _, r in again]
    assert [r.rel_frd_m for _, r in sent] != [r.rel_frd_m for _, r in other]


def test_out_of_view_and_dropouts_send_nothing():
    cam = PadCamera(PadCameraParams(max_range_m=3.0, dropout=0.0), seed=1)
    assert _run(cam, _truth([0, 0, -5], [0, 0, 0])) == []
    assert cam.counts["out_of_view"] == cam.counts["captures"] > 0
    cam = PadCamera(PadCameraParams(dropout=0.5), seed=4)
    sent = _run(cam, _truth([0, 0, -5], [0, 0, 0]), seconds=20.0)
    assert 0.4 < len(sent) / cam.counts["captures"] < 0.6
    assert cam.counts["dropped"] + cam.counts["detections"] == cam.counts["captures"]


def test_landing_target_round_trip_through_the_companions_validator():
    p = PadCameraParams(dropout=0.0, latency_s=0.0)
    cam = PadCamera(p, seed=5)
    (_, reading), *_ = _run(cam, _truth([0.3, -0.2, -4.0], [0.0, 0.0, 0.0]), seconds=0.05)
    enc = mavlink2.MAVLink(None, srcSystem=1, srcComponent=100)
    data = PadCamera.encode(enc, reading)
    dec = mavlink2.MAVLink(None)
    (msg,) = dec.parse_buffer(data)
    assert msg.get_type() == "LANDING_TARGET" and msg.frame == MAV_FRAME_BODY_FRD and msg.position_valid == 1
    fix = parse_landing_target(msg)
    assert fix.time_s == pytest.approx(reading.time_s)
    np.testing.assert_allclose(fix.rel_m, reading.rel_frd_m, atol=1e-5)  # float32 on the wire
    np.testing.assert_allclose(fix.rel_m, [-0.3, 0.2, 4.0], atol=0.05)


def test_bad_parameters_are_refused():
    with pytest.raises(ConfigError):
        PadCameraParams(rate_hz=0.0)
    with pytest.raises(ConfigError):
        PadCameraParams(half_fov_rad=2.0)


def test_the_cli_wires_the_camera_only_when_asked():
    from sitl_bridge.cli import build, build_parser
    from sitl_bridge.pad_sensor import PadSensorTap

    server, _ = build(build_parser().parse_args(["--duration", "1"]))
    assert server.recorder is None  # off by default: the server as it was
    server, _ = build(build_parser().parse_args(["--duration", "1", "--pad-sensor-url", "udpout:127.0.0.1:9"]))
    assert isinstance(server.recorder, PadSensorTap) and server.recorder.inner is None
    with pytest.raises(ConfigError):
        build(build_parser().parse_args(["--duration", "1", "--pad-sensor-url", "bogus"]))
