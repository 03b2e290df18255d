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
    MAV_RESULT_UNSUPPORTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    ArduCopterMode,
    ArduPilotPersona,
    AttitudeSetpoint,
    DemandKind,
    PersonaError,
    Px4Mode,
    Px4Persona,
    RtlPhase,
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


def test_px4_offboard_accepted_after_one_setpoint_younger_than_com_of_loss_t():
    # offboardCheck.cpp: now < offboard_control_mode.timestamp + COM_OF_LOSS_T, no stream length
    p = px4()
    assert p.on_setpoint(sp(0, mask=0), 0.0) is SetpointVerdict.STORED  # MAVSDK: one setpoint,
    assert p.command_set_mode(1, 6, 0, 0.02, view()) == MAV_RESULT_ACCEPTED  # then start()
    assert p.custom_mode == 6 << 16
    q = px4()
    q.on_setpoint(sp(0), 0.0)
    assert q.command_set_mode(1, 6, 0, 0.999, view()) == MAV_RESULT_ACCEPTED  # 0.999 s old
    r = px4()
    r.on_setpoint(sp(0), 0.0)
    assert r.command_set_mode(1, 6, 0, 1.0, view()) == MAV_RESULT_TEMPORARILY_REJECTED  # not <
    s = px4()
    assert s.params.set("COM_OF_LOSS_T", 3.0)
    s.on_setpoint(sp(0), 0.0)
    assert s.command_set_mode(1, 6, 0, 2.5, view()) == MAV_RESULT_ACCEPTED  # the parameter
    t = px4()
    stream(t, 0.0, 3.0, rate_hz=1)  # 1 Hz is enough when each is younger than 1 s at the request
    assert t.command_set_mode(1, 6, 0, 3.5, view()) == MAV_RESULT_ACCEPTED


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


def test_px4_offboard_loss_holds_then_position_mode_by_default():
    p = px4()
    assert p.params["COM_OBL_RC_ACT"] == 0  # commander_params.yaml: 0 Position mode
    stream(p, 0.0, 1.5)
    assert p.command_set_mode(1, 6, 0, 1.5, view()) == MAV_RESULT_ACCEPTED
    assert p.update(2.4, view()).kind is DemandKind.ATTITUDE_THRUST  # 0.9 s: still alive
    d = p.update(2.6, view(z=-7.0))  # 1.1 s > COM_OF_LOSS_T
    assert p.mode is Px4Mode.AUTO_LOITER and p.in_failsafe
    assert d.kind is DemandKind.HOLD and d.hold_pos_ned_m[2] == -7.0  # holds its altitude
    assert p.system_status == MAV_STATE_CRITICAL
    assert p.update(2.6 + 4.9, view(z=-7.0)).kind is DemandKind.HOLD
    d = p.update(2.6 + 5.0, view(z=-6.5))  # COM_FAIL_ACT_T = 5 s
    # failsafe.cpp: Position mode; no RC since arming is no RC-loss failsafe: it holds there
    assert p.mode is Px4Mode.POSCTL and d.kind is DemandKind.HOLD
    assert d.hold_pos_ned_m[2] == -6.5
    assert p.landed_state == MAV_LANDED_STATE_IN_AIR
    assert p.custom_mode == 3 << 16
    assert p.update(30.0, view(z=-6.5)).kind is DemandKind.HOLD and p.mode is Px4Mode.POSCTL
    # action 4 lands
    q = px4_in_offboard(COM_OBL_RC_ACT=4)
    q.update(2.6, view(z=-7.0))
    d = q.update(2.6 + 5.0, view(z=-7.0))
    assert q.mode is Px4Mode.AUTO_LAND and d.kind is DemandKind.LAND
    assert d.descent_speed_m_s == pytest.approx(0.7)
    assert q.landed_state == MAV_LANDED_STATE_LANDING
    assert q.custom_mode == (4 << 16) | (6 << 24)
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


# ---------------------------------------------------------------------------------------------
# PX4 Return (AUTO.RTL) and the COM_OBL_RC_ACT = 3 failsafe

PX4_RTL = (4 << 16) | (5 << 24)
DT = 0.01  # the persona's control period in the server (--autopilot-rate-hz 100)
HOME = np.array([1.0, 1.0, -10.0])  # px4(): airborne start at (1, 1, -10) is home


def at(pos, thrust=0.5):
    return VehicleView(np.array(pos, dtype=float), np.zeros(3), quat_from_euler(0.0, 0.0, 0.0),
                       np.zeros(3), thrust)


def px4_in_offboard(**params):
    """PX4 airborne at home in OFFBOARD since 1.5 s (last keep-alive at 1.5 s), ``params`` set."""
    p = px4()
    for name, value in params.items():
        assert p.params.set(name, value), name
    stream(p, 0.0, 1.5)
    assert p.command_set_mode(1, 6, 0, 1.5, view()) == MAV_RESULT_ACCEPTED
    p.pop_status_texts()
    return p


def fly(p, t_s, d, until_s, dt=DT):
    """Advance to ``until_s`` with a vehicle that is where the last demand's target was
    (a perfect tracker); returns (time, last demand)."""
    n = int(round((until_s - t_s) / dt))
    t0 = t_s
    for i in range(1, n + 1):
        t_s = t0 + i * dt
        d = p.update(t_s, at(d.hold_pos_ned_m))
    return t_s, d


RTL_ACT = {"COM_OBL_RC_ACT": 3, "COM_FAIL_ACT_T": 0.0, "RTL_CONE_ANG": 0}


def test_px4_rtl_mode_number_and_mode_commands():
    assert Px4Mode.AUTO_RTL.custom_mode == PX4_RTL == 84148224 == 0x05040000
    assert Px4Mode.AUTO_RTL.label == "AUTO.RTL"
    p = px4()
    assert p.command_set_mode(1, 4, 5, 0.0, view()) == MAV_RESULT_ACCEPTED
    assert p.mode is Px4Mode.AUTO_RTL and p.custom_mode == PX4_RTL and p.mode_name == "AUTO.RTL"
    assert p.rtl_phase is RtlPhase.CLIMB and p.update(0.01, view()).kind is DemandKind.HOLD
    texts = [t for _, t in p.pop_status_texts()]
    assert "Mode: AUTO.RTL" in texts
    assert p.set_mode_message(1, Px4Mode.AUTO_LOITER.custom_mode, 0.1, view()) == MAV_RESULT_ACCEPTED
    assert p.mode is Px4Mode.AUTO_LOITER and p.rtl_phase is None
    assert p.set_mode_message(1, PX4_RTL, 0.2, view()) == MAV_RESULT_ACCEPTED
    assert p.custom_mode == PX4_RTL
    assert p.command_set_mode(1, 4, 7, 0.3, view()) == MAV_RESULT_DENIED  # AUTO.PRECLAND: not modelled
    # MAV_CMD_NAV_RETURN_TO_LAUNCH: armed only; ArduPilot's RTL is not modelled
    q = px4()
    assert q.command_return(0.0, view()) == MAV_RESULT_ACCEPTED and q.custom_mode == PX4_RTL
    g = px4(airborne=False)
    assert g.command_return(0.0, view(z=0.0, thrust=0.0)) == MAV_RESULT_TEMPORARILY_REJECTED
    assert ardu().command_return(0.0, view()) == MAV_RESULT_UNSUPPORTED


def test_px4_rtl_parameters_with_px4_defaults_ranges_and_types():
    p = px4().params
    expected = {  # name: (default, MAV_PARAM_TYPE, min, max); PX4 v1.14 defaults
        "RTL_RETURN_ALT": (60.0, 9, 0.0, 150.0), "RTL_DESCEND_ALT": (30.0, 9, 0.0, 100.0),
        "RTL_LAND_DELAY": (0.0, 9, -1.0, 300.0), "MPC_Z_V_AUTO_UP": (3.0, 9, 0.5, 8.0),
        "MPC_Z_V_AUTO_DN": (1.5, 9, 0.5, 4.0), "MPC_XY_CRUISE": (5.0, 9, 1.0, 20.0),
        "RTL_CONE_ANG": (45.0, 6, 0.0, 90.0), "RTL_MIN_DIST": (10.0, 9, 0.5, 100.0),
        "NAV_ACC_RAD": (10.0, 9, 0.05, 200.0), "NAV_MC_ALT_RAD": (0.8, 9, 0.05, 5.0),
    }
    for name, (default, ptype, lo, hi) in expected.items():
        spec = p.spec(name)
        assert len(name) <= 16
        assert (p[name], spec.mav_type, spec.minimum, spec.maximum) == (default, ptype, lo, hi), name
        assert not p.set(name, hi + 1.0) and not p.set(name, lo - 1.0) and p[name] == default
        assert p.set(name, hi) and p[name] == hi
    assert p.set("RTL_LAND_DELAY", -1) and p["RTL_LAND_DELAY"] == -1.0
    wire, ptype = p.encode("RTL_CONE_ANG")  # INT32, bytewise as every PX4 integer
    assert ptype == 6 and struct.pack("<f", wire) == struct.pack("<i", 90)
    assert "Return" in p.spec("COM_OBL_RC_ACT").doc or "return" in p.spec("COM_OBL_RC_ACT").doc


def test_px4_offboard_loss_with_return_action_enters_rtl_at_the_loss_timeout():
    p = px4_in_offboard(**RTL_ACT)
    assert p.update(2.49, view(z=-3.0)).kind is DemandKind.ATTITUDE_THRUST  # 0.99 s: not yet lost
    assert p.mode is Px4Mode.OFFBOARD
    d = p.update(2.51, view(z=-3.0))  # >= COM_OF_LOSS_T = 1 s, COM_FAIL_ACT_T = 0: at once
    assert p.mode is Px4Mode.AUTO_RTL and p.custom_mode == PX4_RTL and p.in_failsafe
    assert p.system_status == MAV_STATE_CRITICAL and p.landed_state == MAV_LANDED_STATE_IN_AIR
    assert d.kind is DemandKind.HOLD and d.hold_pos_ned_m == (1.0, 1.0, -3.0)  # starts where it is
    texts = [t for _, t in p.pop_status_texts()]
    assert texts[0].startswith("Failsafe: offboard signal lost") and "holding" not in texts[0]
    assert "Failsafe: returning" in texts and "Mode: AUTO.RTL" in texts and "RTL: climbing" in texts
    assert "Mode: AUTO.LOITER" not in texts
    assert p.events["rtl_entered"] == 1 and p.events["offboard_lost"] == 1


def test_px4_rtl_climb_target_rises_at_mpc_z_v_auto_up_and_stops_at_the_return_altitude():
    p = px4_in_offboard(**RTL_ACT)
    t0 = 2.51
    p.update(t0, view(z=-3.0))
    v_up = p.params["MPC_Z_V_AUTO_UP"]
    for k in range(1, 501):  # 5 s of control periods, the vehicle does not move
        d = p.update(t0 + k * DT, view(z=-3.0))
        # oracle: the target moves v_up per second straight up over the entry point
        assert d.hold_pos_ned_m[2] == pytest.approx(-3.0 - v_up * k * DT, abs=1e-9)
        assert d.hold_pos_ned_m[:2] == (1.0, 1.0) and d.kind is DemandKind.HOLD
    assert d.hold_pos_ned_m[2] == pytest.approx(-18.0)
    # it stops at home + RTL_RETURN_ALT (home at 10 m: 70 m) and waits for the vehicle
    for k in range(1, 3001):
        d = p.update(t0 + 5.0 + k * DT, view(z=-3.0))
    assert d.hold_pos_ned_m[2] == HOME[2] - 60.0 == -70.0
    assert p.rtl_phase is RtlPhase.CLIMB and p.mode is Px4Mode.AUTO_RTL
    # already above the return altitude: no climb
    q = px4_in_offboard(**RTL_ACT)
    q.update(2.51, view(z=-90.0))
    assert q.update(3.51, view(z=-90.0)).hold_pos_ned_m[2] == -90.0
    assert "RTL: climbing" not in [t for _, t in q.pop_status_texts()]


def test_px4_rtl_full_return_with_land_delay_minus_one_never_lands():
    p = px4_in_offboard(**RTL_ACT, RTL_LAND_DELAY=-1)
    d = p.update(2.51, view(z=-3.0))
    v_up, v_dn = p.params["MPC_Z_V_AUTO_UP"], p.params["MPC_Z_V_AUTO_DN"]
    t_top = 2.51 + 67.0 / v_up  # climb 3 m -> 70 m
    t, d = fly(p, 2.51, d, t_top - 0.1)
    assert p.rtl_phase is RtlPhase.CLIMB
    t, d = fly(p, t, d, t_top + 0.1)
    assert p.rtl_phase in (RtlPhase.RETURN, RtlPhase.DESCEND)  # already over home
    t_low = t_top + 40.0 / v_dn  # descend 70 m -> home + RTL_DESCEND_ALT = 40 m
    t, d = fly(p, t, d, t_top + 1.0)
    assert p.rtl_phase is RtlPhase.DESCEND and d.hold_pos_ned_m[2] > -70.0
    t, d = fly(p, t, d, t_low + 0.1)
    assert p.rtl_phase is RtlPhase.LOITER
    assert d.hold_pos_ned_m == (1.0, 1.0, HOME[2] - 30.0) and d.kind is DemandKind.HOLD
    texts = [x for _, x in p.pop_status_texts()]
    assert {"RTL: returning home", "RTL: descending", "RTL: completed, loitering"} <= set(texts)
    # an hour at the descend altitude: it never lands
    for k in range(1, 3601):
        d = p.update(t + k * 1.0, at((1.0, 1.0, -40.0)))
        assert d.kind is DemandKind.HOLD
    assert p.mode is Px4Mode.AUTO_RTL and p.rtl_phase is RtlPhase.LOITER and p.armed
    assert d.hold_pos_ned_m[2] == -40.0 and p.landed_state == MAV_LANDED_STATE_IN_AIR


def test_px4_rtl_lands_at_home_after_the_land_delay():
    # climb 3 m -> 30 m (home + 20) in 9 s; loiter at min(home + 30, 30 m): no descent
    p2 = px4_in_offboard(**RTL_ACT, RTL_LAND_DELAY=2.0, RTL_RETURN_ALT=20.0)
    d = p2.update(2.51, view(z=-3.0))
    t, d = fly(p2, 2.51, d, 2.51 + 8.9)
    assert p2.rtl_phase is RtlPhase.CLIMB
    while p2.rtl_phase is not RtlPhase.LOITER:  # the control period it starts loitering
        t, d = fly(p2, t, d, t + DT)
    since = t
    assert since < 2.51 + 9.1 and d.hold_pos_ned_m[2] == -30.0
    t, d = fly(p2, t, d, since + 2.0 - 0.02)
    assert d.kind is DemandKind.HOLD and p2.rtl_phase is RtlPhase.LOITER
    t, d = fly(p2, t, d, since + 2.0 + 0.005)
    assert d.kind is DemandKind.LAND and p2.rtl_phase is RtlPhase.LAND
    assert d.descent_speed_m_s == pytest.approx(p2.params["MPC_LAND_SPEED"])
    assert d.hold_pos_ned_m[:2] == (1.0, 1.0)  # home
    assert p2.custom_mode == PX4_RTL and p2.landed_state == MAV_LANDED_STATE_LANDING
    assert "RTL: land at home" in [x for _, x in p2.pop_status_texts()]


def test_px4_rtl_flies_home_at_mpc_xy_cruise_at_the_return_altitude():
    p = px4_in_offboard(**RTL_ACT, RTL_RETURN_ALT=10.0)
    d = p.update(2.51, at((41.0, -29.0, -20.0)))  # 50 m from home, already at 20 m
    assert d.hold_pos_ned_m == (41.0, -29.0, -20.0)
    assert p.rtl_phase is RtlPhase.RETURN  # no climb: straight to the return leg
    v = p.params["MPC_XY_CRUISE"]
    for k in range(1, 201):
        d = p.update(2.51 + k * DT, at((41.0, -29.0, -20.0)))
    # oracle: 2 s at 5 m/s along the line to home, direction (-0.8, 0.6)
    assert d.hold_pos_ned_m[0] == pytest.approx(41.0 - 0.8 * v * 2.0)
    assert d.hold_pos_ned_m[1] == pytest.approx(-29.0 + 0.6 * v * 2.0)
    assert d.hold_pos_ned_m[2] == -20.0
    for k in range(1, 2001):
        d = p.update(4.51 + k * DT, at((41.0, -29.0, -20.0)))
    assert d.hold_pos_ned_m == (1.0, 1.0, -20.0) and p.rtl_phase is RtlPhase.RETURN  # waits


def test_px4_rtl_return_height_follows_the_cone_rule():
    p = px4()  # RTL_CONE_ANG 45 (PX4's default), NAV_ACC_RAD 10, RTL_MIN_DIST 10, home 10 m
    assert p.return_height_m(at((1.0, 1.0, -3.0))) == pytest.approx(10.0)    # over home: h_H + 2 d
    assert p.return_height_m(at((4.0, 5.0, -3.0))) == pytest.approx(20.0)    # d = 5: h_H + 10
    assert p.return_height_m(at((4.0, 5.0, -25.0))) == pytest.approx(25.0)   # never below h_0
    assert p.return_height_m(at((13.0, 1.0, -3.0))) == pytest.approx(70.0)   # d = 12 > MIN_DIST
    assert p.params.set("RTL_MIN_DIST", 20.0)
    # d = 12 in the cone: min(h_H + 60, h_H + 12 / tan 45) = 22, at least h_H + 2 NAV_ACC_RAD = 30
    assert p.return_height_m(at((13.0, 1.0, -3.0))) == pytest.approx(30.0)
    assert p.params.set("RTL_MIN_DIST", 100.0) and p.params.set("NAV_ACC_RAD", 2.0)
    assert p.return_height_m(at((51.0, 1.0, -3.0))) == pytest.approx(60.0)  # 10 + 50 / tan 45
    assert p.params.set("RTL_CONE_ANG", 0)
    assert p.return_height_m(at((1.0, 1.0, -3.0))) == pytest.approx(70.0)    # no cone
    # with the default cone, a vehicle near home loiters at max(h_0, h_H) and does not climb
    q = px4_in_offboard(COM_OBL_RC_ACT=3, COM_FAIL_ACT_T=0.0, RTL_LAND_DELAY=-1)
    d = q.update(2.51, view(z=-30.0))
    t, d = fly(q, 2.51, d, 60.0)
    assert q.rtl_phase is RtlPhase.LOITER and d.hold_pos_ned_m[2] == -30.0


def test_px4_home_is_where_it_was_armed():
    p = px4()
    assert np.array_equal(p.home_ned_m, HOME)
    g = px4(airborne=False)
    assert g.command_arm(1, 0, 0.0, at((3.0, -2.0, -0.5), thrust=0.0)) == MAV_RESULT_ACCEPTED
    assert np.array_equal(g.home_ned_m, [3.0, -2.0, -0.5])


def test_px4_rtl_after_the_hold_delay_and_other_actions_unchanged():
    p = px4_in_offboard(COM_OBL_RC_ACT=3, RTL_CONE_ANG=0)  # COM_FAIL_ACT_T 5 s
    p.update(2.6, view(z=-7.0))
    assert p.mode is Px4Mode.AUTO_LOITER
    assert p.update(7.5, view(z=-7.0)).kind is DemandKind.HOLD and p.mode is Px4Mode.AUTO_LOITER
    d = p.update(7.6, view(z=-7.0))
    assert p.mode is Px4Mode.AUTO_RTL and d.hold_pos_ned_m[2] == -7.0
    # 0-2 the manual modes (held: no sticks in the sim), 4 lands, at once with COM_FAIL_ACT_T = 0
    for action, mode in ((0, Px4Mode.POSCTL), (1, Px4Mode.ALTCTL), (2, Px4Mode.STABILIZED)):
        q = px4_in_offboard(COM_OBL_RC_ACT=action, COM_FAIL_ACT_T=0.0)
        d = q.update(2.51, view(z=-7.0))
        assert q.mode is mode and d.kind is DemandKind.HOLD, action
    q = px4_in_offboard(COM_OBL_RC_ACT=4, COM_FAIL_ACT_T=0.0)
    d = q.update(2.51, view(z=-7.0))
    assert q.mode is Px4Mode.AUTO_LAND and d.kind is DemandKind.LAND
    q = px4_in_offboard(COM_OBL_RC_ACT=5, COM_FAIL_ACT_T=0.0)
    assert q.update(2.51, view(z=-7.0)).kind is DemandKind.HOLD and q.mode is Px4Mode.AUTO_LOITER
    q = px4_in_offboard(COM_OBL_RC_ACT=6, COM_FAIL_ACT_T=0.0)
    assert q.update(2.51, view(z=-7.0)).kind is DemandKind.DISARMED and not q.armed


def test_px4_rtl_on_the_ground_idles():
    g = px4(airborne=False)
    assert g.command_arm(1, 0, 0.0, view(z=0.0, thrust=0.0)) == MAV_RESULT_ACCEPTED
    assert g.command_return(0.1, view(z=0.0, thrust=0.0)) == MAV_RESULT_ACCEPTED
    assert g.update(0.2, view(z=0.0, thrust=0.0)).kind is DemandKind.IDLE


@pytest.mark.slow
def test_px4_rtl_closed_loop_climbs_at_about_mpc_z_v_auto_up():
    """The world's vehicle under the autopilot's hold loop chasing the moving RTL target."""
    from sitl_bridge.plant import WorldPlant
    from sitl_bridge.world import World, WorldConfig

    world = World(WorldConfig(vehicle=VEH, seed=1))
    plant = WorldPlant(world)
    p = Px4Persona(VEH)
    p.start(True, plant.vehicle_view(), plant.time_s)
    # 2 m/s: below the position loop's own limit MPC_Z_VEL_MAX_UP (3 m/s), so the speed seen is
    # the trajectory's, not the limit's
    assert p.params.set("RTL_CONE_ANG", 0) and p.params.set("MPC_Z_V_AUTO_UP", 2.0)
    assert p.command_set_mode(1, 4, 5, plant.time_s, plant.vehicle_view()) == MAV_RESULT_ACCEPTED
    h0 = -float(world.truth().pos_ned_m[0, 2])
    heights = {}
    for i in range(600):  # 6 s at the 100 Hz control period, 10 physics steps each
        d = p.update(plant.time_s, plant.vehicle_view())
        plant.apply(d, p.armed)
        plant.step(10)
        heights[i + 1] = -float(world.truth().pos_ned_m[0, 2])
    rate = (heights[600] - heights[100]) / 5.0
    assert rate == pytest.approx(2.0, rel=0.03)
    # the target's velocity is fed forward (PX4's trajectory setpoint): the vehicle does not
    # trail the target by the position loop's v / K_pos = 2 m, only by its spin-up
    assert p.rtl_phase is RtlPhase.CLIMB and abs(heights[600] - (h0 + 2.0 * 6.0)) < 0.5
