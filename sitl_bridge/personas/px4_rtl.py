"""PX4's Return (AUTO.RTL): :class:`RtlPhase` and :class:`Px4Return`, the return-height
computation and the phase state machine, as a layer between :class:`Persona` and
:class:`sitl_bridge.personas.px4.Px4Persona` (which owns the mode numbers)."""

from __future__ import annotations

import enum
import math

import numpy as np

from companion.frames import yaw_of
from companion.params import VehicleParams
from sitl_bridge.personas.base import Demand, Persona, VehicleView
from sitl_bridge.personas.constants import MAV_SEVERITY_INFO


class RtlPhase(enum.Enum):
    """The phases of the PX4 persona's Return (navigator ``RtlDirect::RTLState`` in brackets)."""

    CLIMB = "climb"        # climb above the entry point to the return altitude (CLIMBING)
    RETURN = "return"      # fly at the return altitude to above home (MOVE_TO_LOITER)
    DESCEND = "descend"    # descend to the loiter altitude above home (LOITER_DOWN)
    LOITER = "loiter"      # hold RTL_LAND_DELAY there, -1: for ever (LOITER_HOLD)
    LAND = "land"          # land at home at MPC_LAND_SPEED (LAND)


class Px4Return(Persona):
    """PX4's Return, flown by :class:`sitl_bridge.personas.px4.Px4Persona` in AUTO.RTL.

    AUTO.RTL (main 4, sub 5; navigator ``RtlDirect``, RTL_TYPE 0, simplified), entered
    by COM_OBL_RC_ACT 3, DO_SET_MODE / SET_MODE or MAV_CMD_NAV_RETURN_TO_LAUNCH. Home ``H`` is
    where the vehicle was armed (an airborne start: the start position). At entry, with
    heights ``h = -z``, ``d`` the horizontal distance to home, ``h_0`` the current height:

    - return height (``RTL::calculate_return_alt_from_cone_half_angle``): RTL_CONE_ANG = 0:
      ``h_r = max(h_0, h_H + RTL_RETURN_ALT)``; RTL_CONE_ANG > 0 (PX4's default 45): within
      NAV_ACC_RAD of home ``h_r = max(h_0, h_H + 2 d)`` (**no climb near home**), else
      ``h_r = max(h_0, h_H + 2 NAV_ACC_RAD, min(h_H + RTL_RETURN_ALT, h_H + d / tan(cone)))``,
      the cone term only for ``d <= RTL_MIN_DIST``;
    - loiter height ``h_l = min(h_H + RTL_DESCEND_ALT, h_r)``.

    Phases (:class:`RtlPhase`), each flown as a HOLD demand whose target (PX4's trajectory
    setpoint) moves every control period ``dt`` by at most ``v dt`` toward the phase's end
    point: (a) climb over the entry point to ``h_r`` at MPC_Z_V_AUTO_UP; (b) fly at ``h_r`` to
    above home at MPC_XY_CRUISE (straight line); (c) descend to ``h_l`` at MPC_Z_V_AUTO_DN;
    (d) loiter RTL_LAND_DELAY s (-1: for ever, never lands), then (e) land at home at
    MPC_LAND_SPEED (the LAND demand, landed_state LANDING). A phase ends when its target has
    reached the end point and the vehicle is within NAV_MC_ALT_RAD of it vertically and
    NAV_ACC_RAD horizontally (PX4's waypoint acceptance). Simplifications: heading held (no
    yaw to the waypoint), no terrain / geofence / rally points, RTL_LAND_DELAY 0 still
    descends to ``h_l`` first (PX4 lands straight from ``h_r``, with its land-speed profile),
    the trajectory is not jerk-limited (its velocity is fed forward to the position loop,
    ``Demand.hold_vel_ned_m_s``, as PX4's trajectory setpoint is). A landed vehicle in AUTO.RTL
    idles (PX4: "don't go into RTL if landed").

    The subclass gives the mode switch (:meth:`_set_mode_return`) and calls :meth:`_enter_rtl`
    to start a Return and :meth:`_rtl_demand` for each control period in it.
    """

    def __init__(self, vehicle: VehicleParams, sysid: int = 1, compid: int = 1) -> None:
        super().__init__(vehicle, sysid, compid)
        self.rtl_phase: RtlPhase | None = None
        """The Return's phase in AUTO.RTL, None in any other mode."""
        self._rtl_target = np.zeros(3)
        self._rtl_target_s = 0.0
        self._rtl_z = 0.0          # return height h_r as NED z
        self._rtl_loiter_z = 0.0   # loiter height h_l as NED z
        self._rtl_loiter_since_s = 0.0

    def _set_mode_return(self) -> None:  # pragma: no cover - abstract
        """Switch the mode to the stack's Return (PX4: AUTO.RTL); resets ``rtl_phase``."""
        raise NotImplementedError

    def return_height_m(self, view: VehicleView) -> float:
        """PX4's return height ``h_r`` above the NED origin for the vehicle at ``view`` (class
        docstring; ``RTL::calculate_return_alt_from_cone_half_angle`` / RTL_CONE_ANG = 0)."""
        home_h = -float(self.home_ned_m[2])
        h_now = -float(view.pos_ned_m[2])
        ret = home_h + self.params["RTL_RETURN_ALT"]
        cone_deg = self.params["RTL_CONE_ANG"]
        if cone_deg > 0:
            d = math.hypot(float(view.pos_ned_m[0] - self.home_ned_m[0]),
                           float(view.pos_ned_m[1] - self.home_ned_m[1]))
            acc = self.params["NAV_ACC_RAD"]
            if d <= acc:
                ret = home_h + 2.0 * d
            else:
                if d <= self.params["RTL_MIN_DIST"]:
                    cone = math.radians(min(max(cone_deg, 1.0), 89.0))
                    ret = min(home_h + d / math.tan(cone), ret)
                ret = max(ret, home_h + 2.0 * acc)
        return max(ret, h_now)

    def _enter_rtl(self, view: VehicleView, now_s: float) -> None:
        """Enter AUTO.RTL: fix ``h_r`` and ``h_l`` and start the climb over the current point."""
        self._hold_yaw = float(yaw_of(view.q_ned_to_frd))
        self._rtl_target = np.array(view.pos_ned_m, dtype=float)
        self._hold_pos = self._rtl_target.copy()
        self._rtl_target_s = now_s
        h_r = self.return_height_m(view)
        home_h = -float(self.home_ned_m[2])
        self._rtl_z = -h_r
        self._rtl_loiter_z = -min(home_h + self.params["RTL_DESCEND_ALT"], h_r)
        self._set_mode_return()
        self.rtl_phase = RtlPhase.CLIMB
        self._count("rtl_entered")
        self._say(MAV_SEVERITY_INFO,
                  f"RTL: return at {h_r:.0f} m ({h_r - home_h:.0f} m above home)")
        if -float(view.pos_ned_m[2]) < h_r - self.params["NAV_MC_ALT_RAD"]:
            self._say(MAV_SEVERITY_INFO, "RTL: climbing")

    def _rtl_step(self, now_s: float, view: VehicleView) -> None:
        """Move the RTL target for this control period and advance the phase (class docstring)."""
        dt = max(0.0, now_s - self._rtl_target_s)
        self._rtl_target_s = now_s
        tgt = self._rtl_target
        before = tgt.copy()
        pos = view.pos_ned_m
        alt_rad = self.params["NAV_MC_ALT_RAD"]
        phase = self.rtl_phase
        if phase is RtlPhase.CLIMB:
            tgt[2] = max(tgt[2] - self.params["MPC_Z_V_AUTO_UP"] * dt, self._rtl_z)
            if tgt[2] <= self._rtl_z and abs(float(pos[2]) - self._rtl_z) <= alt_rad:
                self.rtl_phase = RtlPhase.RETURN
                self._say(MAV_SEVERITY_INFO, "RTL: returning home")
        elif phase is RtlPhase.RETURN:
            home_xy = self.home_ned_m[0:2]
            gap = home_xy - tgt[0:2]
            dist = float(np.hypot(gap[0], gap[1]))
            step = self.params["MPC_XY_CRUISE"] * dt
            tgt[0:2] = home_xy if dist <= step else tgt[0:2] + gap * (step / dist)
            tgt[2] = self._rtl_z
            off = math.hypot(float(pos[0] - home_xy[0]), float(pos[1] - home_xy[1]))
            if (dist <= step and off <= self.params["NAV_ACC_RAD"]
                    and abs(float(pos[2]) - self._rtl_z) <= alt_rad):
                self.rtl_phase = RtlPhase.DESCEND
                if self._rtl_loiter_z > self._rtl_z:
                    self._say(MAV_SEVERITY_INFO, "RTL: descending")
        elif phase is RtlPhase.DESCEND:
            tgt[2] = min(tgt[2] + self.params["MPC_Z_V_AUTO_DN"] * dt, self._rtl_loiter_z)
            if tgt[2] >= self._rtl_loiter_z and abs(float(pos[2]) - self._rtl_loiter_z) <= alt_rad:
                self.rtl_phase = RtlPhase.LOITER
                self._rtl_loiter_since_s = now_s
                if self.params["RTL_LAND_DELAY"] < 0:
                    self._say(MAV_SEVERITY_INFO, "RTL: completed, loitering")
        elif phase is RtlPhase.LOITER:
            delay = self.params["RTL_LAND_DELAY"]
            if delay >= 0 and now_s - self._rtl_loiter_since_s >= delay:
                self.rtl_phase = RtlPhase.LAND
                self._hold_pos = np.array([self.home_ned_m[0], self.home_ned_m[1], tgt[2]])
                self._say(MAV_SEVERITY_INFO, "RTL: land at home")
        if self.rtl_phase is not RtlPhase.LAND:
            self._hold_pos = tgt.copy()
            # the target's velocity this period, fed forward as PX4's trajectory setpoint is:
            # the vehicle climbs at MPC_Z_V_AUTO_UP instead of trailing the target
            self._hold_vel = (tgt - before) / dt if dt > 0.0 else np.zeros(3)
        else:
            self._hold_vel = np.zeros(3)

    def _rtl_demand(self, now_s: float, view: VehicleView) -> Demand:
        """The demand of one control period in AUTO.RTL (a landed vehicle idles)."""
        if self.landed:  # PX4: a landed vehicle does not start a return
            self._rtl_target_s = now_s
            return self._hold_demand(view)
        self._rtl_step(now_s, view)
        if self.rtl_phase is RtlPhase.LAND:
            return self._land_demand(view, self.params["MPC_LAND_SPEED"])
        return self._hold_demand(view)
