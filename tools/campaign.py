"""Monte Carlo landing campaigns: many seeded landings, in-process, vectorised over a batch.

Each batch of B landings is one :class:`sitl_bridge.world.World` (``batch=B``, 1 kHz physics: the
same numeric core the ``sitl-bridge`` process steps for one vehicle) flown by one
:class:`companion.control.law.LandingController` (``batch_shape=(B,)``: the same law the
``companion`` daemon runs with batch shape ``()``), or by the PID baseline
(:mod:`companion.control.baseline`), with no sockets in between:

* every control tick (the profile's ``control_rate_hz``, 50 Hz) the controller sees
  ``World.measured_vehicle()`` and ``World.measured_deck()`` (what the server sends as
  LOCAL_POSITION_NED / ATTITUDE_QUATERNION and the ship's ODOMETRY), its command goes through the
  persona's thrust mapping (:class:`PersonaThrust`: the firmware's own
  ``demand_from_setpoint`` of :mod:`sitl_bridge.personas`, probed once and applied to the batch
  as the affine map it is, with ArduPilot's GUID_OPTIONS bit set as the companion sets it), and the
  world advances one control period holding that setpoint (the server's lockstep);
* the landing procedure is :class:`companion.procedure.LandingProcedure` with batch B (the
  references per phase, contact and ellipsoid timers, climb / wave-off / transfer set-up: the
  very code the daemon runs with B = 1) and :func:`companion.statemachine.transition`, called
  per landing per tick (:class:`BatchLanding`). Only the daemon's link work is left out: the link
  phases (WAIT_LINK, STREAM, ENGAGE) are skipped, a batch starts in CLIMB at t = 0 with the
  vehicles hovering, armed, under the companion's control, the deck data always fresh;
* the figures are :func:`tools.landing_metrics.compute_metrics` on the tick-rate truth, the same
  function ``ship-landing`` uses on a run directory.

Seeds: batch ``j`` of a campaign with seed ``s`` on sea ``n`` flies the world seeded with
``SeedSequence([s, n, j])``; the persona and the controller are not part of the seed, so PX4 and
ArduPilot, the invariant-ellipsoid law and the PID baseline meet the same seas, winds and noise.
A landing is identified by (seed, sea, batch, member) and depends on the batch size.

Parallel: a process pool of at most 2 workers (``--workers``), or a Dask cluster
(``--dask tcp://host:port``); progress on stderr. Output: ``landings.csv`` (one row per landing),
``summary.csv`` / ``summary.json`` (per sea state, persona, controller and gain file) and the plots
(``--out DIR``).

    python -m tools.campaign --n 200 --sea-states 3,4,5,6,7 --personas px4,ardupilot --controllers ie,pid
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion import frames
from companion.autopilot import AutopilotKind, profile_for
from companion.constants import KNOT_M_S
from companion.control.baseline import CONTROLLERS, PIDGains, make_controller, tune_pid
from companion.control.law import Command, Measurement
from companion.control.thrust import ThrustMapping, check_hover
from companion.errors import ConfigError
from companion.gainfile import (
    GainSet,
    default_gain_file_path,
    load_gain_file,
    sea_state_gain_file_path,
)
from companion.params import VehicleParams, load_vehicle
from companion.procedure import PHASES, LandingProcedure
from companion.profile import LandingProfile, load_profile
from companion.statemachine import Inputs, Phase, transition
from tools.landing_metrics import (
    METRIC_KEYS,
    PHASE_CODE,
    Bounds,
    ContactSummary,
    LandingSeries,
    compute_metrics,
)

log = logging.getLogger(__name__)

PROG = "campaign"
MAX_WORKERS = 2
PERSONAS = ("px4", "ardupilot")
SEA_CHOICES = ("paper", "3", "4", "5", "6", "7")
ESTIMATOR_ERROR_CHOICES = ("off", "px4", "ardupilot", "persona")

CSV_COLUMNS: tuple[str, ...] = (
    "landing", "seed", "world_seed", "batch_index", "member", "sea_state", "wind_kt", "persona", "controller",
    "gain_file", "deck", *METRIC_KEYS, "attempts", "sim_time_s",
)


class CampaignError(ConfigError):
    """A campaign option is out of range: the message names it and the valid values."""


# ----------------------------------------------------------------------------------------------
# The persona's thrust mapping, on a batch
# ----------------------------------------------------------------------------------------------
class PersonaThrust:
    """SET_ATTITUDE_TARGET -> the world's :class:`InnerSetpoint`, as the persona maps it.

    The persona's own :meth:`demand_from_setpoint` is evaluated on probe setpoints (thrust 0,
    0.25, 0.5, 1, out-of-range values, body rates (1, 2, 3)) after the companion's required
    parameter bits are set (ArduPilot: GUID_OPTIONS |= 8). The mapping it implements is
    ``thrust_n = T_0 + (T_1 - T_0) clip(thrust, 0, 1)``, the angle-boost flag, and a per-axis mask
    on the body-rate feed-forward; the probes verify that form (else :class:`CampaignError`) and
    the batch then uses it without a Python loop. ``hover`` is the persona's hover parameter
    (MPC_THR_HOVER / MOT_THST_HOVER), the value the companion reads over the parameter protocol.
    """

    def __init__(self, kind: str, vehicle: VehicleParams, sysid: int = 1) -> None:
        from sitl_bridge.personas import AttitudeSetpoint, DemandKind, VehicleView, make_persona

        try:
            self.kind = AutopilotKind(kind)
        except ValueError:
            raise CampaignError(f"persona {kind!r}: expected one of {', '.join(PERSONAS)}") from None
        self.profile = ap = profile_for(self.kind)
        self.persona = persona = make_persona(kind, vehicle, sysid)
        for name, bits in ap.required_param_bits:
            persona.params.set(name, float(int(persona.params[name]) | bits))
        self.hover = check_hover(float(persona.params[ap.hover_param]), ap.hover_param)
        self.hover_param = ap.hover_param
        self.type_mask = ap.type_mask
        import dataclasses as _dc

        view_kw: dict[str, Any] = {}
        for f in _dc.fields(VehicleView):  # a vehicle at rest, level (the mapping ignores the view)
            view_kw[f.name] = (np.array([1.0, 0.0, 0.0, 0.0]) if f.name.startswith("q") else
                               0.5 if f.name == "thrust_norm" else np.zeros(3))
        view = VehicleView(**view_kw)

        def probe(thrust: float, rates: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Any:
            sp = AttitudeSetpoint(0, sysid, 1, ap.type_mask, (1.0, 0.0, 0.0, 0.0), *rates, thrust)
            d = persona.demand_from_setpoint(sp, view)
            if d.kind is not DemandKind.ATTITUDE_THRUST:
                raise CampaignError(f"persona {kind}: thrust setpoints give {d.kind.value} demands, expected "
                                    f"attitude + thrust (are the companion's parameter bits set?)")
            return d

        d0, d1 = probe(0.0), probe(1.0)
        self.thrust0_n = float(d0.thrust_n)
        self.thrust_span_n = float(d1.thrust_n) - self.thrust0_n
        self.angle_boost = bool(d1.angle_boost)
        for x in (-0.5, 0.25, 0.5, 1.5):
            want = self.thrust0_n + self.thrust_span_n * min(max(x, 0.0), 1.0)
            got = float(probe(x).thrust_n)
            if abs(got - want) > 1e-9 * max(1.0, abs(want)) or bool(probe(x).angle_boost) != self.angle_boost:
                raise CampaignError(f"persona {kind}: thrust {x} maps to {got} N, not the affine {want} N")
        r = np.asarray(probe(0.5, (1.0, 2.0, 3.0)).body_rate_ff_frd_rad_s, dtype=float) / np.array([1.0, 2.0, 3.0])
        if not np.all(np.isin(np.round(r, 12), (0.0, 1.0))):
            raise CampaignError(f"persona {kind}: body rates map by {r.tolist()}, expected a 0/1 mask")
        self.rate_mask = r

    def thrust_mapping(self, mass_kg: float) -> ThrustMapping:
        """The companion's :class:`ThrustMapping` for this persona (hover read from its parameter)."""
        return ThrustMapping(self.kind, self.hover, float(mass_kg), hover_source=self.hover_param)

    def inner_setpoint(self, cmd: Command, armed: np.ndarray) -> Any:
        """The batch's inner setpoint for the companion's command (disarmed: level, thrust 0)."""
        from sitl_bridge.flight_control import InnerSetpoint

        q = np.asarray(cmd.q_ned_to_frd, dtype=float)
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
        rates = np.asarray(cmd.body_rates_frd_rad_s, dtype=float) * self.rate_mask
        thrust = np.clip(np.asarray(cmd.thrust, dtype=float), 0.0, 1.0)
        thrust_n = np.maximum(self.thrust0_n + self.thrust_span_n * thrust, 0.0)
        if not armed.all():
            yaw = frames.yaw_of(q)
            level = frames.quat_from_euler(np.zeros_like(yaw), np.zeros_like(yaw), yaw)
            q = np.where(armed[:, None], q, level)
            rates = np.where(armed[:, None], rates, 0.0)
            thrust_n = np.where(armed, thrust_n, 0.0)
        b = q.shape[0]
        return InnerSetpoint(np.ascontiguousarray(q), np.ascontiguousarray(rates), np.ascontiguousarray(thrust_n),
                             np.full(b, self.angle_boost))


# ----------------------------------------------------------------------------------------------
# The landing procedure of a batch: companion.procedure, driven without a link
# ----------------------------------------------------------------------------------------------
_CODE_OF = np.array([PHASE_CODE[ph.value] for ph in PHASES], dtype=np.int8)


class BatchLanding:
    """B landings through :class:`companion.procedure.LandingProcedure` (the daemon's own
    procedure, batch B) and :func:`companion.statemachine.transition` per member.

    Only what the daemon does on its link is replaced: the link phases are skipped (the batch
    starts in CLIMB), the link inputs of :class:`companion.statemachine.Inputs` are constants
    (link up, streamed, engaged, the deck data always fresh), arming is the world's.
    """

    def __init__(self, profile: LandingProfile, vehicle: VehicleParams, controller: Any, batch: int) -> None:
        self.p = profile
        self.ctrl = controller
        self.b = b = int(batch)
        self.proc = LandingProcedure(profile, vehicle, b, Phase.CLIMB)
        self.deck_ok = np.ones(b, dtype=bool)
        self.phase_t0 = np.zeros(b)
        self.armed = np.ones(b, dtype=bool)
        self.transitions: list[tuple[float, int, str, str, str]] = []

    @property
    def phase(self) -> list[Phase]:
        return self.proc.phase

    @property
    def codes(self) -> np.ndarray:
        """Phases as :data:`tools.landing_metrics.PHASE_CODE`."""
        return _CODE_OF[self.proc.codes]

    @property
    def attempts(self) -> np.ndarray:
        return self.proc.attempts

    @property
    def wave_offs(self) -> np.ndarray:
        return self.proc.wave_offs

    def start(self, t: float, meas: Measurement) -> None:
        """The vehicles hover under the companion's control: reset the law, enter CLIMB."""
        self.proc.hold_yaw(meas.q_ned_to_frd)
        self.ctrl.reset(meas.q_ned_to_frd)
        self.proc.update_deck_mean(t, meas.pad_pos_ned_m, self.deck_ok)
        for i in range(self.b):
            self._enter(i, Phase.CLIMB, "start (in-process: link, stream and engage skipped)", t, meas)

    def evaluate(self, t: float, meas: Measurement, landed: np.ndarray) -> None:
        """The state machine for every member not yet terminal (bounded chain of transitions)."""
        p = self.p
        for i in range(self.b):
            ph = self.proc.phase[i]
            if ph.terminal:
                continue
            for _ in range(3):
                inp = Inputs(phase_time_s=t - self.phase_t0[i], deck_age_s=0.0, streamed_s=p.stream_before_engage_s,
                             engaged=True, armed=bool(self.armed[i]), landed=bool(landed[i]),
                             **self.proc.inputs(i, t))
                nxt, reason = transition(ph, inp, p)
                if nxt is ph:
                    break
                self._enter(i, nxt, reason, t, meas)
                ph = nxt

    def _enter(self, i: int, phase: Phase, reason: str, t: float, meas: Measurement) -> None:
        old = self.proc.phase[i]
        self.phase_t0[i] = t
        self.transitions.append((t, i, old.value, phase.value, reason))
        self.proc.enter(i, phase, t, meas, bool(self.deck_ok[i]), self.ctrl)

    def disarm_due(self, t: float) -> np.ndarray:
        """Members that have idled ``touchdown_idle_s`` in TOUCHDOWN (the daemon's disarm command)."""
        td = self.proc.in_phase(Phase.TOUCHDOWN)
        return td & (t - self.phase_t0 >= self.p.touchdown_idle_s) & self.armed

    @property
    def finished(self) -> bool:
        """Every member is terminal or holding (no retries left)."""
        return all(ph.terminal or ph is Phase.HOLD for ph in self.proc.phase)


# ----------------------------------------------------------------------------------------------
# One batch
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BatchTask:
    """One batch of landings (picklable: it travels to the workers)."""

    seed: int
    sea: str
    """``paper`` (the fully developed 30 kt sea) or a WMO code ``3``..``7``."""
    persona: str
    controller: str
    gain_file: str
    batch: int
    batch_index: int = 0
    first_landing: int = 0
    horizon_s: float = 130.0
    full_horizon: bool = False
    """Simulate the whole horizon even when every landing has ended (the benchmark)."""
    deck: str = "sines"
    wind_kt: float | None = None
    pid: dict[str, float] | None = None
    keep_series: bool = False
    estimator_error: str = "off"
    """The autopilot's estimator error: ``off``, ``px4``, ``ardupilot`` or ``persona`` (the
    batch's persona's own defaults, :mod:`sitl_bridge.estimator_error`)."""

    @property
    def world_seed(self) -> int:
        sea_key = 0 if self.sea == "paper" else int(self.sea)
        return int(np.random.SeedSequence([int(self.seed), sea_key, int(self.batch_index)]).generate_state(1)[0])


def resolve_gain_file(spec: str, sea: str) -> Path:
    """``paper`` -> gains/paper_ss6.yaml, ``matched`` -> gains/files/ssN.yaml of the sea, else a path."""
    if spec == "paper":
        return default_gain_file_path()
    if spec == "matched":
        return default_gain_file_path() if sea == "paper" else sea_state_gain_file_path(int(sea))
    return Path(spec)


def _sea_and_wind(sea: str, wind_kt: float | None) -> tuple[Any, float]:
    from sitl_bridge.sea import paper_sea, sea_state

    if sea == "paper":
        s = paper_sea()
        w = 15.4 if wind_kt is None else wind_kt * KNOT_M_S
    else:
        s = sea_state(int(sea))
        w = s.wind_m_s if wind_kt is None else wind_kt * KNOT_M_S
    return s, float(w)


def run_batch(task: BatchTask, progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fly one batch; returns ``{"rows": [dict per landing], "stats": {...}, "series": ... (optional)}``."""
    from sitl_bridge.estimator_error import estimator_error_preset
    from sitl_bridge.flight_control import InnerSetpoint  # noqa: F401 - the setpoint type of World.step
    from sitl_bridge.world import World, WorldConfig

    wall0 = time.perf_counter()
    vehicle = load_vehicle()
    profile = load_profile()
    gains: GainSet = load_gain_file(resolve_gain_file(task.gain_file, task.sea))
    sea, wind_m_s = _sea_and_wind(task.sea, task.wind_kt)
    b = int(task.batch)
    est = task.persona if task.estimator_error == "persona" else task.estimator_error
    world = World(WorldConfig(vehicle=vehicle, sea=sea, deck_mode=task.deck, wind_mean_m_s=wind_m_s,
                              seed=task.world_seed, estimator_error=estimator_error_preset(est)), batch=b)
    pt = PersonaThrust(task.persona, vehicle)
    pid = PIDGains(**task.pid) if task.pid else None
    ctrl = make_controller(task.controller, gains, vehicle, profile, pt.thrust_mapping(vehicle.mass_kg), (b,), pid=pid)
    seq = BatchLanding(profile, vehicle, ctrl, b)

    n_sub = int(round(world.config.physics_rate_hz / profile.control_rate_hz))
    if abs(n_sub * profile.control_rate_hz - world.config.physics_rate_hz) > 1e-6:
        raise CampaignError(f"control rate {profile.control_rate_hz} Hz does not divide the physics rate "
                            f"{world.config.physics_rate_hz} Hz")
    dt_tick = n_sub * world.dt_s
    n_ticks = int(math.floor(task.horizon_s / dt_tick + 1e-9)) + 1
    t_hist = np.empty(n_ticks)
    ph_hist = np.empty((n_ticks, b), dtype=np.int8)
    e1_hist = np.empty((n_ticks, b))
    e2_hist = np.empty((n_ticks, b))
    pitch_hist = np.empty((n_ticks, b), dtype=np.float32)
    roll_hist = np.empty((n_ticks, b), dtype=np.float32)
    lat_hist = np.empty((n_ticks, b), dtype=np.float32)
    sat_hist = np.empty((n_ticks, b), dtype=bool)
    extra: dict[str, np.ndarray] = {}
    if task.keep_series:
        for k in ("h_m", "heave_m", "ref_h_m", "thrust_n", "e1_meas_m", "e2_meas_m_s", "x_m", "y_m", "vx_m_s", "vy_m_s", "yaw_rad"):
            extra[k] = np.empty((n_ticks, b))
    pad_c = world.contact.pad_center_ne_m
    t_prev = None
    k = 0
    ctrl_s = 0.0
    seq_s = 0.0
    for k in range(n_ticks):
        t = world.time_s
        mv, md = world.measured_vehicle(), world.measured_deck()
        meas = Measurement(mv.pos_ned_m, mv.vel_ned_m_s, mv.q_ned_to_frd, md.pad_pos_ned_m, md.pad_vel_ned_m_s)
        if t_prev is None:
            seq.start(t, meas)
            dt = 0.0
        else:
            dt = min(max(t - t_prev, 0.0), profile.max_tick_dt_s)
        t_prev = t
        c0 = time.perf_counter()
        cm, live = seq.proc.measurement(meas, seq.deck_ok)
        ref = seq.proc.reference(t, cm)
        cmd = ctrl.update(t, cm, ref)
        c1 = time.perf_counter()
        seq.proc.update_invalid(np.asarray(cmd.finite, dtype=bool), dt)
        seq.proc.update_deck_mean(t, meas.pad_pos_ned_m, seq.deck_ok)  # after the command, as the daemon
        seq.proc.accumulate(t, dt, cm, cmd, live)
        # the truth at this tick (the metrics' input)
        tr, dk = world.truth(), world.deck_truth()
        t_hist[k] = t
        ph_hist[k] = seq.codes
        e1_hist[k] = -tr.pos_ned_m[:, 2] - dk.heave_m - ref.height_m
        e2_hist[k] = -tr.vel_ned_m_s[:, 2] - dk.heave_rate_m_s - ref.height_rate_m_s
        roll, pitch, yaw = frames.euler_from_quat(tr.q_ned_to_frd)
        pitch_hist[k] = pitch
        roll_hist[k] = roll
        lat_hist[k] = np.hypot(tr.pos_ned_m[:, 0] - pad_c[:, 0], tr.pos_ned_m[:, 1] - pad_c[:, 1])
        sat_hist[k] = np.asarray(cmd.thrust_saturated, dtype=bool)
        if extra:
            extra["h_m"][k] = -tr.pos_ned_m[:, 2]
            extra["heave_m"][k] = dk.heave_m
            extra["ref_h_m"][k] = ref.height_m
            extra["thrust_n"][k] = cmd.thrust_n
            extra["e1_meas_m"][k] = cmd.e1_m
            extra["e2_meas_m_s"][k] = cmd.e2_m_s
            extra["x_m"][k] = tr.pos_ned_m[:, 0]
            extra["y_m"][k] = tr.pos_ned_m[:, 1]
            extra["vx_m_s"][k] = tr.vel_ned_m_s[:, 0]
            extra["vy_m_s"][k] = tr.vel_ned_m_s[:, 1]
            extra["yaw_rad"][k] = yaw
        # the state machine, then the autopilot applies this tick's setpoint (lockstep)
        seq.evaluate(t, meas, world.landed)
        due = seq.disarm_due(t)
        if due.any():
            seq.armed &= ~due
            world.set_armed(seq.armed)
            seq.evaluate(t, meas, world.landed)
        seq_s += time.perf_counter() - c1
        ctrl_s += c1 - c0
        if k == n_ticks - 1 or (not task.full_horizon and seq.finished):
            break
        world.step(pt.inner_setpoint(cmd, seq.armed), n_sub)
        if progress is not None and k % 250 == 249:
            progress(250 * dt_tick * b)
    n = k + 1
    events = world.finish()
    series = LandingSeries(t_hist[:n], ph_hist[:n], e1_hist[:n], e2_hist[:n], pitch_hist[:n].astype(float),
                           roll_hist[:n].astype(float), lat_hist[:n].astype(float), sat_hist[:n])
    contacts = ContactSummary.from_events(events, b)
    met = compute_metrics(series, contacts, Bounds.from_gains(gains, profile.attraction_sigma),
                          final_phase=[ph.value for ph in seq.phase], wave_offs=seq.wave_offs)
    wall = time.perf_counter() - wall0
    rows = []
    for i in range(b):
        row: dict[str, Any] = {
            "landing": task.first_landing + i, "seed": task.seed, "world_seed": task.world_seed,
            "batch_index": task.batch_index, "member": i, "sea_state": task.sea,
            "wind_kt": wind_m_s / KNOT_M_S, "persona": task.persona, "controller": task.controller,
            "gain_file": task.gain_file, "deck": task.deck, "attempts": int(seq.attempts[i]),
            "sim_time_s": float(series.time_s[-1]),
        }
        for key in METRIC_KEYS:
            v = met[key][i]
            row[key] = v.item() if hasattr(v, "item") else v
        rows.append(row)
    if progress is not None:
        progress(((n - 1) % 250) * dt_tick * b)
    out: dict[str, Any] = {"rows": rows, "stats": {
        "wall_s": wall, "controller_s": ctrl_s, "sequencer_s": seq_s, "ticks": n, "batch": b,
        "simulated_s": float(series.time_s[-1]), "physics_steps": int(world.steps)}}
    if task.keep_series:
        out["series"] = {"time_s": series.time_s, "phase": series.phase, "e1_m": series.e1_m, "e2_m_s": series.e2_m_s,
                         "pitch_rad": series.pitch_rad, "roll_rad": series.roll_rad,
                         **{k2: v2[:n] for k2, v2 in extra.items()}}
        out["events"] = [e.as_dict() for e in events]
        out["transitions"] = seq.transitions
    return out


# ----------------------------------------------------------------------------------------------
# Many batches
# ----------------------------------------------------------------------------------------------
@dataclass
class CampaignSpec:
    """What a campaign flies (validated by :meth:`tasks`)."""

    n: int = 100
    """Landings per (sea state, persona, controller, gain file) cell."""
    seed: int = 0
    seas: Sequence[str] = ("paper",)
    personas: Sequence[str] = ("px4",)
    controllers: Sequence[str] = ("ie",)
    gain_files: Sequence[str] = ("paper",)
    batch: int = 125
    horizon_s: float = 130.0
    full_horizon: bool = False
    deck: str = "sines"
    wind_kt: float | None = None
    pid: dict[str, float] | None = None
    estimator_error: str = "off"

    def tasks(self) -> list[BatchTask]:
        if self.n < 1:
            raise CampaignError(f"--n {self.n}: expected at least 1 landing")
        if self.batch < 1:
            raise CampaignError(f"--batch {self.batch}: expected at least 1")
        if not 10.0 <= self.horizon_s <= 3600.0:
            raise CampaignError(f"--horizon {self.horizon_s}: expected 10..3600 s")
        if self.seed < 0:
            raise CampaignError(f"--seed {self.seed}: expected an integer >= 0")
        for s in self.seas:
            if s not in SEA_CHOICES:
                raise CampaignError(f"sea state {s!r}: expected one of {', '.join(SEA_CHOICES)}")
        for p in self.personas:
            if p not in PERSONAS:
                raise CampaignError(f"persona {p!r}: expected one of {', '.join(PERSONAS)}")
        for c in self.controllers:
            if c not in CONTROLLERS:
                raise CampaignError(f"controller {c!r}: expected one of {', '.join(CONTROLLERS)}")
        if self.deck not in ("sines", "stochastic"):
            raise CampaignError(f"--deck {self.deck!r}: expected sines or stochastic")
        if self.estimator_error not in ESTIMATOR_ERROR_CHOICES:
            raise CampaignError(f"--estimator-error {self.estimator_error!r}: expected one of "
                                f"{', '.join(ESTIMATOR_ERROR_CHOICES)}")
        for gspec in self.gain_files:
            for s in self.seas:
                path = resolve_gain_file(gspec, s)
                load_gain_file(path)  # a bad file fails here, once, with its one-line message
        out: list[BatchTask] = []
        for s in self.seas:
            for gspec in self.gain_files:
                pid = self.pid
                if pid is None and "pid" in self.controllers:
                    g = load_gain_file(resolve_gain_file(gspec, s))
                    pid = tune_pid(float(g.u_max_m_s2)).as_dict()
                for p in self.personas:
                    for c in self.controllers:
                        first = 0
                        j = 0
                        while first < self.n:
                            bsz = min(self.batch, self.n - first)
                            out.append(BatchTask(seed=self.seed, sea=s, persona=p, controller=c, gain_file=gspec,
                                                 batch=bsz, batch_index=j, first_landing=first,
                                                 horizon_s=self.horizon_s, full_horizon=self.full_horizon,
                                                 deck=self.deck, wind_kt=self.wind_kt,
                                                 pid=pid if c == "pid" else None,
                                                 estimator_error=self.estimator_error))
                            first += bsz
                            j += 1
        return out


class Progress:
    """A one-line progress bar on stderr (simulated landing-seconds done of the total)."""

    def __init__(self, total: float, enabled: bool = True, stream: Any = None) -> None:
        self.total = max(float(total), 1e-9)
        self.done = 0.0
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self._last = 0.0

    def add(self, amount: float) -> None:
        self.done = min(self.total, self.done + amount)
        now = time.perf_counter()
        if self.enabled and (now - self._last > 0.5 or self.done >= self.total):
            self._last = now
            frac = self.done / self.total
            bar = "#" * int(30 * frac)
            el = now - self.t0
            eta = el * (1 - frac) / frac if frac > 0 else float("nan")
            self.stream.write(f"\r{PROG} [{bar:<30}] {100 * frac:5.1f} %  {el:6.1f} s  eta {eta:6.1f} s")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _worker(task: BatchTask, queue: Any = None) -> dict[str, Any]:
    cb = None
    if queue is not None:
        def cb(x: float) -> None:
            queue.put(x)
    return run_batch(task, cb)


def run_tasks(tasks: Sequence[BatchTask], workers: int = MAX_WORKERS, dask_address: str | None = None,
              progress: bool = True, dask_client: Any = None) -> list[dict[str, Any]]:
    """Run the batches: in this process (``workers <= 1``), a pool of at most 2 processes, or Dask.

    Results come back in task order."""
    total = sum(t.batch * t.horizon_s for t in tasks)
    bar = Progress(total, progress)
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    try:
        if dask_client is not None or dask_address:
            from distributed import Client, as_completed

            client = dask_client or Client(dask_address, timeout="20s")
            try:
                futs = {client.submit(run_batch, t, pure=False): i for i, t in enumerate(tasks)}
                for fut in as_completed(list(futs)):
                    i = futs[fut]
                    results[i] = fut.result()
                    bar.add(tasks[i].batch * tasks[i].horizon_s)
            finally:
                if dask_client is None:
                    client.close()
        elif workers <= 1 or len(tasks) == 1:
            for i, t in enumerate(tasks):
                before = bar.done
                results[i] = run_batch(t, bar.add)
                bar.add(before + t.batch * t.horizon_s - bar.done)
        else:
            import multiprocessing as mp
            from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

            ctx = mp.get_context("spawn" if sys.platform == "darwin" else "fork")
            with mp.Manager() as mgr:
                q = mgr.Queue()
                with ProcessPoolExecutor(max_workers=min(int(workers), MAX_WORKERS), mp_context=ctx) as ex:
                    pending = {ex.submit(_worker, t, q): i for i, t in enumerate(tasks)}
                    credited = [0.0] * len(tasks)
                    while pending:
                        done, _ = wait(list(pending), timeout=0.5, return_when=FIRST_COMPLETED)
                        while not q.empty():
                            bar.add(q.get_nowait())
                        for fut in done:
                            i = pending.pop(fut)
                            results[i] = fut.result()
                            credited[i] = 1.0
    finally:
        bar.add(total)  # whatever the per-tick reports missed
        bar.close()
    return [r for r in results if r is not None]


# ----------------------------------------------------------------------------------------------
# Outputs
# ----------------------------------------------------------------------------------------------
def _fmt_csv(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    return str(v)


def write_csv(rows: Sequence[dict[str, Any]], path: Path, columns: Sequence[str] = CSV_COLUMNS) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt_csv(r.get(c)) for c in columns])


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of ``landings.csv`` with numbers as floats (empty -> NaN) and text as text."""
    out = []
    with open(path, encoding="utf-8", newline="") as f:
        for row in csv.DictReader(f):
            r: dict[str, Any] = {}
            for k, v in row.items():
                if k in ("sea_state", "persona", "controller", "gain_file", "deck", "final_phase"):
                    r[k] = v
                elif v == "":
                    r[k] = math.nan
                else:
                    try:
                        r[k] = float(v)
                    except ValueError:
                        r[k] = v
            out.append(r)
    return out


def _num(rows: Sequence[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([np.nan if r.get(key) is None else float(r[key]) for r in rows], dtype=float)


def summarize(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (sea state, persona, controller, gain file): counts, rates and impulse percentiles."""
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r["sea_state"]), str(r["persona"]), str(r["controller"]), str(r["gain_file"])), []).append(r)
    out = []
    for (sea, persona, ctrl, gfile), rs in sorted(groups.items()):
        imp = _num(rs, "touchdown_impulse_n_s")
        bound = _num(rs, "impulse_bound_n_s")
        ok = ~np.isnan(imp)
        succ = _num(rs, "success") > 0.5
        within = ok & (imp <= bound)

        def pct(q: float, imp: np.ndarray = imp, ok: np.ndarray = ok) -> float:
            return float(np.percentile(imp[ok], q)) if ok.any() else math.nan

        def mean(key: str, rs: list[dict[str, Any]] = rs) -> float:
            v = _num(rs, key)
            return float(np.nanmean(v)) if np.isfinite(v).any() else math.nan

        out.append({
            "sea_state": sea, "persona": persona, "controller": ctrl, "gain_file": gfile, "landings": len(rs),
            "touched_down": int(ok.sum()), "success_rate": float(succ.mean()),
            "within_bound_rate": float(within.sum() / len(rs)),
            "impulse_median_n_s": pct(50), "impulse_p99_n_s": pct(99), "impulse_max_n_s": float(np.max(imp[ok])) if ok.any() else math.nan,
            "impulse_bound_n_s": float(np.nanmax(bound)) if np.isfinite(bound).any() else math.nan,
            "rel_speed_median_m_s": float(np.nanmedian(_num(rs, "touchdown_rel_speed_m_s"))) if ok.any() else math.nan,
            "deck_strikes": int((_num(rs, "deck_strike") > 0.5).sum()),
            "in_sea": int((_num(rs, "in_sea") > 0.5).sum()),
            "wave_offs": int(np.nansum(_num(rs, "wave_offs"))),
            "landings_with_wave_off": int((_num(rs, "wave_offs") > 0).sum()),
            "unresolved": int(sum(1 for r in rs if str(r.get("final_phase")) in ("WAVE_OFF", "HOLD", "FAILED"))),
            "share_inside_p_noise_mean": mean("share_inside_p_noise"),
            "share_inside_p_noise_min": float(np.nanmin(_num(rs, "share_inside_p_noise"))) if np.isfinite(_num(rs, "share_inside_p_noise")).any() else math.nan,
            "share_inside_p_noise_tight_mean": mean("share_inside_p_noise_tight"),
            "max_abs_e2_m_s_max": float(np.nanmax(_num(rs, "max_abs_e2_m_s"))) if np.isfinite(_num(rs, "max_abs_e2_m_s")).any() else math.nan,
            "thrust_saturation_share_mean": mean("thrust_saturation_share"),
            "lateral_error_at_touchdown_median_m": float(np.nanmedian(_num(rs, "lateral_error_at_touchdown_m"))) if ok.any() else math.nan,
            "mean_pitch_deg_mean": mean("mean_pitch_deg"),
        })
    return out


def plot_campaign(rows: Sequence[dict[str, Any]], out_dir: Path) -> list[Path]:
    """Touchdown impulse distribution per sea state, success rate, wave-offs, share inside P_noise."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    summ = summarize(rows)
    cells = sorted({(s["persona"], s["controller"], s["gain_file"]) for s in summ})
    seas = sorted({str(r["sea_state"]) for r in rows}, key=lambda s: (s != "paper", s))
    paths = []

    fig, ax = plt.subplots(figsize=(9, 4.8))
    width = 0.8 / max(len(cells), 1)
    for j, cell in enumerate(cells):
        data, pos = [], []
        for i, s in enumerate(seas):
            rs = [r for r in rows if (str(r["sea_state"]), r["persona"], r["controller"], r["gain_file"]) == (s, *cell)]
            v = _num(rs, "touchdown_impulse_n_s")
            v = v[np.isfinite(v)]
            if v.size:
                data.append(v)
                pos.append(i + (j - (len(cells) - 1) / 2) * width)
        if data:
            bp = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True, showfliers=True)
            col = f"C{j}"
            for b_ in bp["boxes"]:
                b_.set_facecolor(col)
                b_.set_alpha(0.5)
            ax.plot([], [], color=col, lw=6, alpha=0.5, label="/".join(cell))
    bounds = {s["sea_state"]: s["impulse_bound_n_s"] for s in summ}
    for i, s in enumerate(seas):
        if s in bounds and math.isfinite(bounds[s]):
            ax.hlines(bounds[s], i - 0.45, i + 0.45, colors="k", linestyles="--")
    ax.axhline(0.3, color="r", lw=0.8, ls=":", label="paper: 0.3 N s")
    ax.set_xticks(range(len(seas)), [f"SS {s}" if s != "paper" else "paper SS6 (30 kt)" for s in seas])
    ax.set_ylabel("touchdown impulse (N s)")
    ax.set_title("Touchdown impulse per sea state (dashed: gain file bound)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = out_dir / "impulse_per_sea_state.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    for key, title, fname, ylab in (
        ("success_rate", "Success rate", "success_rate.png", "success rate"),
        ("landings_with_wave_off", "Landings with a wave-off", "wave_offs.png", "landings"),
        ("share_inside_p_noise_mean", "Mean share of samples inside P_noise after the attraction time",
         "share_inside_ellipsoid.png", "share"),
    ):
        fig, ax = plt.subplots(figsize=(8, 4))
        for j, cell in enumerate(cells):
            xs, ys = [], []
            for i, s in enumerate(seas):
                for row in summ:
                    if (row["sea_state"], row["persona"], row["controller"], row["gain_file"]) == (s, *cell):
                        xs.append(i + (j - (len(cells) - 1) / 2) * width)
                        ys.append(row[key])
            ax.bar(xs, ys, width=width * 0.9, label="/".join(cell), color=f"C{j}", alpha=0.7)
        ax.set_xticks(range(len(seas)), [f"SS {s}" if s != "paper" else "paper" for s in seas])
        ax.set_ylabel(ylab)
        ax.set_title(title)
        ax.legend(fontsize=8)
        fig.tight_layout()
        p = out_dir / fname
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    return paths


def write_outputs(results: Sequence[dict[str, Any]], out_dir: Path, plots: bool = True) -> dict[str, Any]:
    rows = [r for res in results for r in res["rows"]]
    write_csv(rows, out_dir / "landings.csv")
    summ = summarize(rows)
    if summ:
        write_csv(summ, out_dir / "summary.csv", list(summ[0].keys()))
    stats = {"wall_s": sum(r["stats"]["wall_s"] for r in results),
             "controller_s": sum(r["stats"]["controller_s"] for r in results),
             "sequencer_s": sum(r["stats"]["sequencer_s"] for r in results),
             "simulated_landing_s": sum(r["stats"]["simulated_s"] * r["stats"]["batch"] for r in results)}
    doc = {"summary": summ, "worker_stats": stats}
    (out_dir / "summary.json").write_text(json.dumps(doc, indent=2, default=float), encoding="utf-8")
    if plots:
        plot_campaign(rows, out_dir)
    return doc


def _csv_list(text: str) -> list[str]:
    return [x.strip() for x in str(text).split(",") if x.strip()]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m tools.campaign", description="Monte Carlo landing campaigns (in-process, vectorised).")
    p.add_argument("--n", type=int, default=100, help="landings per cell (sea state x persona x controller x gain file)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (the seas, winds and noise)")
    p.add_argument("--sea-states", default="paper",
                   help="comma list of 'paper' (the fully developed 30 kt sea, the paper's SS6) and WMO codes 3-7")
    p.add_argument("--personas", default="px4", help="comma list of px4, ardupilot")
    p.add_argument("--controllers", default="ie", help="comma list of ie (invariant ellipsoid), pid (baseline)")
    p.add_argument("--gains", default="paper",
                   help="comma list of gain files: 'paper' (gains/paper_ss6.yaml), 'matched' (gains/files/ssN.yaml), or paths")
    p.add_argument("--batch", type=int, default=125, help="landings per vectorised batch")
    p.add_argument("--workers", type=int, default=MAX_WORKERS, help=f"worker processes (at most {MAX_WORKERS}; 1: in this process)")
    p.add_argument("--dask", default=None, metavar="tcp://HOST:PORT", help="run the batches on this Dask scheduler")
    p.add_argument("--horizon", type=float, default=130.0, help="simulated time per landing at most (s)")
    p.add_argument("--full-horizon", action="store_true", help="simulate the whole horizon even after every landing ended")
    p.add_argument("--deck", choices=("sines", "stochastic"), default="sines")
    p.add_argument("--wind-kt", type=float, default=None, help="mean wind (kt) (default: 15.4 m/s for 'paper', the sea state's own otherwise)")
    p.add_argument("--out", default=None, help="output directory (default ./runs/campaign-<time>)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--estimator-error", choices=ESTIMATOR_ERROR_CHOICES, default="off",
                   help="the autopilot's estimator error (sitl_bridge.estimator_error): off, the px4 or "
                        "ardupilot defaults, or persona (each cell's persona's own)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """0: done (every landing a success), 1: some landing failed, 2: bad input."""
    try:
        a = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if a.workers < 1 or a.workers > MAX_WORKERS:
        print(f"{PROG}: error: --workers {a.workers}: expected 1..{MAX_WORKERS}", file=sys.stderr)
        return 2
    spec = CampaignSpec(n=a.n, seed=a.seed, seas=_csv_list(a.sea_states), personas=_csv_list(a.personas),
                        controllers=_csv_list(a.controllers), gain_files=_csv_list(a.gains), batch=a.batch,
                        horizon_s=a.horizon, full_horizon=a.full_horizon, deck=a.deck, wind_kt=a.wind_kt,
                        estimator_error=a.estimator_error)
    try:
        tasks = spec.tasks()
    except (ConfigError, OSError, ValueError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    out = Path(a.out) if a.out else Path("runs") / time.strftime("campaign-%Y%m%d-%H%M%S")
    t0 = time.perf_counter()
    try:
        results = run_tasks(tasks, a.workers, a.dask, progress=not a.quiet)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    doc = write_outputs(results, out, plots=not a.no_plots)
    doc["wall_s"] = wall
    doc["estimator_error"] = a.estimator_error
    (out / "summary.json").write_text(json.dumps(doc, indent=2, default=float), encoding="utf-8")
    n_land = sum(len(r["rows"]) for r in results)
    print(f"{n_land} landings in {wall:.1f} s ({n_land / wall:.2f} landings/s) -> {out}")
    cols = ("sea_state", "persona", "controller", "gain_file", "landings", "success_rate", "impulse_median_n_s",
            "impulse_p99_n_s", "impulse_max_n_s", "impulse_bound_n_s", "landings_with_wave_off", "deck_strikes",
            "share_inside_p_noise_mean")
    print("  ".join(cols))
    for s in doc["summary"]:
        print("  ".join(f"{s[c]:.4g}" if isinstance(s[c], float) else str(s[c]) for c in cols))
    all_ok = all(s["success_rate"] >= 1.0 for s in doc["summary"])
    return 0 if all_ok else 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
