"""The PX4 and ArduPilot personas against the facts of ../shared/docs/flight-stacks.md."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from companion.errors import ConfigError
from companion.frames import quat_from_euler, tilt_cosine
from companion.params import load_vehicle
from sitl_bridge.personas import (
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    ArduCopterMode,
    ArduPilotPersona,
    AttitudeSetpoint,
    DemandKind,
    PersonaError,
    Px4Mode,
    Px4Persona,
    SetpointVerdict,
    VehicleView,
    make_persona,
)

VEH = load_vehicle()


def view(z=-10.0, vz=0.0, thrust=0.5, yaw=0.0):
    return VehicleView(np.array([1.0, 1.0, z]), np.array([0.0, 0.0, vz]),
                       quat_from_euler(0.0, 0.0, yaw), np.zeros(3), thrust)


def sp(t_ms=0, thrust=0.5, mask=7, q=(1.0, 0.0, 0.0, 0.0), ts=1, tc=1, rates=(0.0, 0.0, 0.0)):
    return AttitudeSetpoint(t_ms, ts, tc, mask, tuple(q), *rates, thrust)


def px4(airborne=True):
    p = Px4Persona(VEH)
    p.start(airborne, view(z=-10.0 if airborne else 0.0, thrust=0.5 if airborne else 0.0))
    return p


def ardu(airborne=True):
    p = ArduPilotPersona(VEH)
    p.start(airborne, view(z=-10.0 if airborne else 0.0, thrust=0.5 if airborne else 0.0))
    return p


def stream(p, t0, t1, rate_hz=10.0, **kw):
    n = int(round((t1 - t0) * rate_hz))
    for i in range(n + 1):
        t = t0 + i / rate_hz
        p.on_setpoint(sp(int(t * 1000), **kw), t)
        p.update(t, view())
    return t1


# ---------------------------------------------------------------------------------------------
# identity, modes, parameters


def test_px4_custom_mode_packing_and_identity():
    assert Px4Mode.OFFBOARD.custom_mode == 0x00060000 == 6 << 16
    assert Px4Mode.AUTO_LOITER.custom_mode == (4 << 16) | (3 << 24)
    assert Px4Mode.AUTO_LAND.custom_mode == (4 << 16) | (6 << 24)
    p = px4()
    assert p.mav_autopilot == 12 and p.custom_mode == Px4Mode.AUTO_LOITER.custom_mode
    assert p.base_mode & 128 and p.base_mode & 1 and p.system_status == MAV_STATE_ACTIVE
    assert ArduPilotPersona(VEH).mav_autopilot == 3


def test_ardupilot_mode_numbers():
    assert (ArduCopterMode.GUIDED, ArduCopterMode.GUIDED_NOGPS, ArduCopterMode.LOITER,
            ArduCopterMode.LAND) == (4, 20, 5, 9)
    p = ardu()
    assert p.custom_mode == 5
    assert p.command_set_mode(1, 20, 0, 0.0, view()) == MAV_RESULT_ACCEPTED
    assert p.custom_mode == 20
    assert p.command_set_mode(1, 17, 0, 0.1, view()) == MAV_RESULT_FAILED
    assert p.custom_mode == 20
    assert p.command_set_mode(0, 4, 0, 0.1, view()) == MAV_RESULT_DENIED  # no custom-mode flag


def test_hover_parameters_are_the_true_hover_thrust():
    assert px4().params["MPC_THR_HOVER"] == pytest.approx(1.0 / VEH.thrust_to_weight) == pytest.approx(0.5)
    a = ardu()
    assert a.params["MOT_THST_HOVER"] == pytest.approx(0.5)
    assert (a.params["GUID_OPTIONS"], a.params["GUID_TIMEOUT"], a.params["ATC_ANGLE_BOOST"],
            a.params["WPNAV_SPEED_UP"], a.params["WPNAV_SPEED_DN"]) == (0, 3, 1, 250, 150)
    assert "FOLL_SYSID" in a.params
    p = px4()
    assert p.params["COM_OF_LOSS_T"] == 1.0 and "COM_OBL_RC_ACT" in p.params


def test_param_encodings_bytewise_for_px4_and_c_cast_for_ardupilot():
    p = px4().params
    wire, ptype = p.encode("COM_OBL_RC_ACT")
    assert ptype == 6  # INT32
    assert p.set("COM_OBL_RC_ACT", 4)
    wire, _ = p.encode("COM_OBL_RC_ACT")
    assert struct.pack("<f", wire) == struct.pack("<i", 4)  # the int's bytes in the float field
    assert p.decode("COM_OBL_RC_ACT", wire) == 4
    a = ardu().params
    assert a.set("GUID_OPTIONS", a.decode("GUID_OPTIONS", 8.0))
    assert a.encode("GUID_OPTIONS") == (8.0, 6)
    assert not a.set("GUID_TIMEOUT", 99.0)       # out of range: refused, unchanged
    assert not a.set("GUID_TIMEOUT", math.nan)
    assert a["GUID_TIMEOUT"] == 3.0
    assert not a.set("NO_SUCH_PARAM", 1.0)


def test_make_persona_rejects_bad_names():
    assert isinstance(make_persona("PX4", VEH), Px4Persona)
    assert isinstance(make_persona("ardupilot", VEH), ArduPilotPersona)
    with pytest.raises(PersonaError, match="px4, ardupilot"):
        make_persona("inav", VEH)
    with pytest.raises(ConfigError, match="1..255"):
        make_persona("px4", VEH, sysid=0)


# ---------------------------------------------------------------------------------------------
# PX4 OFFBOARD entry and setpoint rules


def test_px4_offboard_refused_without_a_prior_stream():
    p = px4()
    assert p.command_set_mode(1, 6, 0, 5.0, view()) == MAV_RESULT_TEMPORARILY_REJECTED
    assert p.mode is Px4Mode.AUTO_LOITER
    texts = [t for _, t in p.pop_status_texts()]
    assert any("Offboard" in t for t in texts)


def test_px4_offboard_refused_with_a_short_or_slow_stream_and_accepted_with_one_second_at_2hz():
    p = px4()
    stream(p, 0.0, 0.5, rate_hz=10)  # 0.5 s only
    assert p.command_set_mode(1, 6, 0, 0.5, view()) == MAV_RESULT_TEMPORARILY_REJECTED
    q = px4()
    stream(q, 0.0, 3.0, rate_hz=1)  # 1 Hz: gaps of 1 s
    assert q.command_set_mode(1, 6, 0, 3.0, view()) == MAV_RESULT_TEMPORARILY_REJECTED
    r = px4()
    stream(r, 0.0, 1.0, rate_hz=2)  # exactly 2 Hz for 1 s
    assert r.command_set_mode(1, 6, 0, 1.0, view()) == MAV_RESULT_ACCEPTED
    assert r.custom_mode == 6 << 16
    s = px4()
    stream(s, 0.0, 2.0, rate_hz=10)
    assert s.command_set_mode(1, 6, 0, 2.8, view()) == MAV_RESULT_TEMPORARILY_REJECTED  # stale


def test_px4_throttle_ignore_does_not_keep_offboard_alive():
    p = px4()
    for i in range(30):
        t = i * 0.1
        assert p.on_setpoint(sp(int(t * 1000), mask=7 | 64), t) is SetpointVerdict.THROTTLE_IGNORED
    assert p.command_set_mode(1, 6, 0, 3.0, view()) == MAV_RESULT_TEMPORARILY_REJECTED


def test_px4_setpoint_target_and_finiteness_rules():
    p = px4()
    assert p.on_setpoint(sp(ts=2), 0.0) is SetpointVerdict.WRONG_TARGET
    assert p.on_setpoint(sp(tc=191), 0.0) is SetpointVerdict.WRONG_TARGET
    assert p.on_setpoint(sp(ts=0, tc=0), 0.0) is SetpointVerdict.STORED  # 0 = broadcast
    assert p.on_setpoint(sp(thrust=math.nan), 0.0) is SetpointVerdict.NOT_FINITE
    assert p.on_setpoint(sp(q=(math.nan, 0, 0, 0)), 0.0) is SetpointVerdict.NOT_FINITE
    assert p.on_setpoint(sp(q=(0, 0, 0, 0)), 0.0) is SetpointVerdict.BAD_QUATERNION
    # a NaN in an ignored field is harmless
    assert p.on_setpoint(sp(mask=7, rates=(math.nan, math.nan, math.inf)), 0.0) is SetpointVerdict.STORED


def test_px4_setpoints_are_applied_only_in_offboard_with_thrust_passed_through():
    p = px4()
    stream(p, 0.0, 1.2, thrust=0.3)
    d = p.update(1.2, view())
    assert d.kind is DemandKind.HOLD  # stored, not obeyed in AUTO.LOITER
    assert p.command_set_mode(1, 6, 0, 1.2, view()) == MAV_RESULT_ACCEPTED
    q_sp = quat_from_euler(0.2, -0.1, 0.3)
    assert p.on_setpoint(sp(1300, thrust=0.62, q=q_sp, mask=0, rates=(1.0, 2.0, 0.4)), 1.3) \
        is SetpointVerdict.APPLIED
    d = p.update(1.3, view())
    assert d.kind is DemandKind.ATTITUDE_THRUST
    assert d.thrust_n == pytest.approx(0.62 * VEH.max_thrust_n)   # no hover scaling, no tilt
    assert d.angle_boost is False
    assert np.allclose(d.q_sp_ned_to_frd, q_sp)
    assert d.body_rate_ff_frd_rad_s == (0.0, 0.0, 0.4)  # attitude mode: yaw feed-forward only
    # thrust 0.5 is the hover thrust of the simulated vehicle
    assert 0.5 * VEH.max_thrust_n == pytest.approx(VEH.weight_n)


def test_px4_offboard_loss_holds_then_lands():
    p = px4()
    stream(p, 0.0, 1.5)
    assert p.command_set_mode(1, 6, 0, 1.5, view()) == MAV_RESULT_ACCEPTED
    assert p.update(2.4, view()).kind is DemandKind.ATTITUDE_THRUST  # 0.9 s: still alive
    d = p.update(2.6, view(z=-7.0))  # 1.1 s > COM_OF_LOSS_T
    assert p.mode is Px4Mode.AUTO_LOITER and p.in_failsafe
    assert d.kind is DemandKind.HOLD and d.hold_pos_ned_m[2] == -7.0  # holds its altitude
    assert p.system_status == MAV_STATE_CRITICAL
    assert p.update(2.6 + 4.9, view(z=-7.0)).kind is DemandKind.HOLD
    d = p.update(2.6 + 5.0, view(z=-7.0))  # COM_FAIL_ACT_T = 5 s
    assert p.mode is Px4Mode.AUTO_LAND and d.kind is DemandKind.LAND
    assert d.descent_speed_m_s == pytest.approx(0.7)
    assert p.landed_state == MAV_LANDED_STATE_LANDING
    assert p.custom_mode == (4 << 16) | (6 << 24)
    # OFFBOARD can be re-entered once setpoints stream again
    stream(p, 8.0, 9.2)
    assert p.command_set_mode(1, 6, 0, 9.2, view()) == MAV_RESULT_ACCEPTED and not p.in_failsafe


def test_px4_offboard_loss_with_hold_action_keeps_holding():
    p = px4()
    assert p.params.set("COM_OBL_RC_ACT", 5)
    stream(p, 0.0, 1.5)
    p.command_set_mode(1, 6, 0, 1.5, view())
    p.update(3.0, view())
    p.update(20.0, view())
    assert p.mode is Px4Mode.AUTO_LOITER


def test_px4_arming_rules_and_land_detector():
    p = px4()
    assert p.command_arm(0, 0, 1.0, view()) == MAV_RESULT_DENIED          # in the air
    assert p.armed
    g = px4(airborne=False)
    assert not g.armed and g.landed_state == MAV_LANDED_STATE_ON_GROUND
    assert g.command_arm(1, 0, 0.0, view(z=0.0, thrust=0.0)) == MAV_RESULT_ACCEPTED
    assert g.armed
    # no takeoff within COM_DISARM_PRFLT: disarms by itself
    g.update(5.0, view(z=0.0, thrust=0.0))
    assert g.armed
    g.update(10.01, view(z=0.0, thrust=0.0))
    assert not g.armed
    # in the air, low thrust and still for LNDMC_TRIG_TIME -> landed, then COM_DISARM_LAND
    p.update(10.0, view(thrust=0.1))
    assert p.landed_state == MAV_LANDED_STATE_IN_AIR
    p.update(11.0, view(thrust=0.1))
    assert p.landed and p.landed_state == MAV_LANDED_STATE_ON_GROUND
    p.update(12.9, view(thrust=0.1))
    assert p.armed
    p.update(13.0, view(thrust=0.1))
    assert not p.armed


def test_px4_heaving_deck_defeats_the_land_detector():
    """A deck moving at 0.6 m/s keeps |vz| above LNDMC_Z_VEL_MAX: never detected as landed."""
    p = px4()
    for i in range(40):
        t = 10.0 + 0.1 * i
        p.update(t, view(thrust=0.1, vz=0.6 if (i // 10) % 2 else -0.6))
    assert not p.landed


def test_forced_disarm_in_the_air():
    p = px4()
    assert p.command_arm(0, 21196, 1.0, view()) == MAV_RESULT_ACCEPTED
    assert not p.armed
    assert p.update(1.1, view()).kind is DemandKind.DISARMED


# ---------------------------------------------------------------------------------------------
# ArduPilot


def test_ardupilot_guided_nogps_accepted_without_stream_and_setpoint_rules():
    p = ardu()
    assert p.on_setpoint(sp(), 0.0) is SetpointVerdict.STORED  # LOITER: ignored
    assert p.update(0.0, view()).kind is DemandKind.HOLD
    assert p.command_set_mode(1, 20, 0, 0.0, view()) == MAV_RESULT_ACCEPTED
    assert p.on_setpoint(sp(mask=3), 0.1) is SetpointVerdict.BAD_TYPE_MASK
    assert p.on_setpoint(sp(mask=7 | 64), 0.1) is SetpointVerdict.BAD_TYPE_MASK
    assert p.on_setpoint(sp(q=(1.01, 0, 0, 0)), 0.1) is SetpointVerdict.BAD_QUATERNION
    assert p.on_setpoint(sp(q=(1.0005, 0, 0, 0)), 0.1) is SetpointVerdict.APPLIED
    assert p.on_setpoint(sp(ts=7), 0.1) is SetpointVerdict.WRONG_TARGET
    assert p.on_setpoint(sp(ts=0, tc=0), 0.1) is SetpointVerdict.APPLIED  # broadcast
    assert p.on_setpoint(sp(thrust=math.inf), 0.1) is SetpointVerdict.NOT_FINITE


def test_ardupilot_thrust_is_a_climb_rate_by_default():
    p = ardu()
    p.command_set_mode(1, 20, 0, 0.0, view())
    for thrust, rate in ((0.5, 0.0), (1.0, 2.5), (0.0, -1.5), (0.75, 1.25), (0.25, -0.75)):
        p.on_setpoint(sp(thrust=thrust), 0.1)
        d = p.update(0.1, view())
        assert d.kind is DemandKind.ATTITUDE_CLIMB
        assert d.climb_rate_m_s == pytest.approx(rate)


def test_ardupilot_guid_options_8_makes_thrust_a_throttle_with_angle_boost():
    p = ardu()
    assert p.params.set("GUID_OPTIONS", 8)
    p.command_set_mode(1, 20, 0, 0.0, view())
    q_sp = quat_from_euler(0.3, 0.0, 0.0)
    p.on_setpoint(sp(thrust=0.5, q=q_sp, mask=0, rates=(0.1, 0.2, 0.3)), 0.1)
    d = p.update(0.1, view())
    assert d.kind is DemandKind.ATTITUDE_THRUST and d.angle_boost is True
    assert d.thrust_n == pytest.approx(0.5 * VEH.max_thrust_n)
    assert d.body_rate_ff_frd_rad_s == (0.1, 0.2, 0.3)
    # the world divides by the tilt: the vertical component is the weight
    assert d.thrust_n / float(tilt_cosine(q_sp)) * float(tilt_cosine(q_sp)) == pytest.approx(VEH.weight_n)
    p.params.set("ATC_ANGLE_BOOST", 0)
    assert p.update(0.2, view()).angle_boost is False


def test_ardupilot_guid_timeout_levels_with_zero_climb_rate_and_resumes():
    p = ardu()
    p.command_set_mode(1, 20, 0, 0.0, view())
    p.on_setpoint(sp(thrust=0.9, q=quat_from_euler(0.2, 0.1, 0.0)), 0.0)
    assert p.update(2.9, view(yaw=0.5)).climb_rate_m_s > 0
    d = p.update(3.1, view(yaw=0.5))
    assert p.guided_timed_out and d.kind is DemandKind.ATTITUDE_CLIMB
    assert d.climb_rate_m_s == 0.0
    assert np.allclose(d.q_sp_ned_to_frd, quat_from_euler(0.0, 0.0, 0.5))  # level, current yaw
    assert p.custom_mode == 20  # no mode change
    assert p.on_setpoint(sp(thrust=0.75), 3.2) is SetpointVerdict.APPLIED
    assert p.update(3.2, view()).climb_rate_m_s == pytest.approx(1.25)


def test_ardupilot_disarms_after_disarm_delay_and_at_touchdown_in_land():
    g = ardu(airborne=False)
    assert g.command_arm(1, 0, 0.0, view(z=0.0, thrust=0.0)) == MAV_RESULT_ACCEPTED
    g.update(9.9, view(z=0.0, thrust=0.0))
    assert g.armed
    g.update(10.0, view(z=0.0, thrust=0.0))
    assert not g.armed
    p = ardu()
    assert p.command_set_mode(1, 9, 0, 0.0, view()) == MAV_RESULT_ACCEPTED
    d = p.update(0.0, view())
    assert d.kind is DemandKind.LAND and d.descent_speed_m_s == pytest.approx(0.5)
    p.update(5.0, view(z=0.0, thrust=0.05))
    p.update(6.0, view(z=0.0, thrust=0.05))
    assert p.landed and not p.armed  # LAND disarms as soon as it has landed


def test_statustexts_fit_in_fifty_characters():
    p = px4()
    p.command_set_mode(1, 6, 0, 0.0, view())
    texts = p.pop_status_texts()
    assert texts and all(len(t) <= 50 for _, t in texts)
    assert p.pop_status_texts() == []


def test_ardupilot_land_detector_needs_a_quiet_filtered_acceleration():
    """Low throttle and |vz| < 1 m/s are not enough while the vehicle is being shaken."""
    p = ardu()
    for i in range(40):
        t = 10.0 + 0.05 * i
        p.update(t, view(thrust=0.05, vz=0.9 if i % 2 else -0.9))
    assert not p.landed
    for i in range(60):
        p.update(12.0 + 0.05 * i, view(thrust=0.05, vz=0.0))
    assert p.landed


def test_a_flood_of_refused_commands_does_not_flood_statustext():
    p = px4()
    for i in range(1000):
        p.command_set_mode(1, 6, 0, 0.001 * i, view())
    assert len(p.pop_status_texts()) == Px4Persona.MAX_QUEUED_TEXTS
    assert p.events["status_text_dropped"] == 1000 - Px4Persona.MAX_QUEUED_TEXTS
    assert p.events["offboard_refused"] == 1000
