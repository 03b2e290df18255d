"""What the daemon records: the run's identity in ``run.json`` at the start, a row of
``ticks.csv`` per tick, and the periodic health report.

Health (``docs/safety.md``): every bad input is counted
(:meth:`companion.link.CompanionLink.rejections`) and reported every ``health_period_s``
(NAMED_VALUE_INT ``rx_bad``, a STATUSTEXT and a log line when it grew, and ``run.json``
rewritten, so that a crash leaves the counters); ignored input (traffic not for the companion,
:meth:`companion.link.CompanionLink.ignored_input`) only in ``run.json`` as ``rx_ignored``.
"""

from __future__ import annotations

import logging
import math
import time
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from companion import frames
from companion.link import MAV_SEVERITY_WARNING
from companion.logs import TICK_FIELDS

if TYPE_CHECKING:
    from companion.control.law import Command, LandingController, Reference
    from companion.control.thrust import ThrustMapping
    from companion.daemon_config import ExitCode
    from companion.link import CompanionLink, DeckSample, PositionSample
    from companion.logs import RunLogs
    from companion.statemachine import Phase

log = logging.getLogger("companion.daemon")
"""The daemon's log (``companion.log`` names the logger on every line)."""


def record_identity(logs: RunLogs | None, gains: Any, identity: dict[str, Any]) -> None:
    """``run.json`` at the start: the gain set's k and impulse bound, and the run's identity."""
    if logs is None:
        return
    g = gains
    logs.record_run(
        started_wall=time.time(), k=[float(v) for v in g.k], impulse_bound_n_s=float(g.impulse_bound_n_s),
        gains_sha256=getattr(g, "sha256", ""), **identity)


def reference_values(ref: Reference | None) -> dict[str, float]:
    """The reference's columns of ``ticks.csv`` (none before the first reference)."""
    if ref is None:
        return {}
    return {"ref_h_m": float(ref.height_m), "ref_rate_m_s": float(ref.height_rate_m_s),
            "ref_accel_m_s2": float(ref.height_accel_m_s2)}


def record_tick(logs: RunLogs | None, link: CompanionLink, t: float, pos: PositionSample, cmd: Command | None,
                valid: bool, latency_us: float, phase: str, attempt: int, idle: bool, ref: Reference | None,
                yaw_hold: float | None) -> None:
    """A row of ``ticks.csv``: the telemetry, the deck, the attitude, and (when the law ran) its
    command and reference. ``idle``: a touchdown tick, whose law output is not flown."""
    if logs is None or logs.ticks is None:
        return
    if logs.ticks.fields is TICK_FIELDS:
        logs.ticks.write_line(tick_line(link, t, pos, cmd, valid, latency_us, phase, attempt, idle, ref, yaw_hold))
    else:
        logs.ticks.write(tick_row(link, t, pos, cmd, valid, latency_us, phase, attempt, idle, ref, yaw_hold))


_CMD_FIELDS = ("deck_m", "e1_m", "e2_m_s", "v_nominal", "v_noise", "u_m_s2", "thrust_n", "thrust", "q_w", "q_x",
               "q_y", "q_z", "roll_sp_deg", "pitch_sp_deg", "yaw_sp_deg", "rate_x", "rate_y", "rate_z",
               "lat_err_n_m", "lat_err_e_m", "wind_est_n_m_s2", "wind_est_e_m_s2")
_FLAG_FIELDS = ("tilt_limited", "thrust_saturated", "thrust_clipped", "valid")
_TEXT_FIELDS = ("phase",)
_INT_FIELDS = ("time_boot_ms", "attempt")
_TEMPLATES: dict[tuple[bool, bool, bool, bool], str] = {}


def _template(has_cmd: bool, has_ref: bool, has_att: bool, has_deck: bool) -> str:
    """The ``%`` template of a ``ticks.csv`` line with these columns filled (the others empty):
    ``%.6g`` for a float (what ``format(v, ".6g")`` writes, ``nan`` and ``inf`` included), ``%s``
    for text and the ``1`` / ``0`` of a flag, ``%d`` for an integer."""
    key = (has_cmd, has_ref, has_att, has_deck)
    tpl = _TEMPLATES.get(key)
    if tpl is None:
        empty = set()
        if not has_cmd:
            empty |= set(_CMD_FIELDS) | set(_FLAG_FIELDS[:3])
        if not (has_cmd and has_ref):
            empty |= {"ref_h_m", "ref_rate_m_s", "ref_accel_m_s2"}
        if not has_att:
            empty |= {"roll_deg", "pitch_deg", "yaw_deg"}
        if not has_deck:
            empty |= {"pad_x_m", "pad_y_m", "pad_z_m", "pad_vz_m_s"}
        cells = ["" if f in empty else "%s" if f in _TEXT_FIELDS or f in _FLAG_FIELDS else "%d" if f in _INT_FIELDS
                 else "%.6g" for f in TICK_FIELDS]
        tpl = _TEMPLATES[key] = ",".join(cells) + "\n"
    return tpl


def tick_line(link: CompanionLink, t: float, pos: PositionSample, cmd: Command | None, valid: bool,
              latency_us: float, phase: str, attempt: int, idle: bool, ref: Reference | None,
              yaw_hold: float | None) -> str:
    """The tick's line of ``ticks.csv``: the values in :data:`companion.logs.TICK_FIELDS` order
    through one ``%`` template (:func:`_template`); the text :meth:`TickRecorder.format_row` makes
    of :func:`tick_row` (the reference; tests/companion/test_tick_line.py holds the two equal),
    without the dictionary and a call per cell."""
    p, v = pos.pos_ned_m, pos.vel_ned_m_s
    x, y, z = p.tolist() if type(p) is np.ndarray else (float(p[0]), float(p[1]), float(p[2]))
    vals: list[Any] = [float(t), int(pos.time_boot_ms), phase, int(attempt), -float(z)]
    has_ref = ref is not None
    if cmd is not None:
        q = cmd.q_ned_to_frd
        rates = cmd.body_rates_frd_rad_s
        vals.append(float(cmd.deck_m))
        if ref is not None:
            vals += (float(ref.height_m), float(ref.height_rate_m_s), float(ref.height_accel_m_s2))
        vals += (float(cmd.e1_m), float(cmd.e2_m_s), float(cmd.v_nominal), float(cmd.v_noise), float(cmd.u_m_s2),
                 float(cmd.thrust_n), float(cmd.thrust), float(q[0]), float(q[1]), float(q[2]), float(q[3]),
                 math.degrees(float(cmd.roll_sp_rad)), math.degrees(float(cmd.pitch_sp_rad)),
                 math.degrees(yaw_hold or 0.0), float(rates[0]), float(rates[1]), float(rates[2]))
    att = link.attitude
    if att is not None:
        r, pch, yw = frames.euler_from_quat(att.q_ned_to_frd)
        vals += (math.degrees(r), math.degrees(pch), math.degrees(yw))
    vals += (float(x), float(y), float(z), float(v[0]), float(v[1]), float(v[2]))
    deck = link.deck
    if deck is not None:
        dp = deck.pos_ned_m
        vals += (float(dp[0]), float(dp[1]), float(dp[2]), float(deck.vel_ned_m_s[2]))
    if cmd is not None:
        lat, wind = cmd.lateral_error_ned_m, cmd.wind_estimate_ned_m_s2
        vals += (float(lat[0]), float(lat[1]), float(wind[0]), float(wind[1]),
                 # an idle (touchdown) tick's law output is not flown: no saturation to report
                 "1" if bool(cmd.tilt_limited) and not idle else "0",
                 "1" if bool(cmd.thrust_saturated) and not idle else "0",
                 "1" if bool(cmd.thrust_clipped) and not idle else "0")
    vals += ("1" if valid else "0", float(link.deck_age_s()), float(latency_us))
    return _template(cmd is not None, has_ref, att is not None, deck is not None) % tuple(vals)


def tick_row(link: CompanionLink, t: float, pos: PositionSample, cmd: Command | None, valid: bool,
             latency_us: float, phase: str, attempt: int, idle: bool, ref: Reference | None,
             yaw_hold: float | None) -> dict[str, Any]:
    """The tick's row of ``ticks.csv`` by column name (the reference of :func:`tick_line`)."""
    row: dict[str, Any] = {"t_s": t, "time_boot_ms": pos.time_boot_ms, "phase": phase,
                           "attempt": attempt, "valid": valid, "latency_us": latency_us,
                           "deck_age_s": link.deck_age_s(),
                           "x_m": float(pos.pos_ned_m[0]), "y_m": float(pos.pos_ned_m[1]), "z_m": float(pos.pos_ned_m[2]),
                           "vx_m_s": float(pos.vel_ned_m_s[0]), "vy_m_s": float(pos.vel_ned_m_s[1]),
                           "vz_m_s": float(pos.vel_ned_m_s[2]), "h_m": -float(pos.pos_ned_m[2])}
    deck = link.deck
    if deck is not None:
        row.update(pad_x_m=float(deck.pos_ned_m[0]), pad_y_m=float(deck.pos_ned_m[1]),
                   pad_z_m=float(deck.pos_ned_m[2]), pad_vz_m_s=float(deck.vel_ned_m_s[2]))
    att = link.attitude
    if att is not None:
        r, pch, y = frames.euler_from_quat(att.q_ned_to_frd)
        row.update(roll_deg=math.degrees(r), pitch_deg=math.degrees(pch), yaw_deg=math.degrees(y))
    if cmd is not None:
        q = cmd.q_ned_to_frd
        rates = cmd.body_rates_frd_rad_s
        ref_values = reference_values(ref)
        row.update(deck_m=float(cmd.deck_m), e1_m=float(cmd.e1_m), e2_m_s=float(cmd.e2_m_s),
                   v_nominal=float(cmd.v_nominal), v_noise=float(cmd.v_noise), u_m_s2=float(cmd.u_m_s2),
                   thrust_n=float(cmd.thrust_n), thrust=float(cmd.thrust),
                   q_w=float(q[0]), q_x=float(q[1]), q_y=float(q[2]), q_z=float(q[3]),
                   roll_sp_deg=math.degrees(float(cmd.roll_sp_rad)), pitch_sp_deg=math.degrees(float(cmd.pitch_sp_rad)),
                   yaw_sp_deg=math.degrees(yaw_hold or 0.0),
                   rate_x=float(rates[0]), rate_y=float(rates[1]), rate_z=float(rates[2]),
                   lat_err_n_m=float(cmd.lateral_error_ned_m[0]), lat_err_e_m=float(cmd.lateral_error_ned_m[1]),
                   wind_est_n_m_s2=float(cmd.wind_estimate_ned_m_s2[0]),
                   wind_est_e_m_s2=float(cmd.wind_estimate_ned_m_s2[1]),
                   # an idle (touchdown) tick's law output is not flown: no saturation to report
                   tilt_limited=bool(cmd.tilt_limited) and not idle,
                   thrust_saturated=bool(cmd.thrust_saturated) and not idle,
                   thrust_clipped=bool(cmd.thrust_clipped) and not idle, **ref_values)
    return row


def send_ellipsoid(link: CompanionLink, pos: PositionSample, cmd: Command) -> None:
    """NAMED_VALUE_FLOAT ``ell_V``, ``ell_e1``, ``ell_e2`` (the daemon sends them every
    ``ELL_DECIMATION``-th tick, after the setpoint: a ground station's plot, not three more packs
    and sends on every tick)."""
    tb = pos.time_boot_ms
    link.send_named_value_float(tb, "ell_V", float(cmd.v_noise))
    link.send_named_value_float(tb, "ell_e1", float(cmd.e1_m))
    link.send_named_value_float(tb, "ell_e2", float(cmd.e2_m_s))


def touchdown_record(t: float, pos: PositionSample, deck: DeckSample | None, cmd: Command, live: bool,
                     gear_height_m: float) -> dict[str, float] | None:
    """The touchdown for ``run.json`` when the feet (``gear_height_m``) are at the live deck."""
    rel_h = math.inf
    if live and deck is not None:
        rel_h = float(deck.pos_ned_m[2] - pos.pos_ned_m[2])
    if not rel_h <= gear_height_m + 0.02:
        return None
    rel_v = float(deck.vel_ned_m_s[2] - pos.vel_ned_m_s[2]) if deck is not None else math.nan
    out = {"t_s": t, "e1_m": float(cmd.e1_m), "e2_m_s": float(cmd.e2_m_s), "rel_speed_m_s": rel_v,
           "lateral_error_m": float(np.hypot(*cmd.lateral_error_ned_m)), "v_noise": float(cmd.v_noise)}
    q = getattr(deck, "q_ned_to_frd", None)
    if q is not None:  # the deck's tilt as the deck source reports it (issue 13; 0 on the paper's deck)
        roll, pitch, _ = frames.euler_from_quat(np.asarray(q, dtype=float))
        out["deck_roll_deg"], out["deck_pitch_deg"] = math.degrees(float(roll)), math.degrees(float(pitch))
    return out


class OutcomeHost(Protocol):
    """The daemon as ``run.json``'s outcome sees it (read only)."""

    @property
    def logs(self) -> RunLogs | None: ...
    @property
    def link(self) -> CompanionLink: ...
    @property
    def phase(self) -> Phase: ...
    @property
    def phase_reason(self) -> str: ...
    @property
    def stop_reason(self) -> str: ...
    @property
    def exit_code(self) -> ExitCode | None: ...
    @property
    def transitions(self) -> list[tuple[float, str, str, str]]: ...
    @property
    def ticks(self) -> int: ...
    @property
    def tick_errors(self) -> int: ...
    @property
    def attempts(self) -> int: ...
    @property
    def touchdown(self) -> dict[str, float] | None: ...
    @property
    def thrust_map(self) -> ThrustMapping: ...
    @property
    def controller(self) -> LandingController: ...
    @property
    def attraction_s(self) -> float: ...
    @property
    def link_losses(self) -> int: ...
    @property
    def resumes(self) -> int: ...
    @property
    def setpoint_timeout(self) -> dict[str, Any]: ...
    @property
    def offboard_loss(self) -> dict[str, Any]: ...
    @property
    def health_reports(self) -> int: ...


def record_outcome(d: OutcomeHost) -> None:
    """``run.json`` at the end: the outcome, the counters, and what the set-up left in place."""
    if d.logs is None:
        return
    d.logs.record_run(
        ended_wall=time.time(), phase=d.phase.value, reason=d.phase_reason, stop_reason=d.stop_reason,
        exit_code=int(d.exit_code or 0), transitions=d.transitions, ticks=d.ticks,
        tick_errors=d.tick_errors, attempts=d.attempts, touchdown=d.touchdown,
        autopilot=d.thrust_map.kind.value, hover_thrust=d.thrust_map.hover_thrust,
        hover_source=d.thrust_map.hover_source, controller=d.controller.counters.as_dict(),
        link=d.link.health(), attraction_time_s=d.attraction_s, rx_bad=d.link.rx_bad(),
        rejections=d.link.rejections(), rx_ignored=d.link.ignored_input(), link_losses=d.link_losses, resumes=d.resumes,
        setpoint_timeout=d.setpoint_timeout, offboard_loss=d.offboard_loss,
        health_reports=d.health_reports)


class HealthReport:
    """The periodic health report: :meth:`due` at every loop pass, :meth:`send` when it is."""

    def __init__(self) -> None:
        self.next_wall: float | None = None
        self.last: dict[str, int] = {}
        self.reports = 0

    def due(self, now: float, period_s: float) -> bool:
        """Every ``period_s`` of wall time, the first one period after the first call."""
        if self.next_wall is None:
            self.next_wall = now + period_s
            return False
        if now < self.next_wall:
            return False
        self.next_wall = now + period_s
        self.reports += 1
        return True

    def send(self, link: CompanionLink, logs: RunLogs | None, state: dict[str, Any]) -> None:
        """NAMED_VALUE_INT ``rx_bad`` (the total of bad input), and when it grew a STATUSTEXT
        ``rx_bad +N: <kind> <count> ...`` and a log line with every kind; ``run.json`` is
        rewritten with the counters (``health``: ``state``, then the link's). Ignored input
        (``rx_ignored``: ids outside the dialect, other systems' traffic, ...) is only recorded
        in ``run.json``: it is no reason to warn the autopilot."""
        rej = link.rejections()
        total = sum(rej.values())
        pos = link.position
        link.send_named_value_int(pos.time_boot_ms if pos is not None else 0, "rx_bad", total)
        new = {k: v - self.last.get(k, 0) for k, v in rej.items() if v > self.last.get(k, 0)}
        self.last = dict(rej)
        if new:
            kinds = sorted(new.items(), key=lambda kv: (-kv[1], kv[0]))
            link.send_statustext(f"rx_bad +{sum(new.values())}: " + " ".join(f"{k} {v}" for k, v in kinds),
                                 MAV_SEVERITY_WARNING)
            log.warning("health: rx_bad %d (+%d since the last report): %s", total, sum(new.values()),
                        ", ".join(f"{k} {v}" for k, v in sorted(rej.items())))
        if logs is not None:
            logs.record_run(health={**state, "rx_bad": total, "rejections": rej,
                                    "rx_ignored": link.ignored_input(), "link": link.health()})
            if logs.tlog is not None:
                logs.tlog.flush()
