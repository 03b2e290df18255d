"""One sortie of the landing service: :class:`SortieDaemon`, the daemon of :mod:`companion.daemon`
with what a service needs around it.

* It starts on a link the service has already set up (:meth:`SortieDaemon.adopt_setup`): the
  set-up task ran once when the service connected, its results (hover thrust, setpoint timeout,
  offboard-loss failsafe) are copied, and the sortie begins in WAIT_LINK, which it leaves at its
  first evaluation when the telemetry and the deck data are fresh (the service accepted the
  request on the same rule).
* :meth:`SortieDaemon.cancel`: the ground station's cancel. In flight (CLIMB, TRACK, DESCEND) a
  wave-off to the safe height (the profile's ``safe_height_m``, the WAVE_OFF phase), then, once
  there, FAILED with the autopilot asked for its hold mode (never the retry a wave-off makes by
  itself); before flying (STREAM, ENGAGE) FAILED at once, the hold mode asked for if the
  companion's mode is already engaged; on the deck (TOUCHDOWN) refused: the disarm finishes.
* HOLD (no retries left) is not held by the companion in a service: it ends the sortie in FAILED
  with the autopilot's hold mode (the autopilot holds, the companion waits for a new request).

The daemon's loop, tick and state machine are unchanged; only the phase-entry and evaluation
hooks are wrapped, and the service steps the loop (:meth:`Daemon.step`) itself.
"""

from __future__ import annotations

import logging
from typing import Any

from companion.daemon import Daemon
from companion.daemon_inputs import PhaseTimes, state_machine_inputs
from companion.daemon_record import record_identity
from companion.link import MAV_SEVERITY_WARNING
from companion.statemachine import FLIGHT_PHASES, Phase
from companion.tasks.linkloss import request_hold_mode, still_ours

log = logging.getLogger("companion.daemon")


class SortieDaemon(Daemon):
    """A :class:`~companion.daemon.Daemon` for one sortie of the service (module docstring)."""

    cancel_reason: str = ""
    """Non-empty once the ground station cancelled this sortie."""

    def adopt_setup(self, prep: Daemon) -> None:
        """Take the results of the service's set-up (``prep`` ran :func:`setup_task`)."""
        tm = prep.thrust_map
        self.configure(tm.kind, tm.hover_thrust if tm.hover_source != "fallback" else None, tm.hover_source)
        self.setpoint_timeout = dict(prep.setpoint_timeout)
        self.offboard_loss = dict(prep.offboard_loss)
        self.setup_done = True

    def begin(self) -> None:
        """What :meth:`Daemon.run` does before its loop: the start times and ``run.json``'s
        identity; the link's HEARTBEAT is already there (the set-up deadline starts now)."""
        now = self.clock()
        self._start_wall = now
        self._first_hb_wall = now
        self._first_hb_tel = self.link.telemetry_s
        self.phase_times = PhaseTimes(self.link.telemetry_s, now)
        record_identity(self.logs, self.cfg.gains, self.cfg.identity)
        if self.logs is not None:
            self.logs.record_run(setpoint_timeout=self.setpoint_timeout, offboard_loss=self.offboard_loss)

    @property
    def finished(self) -> bool:
        return self.phase.terminal

    # -- the ground station's cancel -------------------------------------------------------------
    def cancel(self, reason: str) -> tuple[bool, str]:
        """The ground station cancels the landing: (accepted, what happens)."""
        ph = self.phase
        if ph.terminal:
            return False, "the sortie has ended"
        if ph is Phase.TOUCHDOWN:
            return False, "on the deck: the disarm finishes"
        self.cancel_reason = reason
        if ph in FLIGHT_PHASES:
            self._enter(Phase.WAVE_OFF, f"cancelled: {reason}", None)
            return True, "wave-off to the safe height, then the autopilot's hold"
        if ph is Phase.WAVE_OFF:
            return True, "wave-off under way, then the autopilot's hold"
        ours = still_ours(self.link, self.ap_profile)
        self._enter(Phase.FAILED, f"cancelled: {reason}", None)
        if ours and self._hold_tx is None and (tx := request_hold_mode(self.link, self.ap_profile)) is not None:
            self._hold_tx = tx  # engaged but not yet flying the procedure: the autopilot's hold now
        return True, "stopped before the approach" + (", the autopilot's hold" if ours else "")

    # -- hooks around the daemon's state machine --------------------------------------------------
    def _evaluate(self, now: float, cmd: Any = None, at_tick: bool = True) -> None:
        if self.cancel_reason and self.phase is Phase.WAVE_OFF:
            inp = state_machine_inputs(self, now, at_tick)
            if inp.link_ok and inp.climb_done:
                self._enter(Phase.FAILED, "cancelled: at the safe height, autopilot hold", cmd)
                return
        super()._evaluate(now, cmd, at_tick)

    def _enter(self, phase: Phase, reason: str, cmd: Any) -> None:
        super()._enter(phase, reason, cmd)
        if phase is Phase.HOLD:
            # a service does not hold the vehicle itself: the autopilot's hold, then wait
            super()._enter(Phase.FAILED, f"{reason}: autopilot hold", cmd)
        elif phase is Phase.CLIMB and self.cancel_reason:  # cannot happen (see _evaluate): guard
            self.link.send_statustext("companion: cancelled, no retry", MAV_SEVERITY_WARNING)
            super()._enter(Phase.FAILED, "cancelled: no retry", cmd)


__all__ = ["SortieDaemon"]
