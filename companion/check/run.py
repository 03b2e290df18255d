"""``companion --check``: everything short of arming, on an open :class:`CompanionLink`.

:func:`run_check` is the entry point (the CLI's ``--check`` and the service's readiness both call
it): it waits for the autopilot's HEARTBEAT, asks for AUTOPILOT_VERSION
(MAV_CMD_REQUEST_MESSAGE, falling back to MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES), requests the
telemetry rates the companion flies with (MAV_CMD_SET_MESSAGE_INTERVAL, as the set-up does: not
persistent), reads every parameter the companion would set (PARAM_REQUEST_READ only: never a
PARAM_SET), listens for ``window_s`` and builds one item per check
(:mod:`companion.check.items`). Every wait is bounded: the whole check ends at most
``rates_wait_s + settle_s + window_s + answer_wait_s`` (4.8 s) after the HEARTBEAT, and about 3 s
after it when the autopilot answers.
"""

from __future__ import annotations

import logging
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

from companion.autopilot import AutopilotKind, profile_for
from companion.check import items as it
from companion.check.collect import Collector
from companion.check.report import CheckItem, CheckReport, Status
from companion.errors import LinkError
from companion.gain_fit import HOVER_TOLERANCE
from companion.gainfile import GainSet
from companion.link import MSG_ID, CommandTransaction, CompanionLink, ParamTransaction
from companion.params import VehicleParams
from companion.profile import LandingProfile

log = logging.getLogger(__name__)

MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MSG_AUTOPILOT_VERSION = 148

ITEM_NAMES = ("link", "identity", "rate-position", "rate-attitude", "params", "hover", "gain-fit",
              "deck", "deck-noise", "signing")
"""Every item, in report order (stable names: the JSON report and the tests use them)."""


@dataclass(frozen=True)
class CheckOptions:
    """Bounds and tolerances of :func:`run_check` (wall seconds)."""

    link_timeout_s: float = 5.0
    """Wait for the first HEARTBEAT (when the link has none yet)."""
    settle_s: float = 0.3
    """After the rate requests are answered (or ``rates_wait_s`` passed), before listening."""
    rates_wait_s: float = 1.0
    window_s: float = 2.0
    """How long the rates, jitter and deck noise are measured."""
    answer_wait_s: float = 1.5
    """Longest wait for an outstanding answer after the window."""
    answer_timeout_s: float = 0.4
    answer_attempts: int = 3
    hover_tolerance: float = HOVER_TOLERANCE
    noise_tolerance: float = it.NOISE_TOLERANCE
    rate_tolerance: float = it.RATE_TOLERANCE
    key_path: str | None = None
    """The signing key file given (``--signing-key``), for the report; whether it is loaded is
    read from the link's transports."""


def planned_params(kind: AutopilotKind, profile: LandingProfile) -> list[tuple[str, str, Callable[[float], float | None]]]:
    """The parameters the companion's set-up reads or sets (:mod:`companion.tasks.setup`), from
    the same sources: ``(name, why, want)`` with ``want(current)`` the value it would set (None:
    read only)."""
    ap = profile_for(kind)
    out: list[tuple[str, str, Callable[[float], float | None]]] = [
        (ap.hover_param, "hover thrust (read only)", lambda _have: None)]
    def with_bits(bits: int) -> Callable[[float], float | None]:
        return lambda have: float(int(have) | int(bits))

    def constant(value: float) -> Callable[[float], float | None]:
        return lambda _have: float(value)

    for name, bits in ap.required_param_bits:
        out.append((name, f"bit {bits}: thrust, not climb rate", with_bits(bits)))
    if ap.setpoint_timeout_param and profile.autopilot_setpoint_timeout_s > 0.0:
        out.append((ap.setpoint_timeout_param, "setpoint timeout", constant(profile.autopilot_setpoint_timeout_s)))
    if profile.offboard_loss_action == "return":
        for name, value in ap.return_failsafe_params:
            out.append((name, "offboard-loss return", constant(value)))
    return out


def _skipped(reason: str, names: tuple[str, ...]) -> list[CheckItem]:
    return [CheckItem(n, Status.SKIP, f"not checked: {reason}") for n in names]


def run_check(link: CompanionLink, vehicle: VehicleParams, profile: LandingProfile, gains: GainSet,
              options: CheckOptions | None = None) -> CheckReport:
    """Run every check on ``link`` (open; its HEARTBEAT may have arrived already) and return the
    report. Sends only HEARTBEAT, COMMAND_LONG (REQUEST_MESSAGE, SET_MESSAGE_INTERVAL) and
    PARAM_REQUEST_READ: nothing that arms, moves or reconfigures the vehicle."""
    opt = options or CheckOptions()
    t_begin = time.monotonic()
    context = {"vehicle_system_id": link.cfg.vehicle_system_id, "ship_system_id": link.cfg.ship_system_id,
               "gains": str(gains.path), "gains_sha256": gains.sha256, "control_rate_hz": profile.control_rate_hz}
    col = Collector(link.cfg)
    signing_before = link.ap.signing_counters()
    link.rx_observers.append(col)
    try:
        if link.heartbeat is None:
            try:
                link.wait_heartbeat(opt.link_timeout_s)
            except LinkError as exc:
                items = [CheckItem("link", Status.FAIL, str(exc))] + _skipped("no HEARTBEAT", ITEM_NAMES[1:-1])
                items.append(it.signing_item(link, col, opt.key_path, signing_before))
                return CheckReport(tuple(items), context, time.monotonic() - t_begin)
        context["heartbeat_wait_s"] = time.monotonic() - t_begin
        return _run(link, vehicle, profile, gains, opt, col, context, time.monotonic(), signing_before)
    finally:
        link.rx_observers.remove(col)


def _run(link: CompanionLink, vehicle: VehicleParams, profile: LandingProfile, gains: GainSet,
         opt: CheckOptions, col: Collector, context: dict[str, object], t_begin: float,
         signing_before: dict[str, int]) -> CheckReport:
    kind = link.kind
    to, n = opt.answer_timeout_s, opt.answer_attempts
    t_sent = link.clock()
    version_tx = link.command(MAV_CMD_REQUEST_MESSAGE, (MSG_AUTOPILOT_VERSION,),
                              "REQUEST_MESSAGE AUTOPILOT_VERSION", timeout_s=to, attempts=n)
    fallback_tx: CommandTransaction | None = None
    rate_txs = {name: link.set_message_interval(MSG_ID[name], profile.control_rate_hz)
                for name in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION")}
    planned = planned_params(kind, profile) if kind is not None else []
    param_txs: dict[str, ParamTransaction] = {name: link.read_param(name, timeout_s=to, attempts=n)
                                              for name, _why, _want in planned}
    hard = time.monotonic() + opt.rates_wait_s + opt.settle_s + opt.window_s + opt.answer_wait_s
    rates_deadline = time.monotonic() + opt.rates_wait_s
    listen_from: float | None = None  # link clock
    listen_until_mono: float | None = None
    while True:
        mono = time.monotonic()
        now = link.clock()
        if listen_from is None and (all(tx.done for tx in rate_txs.values()) or mono >= rates_deadline):
            listen_from = now + opt.settle_s
            listen_until_mono = mono + opt.settle_s + opt.window_s
        if version_tx.done and not version_tx.ok and version_tx.result is not None and fallback_tx is None:
            # refused (not timed out): older PX4 answers only REQUEST_AUTOPILOT_CAPABILITIES
            fallback_tx = link.command(MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,),
                                       "REQUEST_AUTOPILOT_CAPABILITIES", timeout_s=to, attempts=n)
        answers_done = all(tx.done for tx in param_txs.values()) and version_tx.done \
            and (fallback_tx is None or fallback_tx.done)
        version_done = col.autopilot_version is not None or (version_tx.done and not version_tx.ok
                                                             and (fallback_tx is None or fallback_tx.done))
        window_done = listen_until_mono is not None and mono >= listen_until_mono
        if (window_done and answers_done and version_done) or mono >= hard:
            break
        link.service(now)
        link.send_deferred()  # a frame-driven link holds its follow-ups for the caller
        link.wait_readable(0.005)
        link.poll()
    assert listen_from is not None
    rtts = [col.acks_s[MAV_CMD_REQUEST_MESSAGE] - t_sent] if MAV_CMD_REQUEST_MESSAGE in col.acks_s else []
    rtts += [col.param_values_s[n] - t_sent for n in param_txs if n in col.param_values_s]
    # the shortest answer: the path's latency (the later answers of the batch queue behind it)
    delay_s = min(rtts) if rtts else math.nan
    context.update({"autopilot": kind.value if kind is not None else None, "delay_s": delay_s,
                    "delay_median_s": statistics.median(rtts) if rtts else math.nan,
                    "delay_answers": len(rtts), "window_s": opt.window_s})
    fit = it.fit_for(gains, vehicle, kind, param_txs, profile, delay_s, opt.hover_tolerance)
    items = [
        it.link_item(link, col, listen_from),
        it.identity_item(link, col, version_tx, fallback_tx),
        it.rate_item("rate-position", "LOCAL_POSITION_NED", col.position.since(listen_from),
                     profile.control_rate_hz, rate_txs["LOCAL_POSITION_NED"], opt.rate_tolerance),
        it.rate_item("rate-attitude", "ATTITUDE_QUATERNION", col.attitude.since(listen_from),
                     profile.control_rate_hz, rate_txs["ATTITUDE_QUATERNION"], opt.rate_tolerance),
        it.params_item(planned, param_txs, kind),
        it.hover_item(fit, kind, param_txs),
        it.gain_fit_item(fit, gains),
        it.deck_item(link, col, listen_from, profile, fit),
        it.deck_noise_item(col, listen_from, gains, opt.noise_tolerance),
        it.signing_item(link, col, opt.key_path, signing_before),
    ]
    return CheckReport(tuple(items), context, time.monotonic() - t_begin)
