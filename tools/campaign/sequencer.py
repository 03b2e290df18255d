"""The landing procedure of a batch: :mod:`companion.procedure`, driven without a link.

The procedure is :class:`companion.procedure.LandingProcedure` with batch B (the references per
phase, contact and ellipsoid timers, climb / wave-off / transfer set-up: the very code the daemon
runs with B = 1) and :func:`companion.statemachine.transition`, called per landing per tick. Only
the daemon's link work is left out: the link phases (WAIT_LINK, STREAM, ENGAGE) are skipped, a
batch starts in CLIMB at t = 0 with the vehicles hovering, armed, under the companion's control,
the deck data always fresh.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from companion.control.law import LandingController, Measurement
from companion.params import VehicleParams
from companion.procedure import PHASES, LandingProcedure
from companion.profile import LandingProfile
from companion.statemachine import Inputs, Phase, transition
from tools.landing_metrics import PHASE_CODE

_CODE_OF = np.array([PHASE_CODE[ph.value] for ph in PHASES], dtype=np.int8)


class BatchLanding:
    """B landings through :class:`companion.procedure.LandingProcedure` (the daemon's own
    procedure, batch B) and :func:`companion.statemachine.transition` per member.

    Only what the daemon does on its link is replaced: the link phases are skipped (the batch
    starts in CLIMB), the link inputs of :class:`companion.statemachine.Inputs` are constants
    (link up, streamed, engaged, the deck data always fresh), arming is the world's.
    """

    def __init__(self, profile: LandingProfile, vehicle: VehicleParams, controller: LandingController,
                 batch: int) -> None:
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

    def evaluate(self, t: float, meas: Measurement, landed: np.ndarray,
                 deck_over_limits: Sequence[str] | None = None) -> None:
        """The state machine for every member not yet terminal (bounded chain of transitions);
        ``deck_over_limits`` (B reasons, "" within them): the deck limits' input (None: none)."""
        p = self.p
        for i in range(self.b):
            ph = self.proc.phase[i]
            if ph.terminal:
                continue
            extra: dict[str, Any] = {"deck_over_limits": deck_over_limits[i]} if deck_over_limits is not None else {}
            for _ in range(3):
                inp = Inputs(phase_time_s=t - self.phase_t0[i], deck_age_s=0.0, streamed_s=p.stream_before_engage_s,
                             engaged=True, armed=bool(self.armed[i]), landed=bool(landed[i]),
                             **self.proc.inputs(i, t), **extra)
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
