"""The companion daemon: the landing's tick loop on the telemetry's clock.

One control tick per LOCAL_POSITION_NED from the autopilot (``docs/mavlink.md``): the tick reads
the latest ATTITUDE_QUATERNION and deck ODOMETRY, computes the phase's reference, runs
:class:`companion.control.law.LandingController` and answers with one SET_ATTITUDE_TARGET whose
``time_boot_ms`` echoes the telemetry's (the simulator's lockstep waits for it); only after that
send it publishes NAMED_VALUE_FLOAT ``ell_V``, ``ell_e1``, ``ell_e2`` (every
:data:`~companion.daemon_config.ELL_DECIMATION`-th tick), updates the timers, evaluates the state
machine (:func:`companion.statemachine.transition`) and writes a row of ``ticks.csv``
(:mod:`companion.daemon_record`).
Between ticks the loop waits on the sockets (select, at most 50 ms; after a tick on a frame that
came at a real-time pace a nap first, :mod:`companion.daemon_nap`), services the link and steps
the current task (:mod:`companion.tasks`: setup, engage, disarm), a generator that yields to the
loop, so nothing blocks the ticks; every wait has a deadline. A bad packet is rejected and counted
by :mod:`companion.link`; an exception inside a tick is logged and counted and the last setpoint
repeated. Faults (``docs/safety.md``): each iteration reads input for at most ``rx_budget_ms``;
rejected input is reported every ``health_period_s``; an autopilot-link outage in flight enters
LINK_LOST (:mod:`companion.tasks.linkloss`). Shutdown (:meth:`Daemon.request_stop`, from SIGINT /
SIGTERM or the landing's end): if flying, the safe setpoint and the hold mode (bounded wait),
then the outcome is recorded and every log closed."""
from __future__ import annotations

import gc
import logging
import math
import time
from collections.abc import Callable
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
from companion.daemon_config import (
    ELL_DECIMATION,
    WALL_GUARD_FACTOR,
    DaemonConfig,
    ExitCode,
    outcome_of,
    thrust_mapping,
)
from companion.daemon_inputs import PhaseTimes, deck_ok, raw_measurement, state_machine_inputs
from companion.daemon_nap import RxNap
from companion.daemon_record import (
    HealthReport,
    record_identity,
    record_outcome,
    record_tick,
    send_ellipsoid,
    touchdown_record,
)
from companion.link import (
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
    CommandTransaction,
    CompanionLink,
    HeartbeatInfo,
    PositionSample,
    TxState,
)
from companion.logs import RunLogs
from companion.procedure import LandingProcedure
from companion.statemachine import Phase, severity_of, transition
from companion.tasks import Task
from companion.tasks.disarm import disarm_task
from companion.tasks.engage import engage_task
from companion.tasks.linkloss import hold_on_failure, request_hold_mode
from companion.tasks.setup import setup_task

log = logging.getLogger(__name__)

_NOT_LIVE = np.zeros(1, dtype=bool)
_NOT_LIVE.flags.writeable = False  # the live mask of a tick without attitude (read only)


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
        self._nap = RxNap(config.rx_nap and not self._frame_driven, link.clock)  # never frame-driven
        self._first_hb_tel: float | None = None
        self.phase_times = PhaseTimes()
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
        self.thrust_map = thrust_mapping(config, kind, None, "fallback")
        self.controller: LandingController = make_controller(config.controller, config.gains, config.vehicle,
                                                             config.profile, self.thrust_map)
        self._last_cmd: Command | None = None
        self._last_ref: Reference | None = None
        self._last_setpoint: tuple[list[float], list[float], float, int] | None = None
        self._answered_tb: int | None = None  # the last frame answered (time_boot_ms)
        self.ticks = 0
        self.tick_errors = 0
        # the landing procedure (references, timers, phase-entry set-up): companion.procedure,
        # the same code the campaign runs on a batch; B = 1 here, and it holds the phase
        self.proc = LandingProcedure(config.profile, config.vehicle, 1, Phase.WAIT_LINK)
        self.stream_t0: float | None = None
        # accumulators on the telemetry clock
        self._t_prev: float | None = None
        self.last_e: tuple[float, float] = (math.nan, math.nan)
        self.touchdown: dict[str, float] | None = None
        # faults: the telemetry gap of the latest tick, the autopilot's HEARTBEAT as of the latest
        # tick (mode and arming are judged at ticks, after the gap check), LINK_LOST bookkeeping
        self.gap_s = 0.0
        self.tick_heartbeat: HeartbeatInfo | None = None
        self.link_back_tel_s: float | None = None
        self.lost_wall_s: float | None = None
        self.link_losses = 0
        self.resumes = 0
        self._hold_tx: CommandTransaction | None = None
        # health report
        self._health = HealthReport()

    @property
    def phase(self) -> Phase:
        """The current phase (held by the landing procedure)."""
        return self.proc.phase[0]

    @phase.setter
    def phase(self, value: Phase) -> None:
        self.proc.set_phase(0, value)

    @property
    def start_wall(self) -> float | None:
        """The wall clock at :meth:`run`'s start."""
        return self._start_wall

    @property
    def health_reports(self) -> int:
        """Health reports sent so far."""
        return self._health.reports

    @property
    def attempts(self) -> int:
        """Landing attempts so far (CLIMB entries)."""
        return int(self.proc.attempts[0])

    @property
    def _yaw_hold(self) -> float | None:
        y = float(self.proc.yaw_hold[0])
        return None if math.isnan(y) else y

    @property
    def attraction_s(self) -> float:
        """The attraction time of eq. 28 (set at TRACK entry)."""
        return float(self.proc.attraction_s[0])

    # ------------------------------------------------------------------------------------------
    # configuration

    def configure(self, kind: AutopilotKind, hover: float | None, source: str) -> None:
        """(Re)build the thrust mapping and the controller, keeping the wind estimate."""
        self.ap_profile = profile_for(kind)
        self.thrust_map = thrust_mapping(self.cfg, kind, hover, source)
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
        self.phase_times = PhaseTimes(0.0, self._start_wall)
        record_identity(self.logs, self.cfg.gains, self.cfg.identity)
        gc.freeze()  # the set-up's objects out of the collector's full passes (issue 15)
        try:
            while not self.phase.terminal and not self._stop_requested:
                if max_wall_s is not None and self.clock() - self._start_wall > max_wall_s:
                    self.request_stop(f"wall-clock limit {max_wall_s:g} s")
                    break
                self.step()
        finally:
            gc.unfreeze()
            self.shutdown()
        return self.exit_code if self.exit_code is not None else ExitCode.ERROR

    def step(self, wait_s: float = 0.05) -> None:
        """One loop iteration: wait for input (bounded), read it (``rx_budget_ms``), handle it, service, report."""
        self._nap.wait(self.link, wait_s)  # select, or after a real-time frame's tick a nap (daemon_nap)
        ticked = False
        for ev in self.link.poll(self.profile.rx_budget_ms * 1e-3):
            if ev.kind == "position":
                self._tick(ev.sample)
                ticked = True
            elif ev.kind == "repeat" and not self._frame_driven and self._answered_tb != ev.sample.time_boot_ms:
                self._tick(ev.sample)  # a held world's frame again, not yet answered (wall clock)
                ticked = True
            elif ev.kind == "heartbeat":
                self._on_first_heartbeat()
        self._nap.after_poll(self.link.position.rx_wall_s if ticked and self.link.position is not None else None)
        now = self.clock()
        self.link.service(now)
        if not self._frame_driven or self._world_held:
            self._step_task()  # frame-driven: the task advances in the tick (before the setpoint)
        if (self._world_held and self.setup_done and not ticked and self.link.position is not None
                and self.link.attitude is not None):
            # the set-up has finished in the held world: answer its t = 0 frame now (the frame's
            # repetitions are stale to the link, and the world waits for this first setpoint)
            self._tick(self.link.position)
        if self._health.due(now, self.profile.health_period_s):
            self._health.send(self.link, self.logs, {"wall_s": now - (self._start_wall or now), "phase": self.phase.value,
                                                     "ticks": self.ticks, "tick_errors": self.tick_errors})
        # without a tick, only the wall-clock rules (link loss, deadlines) can fire: every 50 ms, not per datagram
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

    def elapsed(self, wall0: float, tel0: float, now: float | None = None) -> float:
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

    def _on_first_heartbeat(self) -> None:
        self._first_hb_wall = self.clock()
        self._first_hb_tel = self.link.telemetry_s
        hb = self.link.heartbeat
        log.info("autopilot HEARTBEAT: autopilot %s type %s", hb.autopilot if hb else "?", hb.mav_type if hb else "?")
        if self._task is None and not self.setup_done and self.phase is Phase.WAIT_LINK:
            self._start_task("setup", setup_task(self))

    # ------------------------------------------------------------------------------------------
    # the tick

    def _update_deck_mean(self, t: float) -> None:
        d = self.link.deck
        if d is None:
            return
        self.proc.update_deck_mean(t, np.asarray(d.pos_ned_m, dtype=float), deck_ok(self.link, self.profile))

    def _tick(self, pos: PositionSample) -> None:
        if self._world_held and not self.setup_done and not self.setup_error:
            # the held world re-sends its t = 0 frame: no tick (nor its log row) before the
            # set-up is done, so that the first setpoint, which releases the world, comes after it
            self._step_task()
            return
        t = pos.time_s
        self.gap_s = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        dt = min(self.gap_s, self.profile.max_tick_dt_s)
        self._t_prev = t
        self.ticks += 1
        self.tick_heartbeat = self.link.heartbeat
        if self.gap_s > self.profile.link_gap_s:
            if self.phase is Phase.LINK_LOST:
                self.link_back_tel_s = t  # another interruption: the settling time starts again
            elif self.phase.commanding:
                self._evaluate(self.clock())  # LINK_LOST before anything is sent on stale state
        if self.phase is Phase.LINK_LOST and self.link_back_tel_s is None and self.link.autopilot_age_s() <= \
                self.profile.heartbeat_timeout_s:
            self.link_back_tel_s = t
        if math.isnan(self.proc.deck_mean[0]):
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
        live = _NOT_LIVE
        if att is not None:
            self.proc.hold_yaw(att.q_ned_to_frd)
            try:
                meas, live = self.proc.measurement(raw_measurement(self.link), deck_ok(self.link, self.profile))
                ref = self.proc.reference(t, meas)
                self._last_ref = ref
                cmd = self.controller.update(t, meas, ref)
                valid = valid and bool(cmd.finite)
            except Exception:  # noqa: BLE001 - never die in a tick
                self.tick_errors += 1
                if self.tick_errors == 1:
                    log.exception("tick failed (counted; the last setpoint is repeated)")
                cmd, valid = None, False
        sent = self._send_tick(pos, cmd)
        latency_us = (self.clock() - pos.rx_wall_s) * 1e6 if sent else math.nan
        # after the setpoint is out: what only feeds the state machine and the next ticks
        if sent and cmd is not None and self.ticks % ELL_DECIMATION == 0:
            send_ellipsoid(self.link, pos, cmd)
        self.proc.update_invalid(np.array([valid]), dt)
        self._update_deck_mean(t)  # it only feeds the frozen-deck references
        if cmd is not None and meas is not None:  # the law ran on a measurement
            self._last_cmd = cmd
            self.last_e = (float(cmd.e1_m), float(cmd.e2_m_s))
            self._accumulate(t, dt, pos, meas, cmd, live)
        self._evaluate(self.clock(), cmd)
        record_tick(self.logs, self.link, t, pos, cmd, valid, latency_us, self.phase.value, self.attempts,
                    self.phase is Phase.TOUCHDOWN, self._last_ref, self._yaw_hold)

    def _send_tick(self, pos: PositionSample, cmd: Command | None) -> bool:
        if self.phase.terminal or self.phase is Phase.LINK_LOST:
            return False  # LINK_LOST: the autopilot's failsafe has the vehicle, nothing keeps offboard alive
        if cmd is not None:
            mask = self.ap_profile.type_mask if self.ap_profile else TYPE_MASK_IGNORE_BODY_RATES
            q = np.asarray(cmd.q_ned_to_frd, dtype=float).tolist()  # python floats, as float(v) makes them
            r = np.asarray(cmd.body_rates_frd_rad_s, dtype=float).tolist()
            self._last_setpoint = (q, r, float(cmd.thrust), mask)
        elif self._last_setpoint is None:
            return False
        q, r, thrust, mask = self._last_setpoint
        self.link.send_setpoint(pos.time_boot_ms, q, r, thrust, mask)
        self._answered_tb = pos.time_boot_ms
        if self._frame_driven:
            self.link.defer_replies = True  # the world runs: answers act at frames from now on
        if self.phase is Phase.STREAM and self.stream_t0 is None:
            self.stream_t0 = pos.time_s
        return True

    def _accumulate(self, t: float, dt: float, pos: PositionSample, meas: Measurement, cmd: Command,
                    live: np.ndarray) -> None:
        """The procedure's timers (:meth:`companion.procedure.LandingProcedure.accumulate`), then
        the touchdown record for ``run.json``."""
        self.proc.accumulate(t, dt, meas, cmd, live)
        if self.phase is Phase.DESCEND and self.touchdown is None:
            self.touchdown = touchdown_record(t, pos, self.link.deck, cmd, bool(live[0]),
                                              self.cfg.vehicle.landing_gear_height_m)

    # ------------------------------------------------------------------------------------------
    # the state machine

    def setup_elapsed(self, now: float) -> float:
        """Time since the first HEARTBEAT (the set-up deadline's clock, as :meth:`elapsed`)."""
        if self._first_hb_wall is None:
            return 0.0
        if not self._frame_driven:
            return now - self._first_hb_wall  # the wall clock: the telemetry may not flow yet
        return self.elapsed(self._first_hb_wall, self._first_hb_tel or 0.0, now)

    def _evaluate(self, now: float, cmd: Command | None = None, at_tick: bool = True) -> None:
        self._last_eval_wall = now
        for _ in range(3):  # a transition may enable another at once (bounded)
            nxt, reason = transition(self.phase, state_machine_inputs(self, now, at_tick), self.profile)
            if nxt is self.phase:
                return
            self._enter(nxt, reason, cmd)

    def _enter(self, phase: Phase, reason: str, cmd: Command | None) -> None:
        old = self.phase
        t = self.link.telemetry_s
        self.phase, self.phase_reason = phase, reason
        self.phase_times = PhaseTimes(t, self.clock())
        self.transitions.append((t, old.value, phase.value, reason))
        text = f"{phase.value}: {reason}"
        if severity_of(phase) == "warning" and phase is not Phase.FAILED:
            log.warning("%s -> %s", old.value, text)
        else:
            log.info("%s -> %s", old.value, text)
        self.link.send_statustext(text, MAV_SEVERITY_WARNING if severity_of(phase) == "warning" else MAV_SEVERITY_INFO)
        pos, att = self.link.position, self.link.attitude
        if phase is Phase.STREAM:
            self.stream_t0 = None  # set by the first setpoint sent (what the autopilot counts)
            if pos is not None:
                self.proc.hold_pos[0] = np.asarray(pos.pos_ned_m, dtype=float)
            if att is not None:
                self.controller.reset(att.q_ned_to_frd)
                self.proc.yaw_hold[0] = float(frames.yaw_of(att.q_ned_to_frd))
        elif phase is Phase.ENGAGE:
            self._start_task("engage", engage_task(self))
        if phase in (Phase.CLIMB, Phase.TRACK, Phase.WAVE_OFF, Phase.LINK_LOST):
            # the procedure's set-up: climb and transfer, track and attraction time, references off
            self.proc.enter(0, phase, t, raw_measurement(self.link), bool(deck_ok(self.link, self.profile)[0]), self.controller)
        if phase is Phase.TRACK:
            e0 = np.nan_to_num(self.proc.track_error(0, raw_measurement(self.link)), nan=0.0)
            log.info("tracking: e0 = (%.3f m, %.3f m/s), attraction time (eq. 28) %.2f s", e0[0], e0[1], self.attraction_s)
        elif phase is Phase.TOUCHDOWN:
            self._start_task("disarm", disarm_task(self))
        elif phase is Phase.FAILED:
            if hold_on_failure(self.link, self.profile, self.ap_profile, self.offboard_loss, old):
                if (tx := request_hold_mode(self.link, self.ap_profile)) is not None:
                    self._hold_tx = tx
        elif phase is Phase.LINK_LOST:
            self.link_losses += 1
            self.lost_wall_s = self.clock()
            # entered at a tick that shows the gap: that tick is the link's return
            self.link_back_tel_s = t if self.gap_s > self.profile.link_gap_s else None
            log.warning("autopilot link lost (outage %d): not commanding, on_link_loss = %s",
                        self.link_losses, self.profile.on_link_loss)
        if old is Phase.LINK_LOST and phase is Phase.STREAM:
            self.resumes += 1

    # ------------------------------------------------------------------------------------------
    # logs and shutdown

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
                tx = request_hold_mode(self.link, self.ap_profile, timeout_s=0.25)
                if tx is not None:
                    self.link.wait(tx, max_wait_s=0.6)
            elif self._hold_tx is not None and not self._hold_tx.done:
                self.link.wait(self._hold_tx, max_wait_s=1.0)  # the hold asked for on FAILED
        except Exception:  # noqa: BLE001 - shutdown must finish
            log.exception("during shutdown")
        if self.exit_code is None:
            self.exit_code = outcome_of(self.phase, self.transitions)
        if self.logs is not None:
            self.logs.record_run(rx_nap=self._nap.counts())  # companion.daemon_nap
        record_outcome(self)
        if self.logs is not None:
            self.logs.close()

    def setup_state(self) -> str:
        return "done" if self.setup_done else (self.setup_error or "pending")


__all__ = ["Daemon", "DaemonConfig", "ExitCode", "TxState"]
