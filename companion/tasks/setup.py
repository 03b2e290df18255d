"""The set-up task, started at the autopilot's first HEARTBEAT: the telemetry rates, the hover
thrust (which rebuilds the thrust mapping and the controller), the parameters the setpoint needs
(thrust, not climb rate), the autopilot's setpoint timeout and the offboard-loss failsafe.

A parameter that the landing cannot fly without ends the task with ``setup_error`` (the state
machine fails the set-up); the setpoint timeout and the failsafe are not fatal: a refusal is
logged and recorded in ``run.json`` (``setpoint_timeout``, ``offboard_loss``).
"""

from __future__ import annotations

import math
from collections.abc import Generator
from typing import TYPE_CHECKING, Any, Protocol

from companion.autopilot import AutopilotKind, AutopilotProfile, profile_for
from companion.control.thrust import HOVER_MAX, HOVER_MIN
from companion.link import MAV_SEVERITY_INFO, MSG_ID
from companion.tasks.base import Task, TaskHost, log, wait_tx

if TYPE_CHECKING:
    from companion.control.thrust import ThrustMapping
    from companion.link import CompanionLink
    from companion.logs import RunLogs


class SetupHost(TaskHost, Protocol):
    """The daemon as the set-up sees it: it reads the logs and the thrust mapping, rebuilds the
    mapping and the controller (:meth:`configure`), and writes its outcome."""

    setup_done: bool
    setup_error: str
    setpoint_timeout: dict[str, Any]
    offboard_loss: dict[str, Any]

    @property
    def logs(self) -> RunLogs | None: ...

    @property
    def thrust_map(self) -> ThrustMapping: ...

    def configure(self, kind: AutopilotKind, hover: float | None, source: str) -> None: ...


def setup_task(d: SetupHost) -> Task:
    kind = d.link.kind
    if kind is None:
        hb = d.link.heartbeat
        d.setup_error = (f"unknown autopilot (HEARTBEAT.autopilot = {hb.autopilot if hb else '?'}): "
                         "use --autopilot-type px4 or ardupilot")
        return
    d.configure(kind, None, "fallback")
    p = d.profile
    txs = [d.link.set_message_interval(MSG_ID["LOCAL_POSITION_NED"], p.control_rate_hz),
           d.link.set_message_interval(MSG_ID["ATTITUDE_QUATERNION"], p.control_rate_hz),
           d.link.set_message_interval(MSG_ID["EXTENDED_SYS_STATE"], p.status_rate_hz)]
    for tx in txs:
        yield from wait_tx(tx)
        if not tx.ok:
            log.warning("%s: %s (continuing with the autopilot's default rate)", tx.label, tx.error)
    ap = profile_for(kind)
    ptx = d.link.read_param(ap.hover_param)
    yield from wait_tx(ptx)
    if ptx.ok and ptx.result is not None and HOVER_MIN <= ptx.result <= HOVER_MAX:
        d.configure(kind, ptx.result, ap.hover_param)
    else:
        why = ptx.error or f"value {ptx.result!r} outside {HOVER_MIN}-{HOVER_MAX}"
        log.warning("hover thrust %s not read (%s): using the fallback %.3f", ap.hover_param, why,
                    d.thrust_map.hover_thrust)
    for name, bits in ap.required_param_bits:
        rtx = d.link.read_param(name)
        yield from wait_tx(rtx)
        if not rtx.ok or rtx.result is None:
            d.setup_error = f"cannot read {name}: {rtx.error}"
            return
        want = int(rtx.result) | int(bits)
        if want != int(rtx.result):
            stx = d.link.set_param(name, float(want), rtx.result_type or 9)
            yield from wait_tx(stx)
            if not stx.ok:
                d.setup_error = (f"cannot set {name} = {want} (bit {bits}: thrust, not climb rate): "
                                 f"{stx.error}")
                return
        log.info("%s = %d verified", name, want)
    yield from set_setpoint_timeout(d, ap)
    yield from set_offboard_loss_action(d, ap)
    d.setup_done = True
    if d.logs is not None:  # at once: a companion killed later still leaves what it set up
        d.logs.record_run(setpoint_timeout=d.setpoint_timeout, offboard_loss=d.offboard_loss)
    d.link.send_statustext("companion: setup done", MAV_SEVERITY_INFO)


def ensure_param(link: CompanionLink, name: str, want: float) -> Generator[None, None, dict[str, Any]]:
    """Read ``name``; if it is not ``want``, set it and verify the read-back. Returns the
    record for ``run.json``: ``{"param", "value", "state"}`` (not fatal: a refusal is logged)."""
    rtx = link.read_param(name)
    yield from wait_tx(rtx)
    if not rtx.ok or rtx.result is None:
        log.warning("%s not read (%s): the autopilot keeps its own value", name, rtx.error)
        return {"param": name, "value": None, "state": f"not read: {rtx.error}"}
    have = rtx.result
    if math.isclose(have, want, rel_tol=1e-6, abs_tol=1e-6):
        return {"param": name, "value": have, "state": "verified"}
    stx = link.set_param(name, want, rtx.result_type or 9)
    yield from wait_tx(stx)
    if stx.ok:
        log.info("%s = %g set and verified (was %g)", name, want, have)
        return {"param": name, "value": want, "state": "set and verified"}
    log.warning("%s not set to %g (%s): the autopilot keeps %g", name, want, stx.error, have)
    return {"param": name, "value": have, "state": f"not set: {stx.error}"}


def set_setpoint_timeout(d: SetupHost, ap: AutopilotProfile) -> Task:
    """Set and verify the autopilot's setpoint timeout (PX4 COM_OF_LOSS_T, ArduPilot
    GUID_TIMEOUT) to the profile's value: how long a link outage leaves the vehicle on the
    last setpoint (ArduPilot's default 3 s of the last thrust can reach a heaving deck). Not
    fatal: a refusal is logged and recorded (``run.json``: ``setpoint_timeout``)."""
    name, want = ap.setpoint_timeout_param, float(d.profile.autopilot_setpoint_timeout_s)
    if not name or want <= 0.0:
        d.setpoint_timeout = {"param": name, "value": None, "state": "left to the autopilot"}
        return
    d.setpoint_timeout = yield from ensure_param(d.link, name, want)


def set_offboard_loss_action(d: SetupHost, ap: AutopilotProfile) -> Task:
    """``offboard_loss_action: return``: set and verify the stack's return failsafe
    (:attr:`companion.autopilot.AutopilotProfile.return_failsafe_params`), so that a companion
    that dies or loses its link leaves the vehicle climbing clear of the deck. Not fatal;
    recorded in ``run.json`` (``offboard_loss``) and warned about when not in place."""
    if d.profile.offboard_loss_action != "return":
        d.offboard_loss = {"action": "left to the autopilot", "params": []}
        return
    if not ap.return_failsafe_params:
        d.offboard_loss = {"action": "none on this stack (levels at zero climb rate)", "params": []}
        return
    records = []
    for name, want in ap.return_failsafe_params:
        records.append((yield from ensure_param(d.link, name, want)))
    ok = all(r["state"] in ("verified", "set and verified") for r in records)
    d.offboard_loss = {"action": "return" if ok else "return (incomplete)", "params": records}
    if not ok:
        log.warning("the offboard-loss failsafe is not fully in place: %s",
                    "; ".join(f"{r['param']} {r['state']}" for r in records if "verified" not in r["state"]))
