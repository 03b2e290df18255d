"""Newtons to SET_ATTITUDE_TARGET.thrust for each autopilot (../shared/docs/flight-stacks.md)."""

import math

import numpy as np
import pytest

from companion.autopilot import AutopilotKind, profile_for
from companion.constants import GRAVITY_M_S2
from companion.control.thrust import ThrustMapping, check_hover, thrust_command
from companion.errors import ConfigError

M = 1.25
W = M * GRAVITY_M_S2


def test_px4_normalized_thrust_with_hover_scaling():
    c = math.cos(math.radians(15.0))
    t_n = W / c  # level-flight thrust at a 15 deg lean
    out, clipped = thrust_command(AutopilotKind.PX4, t_n, c, M, 0.5)
    assert float(out) == pytest.approx(0.5 / c)  # PX4 passes it straight through: we divide
    assert not clipped
    assert float(thrust_command(AutopilotKind.PX4, W, 1.0, M, 0.36)[0]) == pytest.approx(0.36)


def test_ardupilot_thrust_without_a_second_tilt_division():
    c = math.cos(math.radians(15.0))
    t_n = W / c
    out, _ = thrust_command(AutopilotKind.ARDUPILOT, t_n, c, M, 0.39)
    assert float(out) == pytest.approx(0.39)  # m (u + g) hover / (m g): angle boost divides itself
    u = 1.5
    out2, _ = thrust_command(AutopilotKind.ARDUPILOT, M * (u + GRAVITY_M_S2) / c, c, M, 0.39)
    assert float(out2) == pytest.approx((u + GRAVITY_M_S2) * 0.39 / GRAVITY_M_S2)


def test_mass_cancels():
    for kind in AutopilotKind:
        a = thrust_command(kind, 1.0 * 12.0, 0.9, 1.0, 0.5)[0]
        b = thrust_command(kind, 3.0 * 12.0, 0.9, 3.0, 0.5)[0]
        assert float(a) == pytest.approx(float(b))


def test_clip_and_count():
    out, clipped = thrust_command(AutopilotKind.PX4, np.array([-1.0, 10.0, 100.0]), 1.0, M, 0.5)
    np.testing.assert_allclose(out, [0.0, 10.0 * 0.5 / W, 1.0])
    assert clipped.tolist() == [True, False, True]


def test_mapping_object_and_hover_range():
    m = ThrustMapping(AutopilotKind.ARDUPILOT, 0.4, M, "MOT_THST_HOVER")
    assert m.hover_command == 0.4
    assert float(m.command(W, 1.0)[0]) == pytest.approx(0.4)
    assert check_hover(0.5, "x") == 0.5
    with pytest.raises(ConfigError, match="hover thrust"):
        check_hover(0.99, "MPC_THR_HOVER")


def test_autopilot_profiles():
    assert AutopilotKind.from_heartbeat(12) is AutopilotKind.PX4
    assert AutopilotKind.from_heartbeat(3) is AutopilotKind.ARDUPILOT
    assert AutopilotKind.from_heartbeat(8) is None
    px4, apm = profile_for(AutopilotKind.PX4), profile_for(AutopilotKind.ARDUPILOT)
    assert px4.offboard_mode_param2 == 6 and px4.hover_param == "MPC_THR_HOVER"
    assert px4.is_offboard(6 << 16) and not px4.is_offboard((4 << 16) | (3 << 24))
    assert apm.offboard_mode_param2 == 20 and apm.is_offboard(20) and not apm.is_offboard(5)
    assert apm.required_param_bits == (("GUID_OPTIONS", 8),)
    assert apm.type_mask in (0, 7) and px4.type_mask == 3  # PX4: attitude + yaw-rate feed-forward
    assert AutopilotKind.parse("auto") is None and AutopilotKind.parse("PX4") is AutopilotKind.PX4
    with pytest.raises(ConfigError):
        AutopilotKind.parse("inav")
