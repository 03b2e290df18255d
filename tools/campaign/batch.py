"""One batch, in this process: B landings as one :class:`sitl_bridge.world.World` (``batch=B``,
1 kHz physics) flown by one controller (``batch_shape=(B,)``) through
:class:`tools.campaign.sequencer.BatchLanding`, with no sockets in between.

Every control tick (the profile's ``control_rate_hz``, 50 Hz) the controller sees
``World.measured_vehicle()`` and ``World.measured_deck()`` (what the server sends as
LOCAL_POSITION_NED / ATTITUDE_QUATERNION and the ship's ODOMETRY), its command goes through the
persona's thrust mapping (:class:`tools.campaign.thrust.PersonaThrust`), and the world advances one
control period holding that setpoint (the server's lockstep). The figures are
:func:`tools.landing_metrics.compute_metrics` on the tick-rate truth
(:class:`tools.campaign.history.TickHistory`), the same function ``ship-landing`` uses on a run
directory.

With a ship underway (``BatchTask.ship`` not ``paper``; :mod:`tools.campaign.ship`) the vehicles
start with the ship's mean velocity, the measurement carries the deck's attitude and the pad's
acceleration as the profile's deck source gives them, the state machine gets the deck limits per
member, the truth is taken against the moving pad, and each row gains the ship's columns.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.constants import KNOT_M_S
from companion.control.baseline import PIDGains, make_controller
from companion.control.law import Measurement
from companion.deck_source import DeckTiltMonitor, VelocityDerivative, deck_limits_reasons
from companion.gainfile import GainSet, load_gain_file
from companion.params import load_vehicle
from companion.profile import load_profile
from tools.campaign.history import TickHistory
from tools.campaign.sequencer import BatchLanding
from tools.campaign.ship import (
    keep_live_deck,
    ship_metrics,
    ship_row_values,
    wave_heading_deg,
    wave_off_causes,
)
from tools.campaign.spec import BatchTask, CampaignError, resolve_gain_file
from tools.campaign.thrust import PersonaThrust
from tools.landing_metrics import (
    METRIC_KEYS,
    TRACK,
    Bounds,
    ContactSummary,
    LandingSeries,
    compute_metrics,
)

if TYPE_CHECKING:
    from companion.profile import LandingProfile
    from sitl_bridge.sea import SeaState
    from sitl_bridge.world_outputs import DeckMeasurement

PROGRESS_TICKS = 250
"""Ticks between two progress reports of a batch."""


def _sea_and_wind(sea: str, wind_kt: float | None) -> tuple[SeaState, float]:
    from sitl_bridge.sea import paper_sea, sea_state

    if sea == "paper":
        s = paper_sea()
        w = 15.4 if wind_kt is None else wind_kt * KNOT_M_S
    else:
        s = sea_state(int(sea))
        w = s.wind_m_s if wind_kt is None else wind_kt * KNOT_M_S
    return s, float(w)


def run_batch(task: BatchTask, progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fly one batch; returns ``{"rows": [dict per landing], "stats": {...}, "series": ... (optional)}``.

    ``progress`` is called with the simulated landing-seconds done since its last call."""
    from sitl_bridge.estimator_error import estimator_error_preset
    from sitl_bridge.world import World, WorldConfig

    wall0 = time.perf_counter()
    vehicle = load_vehicle()
    profile = load_profile(task.profile)
    gains: GainSet = load_gain_file(resolve_gain_file(task.gain_file, task.sea))
    sea, wind_m_s = _sea_and_wind(task.sea, task.wind_kt)
    b = int(task.batch)
    est = task.persona if task.estimator_error == "persona" else task.estimator_error
    world = World(WorldConfig(vehicle=vehicle, sea=sea, deck_mode=task.deck, wind_mean_m_s=wind_m_s,
                              seed=task.world_seed, estimator_error=estimator_error_preset(est),
                              **task.ship_fields()), batch=b)
    pt = PersonaThrust(task.persona, vehicle, hover_thrust_error=task.hover_thrust_error)
    pid = PIDGains(**task.pid) if task.pid else None
    ctrl = make_controller(task.controller, gains, vehicle, profile, pt.thrust_mapping(vehicle.mass_kg), (b,), pid=pid)
    if task.integral == "off" and getattr(ctrl, "integral", None) is not None:
        ctrl.integral = None  # the same K_1, K_2 without the integrator: the paper's law
    seq = BatchLanding(profile, vehicle, ctrl, b)

    n_sub = int(round(world.config.physics_rate_hz / profile.control_rate_hz))
    if abs(n_sub * profile.control_rate_hz - world.config.physics_rate_hz) > 1e-6:
        raise CampaignError(f"control rate {profile.control_rate_hz} Hz does not divide the physics rate "
                            f"{world.config.physics_rate_hz} Hz")
    dt_tick = n_sub * world.dt_s
    n_ticks = int(math.floor(task.horizon_s / dt_tick + 1e-9)) + 1
    underway = task.ship != "paper"
    hist = TickHistory(n_ticks, b, task.keep_series, ship=underway)
    pad_c = world.contact.pad_center_ne_m
    deck = ShipDeck(profile, b) if underway else None
    t_prev: float | None = None
    k = 0
    ctrl_s = 0.0
    seq_s = 0.0
    for k in range(n_ticks):
        t = world.time_s
        mv, md = world.measured_vehicle(), world.measured_deck()
        if deck is None:
            meas = Measurement(mv.pos_ned_m, mv.vel_ned_m_s, mv.q_ned_to_frd, md.pad_pos_ned_m, md.pad_vel_ned_m_s)
        else:  # the deck's attitude and (per the profile) the pad's acceleration, as the daemon's deck source
            meas = Measurement(mv.pos_ned_m, mv.vel_ned_m_s, mv.q_ned_to_frd, md.pad_pos_ned_m, md.pad_vel_ned_m_s,
                               md.q_ned_to_deck, deck.pad_accel(t, md))
        if t_prev is None:
            seq.start(t, meas)
            dt = 0.0
        else:
            dt = min(max(t - t_prev, 0.0), profile.max_tick_dt_s)
        t_prev = t
        c0 = time.perf_counter()
        cm, live = seq.proc.measurement(meas, seq.deck_ok)
        if deck is not None:  # each member's deck attitude and pad acceleration (tools.campaign.ship)
            cm = keep_live_deck(cm, meas, live)
        ref = seq.proc.reference(t, cm)
        cmd = ctrl.update(t, cm, ref)
        c1 = time.perf_counter()
        seq.proc.update_invalid(np.asarray(cmd.finite, dtype=bool), dt)
        seq.proc.update_deck_mean(t, meas.pad_pos_ned_m, seq.deck_ok)  # after the command, as the daemon
        seq.proc.accumulate(t, dt, cm, cmd, live)
        # the truth at this tick (the metrics' input)
        tr, dk = world.truth(), world.deck_truth()
        if deck is None:
            hist.record(k, t, seq.codes, tr, dk, ref, cmd, pad_c)
            limits = None
        else:  # against the moving pad
            hist.record(k, t, seq.codes, tr, dk, ref, cmd, dk.pad_pos_ned_m[:, 0:2])
            hist.record_ship(k, tr, dk, ref, profile.pad_above_deck_m)
            limits = deck.limits(t, md.q_ned_to_deck)
        # the state machine, then the autopilot applies this tick's setpoint (lockstep)
        seq.evaluate(t, meas, world.landed, limits)
        due = seq.disarm_due(t)
        if due.any():
            seq.armed &= ~due
            world.set_armed(seq.armed)
            seq.evaluate(t, meas, world.landed, limits)
        seq_s += time.perf_counter() - c1
        ctrl_s += c1 - c0
        if k == n_ticks - 1 or (not task.full_horizon and seq.finished):
            break
        world.step(pt.inner_setpoint(cmd, seq.armed), n_sub)
        if progress is not None and k % PROGRESS_TICKS == PROGRESS_TICKS - 1:
            progress(PROGRESS_TICKS * dt_tick * b)
    n = k + 1
    events = world.finish()
    series = hist.series(n)
    contacts = ContactSummary.from_events(events, b)
    met = compute_metrics(series, contacts, Bounds.from_gains(gains, profile.attraction_sigma),
                          final_phase=[ph.value for ph in seq.phase], wave_offs=seq.wave_offs)
    ship_cols = _ship_columns(task, profile, series, hist.ship_series(n), contacts, seq) if underway else None
    wall = time.perf_counter() - wall0
    rows = []
    for i in range(b):
        row: dict[str, Any] = {
            "landing": task.first_landing + i, "seed": task.seed, "world_seed": task.world_seed,
            "batch_index": task.batch_index, "member": i, "sea_state": task.sea,
            "wind_kt": wind_m_s / KNOT_M_S, "persona": task.persona, "controller": task.controller,
            "gain_file": task.gain_file, "deck": task.deck, "attempts": int(seq.attempts[i]),
            "sim_time_s": float(series.time_s[-1]),
            "track_mean_e1_m": _track_mean(series.e1_m[:, i], series.phase[:, i]),
            "integral": task.integral if getattr(gains, "k_integral", 0.0) != 0.0 else "none",
            "hover_thrust_error": task.hover_thrust_error, "hover_thrust_param": pt.hover,
            "hover_thrust_true": pt.hover_true,
        }
        for key in METRIC_KEYS:
            v = met[key][i]
            row[key] = v.item() if hasattr(v, "item") else v
        if ship_cols is not None:
            row.update(ship_row_values(ship_cols, i))
        rows.append(row)
    if progress is not None:
        progress(((n - 1) % PROGRESS_TICKS) * dt_tick * b)
    out: dict[str, Any] = {"rows": rows, "stats": {
        "wall_s": wall, "controller_s": ctrl_s, "sequencer_s": seq_s, "ticks": n, "batch": b,
        "simulated_s": float(series.time_s[-1]), "physics_steps": int(world.steps)}}
    if task.keep_series:
        out["series"] = {"time_s": series.time_s, "phase": series.phase, "e1_m": series.e1_m, "e2_m_s": series.e2_m_s,
                         "pitch_rad": series.pitch_rad, "roll_rad": series.roll_rad, **hist.extra_series(n)}
        out["events"] = [e.as_dict() for e in events]
        out["transitions"] = seq.transitions
    return out


def _track_mean(e1_m: np.ndarray, phase: np.ndarray) -> float:
    """The height offset the vehicle flew during the track: the mean of the TRUE heave error e1
    over the TRACK ticks (NaN if none). With a biased estimate or a wrong hover thrust the
    controller's own e1 can average zero while this does not."""
    sel = phase == TRACK
    return float(np.mean(e1_m[sel])) if sel.any() else float("nan")


class ShipDeck:
    """What the batch adds with a ship underway (:mod:`tools.campaign.ship`): the pad's acceleration
    the profile's deck source gives and the deck limits per member, by the daemon's own classes
    (:mod:`companion.deck_source`) at B members."""

    def __init__(self, profile: LandingProfile, batch: int) -> None:
        self.profile = profile
        self.accel = VelocityDerivative(profile.odometry_accel_filter_s, batch) \
            if profile.odometry_accel_filter_s > 0.0 else None
        self.follow_target = profile.deck_source != "odometry"
        self.tilt = DeckTiltMonitor(batch)
        self.limits_on = profile.deck_max_roll_deg > 0.0 or profile.deck_max_pitch_deg > 0.0

    def pad_accel(self, t: float, md: DeckMeasurement) -> np.ndarray | None:
        """ODOMETRY's estimate (None until two samples, as the daemon's), or FOLLOW_TARGET's."""
        if self.accel is not None:
            return self.accel.update_batch(t, md.pad_vel_ned_m_s)
        return md.pad_accel_ned_m_s2 if self.follow_target else None

    def limits(self, t: float, q_ned_to_deck: np.ndarray | None) -> list[str] | None:
        if not self.limits_on or q_ned_to_deck is None:
            return None
        self.tilt.update_batch(t, q_ned_to_deck)
        p = self.profile
        return deck_limits_reasons(self.tilt, t, p.deck_max_roll_deg, p.deck_max_pitch_deg, p.deck_limit_window_s)


def _ship_columns(task: BatchTask, profile: LandingProfile, series: LandingSeries, ship: dict[str, np.ndarray],
                  contacts: ContactSummary, seq: BatchLanding) -> dict[str, Any]:
    """The ship campaign's per-landing columns (:data:`tools.campaign.ship.SHIP_KEYS`)."""
    b = series.batch
    out: dict[str, Any] = {"ship": task.ship, "ship_speed_kn": float(task.ship_speed_kn),
                           "wave_heading": task.wave_heading, "ship_course_deg": float(task.ship_course_deg),
                           "wave_from_deg": task.wave_from_deg}
    out["wave_heading_deg"] = wave_heading_deg(task.wave_heading)
    out.update(ship_metrics(series.time_s, series.phase, series.e1_m, series.lateral_error_m, ship["target_m"],
                            ship["over_pad"], ship["deck_roll_rad"], ship["deck_pitch_rad"], contacts.time_s,
                            profile.deck_max_roll_deg, profile.deck_max_pitch_deg, profile.transfer_settle_s))
    out["deck_max_roll_deg"] = float(profile.deck_max_roll_deg)
    out["deck_max_pitch_deg"] = float(profile.deck_max_pitch_deg)
    out.update(wave_off_causes(seq.transitions, b))
    return out
