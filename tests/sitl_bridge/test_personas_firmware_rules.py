"""The persona rules that follow a named firmware source file (docs/world.md, "What the
personas follow, and where"): PX4's SET_ATTITUDE_TARGET type_mask handling and the legacy
rate-setpoint competition, ArduPilot's land detector in guided angle control, and the
parameter defaults checked against the firmware's parameter files."""

from __future__ import annotations

import numpy as np
import pytest

from companion.frames import quat_from_euler
from companion.params import load_vehicle
from sitl_bridge.personas import (
    MAV_LANDED_STATE_IN_AIR,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    ArduPilotPersona,
    AttitudeSetpoint,
    DemandKind,
    Px4Persona,
    SetpointVerdict,
    VehicleView,
)

VEH = load_vehicle()
RATES = (0.4, -0.3, 0.2)
Q_SP = tuple(float(v) for v in quat_from_euler(0.1, -0.05, 0.0))


def view(z=-10.0, vz=0.0, thrust=0.5, q=(1.0, 0.0, 0.0, 0.0)):
    return VehicleView(np.array([0.0, 0.0, z]), np.array([0.0, 0.0, vz]), np.array(q, float),
                       np.zeros(3), thrust)


def sp(mask, thrust=0.5, rates=RATES, q=Q_SP):
    return AttitudeSetpoint(0, 1, 1, mask, q, *rates, thrust)


def px4_offboard(legacy=False):
    p = Px4Persona(VEH, legacy_rate_competition=legacy) if legacy else Px4Persona(VEH)
    p.start(True, view())
    assert p.on_setpoint(sp(7), 0.0) is SetpointVerdict.STORED
    assert p.command_set_mode(1, 6, 0, 0.0, view()) == MAV_RESULT_ACCEPTED
    return p


# -- PX4: mavlink_receiver.cpp handle_message_set_attitude_target ----------------------------

@pytest.mark.parametrize("mask, ff", [
    (0, (0.0, 0.0, 0.2)),    # attitude + yaw_sp_move_rate; roll/pitch rates unused
    (3, (0.0, 0.0, 0.2)),    # same: the receiver's `if (attitude) ... else if (body_rates)`
    (4, (0.0, 0.0, 0.0)),    # yaw rate ignored: yaw_sp_move_rate NaN, no feed-forward
    (7, (0.0, 0.0, 0.0)),
])
def test_px4_attitude_masks_take_the_attitude_alone(mask, ff):
    p = px4_offboard()
    assert p.on_setpoint(sp(mask), 0.02) is SetpointVerdict.APPLIED
    for t in (0.02, 0.025, 0.03):
        d = p.update(t, view())
        assert d.kind is DemandKind.ATTITUDE_THRUST
        assert np.allclose(d.q_sp_ned_to_frd, Q_SP)
        assert d.body_rate_ff_frd_rad_s == ff


def test_px4_rate_masks_and_the_masks_that_publish_nothing():
    p = px4_offboard()
    att = (1.0, 0.0, 0.0, 0.0)
    assert p.on_setpoint(sp(128), 0.02) is SetpointVerdict.APPLIED  # body-rate setpoint
    d = p.update(0.02, view(q=att))
    assert d.body_rate_ff_frd_rad_s == RATES and np.allclose(d.q_sp_ned_to_frd, att)
    assert p.on_setpoint(sp(128 | 4), 0.04) is SetpointVerdict.APPLIED  # yaw rate ignored
    assert p.update(0.04, view(q=att)).body_rate_ff_frd_rad_s == (0.4, -0.3, 0.0)
    # attitude ignored and roll or pitch ignored: nothing published, no keep-alive
    for m in (128 | 1, 128 | 2):
        assert p.on_setpoint(sp(m), 0.06) is SetpointVerdict.BAD_TYPE_MASK
    # THROTTLE_IGNORE (PR 27627): no keep-alive either, so offboard is lost at COM_OF_LOSS_T
    for i in range(1, 12):
        assert p.on_setpoint(sp(64), 0.04 + 0.1 * i) is SetpointVerdict.THROTTLE_IGNORED
    p.update(1.05, view())
    assert p.in_failsafe


def test_px4_legacy_receiver_rates_compete_until_the_next_attitude_output():
    p = px4_offboard(legacy=True)
    att = tuple(float(v) for v in quat_from_euler(0.02, 0.0, 0.0))
    # at an attitude-loop instant (100 Hz): the message arrives after that instant's output
    assert p.on_setpoint(sp(0), 0.02) is SetpointVerdict.APPLIED
    d = p.update(0.02, view(q=att))
    assert d.body_rate_ff_frd_rad_s == RATES                 # the raw rates drive the rate loop
    assert np.allclose(d.q_sp_ned_to_frd, att)               # no attitude term meanwhile
    assert p.update(0.025, view(q=att)).body_rate_ff_frd_rad_s == RATES
    d = p.update(0.03, view(q=att))                          # the attitude controller's output
    assert np.allclose(d.q_sp_ned_to_frd, Q_SP)
    assert d.body_rate_ff_frd_rad_s == (0.0, 0.0, 0.0)       # legacy: yaw_sp_move_rate = 0
    # between two outputs: raw rates only until the next one
    p.on_setpoint(sp(0), 0.047)
    assert p.update(0.047, view(q=att)).body_rate_ff_frd_rad_s == RATES
    assert p.update(0.05, view(q=att)).body_rate_ff_frd_rad_s == (0.0, 0.0, 0.0)
    # any rate bit set: the legacy receiver publishes the attitude alone
    for m in (1, 3, 7):
        p.on_setpoint(sp(m), 0.06)
        d = p.update(0.06, view(q=att))
        assert np.allclose(d.q_sp_ned_to_frd, Q_SP) and d.body_rate_ff_frd_rad_s == (0.0, 0.0, 0.0)
    # the current receiver never competes
    c = px4_offboard()
    c.on_setpoint(sp(0), 0.02)
    assert np.allclose(c.update(0.02, view(q=att)).q_sp_ned_to_frd, Q_SP)
    assert c.next_attitude_output_s(0.02) == pytest.approx(0.03)
    assert c.next_attitude_output_s(0.0249) == pytest.approx(0.03)


# -- ArduPilot: land_detector.cpp, update_throttle_mix, ModeGuided::angle_control_run --------

def ardu_guided_nogps(guid_options):
    p = ArduPilotPersona(VEH)
    p.start(True, view())
    assert p.params.set("GUID_OPTIONS", guid_options)
    assert p.command_set_mode(1, 20, 0, 0.0, view()) == MAV_RESULT_ACCEPTED
    return p


def test_ardupilot_guided_nogps_thrust_as_throttle_never_reports_landed():
    p = ardu_guided_nogps(8)
    level = (1.0, 0.0, 0.0, 0.0)
    t = 0.0
    while t < 60.0:  # on flat ground at idle thrust for a minute
        p.on_setpoint(sp(0, thrust=0.0, rates=(0.0, 0.0, 0.0), q=level), t)
        p.update(t, view(z=0.0, thrust=0.0))
        t = round(t + 0.02, 2)
    assert not p.throttle_mix_min()
    assert not p.landed and p.armed and p.landed_state == MAV_LANDED_STATE_IN_AIR
    assert "landed" not in p.events
    # a plain disarm is refused (not landed); only the forced one ends the landing
    assert p.command_arm(0, 0, t, view(z=0.0, thrust=0.0)) == MAV_RESULT_DENIED and p.armed
    assert p.command_arm(0, 21196, t, view(z=0.0, thrust=0.0)) == MAV_RESULT_ACCEPTED
    assert not p.armed


def test_ardupilot_climb_rate_guided_lands_only_while_a_descent_is_demanded():
    p = ardu_guided_nogps(0)
    level = (1.0, 0.0, 0.0, 0.0)
    p.on_setpoint(sp(7, thrust=0.0, q=level), 0.0)  # thrust 0: climb rate -1.5 m/s
    assert p.throttle_mix_min()
    for i in range(80):
        p.update(i * 0.02, view(z=0.0, thrust=0.0))
    assert p.landed
    # after GUID_TIMEOUT (zero climb rate) nothing demands a descent: no landing detected
    q = ardu_guided_nogps(0)
    q.on_setpoint(sp(7, thrust=0.0, q=level), 0.0)
    for i in range(400):
        q.update(3.2 + i * 0.02, view(z=0.0, thrust=0.0))
    assert q.guided_timed_out and not q.throttle_mix_min() and not q.landed


# -- defaults against the firmware's parameter files -----------------------------------------

def test_px4_defaults_are_the_firmwares():
    p = Px4Persona(VEH)
    expected = {  # commander_params.yaml, rtl_params.yaml (PX4 main)
        "COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0, "COM_FAIL_ACT_T": 5.0,
        "COM_DISARM_LAND": 2.0, "COM_DISARM_PRFLT": 10.0,
        "RTL_RETURN_ALT": 60.0, "RTL_DESCEND_ALT": 30.0, "RTL_LAND_DELAY": 0.0,
        "RTL_MIN_DIST": 10.0, "RTL_CONE_ANG": 45,
    }
    for name, value in expected.items():
        assert p.params[name] == value, name


def test_ardupilot_defaults_are_the_firmwares():
    p = ArduPilotPersona(VEH)
    assert p.params["GUID_TIMEOUT"] == 3.0  # ArduCopter/Parameters.cpp
    assert p.params["DISARM_DELAY"] == 10  # AUTO_DISARMING_DELAY, ArduCopter/config.h
