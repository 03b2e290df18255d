"""The ground station's commands on the autopilot's ground-station link (:mod:`sitl_bridge.gcs`):
those addressed to the autopilot (arm, mode, MAV_CMD_NAV_TAKEOFF, the service's sortie start) are
handled and answered on that link; the landing request addressed to the companion (component
191) is forwarded to the companion's link; and the personas' take-off."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.frames import quat_from_euler
from companion.mav import mavlink2
from sitl_bridge.personas import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    ArduPilotPersona,
    AutopilotType,
    DemandKind,
    Px4Persona,
    VehicleView,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from server_fakes import VEH, LoopLink, make_server  # noqa: E402

M = mavlink2


def view(z=0.0, thrust=0.0):
    return VehicleView(np.array([0.0, 0.0, z]), np.zeros(3), quat_from_euler(0.0, 0.0, 0.3), np.zeros(3), thrust)


@pytest.mark.parametrize("cls", [Px4Persona, ArduPilotPersona])
def test_takeoff_needs_arming_on_the_ground_then_lifts_off_and_holds_at_the_height(cls):
    p = cls(VEH)
    p.start(False, view())
    assert p.command_takeoff(9.0, 0.0, view()) == MAV_RESULT_TEMPORARILY_REJECTED  # disarmed
    assert p.command_arm(1.0, 0.0, 0.0, view()) == MAV_RESULT_ACCEPTED
    assert p.update(0.01, view()).kind is DemandKind.IDLE  # armed on the deck: idle
    assert p.command_takeoff(math.inf, 0.0, view()) == MAV_RESULT_DENIED
    assert p.command_takeoff(9.0, 0.0, view(z=-1.0)) == MAV_RESULT_ACCEPTED
    d = p.update(0.02, view(z=-1.0))
    assert d.kind is DemandKind.HOLD and d.hold_pos_ned_m[2] == pytest.approx(-10.0)  # 9 m above
    assert p.landed  # the land detector has not seen the lift-off yet: still the hold demand
    assert p.update(0.03, view(z=-1.0)).kind is DemandKind.HOLD
    rising = VehicleView(np.array([0.0, 0.0, -2.0]), np.array([0.0, 0.0, -1.0]), quat_from_euler(0.0, 0.0, 0.3),
                         np.zeros(3), 0.7)
    for i in range(60):  # thrust above hover, climbing: the land detector sees the lift-off
        d = p.update(0.04 + 0.01 * i, rising)
    assert not p.landed and d.kind is DemandKind.HOLD
    assert p.command_takeoff(9.0, 1.0, rising) == MAV_RESULT_DENIED  # already in the air


def _server_with_gcs(autopilot=AutopilotType.PX4):
    comp, gcs = LoopLink(answer=True), LoopLink()
    gcs.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    s = make_server(autopilot=autopilot, duration_s=3.0, start_airborne=False)
    s._links_given = {"autopilot": comp, "gcs": gcs}
    s.open()
    gcs.queue_msg(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
    comp.queue_msg(M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
    s.run(max_iterations=20)
    return s, comp, gcs


def _acks(link):
    return [(int(m.command), int(m.result), m.get_srcComponent(), int(m.target_system))
            for m in link.decoded() if m.get_type() == "COMMAND_ACK"]


@pytest.mark.parametrize("autopilot", [AutopilotType.PX4, AutopilotType.ARDUPILOT])
def test_gcs_arm_and_takeoff_are_answered_on_the_gcs_link(autopilot):
    s, comp, gcs = _server_with_gcs(autopilot)
    gcs.queue_msg(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    s.run(max_iterations=20)
    gcs.queue_msg(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, math.nan,
                                                 math.nan, math.nan, 9.0))
    s.run(max_iterations=20)
    got = _acks(gcs)
    assert (M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 255) in got and (M.MAV_CMD_NAV_TAKEOFF, 0, 1, 255) in got
    assert not [a for a in _acks(comp) if a[3] == 255]  # answered where asked, not on the companion's
    assert s.persona.armed and s.stats["gcs_rx_commands"] == 2
    s.close()


@pytest.mark.parametrize("autopilot", [AutopilotType.PX4, AutopilotType.ARDUPILOT])
def test_the_landing_request_to_the_companion_is_forwarded_and_its_ack_comes_back(autopilot):
    s, comp, gcs = _server_with_gcs(autopilot)
    req = gcs.queue_msg(M.MAVLink_command_long_message(1, 191, 31010, 0, 1, 0, 0, 0, 0, 0, 0))
    s.run(max_iterations=20)
    assert req in [d for _, d in comp.sent]  # forwarded unchanged to the companion's link
    assert s.stats.get("gcs_rx_commands", 0) == 0  # not the autopilot's to answer
    ack = comp.queue_msg(M.MAVLink_command_ack_message(31010, 0, 0, 0, 255, 190))
    s.run(max_iterations=20)
    assert ack in [d for _, d in gcs.sent]  # the companion's answer reaches the ground station
    s.close()
