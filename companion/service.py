"""The landing service (``companion --service``): connect, set up, report ready, wait for a
landing request, land, and wait again, all day.

States (``service.json``'s ``state``): ``connecting`` (no HEARTBEAT yet), ``setting-up`` (the
set-up task of :mod:`companion.tasks.setup`: message rates, hover thrust, the required
parameters, the setpoint timeout and the offboard-loss failsafe; parameters and rates only:
nothing that flies), ``waiting`` (ready: the request is answered, nothing is sent to the
autopilot but the companion's HEARTBEAT and the answers), ``landing`` (a sortie,
:class:`companion.service_daemon.SortieDaemon`), then ``waiting`` again.

While waiting the companion never sends a setpoint or a mode change: a companion that starts
while the vehicle flies under the autopilot (after a restart of the companion, say) leaves it
there until a ground station asks (:mod:`companion.service_request`). Waiting is cheap: the
loop reads the link (the samples stay fresh for the readiness rule), runs no controller and
writes no tick; a lockstep simulator, which holds its world only for a setpoint it has been
sent one for, runs on by itself meanwhile (``docs/world.md``, "Clock").

Each sortie writes its own log directory (:class:`companion.logs.SortieLogs`: bounded in number
and total size, the service's text log rotated by size). ``service.json`` in the log root holds
the state and one entry per sortie (its directory, outcome, whether it was cancelled), rewritten
atomically.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from companion.daemon import DaemonConfig, ExitCode
from companion.link import MAV_SEVERITY_INFO, MAV_SEVERITY_WARNING, CompanionLink
from companion.logs import RunRecord, SortieLogs
from companion.service_daemon import SortieDaemon
from companion.service_request import (
    ACTION_CANCEL,
    ACTION_LAND,
    ACTION_QUERY,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    REASON_BAD_ACTION,
    REASON_NONE,
    REASON_NOTHING_TO_CANCEL,
    REASON_ON_DECK,
    REASON_STOPPING,
    REASONS,
    action_of,
    is_request,
    readiness,
)
from companion.tasks import Task
from companion.tasks.setup import setup_task

log = logging.getLogger("companion.service")

SETUP_RETRY_S = 10.0
"""A failed set-up is tried again after this many wall seconds (the autopilot may be booting)."""


@dataclass(frozen=True)
class ServiceConfig:
    """The service's own settings (``companion --config``: ``ready_period_s``, ``log_*``)."""

    ready_period_s: float = 30.0
    """The ready STATUSTEXT is repeated this often while waiting (a ground station that connects
    later sees it)."""
    max_sorties: int = 0
    """Stop after this many sorties (0: never; the soak and the tests)."""
    check: bool = True
    """Run the pre-flight check (:func:`companion.check.run.run_check`) once the set-up is done,
    before the first ready report: its lines go to the log, its JSON to ``check.json`` in the log
    root, its summary into ``service.json`` and a STATUSTEXT. It informs the operator; the
    request's own readiness rule (:func:`companion.service_request.readiness`) decides."""
    key_path: str | None = None
    """The signing key file (the check's signing item)."""


class LandingService:
    """The service loop (module docstring). ``make_daemon(logs)`` builds a sortie's daemon on the
    shared link; ``logs`` the bounded sortie logs (None: no files)."""

    def __init__(self, config: DaemonConfig, link: CompanionLink, logs: SortieLogs | None,
                 service: ServiceConfig | None = None, clock: Callable[[], float] = time.monotonic):
        self.cfg = config
        self.link = link
        self.logs = logs
        self.scfg = service or ServiceConfig()
        self.clock = clock
        self.state = "connecting"
        self.prep = SortieDaemon(config, link, None, clock)  # the set-up's host, never flies
        self._setup: Task | None = None
        self._setup_failed_wall: float | None = None
        self.sortie: SortieDaemon | None = None
        self.sorties: list[dict[str, Any]] = []
        self.requests: dict[str, int] = {}
        self._stop = False
        self.stop_reason = ""
        self._next_ready_wall = 0.0
        self._record = RunRecord(logs.root / "service.json") if logs is not None else None
        self._warned_no_link = False
        self.check: dict[str, Any] = {}
        """The pre-flight check's outcome (``ok``, ``summary``, ``failed``), once run."""

    # -- control -----------------------------------------------------------------------------------
    def request_stop(self, reason: str = "stop requested") -> None:
        """Stop at the next iteration (safe from a signal handler); a sortie in flight is stopped
        as the one-shot daemon stops (safe setpoint, the autopilot's hold)."""
        self._stop = True
        self.stop_reason = self.stop_reason or reason
        if self.sortie is not None:
            self.sortie.request_stop(reason)

    def run(self, max_wall_s: float | None = None) -> ExitCode:
        """Serve until stopped (or ``max_wall_s``, or ``max_sorties``); 0 unless a set-up never
        succeeded (3)."""
        start = self.clock()
        self._save()
        try:
            while not self._stop:
                if max_wall_s is not None and self.clock() - start > max_wall_s:
                    self.request_stop(f"wall-clock limit {max_wall_s:g} s")
                    break
                self.step()
        finally:
            if self.sortie is not None:
                self._end_sortie()
            self.state = "stopped"
            self._save()
        return ExitCode.LANDED if self.prep.setup_done else ExitCode.LINK

    def step(self, wait_s: float = 0.05) -> None:
        """One loop iteration: the sortie's (:meth:`Daemon.step`), or the waiting one."""
        if self.sortie is not None:
            self._step_sortie(wait_s)
        else:
            self._step_waiting(wait_s)

    # -- waiting -------------------------------------------------------------------------------------
    def _step_waiting(self, wait_s: float) -> None:
        link = self.link
        link.wait_readable(wait_s)
        link.poll(self.cfg.profile.rx_budget_ms * 1e-3)
        now = self.clock()
        link.service(now)
        self._step_setup(now)
        self._handle_commands(now)
        if self.state == "waiting" and now >= self._next_ready_wall:
            self._announce_ready(now)

    def _step_setup(self, now: float) -> None:
        p = self.prep
        if p.setup_done:
            return
        if self.link.heartbeat is None:
            if not self._warned_no_link and now - (self.prep.start_wall or now) > self.cfg.link_timeout_s:
                log.warning("no HEARTBEAT from the autopilot yet: still waiting")
                self._warned_no_link = True
            if p.start_wall is None:
                p._start_wall = now
            return
        if self._setup is None:
            if self._setup_failed_wall is not None and now - self._setup_failed_wall < SETUP_RETRY_S:
                return
            self.state = "setting-up"
            p.setup_error = ""
            self._setup = setup_task(p)
            self._save()
        try:
            next(self._setup)
            return
        except StopIteration:
            self._setup = None
        except Exception as exc:  # noqa: BLE001 - a set-up bug must not end the service
            log.exception("service set-up")
            p.setup_error = f"internal error: {exc}"
            self._setup = None
        if p.setup_done:
            log.info("service: set-up done (%s, hover thrust %.3f from %s)", p.thrust_map.kind.value,
                     p.thrust_map.hover_thrust, p.thrust_map.hover_source)
            if self.scfg.check:
                self._run_check()
            self.state = "waiting"
            self._announce_ready(self.clock())
        else:
            self._setup_failed_wall = now
            log.warning("service: set-up failed (%s): trying again in %g s", p.setup_error or "?", SETUP_RETRY_S)
            self.link.send_statustext(f"companion: setup failed: {p.setup_error}"[:50], MAV_SEVERITY_WARNING)
        self._save()

    def _run_check(self) -> None:
        """The pre-flight check on the open link (bounded, a few seconds; nothing flies yet)."""
        self.state = "checking"
        self._save()
        try:
            from companion.check.run import CheckOptions, run_check

            report = run_check(self.link, self.cfg.vehicle, self.cfg.profile, self.cfg.gains,
                               CheckOptions(link_timeout_s=self.cfg.link_timeout_s, key_path=self.scfg.key_path))
        except Exception as exc:  # noqa: BLE001 - the check informs; its failure must not end the service
            log.exception("service: pre-flight check")
            self.check = {"ok": False, "summary": f"check: error: {exc}", "failed": ["error"]}
        else:
            for line in report.lines():
                log.info("service: %s", line)
            self.check = {"ok": report.ok, "summary": report.summary(), "failed": report.failed}
            if self.logs is not None:
                try:
                    report.write_json(self.logs.root / "check.json")
                except OSError as exc:
                    log.warning("service: cannot write check.json: %s", exc)
        text = "companion: check PASS" if self.check["ok"] else \
            "companion: check FAIL: " + ", ".join(self.check["failed"])
        self.link.send_statustext(text[:50], MAV_SEVERITY_INFO if self.check["ok"] else MAV_SEVERITY_WARNING)

    def _announce_ready(self, now: float) -> None:
        why = readiness(self.link, self.cfg.profile, self.prep.setup_done, now)
        text = "companion: ready, waiting for a landing request" if why == REASON_NONE else \
            f"companion: waiting ({REASONS[why]})"
        self.link.send_statustext(text[:50], MAV_SEVERITY_INFO)
        log.info("service: %s", text)
        self._next_ready_wall = now + self.scfg.ready_period_s

    # -- requests --------------------------------------------------------------------------------------
    def _handle_commands(self, now: float) -> None:
        q = self.link.commands_in
        while q:
            msg = q.popleft()
            src = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
            command = int(msg.command)
            if not is_request(msg):
                self.link.send_command_ack(command, MAV_RESULT_UNSUPPORTED, src)
                self._count("unsupported")
                continue
            result, reason, text = self._answer(action_of(msg), now)
            self.link.send_command_ack(command, result, src, reason)
            words = {MAV_RESULT_ACCEPTED: "accepted", MAV_RESULT_TEMPORARILY_REJECTED: "not now",
                     MAV_RESULT_DENIED: "denied"}[result]
            line = f"request {words}: {text}" if text else f"request {words}"
            self.link.send_statustext(line[:50], MAV_SEVERITY_INFO if result == MAV_RESULT_ACCEPTED else MAV_SEVERITY_WARNING)
            log.info("service: %s (param1 %r from %d/%d)", line, msg.param1, src[0], src[1])

    def _count(self, key: str) -> None:
        self.requests[key] = self.requests.get(key, 0) + 1

    def _answer(self, action: int | None, now: float) -> tuple[int, int, str]:
        """(MAV_RESULT, reason code, words) of a request in the current state."""
        if action is None:
            self._count("bad_action")
            return MAV_RESULT_DENIED, REASON_BAD_ACTION, REASONS[REASON_BAD_ACTION]
        if self._stop:
            return MAV_RESULT_TEMPORARILY_REJECTED, REASON_STOPPING, REASONS[REASON_STOPPING]
        s = self.sortie
        if action == ACTION_CANCEL:
            if s is None:
                self._count("cancel_refused")
                return MAV_RESULT_DENIED, REASON_NOTHING_TO_CANCEL, REASONS[REASON_NOTHING_TO_CANCEL]
            ok, what = s.cancel("ground station")
            self._count("cancel_accepted" if ok else "cancel_refused")
            if ok:
                return MAV_RESULT_ACCEPTED, REASON_NONE, f"cancel: {what}"
            return MAV_RESULT_DENIED, REASON_ON_DECK, what
        if s is not None:  # land or query during a sortie: it is landing (a repeated request)
            self._count("land_repeated" if action == ACTION_LAND else "query")
            return MAV_RESULT_ACCEPTED, REASON_NONE, "landing in progress"
        why = readiness(self.link, self.cfg.profile, self.prep.setup_done, now)
        if why != REASON_NONE:
            self._count("land_not_now" if action == ACTION_LAND else "query")
            return MAV_RESULT_TEMPORARILY_REJECTED, why, REASONS[why]
        if action == ACTION_QUERY:
            self._count("query")
            return MAV_RESULT_ACCEPTED, REASON_NONE, "ready"
        self._count("land_accepted")
        self._start_sortie()
        return MAV_RESULT_ACCEPTED, REASON_NONE, "landing"

    # -- sorties ---------------------------------------------------------------------------------------
    def _start_sortie(self) -> None:
        logs = self.logs.open_sortie() if self.logs is not None else None
        if self.logs is not None and logs is not None:
            self.logs.prune(keep=logs.directory)  # room for this one: the cap plus one sortie at most
        for t in self.link.transports:  # the sortie's traffic into its own companion.tlog
            t.tlog = logs.tlog if logs is not None else None
        d = SortieDaemon(self.cfg, self.link, logs, self.clock)
        d.adopt_setup(self.prep)
        d.begin()
        self.sortie = d
        self.state = "landing"
        self.sorties.append({"n": len(self.sorties) + 1, "dir": str(logs.directory) if logs and logs.directory else None,
                             "started_wall": time.time(), "outcome": None, "cancelled": False})
        log.info("service: sortie %d begins (%s)", len(self.sorties), self.sorties[-1]["dir"])
        self._save()

    def _step_sortie(self, wait_s: float) -> None:
        d = self.sortie
        assert d is not None
        d.step(wait_s)
        self._handle_commands(self.clock())
        if d.finished:
            self._end_sortie()

    def _end_sortie(self) -> None:
        d = self.sortie
        assert d is not None
        d.shutdown()  # the outcome in run.json, the logs closed (a stop: safe setpoint and hold first)
        for t in self.link.transports:
            t.tlog = None  # waiting traffic is not recorded (service.json and companion.log are)
        entry = self.sorties[-1]
        entry.update(outcome=d.phase.value, reason=d.phase_reason, exit_code=int(d.exit_code or 0),
                     cancelled=bool(d.cancel_reason), ended_wall=time.time(), ticks=d.ticks,
                     touchdown=d.touchdown)
        self.sortie = None
        # back to waiting: answers go out at once again (no frame to wait for)
        self.link.send_deferred()
        self.link.defer_replies = False
        if self.logs is not None:  # the newest sortie is always kept whole, whatever the caps
            self.logs.prune(keep=d.logs.directory if d.logs is not None else None)
        log.info("service: sortie %d ended: %s (%s)%s", entry["n"], d.phase.value, d.phase_reason,
                 ", cancelled" if entry["cancelled"] else "")
        if self.scfg.max_sorties and len(self.sorties) >= self.scfg.max_sorties:
            self.request_stop(f"{self.scfg.max_sorties} sorties served")
        if not self._stop:
            self.state = "waiting"
            self._announce_ready(self.clock())
        self._save()

    # -- record ------------------------------------------------------------------------------------------
    def _save(self) -> None:
        if self._record is None:
            return
        self._record.data = {"state": self.state, "stop_reason": self.stop_reason, "sorties": self.sorties,
                             "requests": self.requests, "setup_error": self.prep.setup_error, "check": self.check,
                             "setpoint_timeout": self.prep.setpoint_timeout, "offboard_loss": self.prep.offboard_loss,
                             "logs_deleted": self.logs.deleted if self.logs is not None else 0,
                             "identity": self.cfg.identity, "updated_wall": time.time()}
        self._record.save()


__all__ = ["LandingService", "ServiceConfig"]
