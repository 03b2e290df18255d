"""The engage task, started at ENGAGE (after the setpoints have streamed): ask for the
companion's mode (OFFBOARD / GUIDED) until the HEARTBEAT shows it, then arm until the HEARTBEAT
shows armed; ``max_engage_attempts`` attempts, each wait bounded by ``engage_timeout_s``. The
state machine sees the HEARTBEAT (engaged, armed) or ``engage_error``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from companion.link import MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE
from companion.tasks.base import Task, TaskHost, wait_tx

if TYPE_CHECKING:
    from companion.autopilot import AutopilotProfile
    from companion.link import CompanionLink


class EngageHost(TaskHost, Protocol):
    """The daemon as the engage task sees it: the autopilot's profile (set by the set-up), and
    the error it leaves when every attempt failed."""

    engage_error: str

    @property
    def ap_profile(self) -> AutopilotProfile | None: ...


def _armed(link: CompanionLink) -> bool:
    hb = link.heartbeat
    assert hb is not None  # the engage runs after the mode showed in a HEARTBEAT; never cleared
    return hb.armed


def engage_task(d: EngageHost) -> Task:
    ap = d.ap_profile
    assert ap is not None
    p = d.profile
    last_error = ""
    for _attempt in range(1, p.max_engage_attempts + 1):
        hb = d.link.heartbeat
        if hb is None or not ap.is_offboard(hb.custom_mode):
            tx = d.link.command(MAV_CMD_DO_SET_MODE, (1, ap.offboard_mode_param2, 0),
                                f"DO_SET_MODE {ap.offboard_mode_param2}")
            yield from wait_tx(tx)
            if not tx.ok:
                last_error = tx.error
                w0, t0 = d.clock(), d.link.telemetry_s
                while d.elapsed(w0, t0) < 0.5:
                    yield
                continue
        w0, t0 = d.clock(), d.link.telemetry_s
        while d.elapsed(w0, t0) < p.engage_timeout_s:
            hb = d.link.heartbeat
            if hb is not None and ap.is_offboard(hb.custom_mode):
                break
            yield
        else:
            last_error = f"HEARTBEAT does not show the mode after {p.engage_timeout_s:g} s"
            continue
        if not _armed(d.link):
            tx = d.link.command(MAV_CMD_COMPONENT_ARM_DISARM, (1, 0), "arm")
            yield from wait_tx(tx)
            if not tx.ok:
                last_error = tx.error
                continue
            w0, t0 = d.clock(), d.link.telemetry_s
            while d.elapsed(w0, t0) < p.engage_timeout_s and not _armed(d.link):
                yield
            if not _armed(d.link):
                last_error = "HEARTBEAT does not show armed"
                continue
        return
    d.engage_error = f"{last_error} ({p.max_engage_attempts} attempts)"
