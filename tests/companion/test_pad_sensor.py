"""The companion's pad sensor input (companion/pad_sensor.py): LANDING_TARGET validation by kind,
the conversion to NED against an independent rotation, the receiver over a loopback socket
(fixes to the estimator at the capture time, bad input counted in rx_bad), and the options."""

from __future__ import annotations

import math
import socket
import types

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion import frames
from companion.control.estimator import PadSensorParams
from companion.errors import ConfigError
from companion.mav import mavlink2
from companion.pad_sensor import (
    MAV_FRAME_BODY_FRD,
    MAV_FRAME_LOCAL_FRD,
    BadFix,
    PadFix,
    PadSensorReceiver,
    check_pad_sensor_options,
    fix_ned,
    parse_landing_target,
)
from companion.profile import load_profile

ENC = mavlink2.MAVLink(None, srcSystem=1, srcComponent=100)


def _msg(**kw):
    f = dict(time_usec=1_000_000, target_num=0, frame=MAV_FRAME_BODY_FRD, angle_x=0.0, angle_y=0.0, distance=3.0,
             size_x=0.1, size_y=0.1, x=0.3, y=-0.2, z=math.sqrt(9.0 - 0.13), q=[1.0, 0.0, 0.0, 0.0], type=2,
             position_valid=1)
    f.update(kw)
    return types.SimpleNamespace(**f)


def test_a_good_fix_passes():
    fix = parse_landing_target(_msg())
    assert fix.frame == MAV_FRAME_BODY_FRD and fix.time_s == 1.0
    assert fix.rel_m == pytest.approx((0.3, -0.2, math.sqrt(8.87)))


@pytest.mark.parametrize("kw, kind", [
    ({"frame": 1}, "frame"),
    ({"time_usec": 0}, "no_time"),
    ({"x": math.nan}, "not_finite"),
    ({"z": -1.0}, "range"),
    ({"x": 200.0}, "range"),
    ({"distance": 5.0}, "inconsistent"),
    ({"q": [0.5, 0.0, 0.0, 0.0]}, "quaternion"),
    ({"position_valid": 0, "distance": 0.0}, "no_range"),
    ({"position_valid": 0, "angle_x": 1.56}, "angle"),
    ({"position_valid": 0, "angle_y": math.inf}, "not_finite"),
])
def test_bad_fixes_are_refused_by_kind(kw, kind):
    with pytest.raises(BadFix) as exc:
        parse_landing_target(_msg(**kw))
    assert str(exc.value) == kind


def test_angles_only_use_ardupilots_convention():
    fix = parse_landing_target(_msg(position_valid=0, angle_x=0.1, angle_y=-0.2, distance=4.0))
    u = np.array([-math.tan(-0.2), math.tan(0.1), 1.0])
    np.testing.assert_allclose(fix.rel_m, u / np.linalg.norm(u) * 4.0, atol=1e-12)


def test_fix_ned_against_an_independent_rotation():
    roll, pitch, yaw = 0.1, -0.2, 2.0
    q = frames.quat_from_euler(roll, pitch, yaw)
    r = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    v = np.array([0.4, -0.3, 2.5])
    np.testing.assert_allclose(fix_ned(PadFix(1.0, MAV_FRAME_BODY_FRD, tuple(v), 2.6), q), r @ v, atol=1e-12)
    r_yaw = Rotation.from_euler("Z", yaw).as_matrix()  # LOCAL_FRD: the heading only
    np.testing.assert_allclose(fix_ned(PadFix(1.0, MAV_FRAME_LOCAL_FRD, tuple(v), 2.6), q), r_yaw @ v, atol=1e-12)


class _Link:
    def __init__(self):
        self.rejected: dict[str, int] = {}
        self.position = None
        self.attitude = None
        self.deck = None

    def _reject(self, mtype, why):
        key = f"{mtype}:{why}"
        self.rejected[key] = self.rejected.get(key, 0) + 1

    def deck_age_s(self):
        return 0.0

    def tick(self, t, q, pad):
        self.position = types.SimpleNamespace(time_s=t)
        self.attitude = types.SimpleNamespace(q_ned_to_frd=q)
        self.deck = types.SimpleNamespace(pos_ned_m=pad)


class _Pad:
    def __init__(self):
        self.fixes, self.clocks = [], []

    def clock(self, t):
        self.clocks.append(t)

    def add_fix(self, t, rel, pad, var):
        self.fixes.append((t, np.asarray(rel), np.asarray(pad), np.asarray(var)))


def _send(port, **kw):
    f = _msg(**kw)
    data = ENC.landing_target_encode(f.time_usec, 0, f.frame, f.angle_x, f.angle_y, f.distance, 0.1, 0.1,
                                     f.x, f.y, f.z, f.q, 2, f.position_valid).pack(ENC)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(data, ("127.0.0.1", port))
        s.sendto(b"\xfd\x05garbage", ("127.0.0.1", port))


def test_receiver_feeds_fixes_at_their_capture_time_and_counts_bad_input():
    prof = load_profile("companion/data/profile_beyond_pad.yaml")
    params = PadSensorParams.from_profile(prof)
    link, pad = _Link(), _Pad()
    est = types.SimpleNamespace(pad=pad)
    rx = PadSensorReceiver("udpin:127.0.0.1:0", link, lambda: est, params, prof.deck_timeout_s)  # type: ignore[arg-type]
    rx.open()
    try:
        port = rx.local_address[1]
        q0 = frames.quat_from_euler(0.0, 0.0, 0.0)
        q1 = frames.quat_from_euler(0.0, 0.0, math.pi / 2)
        link.tick(0.98, q0, np.array([0.0, 0.0, -1.0]))
        rx.poll()
        link.tick(1.00, q1, np.array([0.0, 0.0, -1.2]))
        _send(port, time_usec=995_000)  # between the two ticks: the pad interpolated, the attitude nearest
        _send(port, time_usec=2_000_000)  # after the latest telemetry
        _send(port, frame=1)
        for _ in range(100):  # loopback delivery is immediate; a bounded wait all the same
            rx.poll()
            if len(pad.fixes) == 1 and sum(link.rejected.values()) >= 5:
                break
        assert pad.clocks[-1] == 1.00
        (t, rel, pad_ned, var), = pad.fixes
        assert t == pytest.approx(0.995)
        np.testing.assert_allclose(pad_ned, [0.0, 0.0, -1.15], atol=1e-12)
        # the attitude nearest 0.995 s: the later one (yaw 90 deg): N = -y, E = x
        np.testing.assert_allclose(rel, [0.2, 0.3, math.sqrt(8.87)], atol=1e-5)
        assert var[0] == pytest.approx((0.002 * 3.0) ** 2 + 0.02 ** 2, rel=1e-3)
        assert link.rejected.get("LANDING_TARGET:future") == 1
        assert link.rejected.get("LANDING_TARGET:frame") == 1
        assert link.rejected.get("pad_sensor:bad_data", 0) >= 1  # the garbage datagrams
    finally:
        rx.close()


def test_options_go_together():
    beyond = load_profile("companion/data/profile_beyond.yaml")
    with_pad = load_profile("companion/data/profile_beyond_pad.yaml")
    check_pad_sensor_options(None, beyond)
    check_pad_sensor_options("udpin:127.0.0.1:14590", with_pad)
    with pytest.raises(ConfigError, match="pad_sensor is false"):
        check_pad_sensor_options("udpin:127.0.0.1:14590", beyond)
    with pytest.raises(ConfigError, match="expected --pad-sensor"):
        check_pad_sensor_options(None, with_pad)
    with pytest.raises(ConfigError, match="--mode once only"):
        check_pad_sensor_options("udpin:127.0.0.1:14590", with_pad, "service")
    with pytest.raises(ConfigError, match="expected udpin"):
        PadSensorReceiver("udpout:127.0.0.1:1", _Link(), lambda: None,  # type: ignore[arg-type]
                          PadSensorParams.from_profile(with_pad), 0.5)


def test_beyond_pad_profile_is_beyond_plus_the_sensor():
    from dataclasses import asdict

    a = asdict(load_profile("companion/data/profile_beyond.yaml"))
    b = asdict(load_profile("companion/data/profile_beyond_pad.yaml"))
    diff = {k for k in a if a[k] != b[k]}
    assert diff == {"pad_sensor"}
