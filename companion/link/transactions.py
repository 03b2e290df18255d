"""Command and parameter transactions: non-blocking state machines serviced by the link.

COMMAND_LONG with retries and the COMMAND_ACK check; PARAM_REQUEST_READ / PARAM_SET ->
PARAM_VALUE with set-and-verify. :class:`TransactionsMixin` is the part of
:class:`companion.link.CompanionLink` that starts them, matches the answers and retries or
times them out from :meth:`CompanionLink.service`, so the control loop keeps answering
telemetry while a command is in flight.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Any

from companion.autopilot import AutopilotKind
from companion.link.protocol import (
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_PARAM_TYPE_REAL32,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_IN_PROGRESS,
    MAV_RESULT_NAMES,
)

if TYPE_CHECKING:
    from companion.link.config import LinkConfig

log = logging.getLogger("companion.link")  # the package's one logger, as before the split


class TxState(Enum):
    PENDING = "pending"
    DONE = "done"
    FAILED = "failed"


class _Transaction:
    """What a command and a parameter transaction share: ``done`` and ``ok`` from ``state``."""

    state: TxState

    @property
    def done(self) -> bool:
        return self.state is not TxState.PENDING

    @property
    def ok(self) -> bool:
        return self.state is TxState.DONE


@dataclass
class CommandTransaction(_Transaction):
    """A COMMAND_LONG until its COMMAND_ACK: resent on timeout (``confirmation`` counts up), done
    on MAV_RESULT_ACCEPTED, failed on any other result or after the last attempt."""

    command: int
    params: tuple[float, ...]
    label: str
    timeout_s: float
    max_attempts: int
    attempts: int = 0
    deadline_s: float = 0.0
    state: TxState = TxState.PENDING
    result: int | None = None
    error: str = ""
    on_done: Callable[[CommandTransaction], None] | None = None


@dataclass
class ParamTransaction(_Transaction):
    """PARAM_REQUEST_READ (``value`` None) or PARAM_SET (``value`` set) until a matching PARAM_VALUE;
    a set is done only when the PARAM_VALUE echoes the value (set-and-verify)."""

    name: str
    value: float | None
    param_type: int
    timeout_s: float
    max_attempts: int
    attempts: int = 0
    deadline_s: float = 0.0
    state: TxState = TxState.PENDING
    result: float | None = None
    result_type: int | None = None
    error: str = ""


def decode_param_value(value: float, param_type: int, kind: AutopilotKind | None) -> float:
    """The value a PARAM_VALUE carries: PX4 sends integer parameters bytewise (the int32's bytes
    in the float field); ArduPilot casts them to float."""
    if kind is AutopilotKind.PX4 and param_type != MAV_PARAM_TYPE_REAL32 and param_type in (1, 2, 3, 4, 5, 6):
        return float(struct.unpack("<i", struct.pack("<f", float(value)))[0])
    return float(value)


def encode_param_value(value: float, param_type: int, kind: AutopilotKind | None) -> float:
    """The float field of a PARAM_SET for ``value`` (inverse of :func:`decode_param_value`)."""
    if kind is AutopilotKind.PX4 and param_type != MAV_PARAM_TYPE_REAL32 and param_type in (1, 2, 3, 4, 5, 6):
        return float(struct.unpack("<f", struct.pack("<i", int(round(value))))[0])
    return float(value)


class TransactionsMixin:
    """The link's transactions: one command per id in flight (the others queued), one
    transaction per parameter name; the state lives on :class:`CompanionLink`, which sets it up."""

    if TYPE_CHECKING:
        cfg: LinkConfig
        clock: Callable[[], float]
        kind: AutopilotKind | None
        counters: dict[str, int]
        defer_replies: bool
        _commands: dict[int, CommandTransaction]
        _queued: dict[int, list[CommandTransaction]]
        _params: dict[str, ParamTransaction]
        _deferred: list[Callable[[], None]]

        @property
        def factory(self) -> Any: ...

        def _send(self, msg: Any, ship_too: bool = False) -> None: ...

        def _reject(self, mtype: str, why: str) -> None: ...

    def command(self, command: int, params: Iterable[float], label: str = "", *,
                timeout_s: float | None = None, attempts: int | None = None, replace: bool = False,
                on_done: Callable[[CommandTransaction], None] | None = None) -> CommandTransaction:
        """Start a COMMAND_LONG to the autopilot.

        A COMMAND_ACK names only the command id, so one command per id is in flight: a second
        one with the same id waits in a queue until the first finishes (``replace``: the pending
        one and the queue are dropped instead, failed as ``superseded``).
        """
        p = tuple(float(v) for v in params) + (0.0,) * 7
        tx = CommandTransaction(int(command), p[:7], label or f"command {command}",
                                timeout_s if timeout_s is not None else self.cfg.command_timeout_s,
                                attempts if attempts is not None else self.cfg.command_retries + 1,
                                on_done=on_done)
        old = self._commands.get(tx.command)
        queue = self._queued.setdefault(tx.command, [])
        if replace:
            for o in ([old] if old is not None else []) + queue:
                if not o.done:
                    o.state, o.error = TxState.FAILED, "superseded"
            queue.clear()
        elif old is not None and not old.done:
            queue.append(tx)
            return tx
        self._commands[tx.command] = tx
        self._send_command(tx, self.clock())
        return tx

    def _next_queued(self, command: int) -> None:
        queue = self._queued.get(command)
        while queue:
            nxt = queue.pop(0)
            if not nxt.done:
                self._commands[command] = nxt
                def send(tx: CommandTransaction = nxt) -> None:
                    if not tx.done:
                        self._send_command(tx, self.clock())

                self._send_or_defer(send, nxt)
                return

    def _send_or_defer(self, send: Callable[[], None], tx: CommandTransaction | ParamTransaction) -> None:
        if not self.defer_replies:
            send()
            return
        tx.deadline_s = math.inf  # not due for a retry before it has been sent
        self._deferred.append(send)

    def defer(self, send: Callable[[], None]) -> None:
        """Run ``send`` at the next :meth:`send_deferred` (frame-driven: at the next frame, before
        its setpoint), after what is already held back."""
        self._deferred.append(send)

    def send_deferred(self) -> int:
        """Send what :attr:`defer_replies` held back, in order; returns how many."""
        todo, self._deferred = self._deferred, []
        for send in todo:
            send()
        return len(todo)

    def _send_command(self, tx: CommandTransaction, now: float) -> None:
        tx.attempts += 1
        tx.deadline_s = now + tx.timeout_s
        self._send(self.factory.command_long_encode(self.cfg.vehicle_system_id, self.cfg.autopilot_component_id,
                                                    tx.command, tx.attempts - 1, *tx.params))

    def _finish(self, tx: CommandTransaction, state: TxState, error: str = "") -> None:
        tx.state, tx.error = state, error
        if state is TxState.FAILED:
            log.warning("%s failed: %s", tx.label, error)
        if tx.on_done is not None:
            try:
                tx.on_done(tx)
            except Exception:  # noqa: BLE001
                log.exception("on_done of %s", tx.label)
        if self._commands.get(tx.command) is tx:
            self._next_queued(tx.command)

    def _on_command_ack(self, msg: Any) -> None:
        cmd, result = int(msg.command), int(msg.result)
        tx = self._commands.get(cmd)
        if tx is None or tx.done:
            self.counters["acks_unmatched"] += 1
            return
        tx.result = result
        if result == MAV_RESULT_ACCEPTED:
            self._finish(tx, TxState.DONE)
        elif result == MAV_RESULT_IN_PROGRESS:
            tx.deadline_s = self.clock() + tx.timeout_s
        else:
            self._finish(tx, TxState.FAILED, f"{tx.label}: {MAV_RESULT_NAMES.get(result, result)}")

    def set_message_interval(self, message_id: int, rate_hz: float) -> CommandTransaction:
        """MAV_CMD_SET_MESSAGE_INTERVAL (511): param1 message id, param2 interval in microseconds."""
        interval = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        return self.command(MAV_CMD_SET_MESSAGE_INTERVAL, (message_id, interval),
                            f"SET_MESSAGE_INTERVAL {message_id} {rate_hz:g} Hz")

    def read_param(self, name: str, *, timeout_s: float | None = None, attempts: int | None = None) -> ParamTransaction:
        tx = ParamTransaction(name, None, MAV_PARAM_TYPE_REAL32,
                              timeout_s if timeout_s is not None else self.cfg.command_timeout_s,
                              attempts if attempts is not None else self.cfg.command_retries + 1)
        self._start_param(tx)
        return tx

    def set_param(self, name: str, value: float, param_type: int = MAV_PARAM_TYPE_REAL32, *,
                  timeout_s: float | None = None, attempts: int | None = None) -> ParamTransaction:
        tx = ParamTransaction(name, float(value), int(param_type),
                              timeout_s if timeout_s is not None else self.cfg.command_timeout_s,
                              attempts if attempts is not None else self.cfg.command_retries + 1)
        self._start_param(tx)
        return tx

    def _start_param(self, tx: ParamTransaction) -> None:
        old = self._params.get(tx.name)
        if old is not None and not old.done:
            old.state, old.error = TxState.FAILED, "superseded"
        self._params[tx.name] = tx
        self._send_param(tx, self.clock())

    def _send_param(self, tx: ParamTransaction, now: float) -> None:
        tx.attempts += 1
        tx.deadline_s = now + tx.timeout_s
        f = self.factory
        if tx.value is None:
            self._send(f.param_request_read_encode(self.cfg.vehicle_system_id, self.cfg.autopilot_component_id,
                                                   tx.name.encode("ascii"), -1))
        else:
            wire = encode_param_value(tx.value, tx.param_type, self.kind)
            self._send(f.param_set_encode(self.cfg.vehicle_system_id, self.cfg.autopilot_component_id,
                                          tx.name.encode("ascii"), wire, tx.param_type))

    def _on_param_value(self, msg: Any) -> None:
        pid = msg.param_id
        if isinstance(pid, bytes):
            pid = pid.decode("ascii", "replace")
        name = str(pid).rstrip("\x00")
        tx = self._params.get(name)
        if tx is None or tx.done:
            return
        ptype = int(msg.param_type)
        value = decode_param_value(float(msg.param_value), ptype, self.kind)
        if not math.isfinite(value):
            self._reject("PARAM_VALUE", "not_finite")
            return
        tx.result, tx.result_type = value, ptype
        if tx.value is None:
            tx.state = TxState.DONE
            return
        if math.isclose(value, tx.value, rel_tol=1e-6, abs_tol=1e-6):
            tx.state = TxState.DONE
        elif tx.attempts >= tx.max_attempts:
            tx.state, tx.error = TxState.FAILED, f"{name} reads back {value:g}, expected {tx.value:g}"
            log.warning("PARAM_SET %s failed: %s", name, tx.error)
        else:
            self._send_or_defer(lambda: None if tx.done else self._send_param(tx, self.clock()), tx)

    def _retry_due(self, now: float) -> None:
        """Resend or time out the pending commands and parameters whose deadline passed."""
        pending = TxState.PENDING
        # only those due now (a cheap pass: every loop iteration calls this), each checked again
        # when its turn comes, as the earlier ones' outcomes may have finished it
        for tx in [c for c in self._commands.values() if c.state is pending and now >= c.deadline_s]:
            if tx.done or now < tx.deadline_s:
                continue
            if tx.attempts >= tx.max_attempts:
                self._finish(tx, TxState.FAILED, f"{tx.label}: no COMMAND_ACK after {tx.attempts} attempts")
            else:
                self._send_command(tx, now)
        for ptx in [p for p in self._params.values() if p.state is pending and now >= p.deadline_s]:
            if ptx.done or now < ptx.deadline_s:
                continue
            if ptx.attempts >= ptx.max_attempts:
                ptx.state = TxState.FAILED
                ptx.error = f"{ptx.name}: no PARAM_VALUE after {ptx.attempts} attempts"
                log.warning("parameter %s", ptx.error)
            else:
                self._send_param(ptx, now)
