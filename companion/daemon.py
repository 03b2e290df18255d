"""The companion daemon: the landing's tick loop on the telemetry's clock.

One control tick per LOCAL_POSITION_NED from the autopilot (``docs/mavlink.md``): the tick
reads the latest ATTITUDE_QUATERNION and deck ODOMETRY, computes the phase's reference, runs
:class:`companion.control.law.LandingController`, answers with one SET_ATTITUDE_TARGET whose
``time_boot_ms`` echoes the telemetry's (the simulator's lockstep waits for it), publishes
NAMED_VALUE_FLOAT ``ell_V``, ``ell_e1``, ``ell_e2``, evaluates the state machine
(:func:`companion.statemachine.transition`) and writes a row of ``ticks.csv``.

Between ticks the loop waits on the sockets (select, at most 50 ms), services the link
(heartbeat, command and parameter retries) and steps the current task (setup, engage, disarm),
each a generator that yields to the loop, so nothing ever blocks the ticks. Every wait has a
deadline. A bad packet is rejected and counted by :mod:`companion.link`; an exception inside a
tick is logged and counted and the last setpoint is repeated: the loop never dies on input.

Faults (``docs/safety.md``): each loop iteration reads input for at most the profile's
``rx_budget_ms`` before it ticks, so a flood cannot stall the ticks; every rejected input is
counted (:meth:`companion.link.CompanionLink.rejections`) and reported every
``health_period_s`` (NAMED_VALUE_INT ``rx_bad``, a STATUSTEXT and a log line when it grew, and
``run.json`` rewritten, so that a crash leaves the counters). An autopilot-link outage in flight
(no message for ``heartbeat_timeout_s``, or a telemetry gap above ``link_gap_s``) enters
LINK_LOST: no setpoint goes out, the autopilot's own failsafe has the vehicle; when the link is
back the companion resumes (STREAM, ENGAGE, CLIMB) or leaves the vehicle in the autopilot's
hold mode, as the profile's ``on_link_loss`` says.

Shutdown (:meth:`Daemon.request_stop`, called from SIGINT / SIGTERM handlers, or the end of the
landing): if the companion is flying the vehicle it sends the safe setpoint (level at the held
heading, hover thrust) and asks the autopilot for its hold mode (bounded wait for the ACK), then
records the outcome and flushes and closes every log.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from companion import frames
from companion.autopilot import (
    TYPE_MASK_IGNORE_BODY_RATES,
    AutopilotKind,
    AutopilotProfile,
    profile_for,
)
from companion.control.baseline import make_controller
from companion.control.law import Command, LandingController, Measurement, Reference
from companion.control.thrust import HOVER_MAX, HOVER_MIN, ThrustMapping
from companion.link import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
    MSG_ID,
    CompanionLink,
    PositionSample,
    TxState,
)
from companion.logs import RunLogs
from companion.procedure import LandingProcedure
from companion.statemachine import Inputs, Phase, severity_of, transition

log = logging.getLogger(__name__)

FORCE_DISARM_MAGIC = 21196


TIME_SOURCES = ("wall", "telemetry")
"""Values of :attr:`DaemonConfig.time_source` (``companion --time-source``)."""

WALL_GUARD_FACTOR = 10.0
"""With ``time_source: telemetry`` a wait of d seconds also ends after d times this factor of
wall time (a simulator that stands still must not hold the daemon forever); lockstep runs
faster than real time, so the guard never decides a seeded run."""


class ExitCode(IntEnum):
    """Exit status of ``companion`` (documented in ``companion --help``)."""

    LANDED = 0
    ERROR = 1
    USAGE = 2
    LINK = 3
    ABORTED = 4


@dataclass
class DaemonConfig:
    """What the daemon flies with: the three validated files and the start-up options."""

    profile: Any
    """:class:`companion.profile.LandingProfile`."""
    vehicle: Any
    """:class:`companion.params.VehicleParams`."""
    gains: Any
    """:class:`companion.gainfile.GainSet`."""
    link_timeout_s: float = 10.0
    """Deadline for the autopilot's first HEARTBEAT (wall clock)."""
    forced_kind: AutopilotKind | None = None
    controller: str = "ie"
    """Altitude law (:data:`companion.control.baseline.CONTROLLERS`): ``ie`` the invariant-ellipsoid
    law of the gain file, ``pid`` the PID baseline tuned at the gain file's ``u_max``."""
    identity: dict[str, Any] = field(default_factory=dict)
    """Extra items for ``run.json`` (files and their hashes, options)."""
    time_source: str = "wall"
    """What the daemon's decisions wait on (:data:`TIME_SOURCES`). ``wall``: a real autopilot;
    the set-up and engage waits run on the faster of the wall and the telemetry clock, and the
    set-up task advances at every loop pass. ``telemetry``: a lockstep simulator; every decision
    is taken at a frame (a LOCAL_POSITION_NED tick), before that frame's setpoint, and the waits
    run on the telemetry clock, so a seeded landing is the same however the CPUs are loaded
    (the wall clock stays a guard: :data:`WALL_GUARD_FACTOR`, and the link-loss rules)."""

    def __post_init__(self) -> None:
        if self.time_source not in TIME_SOURCES:
            raise ValueError(f"time_source {self.time_source!r}: expected one of {', '.join(TIME_SOURCES)}")


@dataclass
class _PhaseTimes:
    phase_start_tel_s: float = 0.0
    phase_start_wall_s: float = 0.0


Task = Generator[None, None, None]


class Daemon:
    """The landing loop. ``link`` is a :class:`companion.link.CompanionLink` on injected
    transports; ``logs`` a :class:`companion.logs.RunLogs` (opened by the caller, or None)."""

    def __init__(self, config: DaemonConfig, link: CompanionLink, logs: RunLogs | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.cfg = config
        self.profile = config.profile
        self.link = link
        self.logs = logs
        self.clock = clock
        self.phase_reason = "start"
        self.transitions: list[tuple[float, str, str, str]] = []
        self.exit_code: ExitCode | None = None
        self.stop_reason = ""
        self._stop_requested = False
        self._last_eval_wall = -math.inf
        self._frame_driven = config.time_source == "telemetry"
        self._first_hb_tel: float | None = None
        self._times = _PhaseTimes()
        self._start_wall: float | None = None
        self._first_hb_wall: float | None = None
        self._task: Task | None = None
        self._task_name = ""
        self.setup_done = False
        self.setup_error = ""
        self.setpoint_timeout: dict[str, Any] = {}
        self.offboard_loss: dict[str, Any] = {}
        self.engage_error = ""
        self.disarm_error = ""
        self.ap_profile: AutopilotProfile | None = None
        kind = config.forced_kind or AutopilotKind.PX4
        self.thrust_map = self._thrust_mapping(kind, None, "fallback")
        self.controller: LandingController = make_controller(config.controller, config.gains, config.vehicle,
                                                             config.profile, self.thrust_map)
        self._last_cmd: Command | None = None
        self._last_ref: Reference | None = None
        self._last_setpoint: tuple[list[float], list[float], float, int] | None = None
        self.ticks = 0
        self.tick_errors = 0
        # the landing procedure (references, timers, phase-entry set-up): companion.procedure,
        # the same code the campaign runs on a batch; B = 1 here, and it holds the phase
        self.proc = LandingProcedure(config.profile, config.vehicle, 1, Phase.WAIT_LINK)
        self._stream_t0: float | None = None
        # accumulators on the telemetry clock
        self._t_prev: float | None = None
        self.last_e: tuple[float, float] = (math.nan, math.nan)
        self.touchdown: dict[str, float] | None = None
        # faults: the telemetry gap of the latest tick, the autopilot's HEARTBEAT as of the latest
        # tick (mode and arming are judged at ticks, after the gap check), LINK_LOST bookkeeping
        self._gap_s = 0.0
        self._tick_hb: Any = None
        self._link_back_tel_s: float | None = None
        self._lost_wall_s: float | None = None
        self.link_losses = 0
        self.resumes = 0
        self._hold_tx: Any = None
        # health report
        self._next_health_wall: float | None = None
        self._health_last: dict[str, int] = {}
        self.health_reports = 0

    @property
    def phase(self) -> Phase:
        """The current phase (held by the landing procedure)."""
        return self.proc.phase[0]

    @phase.setter
    def phase(self, value: Phase) -> None:
        self.proc.set_phase(0, value)

    @property
    def attempts(self) -> int:
        """Landing attempts so far (CLIMB entries)."""
        return int(self.proc.attempts[0])

    @property
    def _yaw_hold(self) -> float | None:
        y = float(self.proc.yaw_hold[0])
        return None if math.isnan(y) else y

    @property
    def _attraction_s(self) -> float:
        return float(self.proc.attraction_s[0])

    # ------------------------------------------------------------------------------------------
    # configuration

    def _thrust_mapping(self, kind: AutopilotKind, hover: float | None, source: str) -> ThrustMapping:
        if hover is None or not (HOVER_MIN <= hover <= HOVER_MAX):
            fb = self.profile.hover_thrust_fallback
            hover = fb if fb > 0.0 else self.cfg.vehicle.hover_thrust_norm
            source = "fallback"
        return ThrustMapping(kind, float(hover), float(self.cfg.vehicle.mass_kg), source)

    def _configure(self, kind: AutopilotKind, hover: float | None, source: str) -> None:
        """(Re)build the thrust mapping and the controller, keeping the wind estimate."""
        self.ap_profile = profile_for(kind)
        self.thrust_map = self._thrust_mapping(kind, hover, source)
        old = self.controller.state
        self.controller = make_controller(self.cfg.controller, self.cfg.gains, self.cfg.vehicle, self.profile,
                                          self.thrust_map)
        self.controller.state = old
        log.info("autopilot %s, hover thrust %.3f (%s)", kind.value, self.thrust_map.hover_thrust, self.thrust_map.hover_source)

    # ------------------------------------------------------------------------------------------
    # the loop

    def request_stop(self, reason: str = "stop requested") -> None:
        """Ask the loop to stop at its next iteration (safe from a signal handler)."""
        self._stop_requested = True
        if not self.stop_reason:
            self.stop_reason = reason

    def run(self, max_wall_s: float | None = None) -> ExitCode:
        """Fly until DONE / FAILED, a stop request or ``max_wall_s``; then shut down cleanly."""
        self._start_wall = self.clock()
        self._times = _PhaseTimes(0.0, self._start_wall)
        self._record_identity()
        try:
            while not self.phase.terminal and not self._stop_requested:
                if max_wall_s is not None and self.clock() - self._start_wall > max_wall_s:
                    self.request_stop(f"wall-clock limit {max_wall_s:g} s")
                    break
                self.step()
        finally:
            self.shutdown()
        return self.exit_code if self.exit_code is not None else ExitCode.ERROR

    def step(self, wait_s: float = 0.05) -> None:
        """One loop iteration: wait for input (bounded), read it for at most ``rx_budget_ms``,
        handle it, service link and task, report health when due."""
        self.link.wait_readable(wait_s)
        ticked = False
        for ev in self.link.poll(self.profile.rx_budget_ms * 1e-3):
            if ev.kind == "position":
                self._tick(ev.sample)
                ticked = True
            elif ev.kind == "heartbeat":
                self._on_first_heartbeat()
        now = self.clock()
        self.link.service(now)
        if not self._frame_driven or self._world_held:
            self._step_task()  # frame-driven: the task advances in the tick (before the setpoint)
        if (self._world_held and self.setup_done and not ticked and self.link.position is not None
                and self.link.attitude is not None):
            # the set-up has finished in the held world: answer its t = 0 frame now (the frame's
            # repetitions are stale to the link, and the world waits for this first setpoint)
            self._tick(self.link.position)
        self._health(now)
        # without a tick, only the wall-clock rules (link loss, deadlines) can fire: evaluate them
        # every 50 ms, not on every datagram (the frame's LOCAL_POSITION_NED may be on its way)
        if not ticked and now - self._last_eval_wall >= 0.05:
            self._evaluate(now, at_tick=False)
        if ticked:
            self._last_eval_wall = now

    # ------------------------------------------------------------------------------------------
    # tasks (generators stepped by the loop)

    def _start_task(self, name: str, task: Task) -> None:
        self._task, self._task_name = task, name

    def _step_task(self) -> None:
        if self._task is None:
            return
        try:
            next(self._task)
        except StopIteration:
            self._task = None
        except Exception as exc:  # noqa: BLE001 - a task bug must not kill the loop
            log.exception("task %s", self._task_name)
            if self._task_name == "setup":
                self.setup_error = f"internal error: {exc}"
            elif self._task_name == "engage":
                self.engage_error = f"internal error: {exc}"
            self._task = None

    @property
    def _world_held(self) -> bool:
        """Frame-driven, before the first setpoint: a lockstep simulator holds its world at t = 0
        (every answer takes effect at t = 0), and the set-up runs there to its end."""
        return self._frame_driven and self._last_setpoint is None

    def _elapsed(self, wall0: float, tel0: float, now: float | None = None) -> float:
        """Time since (wall0, tel0): the larger of the wall and the telemetry clock's, so that the
        task's waits (mode and arming shown in HEARTBEAT, retry back-off, idle before the disarm)
        run on the vehicle's time when a lockstep simulation runs faster than the wall clock, and
        on the wall clock when the telemetry stands still. ``time_source: telemetry``: the
        telemetry clock's, the wall clock only as the guard (:data:`WALL_GUARD_FACTOR`); while the
        simulator holds its world at t = 0, the wall clock's (the only one that runs)."""
        wall = (self.clock() if now is None else now) - wall0
        if not self.link.position or self._world_held:
            return wall
        tel = self.link.telemetry_s - tel0
        if self._frame_driven:
            return max(tel, wall / WALL_GUARD_FACTOR)
        return max(wall, tel)

    def _wait_tx(self, tx) -> Task:  # noqa: ANN001
        while not tx.done:
            yield

    def _setup_task(self) -> Task:
        kind = self.link.kind
        if kind is None:
            hb = self.link.heartbeat
            self.setup_error = (f"unknown autopilot (HEARTBEAT.autopilot = {hb.autopilot if hb else '?'}): "
                                "use --autopilot-type px4 or ardupilot")
            return
        self._configure(kind, None, "fallback")
        p = self.profile
        txs = [self.link.set_message_interval(MSG_ID["LOCAL_POSITION_NED"], p.control_rate_hz),
               self.link.set_message_interval(MSG_ID["ATTITUDE_QUATERNION"], p.control_rate_hz),
               self.link.set_message_interval(MSG_ID["EXTENDED_SYS_STATE"], p.status_rate_hz)]
        for tx in txs:
            yield from self._wait_tx(tx)
            if not tx.ok:
                log.warning("%s: %s (continuing with the autopilot's default rate)", tx.label, tx.error)
        ap = profile_for(kind)
        ptx = self.link.read_param(ap.hover_param)
        yield from self._wait_tx(ptx)
        if ptx.ok and ptx.result is not None and HOVER_MIN <= ptx.result <= HOVER_MAX:
            self._configure(kind, ptx.result, ap.hover_param)
        else:
            why = ptx.error or f"value {ptx.result!r} outside {HOVER_MIN}-{HOVER_MAX}"
            log.warning("hover thrust %s not read (%s): using the fallback %.3f", ap.hover_param, why,
                        self.thrust_map.hover_thrust)
        for name, bits in ap.required_param_bits:
            rtx = self.link.read_param(name)
            yield from self._wait_tx(rtx)
            if not rtx.ok or rtx.result is None:
                self.setup_error = f"cannot read {name}: {rtx.error}"
                return
            want = int(rtx.result) | int(bits)
            if want != int(rtx.result):
                stx = self.link.set_param(name, float(want), rtx.result_type or 9)
                yield from self._wait_tx(stx)
                if not stx.ok:
                    self.setup_error = (f"cannot set {name} = {want} (bit {bits}: thrust, not climb rate): "
                                        f"{stx.error}")
                    return
            log.info("%s = %d verified", name, want)
        yield from self._set_setpoint_timeout(ap)
        yield from self._set_offboard_loss_action(ap)
        self.setup_done = True
        if self.logs is not None:  # at once: a companion killed later still leaves what it set up
            self.logs.record_run(setpoint_timeout=self.setpoint_timeout, offboard_loss=self.offboard_loss)
        self.link.send_statustext("companion: setup done", MAV_SEVERITY_INFO)

    def _ensure_param(self, name: str, want: float) -> Generator[None, None, dict[str, Any]]:
        """Read ``name``; if it is not ``want``, set it and verify the read-back. Returns the
        record for ``run.json``: ``{"param", "value", "state"}`` (not fatal: a refusal is logged)."""
        rtx = self.link.read_param(name)
        yield from self._wait_tx(rtx)
        if not rtx.ok or rtx.result is None:
            log.warning("%s not read (%s): the autopilot keeps its own value", name, rtx.error)
            return {"param": name, "value": None, "state": f"not read: {rtx.error}"}
        have = rtx.result
        if math.isclose(have, want, rel_tol=1e-6, abs_tol=1e-6):
            return {"param": name, "value": have, "state": "verified"}
        stx = self.link.set_param(name, want, rtx.result_type or 9)
        yield from self._wait_tx(stx)
        if stx.ok:
            log.info("%s = %g set and verified (was %g)", name, want, have)
            return {"param": name, "value": want, "state": "set and verified"}
        log.warning("%s not set to %g (%s): the autopilot keeps %g", name, want, stx.error, have)
        return {"param": name, "value": have, "state": f"not set: {stx.error}"}

    def _set_setpoint_timeout(self, ap: AutopilotProfile) -> Task:
        """Set and verify the autopilot's setpoint timeout (PX4 COM_OF_LOSS_T, ArduPilot
        GUID_TIMEOUT) to the profile's value: how long a link outage leaves the vehicle on the
        last setpoint (ArduPilot's default 3 s of the last thrust can reach a heaving deck). Not
        fatal: a refusal is logged and recorded (``run.json``: ``setpoint_timeout``)."""
        name, want = ap.setpoint_timeout_param, float(self.profile.autopilot_setpoint_timeout_s)
        if not name or want <= 0.0:
            self.setpoint_timeout = {"param": name, "value": None, "state": "left to the autopilot"}
            return
        self.setpoint_timeout = yield from self._ensure_param(name, want)

    def _set_offboard_loss_action(self, ap: AutopilotProfile) -> Task:
        """``offboard_loss_action: return``: set and verify the stack's return failsafe
        (:attr:`companion.autopilot.AutopilotProfile.return_failsafe_params`), so that a companion
        that dies or loses its link leaves the vehicle climbing clear of the deck. Not fatal;
        recorded in ``run.json`` (``offboard_loss``) and warned about when not in place."""
        if self.profile.offboard_loss_action != "return":
            self.offboard_loss = {"action": "left to the autopilot", "params": []}
            return
        if not ap.return_failsafe_params:
            self.offboard_loss = {"action": "none on this stack (levels at zero climb rate)", "params": []}
            return
        records = []
        for name, want in ap.return_failsafe_params:
            records.append((yield from self._ensure_param(name, want)))
        ok = all(r["state"] in ("verified", "set and verified") for r in records)
        self.offboard_loss = {"action": "return" if ok else "return (incomplete)", "params": records}
        if not ok:
            log.warning("the offboard-loss failsafe is not fully in place: %s",
                        "; ".join(f"{r['param']} {r['state']}" for r in records if "verified" not in r["state"]))

    def _engage_task(self) -> Task:
        ap = self.ap_profile
        assert ap is not None
        p = self.profile
        last_error = ""
        for _attempt in range(1, p.max_engage_attempts + 1):
            hb = self.link.heartbeat
            if hb is None or not ap.is_offboard(hb.custom_mode):
                tx = self.link.command(MAV_CMD_DO_SET_MODE, (1, ap.offboard_mode_param2, 0),
                                       f"DO_SET_MODE {ap.offboard_mode_param2}")
                yield from self._wait_tx(tx)
                if not tx.ok:
                    last_error = tx.error
                    w0, t0 = self.clock(), self.link.telemetry_s
                    while self._elapsed(w0, t0) < 0.5:
                        yield
                    continue
            w0, t0 = self.clock(), self.link.telemetry_s
            while self._elapsed(w0, t0) < p.engage_timeout_s:
                hb = self.link.heartbeat
                if hb is not None and ap.is_offboard(hb.custom_mode):
                    break
                yield
            else:
                last_error = f"HEARTBEAT does not show the mode after {p.engage_timeout_s:g} s"
                continue
            if not self.link.heartbeat.armed:
                tx = self.link.command(MAV_CMD_COMPONENT_ARM_DISARM, (1, 0), "arm")
                yield from self._wait_tx(tx)
                if not tx.ok:
                    last_error = tx.error
                    continue
                w0, t0 = self.clock(), self.link.telemetry_s
                while self._elapsed(w0, t0) < p.engage_timeout_s and not self.link.heartbeat.armed:
                    yield
                if not self.link.heartbeat.armed:
                    last_error = "HEARTBEAT does not show armed"
                    continue
            return
        self.engage_error = f"{last_error} ({p.max_engage_attempts} attempts)"

    def _disarm_task(self) -> Task:
        p = self.profile
        w0, t0 = self.clock(), self.link.telemetry_s
        while self._elapsed(w0, t0) < p.touchdown_idle_s:
            yield
        forced = False
        while True:
            hb = self.link.heartbeat
            if hb is not None and not hb.armed:
                return
            elapsed = self._elapsed(w0, t0)
            if elapsed > 2.0 * p.disarm_timeout_s + p.touchdown_idle_s:
                self.disarm_error = "still armed"
                return
            landed = self.link.landed_state == MAV_LANDED_STATE_ON_GROUND
            if landed or elapsed > p.disarm_timeout_s:
                forced = forced or (elapsed > p.disarm_timeout_s and not landed)
                tx = self.link.command(MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_DISARM_MAGIC if forced else 0),
                                       "disarm" + (" (forced)" if forced else ""))
                yield from self._wait_tx(tx)
                if tx.ok:
                    w1, t1 = self.clock(), self.link.telemetry_s
                    while self._elapsed(w1, t1) < 2.0:
                        hb = self.link.heartbeat
                        if hb is not None and not hb.armed:
                            return
                        yield
            w1, t1 = self.clock(), self.link.telemetry_s
            while self._elapsed(w1, t1) < 0.5:
                yield

    def _on_first_heartbeat(self) -> None:
        self._first_hb_wall = self.clock()
        self._first_hb_tel = self.link.telemetry_s
        hb = self.link.heartbeat
        log.info("autopilot HEARTBEAT: autopilot %s type %s", hb.autopilot if hb else "?", hb.mav_type if hb else "?")
        if self._task is None and not self.setup_done and self.phase is Phase.WAIT_LINK:
            self._start_task("setup", self._setup_task())

    # ------------------------------------------------------------------------------------------
    # the tick

    def _deck_fresh(self) -> bool:
        return self.link.deck_age_s() <= self.profile.deck_timeout_s

    def _deck_ok(self) -> np.ndarray:
        return np.array([self.link.deck is not None and self._deck_fresh()])

    def _raw_measurement(self) -> Measurement:
        """The latest telemetry and deck as received (NaN where none yet)."""
        pos, att, deck = self.link.position, self.link.attitude, self.link.deck
        nan3 = np.full(3, np.nan)
        return Measurement(np.asarray(pos.pos_ned_m, dtype=float) if pos is not None else nan3,
                           np.asarray(pos.vel_ned_m_s, dtype=float) if pos is not None else nan3,
                           np.asarray(att.q_ned_to_frd, dtype=float) if att is not None else np.full(4, np.nan),
                           np.asarray(deck.pos_ned_m, dtype=float) if deck is not None else nan3,
                           np.asarray(deck.vel_ned_m_s, dtype=float) if deck is not None else nan3)

    def _update_deck_mean(self, t: float) -> None:
        d = self.link.deck
        if d is None:
            return
        self.proc.update_deck_mean(t, np.asarray(d.pos_ned_m, dtype=float), self._deck_ok())

    def _tick(self, pos: PositionSample) -> None:
        if self._world_held and not self.setup_done and not self.setup_error:
            # the held world re-sends its t = 0 frame: no tick (nor its log row) before the
            # set-up is done, so that the first setpoint, which releases the world, comes after it
            self._step_task()
            return
        t = pos.time_s
        self._gap_s = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        dt = min(self._gap_s, self.profile.max_tick_dt_s)
        self._t_prev = t
        self.ticks += 1
        self._tick_hb = self.link.heartbeat
        if self._gap_s > self.profile.link_gap_s:
            if self.phase is Phase.LINK_LOST:
                self._link_back_tel_s = t  # another interruption: the settling time starts again
            elif self.phase.commanding:
                self._evaluate(self.clock())  # LINK_LOST before anything is sent on stale state
        if self.phase is Phase.LINK_LOST and self._link_back_tel_s is None and self.link.autopilot_age_s() <= \
                self.profile.heartbeat_timeout_s:
            self._link_back_tel_s = t
        if np.isnan(self.proc.deck_mean[0]):
            self._update_deck_mean(t)
        att = self.link.attitude
        valid = att is not None and self.link.attitude_age_s() <= self.profile.attitude_timeout_s
        if self._frame_driven:
            # decisions at the frame, before its setpoint: what the task sends now is handled at
            # this frame's instant, and its answers arrive before the next frame
            self.link.send_deferred()
            self._step_task()
        cmd: Command | None = None
        meas: Measurement | None = None
        live = np.zeros(1, dtype=bool)
        if att is not None:
            self.proc.hold_yaw(att.q_ned_to_frd)
            try:
                meas, live = self.proc.measurement(self._raw_measurement(), self._deck_ok())
                ref = self.proc.reference(t, meas)
                self._last_ref = ref
                cmd = self.controller.update(t, meas, ref)
                valid = valid and bool(cmd.finite)
            except Exception:  # noqa: BLE001 - never die in a tick
                self.tick_errors += 1
                if self.tick_errors == 1:
                    log.exception("tick failed (counted; the last setpoint is repeated)")
                cmd, valid = None, False
        self.proc.update_invalid(np.array([valid]), dt)
        sent = self._send_tick(pos, cmd)
        latency_us = (self.clock() - pos.rx_wall_s) * 1e6 if sent else math.nan
        self._update_deck_mean(t)  # after the setpoint is out: it only feeds the frozen-deck references
        if cmd is not None:
            self._last_cmd = cmd
            self.last_e = (float(cmd.e1_m), float(cmd.e2_m_s))
            self._accumulate(t, dt, pos, meas, cmd, live)
        self._evaluate(self.clock(), cmd)
        self._record_tick(t, pos, cmd, valid, latency_us)

    def _send_tick(self, pos: PositionSample, cmd: Command | None) -> bool:
        if self.phase.terminal or self.phase is Phase.LINK_LOST:
            return False  # LINK_LOST: the autopilot's failsafe has the vehicle, nothing keeps offboard alive
        if cmd is not None:
            mask = self.ap_profile.type_mask if self.ap_profile else TYPE_MASK_IGNORE_BODY_RATES
            q = [float(v) for v in cmd.q_ned_to_frd]
            r = [float(v) for v in cmd.body_rates_frd_rad_s]
            self._last_setpoint = (q, r, float(cmd.thrust), mask)
        elif self._last_setpoint is None:
            return False
        q, r, thrust, mask = self._last_setpoint
        self.link.send_setpoint(pos.time_boot_ms, q, r, thrust, mask)
        if self._frame_driven:
            self.link.defer_replies = True  # the world runs: answers act at frames from now on
        if self.phase is Phase.STREAM and self._stream_t0 is None:
            self._stream_t0 = pos.time_s
        if cmd is not None:
            self.link.send_named_value_float(pos.time_boot_ms, "ell_V", float(cmd.v_noise))
            self.link.send_named_value_float(pos.time_boot_ms, "ell_e1", float(cmd.e1_m))
            self.link.send_named_value_float(pos.time_boot_ms, "ell_e2", float(cmd.e2_m_s))
        return True

    def _accumulate(self, t: float, dt: float, pos: PositionSample, meas: Measurement, cmd: Command,
                    live: np.ndarray) -> None:
        """The procedure's timers (:meth:`companion.procedure.LandingProcedure.accumulate`), then
        the touchdown record for ``run.json``."""
        self.proc.accumulate(t, dt, meas, cmd, live)
        rel_h = math.inf
        if bool(live[0]) and self.link.deck is not None:
            rel_h = float(self.link.deck.pos_ned_m[2] - pos.pos_ned_m[2])
        if self.phase is Phase.DESCEND and self.touchdown is None and rel_h <= self.cfg.vehicle.landing_gear_height_m + 0.02:
            rel_v = float(self.link.deck.vel_ned_m_s[2] - pos.vel_ned_m_s[2]) if self.link.deck is not None else math.nan
            self.touchdown = {"t_s": t, "e1_m": float(cmd.e1_m), "e2_m_s": float(cmd.e2_m_s), "rel_speed_m_s": rel_v,
                              "lateral_error_m": float(np.hypot(*cmd.lateral_error_ned_m)),
                              "v_noise": float(cmd.v_noise)}

    # ------------------------------------------------------------------------------------------
    # the state machine

    def _inputs(self, now: float, at_tick: bool = False) -> Inputs:
        p = self.profile
        hb = self.link.heartbeat
        if self.phase.commanding and not at_tick and self._tick_hb is not None:
            # between ticks the mode and the arming are those of the latest tick: after an outage
            # the autopilot's HEARTBEAT (its failsafe's mode) may come before the telemetry that
            # shows the gap, and the gap decides (LINK_LOST, not a takeover)
            hb = self._tick_hb
        t = self.link.telemetry_s
        ap = self.ap_profile
        landed = (self.link.landed_state == MAV_LANDED_STATE_ON_GROUND and self.link.landed_state_rx_s is not None
                  and now - self.link.landed_state_rx_s < 1.5)
        att_ok = self.link.attitude is not None and self.link.attitude_age_s() <= p.attitude_timeout_s
        pi = self.proc.inputs(0, t)
        return Inputs(
            phase_time_s=t - self._times.phase_start_tel_s,
            link_ok=self._link_ok(now),
            link_deadline_passed=hb is None and now - (now if self._start_wall is None else self._start_wall)
            > self.cfg.link_timeout_s,
            heartbeat_seen=hb is not None,
            setup_done=self.setup_done,
            setup_error=self.setup_error,
            setup_elapsed_s=self._setup_elapsed(now),
            telemetry_fresh=self.link.position is not None and att_ok,
            deck_age_s=self.link.deck_age_s(),
            invalid_s=pi["invalid_s"],
            streamed_s=(t - self._stream_t0) if self._stream_t0 is not None else 0.0,
            engaged=bool(hb is not None and ap is not None and ap.is_offboard(hb.custom_mode)),
            armed=bool(hb is not None and hb.armed),
            engage_error=self.engage_error,
            climb_done=pi["climb_done"],
            track_time_s=pi["track_time_s"],
            track_duration_s=pi["track_duration_s"],
            attracted=pi["attracted"],
            v_noise=pi["v_noise"],
            v_excess_s=pi["v_excess_s"],
            contact_s=pi["contact_s"],
            landed=landed,
            disarm_error=self.disarm_error,
            attempts=pi["attempts"],
            telemetry_gap_s=self._gap_s if at_tick else 0.0,
            link_down=self._link_down(),
            link_back_s=(t - self._link_back_tel_s) if self._link_back_tel_s is not None else -math.inf,
            lost_wall_s=(now - self._lost_wall_s) if self._lost_wall_s is not None else 0.0,
        )

    def _setup_elapsed(self, now: float) -> float:
        """Time since the first HEARTBEAT (the set-up deadline's clock, as :meth:`_elapsed`)."""
        if self._first_hb_wall is None:
            return 0.0
        if not self._frame_driven:
            return now - self._first_hb_wall  # the wall clock: the telemetry may not flow yet
        return self._elapsed(self._first_hb_wall, self._first_hb_tel or 0.0, now)

    def _link_ok(self, now: float) -> bool:
        """A message from the autopilot within ``heartbeat_timeout_s`` (wall); while the companion
        flies the vehicle (or waits for the link in LINK_LOST) a LOCAL_POSITION_NED too: HEARTBEATs
        alone fly nothing."""
        p = self.profile
        if self.link.autopilot_age_s(now) > p.heartbeat_timeout_s:
            return False
        if self.phase.commanding or self.phase is Phase.LINK_LOST:
            pos = self.link.position
            return pos is not None and now - pos.rx_wall_s <= p.heartbeat_timeout_s
        return True

    def _link_down(self) -> bool:
        """LINK_LOST: no tick since the outage, or no autopilot HEARTBEAT since the link came back."""
        if self.phase is not Phase.LINK_LOST:
            return False
        back = self._link_back_tel_s
        hb_t = self.link.heartbeat_rx_telemetry_s
        return back is None or hb_t is None or hb_t < back

    def _evaluate(self, now: float, cmd: Command | None = None, at_tick: bool = True) -> None:
        self._last_eval_wall = now
        for _ in range(3):  # a transition may enable another at once (bounded)
            nxt, reason = transition(self.phase, self._inputs(now, at_tick), self.profile)
            if nxt is self.phase:
                return
            self._enter(nxt, reason, cmd)

    def _enter(self, phase: Phase, reason: str, cmd: Command | None) -> None:
        old = self.phase
        t = self.link.telemetry_s
        self.phase, self.phase_reason = phase, reason
        self._times = _PhaseTimes(t, self.clock())
        self.transitions.append((t, old.value, phase.value, reason))
        text = f"{phase.value}: {reason}"
        if severity_of(phase) == "warning" and phase is not Phase.FAILED:
            log.warning("%s -> %s", old.value, text)
        else:
            log.info("%s -> %s", old.value, text)
        self.link.send_statustext(text, MAV_SEVERITY_WARNING if severity_of(phase) == "warning" else MAV_SEVERITY_INFO)
        pos, att = self.link.position, self.link.attitude
        if phase is Phase.STREAM:
            self._stream_t0 = None  # set by the first setpoint sent (what the autopilot counts)
            if pos is not None:
                self.proc.hold_pos[0] = np.asarray(pos.pos_ned_m, dtype=float)
            if att is not None:
                self.controller.reset(att.q_ned_to_frd)
                self.proc.yaw_hold[0] = float(frames.yaw_of(att.q_ned_to_frd))
        elif phase is Phase.ENGAGE:
            self._start_task("engage", self._engage_task())
        if phase in (Phase.CLIMB, Phase.TRACK, Phase.WAVE_OFF, Phase.LINK_LOST):
            # the procedure's set-up: climb and transfer, track and attraction time, references off
            self.proc.enter(0, phase, t, self._raw_measurement(), bool(self._deck_ok()[0]), self.controller)
        if phase is Phase.TRACK:
            e0 = np.nan_to_num(self.proc.track_error(0, self._raw_measurement()), nan=0.0)
            log.info("tracking: e0 = (%.3f m, %.3f m/s), attraction time (eq. 28) %.2f s", e0[0], e0[1], self._attraction_s)
        elif phase is Phase.TOUCHDOWN:
            self._start_task("disarm", self._disarm_task())
        elif phase is Phase.FAILED:
            if old.commanding and old is not Phase.TOUCHDOWN and self._still_ours():
                # the companion gives up a vehicle it still flies: the autopilot's hold mode. Never
                # on the deck, and never after a takeover (a pilot, a ground station, or the
                # autopilot's own failsafe, e.g. its Return, has it: the companion does not fight it)
                self._request_hold_mode()
            elif old is Phase.LINK_LOST and self._airborne_with_link() and (
                    self._still_ours() or not self._return_failsafe_in_place()):
                # link back, no resume (on_link_loss: hold, no retries left): the autopilot's hold
                # mode, rather than its failsafe's blind landing on a heaving deck; a Return set up
                # by the companion (climbing clear, never landing) is left to fly
                self._request_hold_mode()
        elif phase is Phase.LINK_LOST:
            self.link_losses += 1
            self._lost_wall_s = self.clock()
            # entered at a tick that shows the gap: that tick is the link's return
            self._link_back_tel_s = t if self._gap_s > self.profile.link_gap_s else None
            log.warning("autopilot link lost (outage %d): not commanding, on_link_loss = %s",
                        self.link_losses, self.profile.on_link_loss)
        if old is Phase.LINK_LOST and phase is Phase.STREAM:
            self.resumes += 1

    def _airborne_with_link(self) -> bool:
        hb = self.link.heartbeat
        landed = self.link.landed_state == MAV_LANDED_STATE_ON_GROUND
        return (hb is not None and hb.armed and not landed
                and self.link.autopilot_age_s() <= self.profile.heartbeat_timeout_s)

    def _still_ours(self) -> bool:
        """The latest HEARTBEAT shows the companion's mode (OFFBOARD / GUIDED), armed."""
        hb, ap = self.link.heartbeat, self.ap_profile
        return bool(hb is not None and ap is not None and hb.armed and ap.is_offboard(hb.custom_mode))

    def _return_failsafe_in_place(self) -> bool:
        """``offboard_loss_action: return`` set and verified at setup (``run.json``: offboard_loss)."""
        return self.offboard_loss.get("action") == "return"

    def _request_hold_mode(self) -> None:
        ap = self.ap_profile
        if ap is None:
            return
        self._hold_tx = self.link.command(MAV_CMD_DO_SET_MODE, (1, ap.hold_mode_param2, ap.hold_mode_param3),
                                          "DO_SET_MODE hold", attempts=2)

    # ------------------------------------------------------------------------------------------
    # health

    def _health(self, now: float) -> None:
        """Every ``health_period_s`` (wall): NAMED_VALUE_INT ``rx_bad`` (the total of rejected
        input), and when it grew a STATUSTEXT ``rx_bad +N: <kind> <count> ...`` and a log line
        with every kind; ``run.json`` is rewritten with the counters (a crash leaves them)."""
        if self._next_health_wall is None:
            self._next_health_wall = now + self.profile.health_period_s
            return
        if now < self._next_health_wall:
            return
        self._next_health_wall = now + self.profile.health_period_s
        self.health_reports += 1
        rej = self.link.rejections()
        total = sum(rej.values())
        pos = self.link.position
        self.link.send_named_value_int(pos.time_boot_ms if pos is not None else 0, "rx_bad", total)
        new = {k: v - self._health_last.get(k, 0) for k, v in rej.items() if v > self._health_last.get(k, 0)}
        self._health_last = dict(rej)
        if new:
            kinds = sorted(new.items(), key=lambda kv: (-kv[1], kv[0]))
            self.link.send_statustext(f"rx_bad +{sum(new.values())}: " + " ".join(f"{k} {v}" for k, v in kinds),
                                      MAV_SEVERITY_WARNING)
            log.warning("health: rx_bad %d (+%d since the last report): %s", total, sum(new.values()),
                        ", ".join(f"{k} {v}" for k, v in sorted(rej.items())))
        if self.logs is not None:
            self.logs.record_run(health={"wall_s": now - (self._start_wall or now), "phase": self.phase.value,
                                         "ticks": self.ticks, "tick_errors": self.tick_errors, "rx_bad": total,
                                         "rejections": rej, "link": self.link.health()})
            if self.logs.tlog is not None:
                self.logs.tlog.flush()

    # ------------------------------------------------------------------------------------------
    # logs and shutdown

    def _record_identity(self) -> None:
        if self.logs is None:
            return
        g = self.cfg.gains
        self.logs.record_run(
            started_wall=time.time(), k=[float(v) for v in g.k], impulse_bound_n_s=float(g.impulse_bound_n_s),
            gains_sha256=getattr(g, "sha256", ""), **self.cfg.identity)

    def _record_tick(self, t: float, pos: PositionSample, cmd: Command | None, valid: bool, latency_us: float) -> None:
        if self.logs is None or self.logs.ticks is None:
            return
        row: dict[str, Any] = {"t_s": t, "time_boot_ms": pos.time_boot_ms, "phase": self.phase.value,
                               "attempt": self.attempts, "valid": valid, "latency_us": latency_us,
                               "deck_age_s": self.link.deck_age_s(),
                               "x_m": float(pos.pos_ned_m[0]), "y_m": float(pos.pos_ned_m[1]), "z_m": float(pos.pos_ned_m[2]),
                               "vx_m_s": float(pos.vel_ned_m_s[0]), "vy_m_s": float(pos.vel_ned_m_s[1]),
                               "vz_m_s": float(pos.vel_ned_m_s[2]), "h_m": -float(pos.pos_ned_m[2])}
        deck = self.link.deck
        if deck is not None:
            row.update(pad_x_m=float(deck.pos_ned_m[0]), pad_y_m=float(deck.pos_ned_m[1]),
                       pad_z_m=float(deck.pos_ned_m[2]), pad_vz_m_s=float(deck.vel_ned_m_s[2]))
        att = self.link.attitude
        if att is not None:
            r, pch, y = frames.euler_from_quat(att.q_ned_to_frd)
            row.update(roll_deg=math.degrees(r), pitch_deg=math.degrees(pch), yaw_deg=math.degrees(y))
        if cmd is not None:
            q = cmd.q_ned_to_frd
            rates = cmd.body_rates_frd_rad_s
            ref = self._last_ref_values(t)
            idle = self.phase is Phase.TOUCHDOWN
            row.update(deck_m=float(cmd.deck_m), e1_m=float(cmd.e1_m), e2_m_s=float(cmd.e2_m_s),
                       v_nominal=float(cmd.v_nominal), v_noise=float(cmd.v_noise), u_m_s2=float(cmd.u_m_s2),
                       thrust_n=float(cmd.thrust_n), thrust=float(cmd.thrust),
                       q_w=float(q[0]), q_x=float(q[1]), q_y=float(q[2]), q_z=float(q[3]),
                       roll_sp_deg=math.degrees(float(cmd.roll_sp_rad)), pitch_sp_deg=math.degrees(float(cmd.pitch_sp_rad)),
                       yaw_sp_deg=math.degrees(self._yaw_hold or 0.0),
                       rate_x=float(rates[0]), rate_y=float(rates[1]), rate_z=float(rates[2]),
                       lat_err_n_m=float(cmd.lateral_error_ned_m[0]), lat_err_e_m=float(cmd.lateral_error_ned_m[1]),
                       wind_est_n_m_s2=float(cmd.wind_estimate_ned_m_s2[0]),
                       wind_est_e_m_s2=float(cmd.wind_estimate_ned_m_s2[1]),
                       # an idle (touchdown) tick's law output is not flown: no saturation to report
                       tilt_limited=bool(cmd.tilt_limited) and not idle,
                       thrust_saturated=bool(cmd.thrust_saturated) and not idle,
                       thrust_clipped=bool(cmd.thrust_clipped) and not idle, **ref)
        self.logs.ticks.write(row)

    def _last_ref_values(self, t: float) -> dict[str, float]:
        ref = self._last_ref
        if ref is None:
            return {}
        return {"ref_h_m": float(ref.height_m), "ref_rate_m_s": float(ref.height_rate_m_s),
                "ref_accel_m_s2": float(ref.height_accel_m_s2)}

    def safe_setpoint(self) -> tuple[list[float], list[float], float]:
        """Level attitude at the held heading, the hover thrust (the configured safe setpoint)."""
        q = frames.quat_from_euler(0.0, 0.0, self._yaw_hold or 0.0)
        return [float(v) for v in q], [0.0, 0.0, 0.0], float(self.thrust_map.hover_command)

    def shutdown(self) -> None:
        """Safe setpoint and hold mode if flying, then record the outcome and close the logs."""
        was_flying = self.phase.commanding and self.phase is not Phase.TOUCHDOWN
        try:
            if was_flying and self._stop_requested:
                q, r, thrust = self.safe_setpoint()
                pos = self.link.position
                tb = pos.time_boot_ms if pos is not None else 0
                mask = self.ap_profile.type_mask if self.ap_profile else TYPE_MASK_IGNORE_BODY_RATES
                for _ in range(3):
                    self.link.send_setpoint(tb, q, r, thrust, mask)
                self.link.send_statustext(f"companion stopping: {self.stop_reason}", MAV_SEVERITY_WARNING)
                if self.ap_profile is not None:
                    tx = self.link.command(MAV_CMD_DO_SET_MODE, (1, self.ap_profile.hold_mode_param2,
                                                                 self.ap_profile.hold_mode_param3),
                                           "DO_SET_MODE hold", attempts=2, timeout_s=0.25)
                    self.link.wait(tx, max_wait_s=0.6)
            elif self._hold_tx is not None and not self._hold_tx.done:
                self.link.wait(self._hold_tx, max_wait_s=1.0)  # the hold asked for on FAILED
        except Exception:  # noqa: BLE001 - shutdown must finish
            log.exception("during shutdown")
        if self.exit_code is None:
            self.exit_code = self._outcome()
        self._record_outcome()
        if self.logs is not None:
            self.logs.close()

    def _outcome(self) -> ExitCode:
        if self.phase is Phase.DONE:
            return ExitCode.LANDED
        if self.phase is Phase.FAILED:
            failed_from = self.transitions[-1][1] if self.transitions else Phase.WAIT_LINK.value
            return ExitCode.LINK if failed_from == Phase.WAIT_LINK.value else ExitCode.ABORTED
        return ExitCode.ABORTED

    def _record_outcome(self) -> None:
        if self.logs is None:
            return
        self.logs.record_run(
            ended_wall=time.time(), phase=self.phase.value, reason=self.phase_reason, stop_reason=self.stop_reason,
            exit_code=int(self.exit_code or 0), transitions=self.transitions, ticks=self.ticks,
            tick_errors=self.tick_errors, attempts=self.attempts, touchdown=self.touchdown,
            autopilot=self.thrust_map.kind.value, hover_thrust=self.thrust_map.hover_thrust,
            hover_source=self.thrust_map.hover_source, controller=self.controller.counters.as_dict(),
            link=self.link.health(), attraction_time_s=self._attraction_s, rx_bad=self.link.rx_bad(),
            rejections=self.link.rejections(), link_losses=self.link_losses, resumes=self.resumes,
            setpoint_timeout=self.setpoint_timeout, offboard_loss=self.offboard_loss,
            health_reports=self.health_reports)

    def setup_state(self) -> str:
        return "done" if self.setup_done else (self.setup_error or "pending")


__all__ = ["Daemon", "DaemonConfig", "ExitCode", "TxState"]
