"""What the daemon's loop reads: the inputs of the state machine
(:func:`companion.statemachine.transition`) and the controller's raw measurement, from the link
and the daemon's bookkeeping (:class:`InputsHost`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from companion.control.law import Measurement
from companion.deck_source import deck_limits_reason
from companion.link import MAV_LANDED_STATE_ON_GROUND
from companion.statemachine import Inputs, Phase
from companion.tasks.linkloss import link_down, link_ok

if TYPE_CHECKING:
    from companion.autopilot import AutopilotProfile
    from companion.daemon_config import DaemonConfig
    from companion.link import CompanionLink, HeartbeatInfo
    from companion.procedure import LandingProcedure
    from companion.profile import LandingProfile


@dataclass
class PhaseTimes:
    """When the current phase began, on the telemetry and on the wall clock."""

    phase_start_tel_s: float = 0.0
    phase_start_wall_s: float = 0.0


class InputsHost(Protocol):
    """The daemon as the state machine's inputs see it (read only)."""

    @property
    def link(self) -> CompanionLink: ...
    @property
    def profile(self) -> LandingProfile: ...
    @property
    def cfg(self) -> DaemonConfig: ...
    @property
    def phase(self) -> Phase: ...
    @property
    def proc(self) -> LandingProcedure: ...
    @property
    def ap_profile(self) -> AutopilotProfile | None: ...
    @property
    def phase_times(self) -> PhaseTimes: ...
    @property
    def start_wall(self) -> float | None: ...
    @property
    def setup_done(self) -> bool: ...
    @property
    def setup_error(self) -> str: ...
    @property
    def engage_error(self) -> str: ...
    @property
    def disarm_error(self) -> str: ...
    @property
    def stream_t0(self) -> float | None:
        """Telemetry time of the first setpoint sent in STREAM."""
        ...
    @property
    def tick_heartbeat(self) -> HeartbeatInfo | None:
        """The autopilot's HEARTBEAT as of the latest tick."""
        ...
    @property
    def gap_s(self) -> float:
        """The telemetry gap before the latest tick."""
        ...
    @property
    def link_back_tel_s(self) -> float | None:
        """LINK_LOST: telemetry time of the tick that showed the link's return."""
        ...
    @property
    def lost_wall_s(self) -> float | None:
        """Wall clock at the latest LINK_LOST entry."""
        ...

    def setup_elapsed(self, now: float) -> float: ...


def state_machine_inputs(d: InputsHost, now: float, at_tick: bool = False) -> Inputs:
    """The state machine's inputs at wall time ``now`` (at a tick, or between ticks)."""
    p = d.profile
    hb = d.link.heartbeat
    if d.phase.commanding and not at_tick and d.tick_heartbeat is not None:
        # between ticks the mode and the arming are those of the latest tick: after an outage
        # the autopilot's HEARTBEAT (its failsafe's mode) may come before the telemetry that
        # shows the gap, and the gap decides (LINK_LOST, not a takeover)
        hb = d.tick_heartbeat
    t = d.link.telemetry_s
    ap = d.ap_profile
    landed = (d.link.landed_state == MAV_LANDED_STATE_ON_GROUND and d.link.landed_state_rx_s is not None
              and now - d.link.landed_state_rx_s < 1.5)
    att_ok = d.link.attitude is not None and d.link.attitude_age_s() <= p.attitude_timeout_s
    pi = d.proc.inputs(0, t)
    return Inputs(
        phase_time_s=t - d.phase_times.phase_start_tel_s,
        link_ok=link_ok(d.link, p, d.phase, now),
        link_deadline_passed=hb is None and now - (now if d.start_wall is None else d.start_wall)
        > d.cfg.link_timeout_s,
        heartbeat_seen=hb is not None,
        setup_done=d.setup_done,
        setup_error=d.setup_error,
        setup_elapsed_s=d.setup_elapsed(now),
        telemetry_fresh=d.link.position is not None and att_ok,
        deck_age_s=d.link.deck_age_s(),
        invalid_s=pi["invalid_s"],
        streamed_s=(t - d.stream_t0) if d.stream_t0 is not None else 0.0,
        engaged=bool(hb is not None and ap is not None and ap.is_offboard(hb.custom_mode)),
        armed=bool(hb is not None and hb.armed),
        engage_error=d.engage_error,
        climb_done=pi["climb_done"],
        track_time_s=pi["track_time_s"],
        track_duration_s=pi["track_duration_s"],
        attracted=pi["attracted"],
        v_noise=pi["v_noise"],
        v_excess_s=pi["v_excess_s"],
        contact_s=pi["contact_s"],
        landed=landed,
        disarm_error=d.disarm_error,
        attempts=pi["attempts"],
        telemetry_gap_s=d.gap_s if at_tick else 0.0,
        link_down=link_down(d.link, d.phase, d.link_back_tel_s),
        link_back_s=(t - d.link_back_tel_s) if d.link_back_tel_s is not None else -math.inf,
        lost_wall_s=(now - d.lost_wall_s) if d.lost_wall_s is not None else 0.0,
        touchdown_wait_s=pi.get("touchdown_wait_s", 0.0),
        touchdown_missed=pi.get("touchdown_missed", False),
        deck_over_limits=deck_limits(d.link, p),
    )


def deck_limits(link: CompanionLink, profile: LandingProfile) -> str:
    """The deck limits' reason (empty: within them, or no limits in the profile): the latest deck
    sample's roll and pitch enter the link's peak monitor first (companion.deck_source)."""
    if profile.deck_max_roll_deg <= 0.0 and profile.deck_max_pitch_deg <= 0.0:
        return ""
    deck, mon = link.deck, link.deck_source.tilt
    if deck is not None:
        mon.update(deck.rx_telemetry_s, deck.q_ned_to_frd)
    return deck_limits_reason(mon, link.telemetry_s, profile.deck_max_roll_deg, profile.deck_max_pitch_deg,
                              profile.deck_limit_window_s)


def deck_ok(link: CompanionLink, profile: LandingProfile) -> np.ndarray:
    """[deck data received and fresh] (the procedure's batch of one)."""
    return np.array([link.deck is not None and link.deck_age_s() <= profile.deck_timeout_s])


def raw_measurement(link: CompanionLink) -> Measurement:
    """The latest telemetry and deck as received (NaN where none yet). With the pad sensor on
    (``companion --pad-sensor``) its fixes are read first (``companion.pad_sensor``)."""
    pad_poll = getattr(link, "pad_sensor_poll", None)
    if pad_poll is not None:
        pad_poll()
    pos, att, deck = link.position, link.attitude, link.deck
    nan3 = np.full(3, np.nan)
    return Measurement(np.asarray(pos.pos_ned_m, dtype=float) if pos is not None else nan3,
                       np.asarray(pos.vel_ned_m_s, dtype=float) if pos is not None else nan3,
                       np.asarray(att.q_ned_to_frd, dtype=float) if att is not None else np.full(4, np.nan),
                       np.asarray(deck.pos_ned_m, dtype=float) if deck is not None else nan3,
                       np.asarray(deck.vel_ned_m_s, dtype=float) if deck is not None else nan3,
                       None if deck is None else np.asarray(deck.q_ned_to_frd, dtype=float),
                       None if deck is None or deck.accel_ned_m_s2 is None
                       else np.asarray(deck.accel_ned_m_s2, dtype=float))
