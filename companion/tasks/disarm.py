"""The disarm task, started at TOUCHDOWN: idle on the deck for ``touchdown_idle_s``, then disarm
once the autopilot reports the vehicle landed (or, after ``disarm_timeout_s``, force it); give up
with ``disarm_error`` after twice the timeout. The state machine sees the HEARTBEAT (disarmed).

A stack whose land detector never reports landed in the companion's mode (ArduPilot in
GUIDED_NOGPS with thrust as throttle: :attr:`companion.autopilot.AutopilotProfile.reports_landed`)
is disarmed by force as soon as the idle is over: waiting ``disarm_timeout_s`` for a landed state
that cannot come leaves an armed vehicle at idle on a heaving, rolling deck for seconds."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from companion.link import MAV_CMD_COMPONENT_ARM_DISARM, MAV_LANDED_STATE_ON_GROUND
from companion.tasks.base import Task, TaskHost, wait_tx

if TYPE_CHECKING:
    from companion.autopilot import AutopilotProfile

FORCE_DISARM_MAGIC = 21196
"""param2 of MAV_CMD_COMPONENT_ARM_DISARM that disarms a vehicle the autopilot thinks flying."""


class DisarmHost(TaskHost, Protocol):
    """The daemon as the disarm task sees it: the error it leaves when the vehicle stays armed,
    and the stack's profile (None before the first HEARTBEAT)."""

    disarm_error: str

    @property
    def ap_profile(self) -> AutopilotProfile | None: ...


def disarm_task(d: DisarmHost) -> Task:
    p = d.profile
    w0, t0 = d.clock(), d.link.telemetry_s
    while d.elapsed(w0, t0) < p.touchdown_idle_s:
        yield
    forced = False
    no_landed_state = d.ap_profile is not None and not d.ap_profile.reports_landed
    while True:
        hb = d.link.heartbeat
        if hb is not None and not hb.armed:
            return
        elapsed = d.elapsed(w0, t0)
        if elapsed > 2.0 * p.disarm_timeout_s + p.touchdown_idle_s:
            d.disarm_error = "still armed"
            return
        landed = d.link.landed_state == MAV_LANDED_STATE_ON_GROUND
        if landed or no_landed_state or elapsed > p.disarm_timeout_s:
            forced = forced or no_landed_state or (elapsed > p.disarm_timeout_s and not landed)
            tx = d.link.command(MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_DISARM_MAGIC if forced else 0),
                                "disarm" + (" (forced)" if forced else ""))
            yield from wait_tx(tx)
            if tx.ok:
                w1, t1 = d.clock(), d.link.telemetry_s
                while d.elapsed(w1, t1) < 2.0:
                    hb = d.link.heartbeat
                    if hb is not None and not hb.armed:
                        return
                    yield
        w1, t1 = d.clock(), d.link.telemetry_s
        while d.elapsed(w1, t1) < 0.5:
            yield
