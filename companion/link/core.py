"""The companion's link: its state, the transports, the sends, the service tick, the bounded waits.

:class:`CompanionLink` is the companion's side: the autopilot (and optionally a separate ship
link), the latest valid samples, the companion's HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER,
MAV_AUTOPILOT_INVALID, component 191, the vehicle's system id), the autopilot's HEARTBEAT with
its type detection, MAV_CMD_SET_MESSAGE_INTERVAL requests, STATUSTEXT and NAMED_VALUE_FLOAT. Its
receive path is :class:`companion.link.receive.ReceiveMixin`, its transactions
:class:`companion.link.transactions.TransactionsMixin`, its counts
:class:`companion.link.health.HealthMixin`; the state they share is set up here.

No I/O happens in constructors: connections are injected, and nothing is sent before the first
call to :meth:`CompanionLink.service` or a ``send_*`` method.
"""

from __future__ import annotations

import select
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

from companion.autopilot import MAV_AUTOPILOT_INVALID, AutopilotKind
from companion.errors import LinkError
from companion.link.config import LinkConfig
from companion.link.health import HealthMixin
from companion.link.packer import FramePacker, SetpointPacker
from companion.link.protocol import MAV_SEVERITY_INFO, MAV_STATE_ACTIVE, MAV_TYPE_ONBOARD_CONTROLLER
from companion.link.receive import ReceiveMixin
from companion.link.samples import AttitudeSample, DeckSample, HeartbeatInfo, PositionSample
from companion.link.transactions import (
    CommandTransaction,
    ParamTransaction,
    TransactionsMixin,
    TxState,
)
from companion.link.transport import Transport
from companion.link.validate import IGNORED_KINDS


class CompanionLink(ReceiveMixin, TransactionsMixin, HealthMixin):
    """The companion's MAVLink side: autopilot (and ship) transports, samples, transactions.

    ``clock`` is the wall clock used for heartbeats, timeouts and sample receive times.
    """

    def __init__(self, autopilot: Transport, ship: Transport | None = None, config: LinkConfig | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.ap = autopilot
        self.ship = ship if ship is not None and ship is not autopilot else None
        self.cfg = config or LinkConfig()
        self._transports = [self.ap] + ([self.ship] if self.ship is not None else [])
        self.clock = clock
        self.position: PositionSample | None = None
        self.attitude: AttitudeSample | None = None
        self.deck: DeckSample | None = None
        # imported here: companion.deck_source imports link modules (samples, validate)
        from companion.deck_source import DeckSourceSelector

        self.deck_source = DeckSourceSelector(self.cfg.deck_source, self.cfg.odometry_accel_filter_s)
        """Which source makes ``deck`` (ODOMETRY or the ship beacon, :mod:`companion.deck_source`)."""
        self.heartbeat: HeartbeatInfo | None = None
        self.ship_heartbeat: HeartbeatInfo | None = None
        self.landed_state: int | None = None
        self.landed_state_rx_s: float | None = None
        self.last_autopilot_rx_s: float | None = None
        self.heartbeat_rx_telemetry_s: float | None = None
        """The telemetry clock (latest LOCAL_POSITION_NED) when the latest autopilot HEARTBEAT came."""
        self.kind: AutopilotKind | None = self.cfg.forced_kind
        self.status_texts: list[tuple[int, str]] = []
        self.rejected: dict[str, int] = {}
        self.counters: dict[str, int] = {"mavlink1": 0, "unassigned_id": 0, "ticks_skipped": 0,
                                         "acks_unmatched": 0}
        self.ignored: dict[str, int] = dict.fromkeys(IGNORED_KINDS, 0)
        """Well-formed input not for the companion, by kind (``rx_ignored``): never bad input."""
        self.unknown_ids: dict[int, int] = {}
        """The ``unknown_id`` frames by message id."""
        self._commands: dict[int, CommandTransaction] = {}
        self._queued: dict[int, list[CommandTransaction]] = {}
        self._params: dict[str, ParamTransaction] = {}
        self._next_heartbeat_s: float | None = None
        self._telemetry_s: float = 0.0
        self._nvf: FramePacker | None = None
        self._nvi: FramePacker | None = None
        self._packer = self._make_packer()
        self.defer_replies = False
        """Frame-driven (a lockstep simulator): what the link would send on its own when an answer
        arrives (the next queued command, a PARAM_SET repeated after a wrong read-back) waits for
        :meth:`send_deferred`, which the daemon calls at each frame before its setpoint; sent at
        once, it would act at a frame that depends on how the datagrams batched."""
        self._deferred: list[Callable[[], None]] = []
        self.rx_observers: list[Callable[[Any, float], None]] = []
        """Called with every received message and the receive time, before validation (the
        pre-flight check's rates and AUTOPILOT_VERSION, :mod:`companion.check`); empty in flight."""
        self.service_hooks: list[Callable[[float], None]] = []
        """Called with the wall time at every :meth:`service` after the link's own work (the home on
        the pad, :mod:`companion.tasks.home`); empty by default."""
        self.commands_in: deque[Any] = deque(maxlen=16)
        """COMMAND_LONGs from another system addressed to the companion (its system and component
        id), oldest first: the service's landing requests (:mod:`companion.service`); bounded."""
        for t in self.transports:
            t.skip = self.skip_kind  # ignored ids counted without a decode (companion.link.fastpath)
            t.fast_decode = self._no_observer  # pymavlink's messages for a pre-flight observer

    # -- transports ----------------------------------------------------------------------------

    def _no_observer(self) -> bool:
        return not self.rx_observers

    def _make_packer(self) -> SetpointPacker | None:
        """The setpoint's packer (and those of NAMED_VALUE_FLOAT / _INT) for a pymavlink MAVLink 2
        connection; None (pymavlink's encoders) for anything else."""
        self._nvf = self._nvi = None
        try:
            from companion.mav import mavlink2  # type: ignore[attr-defined, unused-ignore]

            if isinstance(self.ap.mav, mavlink2.MAVLink):
                self._nvf = FramePacker(mavlink2.MAVLink_named_value_float_message, mavlink2.x25crc)
                self._nvi = FramePacker(mavlink2.MAVLink_named_value_int_message, mavlink2.x25crc)
                return SetpointPacker(mavlink2)
        except Exception:  # noqa: BLE001 - no fast path, pymavlink's encoder is used
            self._nvf = self._nvi = None
        return None

    @property
    def transports(self) -> list[Transport]:
        ts = self._transports
        if ts[0] is not self.ap or (ts[1] if len(ts) > 1 else None) is not self.ship:  # reassigned
            ts = self._transports = [self.ap] + ([self.ship] if self.ship is not None else [])
        return ts

    @property
    def factory(self) -> Any:
        """The pymavlink MAVLink object used to build messages."""
        return self.ap.mav

    def fileno_list(self) -> list[int]:
        ts = self.transports
        if len(ts) == 1:
            fd = ts[0].fileno()
            return [] if fd is None else [fd]
        return [fd for t in ts if (fd := t.fileno()) is not None]

    def wait_readable(self, timeout_s: float) -> bool:
        """Block until a transport is readable or ``timeout_s`` passes (never longer)."""
        fds = self.fileno_list()
        timeout_s = max(0.0, float(timeout_s))
        if not fds:
            if timeout_s > 0:
                time.sleep(min(timeout_s, 0.001))
            return True
        try:
            r, _, _ = select.select(fds, [], [], timeout_s)
        except (OSError, ValueError):
            return False
        return bool(r)

    # -- send ----------------------------------------------------------------------------------

    def _send(self, msg: Any, ship_too: bool = False) -> None:
        self.ap.send(msg)
        if ship_too and self.ship is not None:
            self.ship.send(msg)

    def send_heartbeat(self, system_status: int = MAV_STATE_ACTIVE) -> None:
        """The companion's HEARTBEAT: onboard controller, MAV_AUTOPILOT_INVALID (minimal.xml)."""
        self._send(self.factory.heartbeat_encode(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0,
                                                 system_status), ship_too=True)

    def send_setpoint(self, time_boot_ms: int, q: Iterable[float], body_rates: Iterable[float], thrust: float,
                      type_mask: int) -> None:
        """SET_ATTITUDE_TARGET to the autopilot (target component 1)."""
        r = [float(v) for v in body_rates]
        qq = [float(v) for v in q]
        tb = int(time_boot_ms) & 0xFFFFFFFF
        mav = self.ap.mav
        signing = getattr(getattr(mav, "signing", None), "sign_outgoing", False)
        if self._packer is not None and not signing and hasattr(self.ap.conn, "write"):
            self.ap.send_raw(self._packer.pack(mav, tb, self.cfg.vehicle_system_id, self.cfg.autopilot_component_id,
                                               int(type_mask), qq, r, float(thrust)))
            return
        self._send(self.factory.set_attitude_target_encode(
            tb, self.cfg.vehicle_system_id, self.cfg.autopilot_component_id, int(type_mask), qq, r[0], r[1], r[2],
            float(thrust)))

    def _raw_ok(self) -> bool:
        """The packers' conditions (:mod:`companion.link.packer`): an unsigned link that writes frames."""
        mav = self.ap.mav
        return (self._packer is not None and not getattr(getattr(mav, "signing", None), "sign_outgoing", False)
                and hasattr(self.ap.conn, "write"))

    def send_named_value_float(self, time_boot_ms: int, name: str, value: float) -> None:
        tb, nm, v = int(time_boot_ms) & 0xFFFFFFFF, name.encode("ascii")[:10], float(value)
        if self._nvf is not None and self._raw_ok():
            self.ap.send_raw(self._nvf.pack(self.ap.mav, tb, nm, v))
            return
        self._send(self.factory.named_value_float_encode(tb, nm, v))

    def send_named_value_int(self, time_boot_ms: int, name: str, value: int) -> None:
        tb, nm, v = int(time_boot_ms) & 0xFFFFFFFF, name.encode("ascii")[:10], max(-2**31, min(2**31 - 1, int(value)))
        if self._nvi is not None and self._raw_ok():
            self.ap.send_raw(self._nvi.pack(self.ap.mav, tb, nm, v))
            return
        self._send(self.factory.named_value_int_encode(tb, nm, v))

    def send_command_ack(self, command: int, result: int, target: tuple[int, int], result_param2: int = 0) -> None:
        """COMMAND_ACK to ``target`` (system, component): the answer to a command addressed to
        the companion (``result_param2``: the reason code of a refusal, docs/mavlink.md)."""
        self._send(self.factory.command_ack_encode(int(command), int(result), 0, int(result_param2),
                                                   int(target[0]), int(target[1])))

    def send_statustext(self, text: str, severity: int = MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT (50 characters; a longer text is cut)."""
        self._send(self.factory.statustext_encode(int(severity), text.encode("utf-8")[:50]))

    # -- service -------------------------------------------------------------------------------

    def service(self, now: float | None = None) -> None:
        """Heartbeat at its period; resend or time out pending commands and parameters."""
        now = self.clock() if now is None else now
        if self._next_heartbeat_s is None or now >= self._next_heartbeat_s:
            self.send_heartbeat()
            self._next_heartbeat_s = now + self.cfg.heartbeat_period_s
        self._retry_due(now)
        for hook in self.service_hooks:
            hook(now)

    # -- blocking helpers (every wait has a deadline) -------------------------------------------

    def wait_heartbeat(self, timeout_s: float) -> HeartbeatInfo:
        """Block until the autopilot's HEARTBEAT arrives; :class:`LinkError` after ``timeout_s``."""
        deadline = self.clock() + float(timeout_s)
        hard = time.monotonic() + float(timeout_s)  # also on the real clock: an injected clock may stand still
        while self.heartbeat is None:
            now = self.clock()
            if now >= deadline or time.monotonic() >= hard:
                raise LinkError(f"no HEARTBEAT from the autopilot (system {self.cfg.vehicle_system_id}) "
                                f"within {timeout_s:g} s")
            self.service(now)
            self.wait_readable(min(0.05, deadline - now))
            self.poll()
        return self.heartbeat

    def wait(self, tx: CommandTransaction | ParamTransaction, max_wait_s: float | None = None) -> bool:
        """Block until a transaction finishes (its own retries bound the wait); returns ``tx.ok``."""
        limit = (tx.timeout_s * (tx.max_attempts + 1)) if max_wait_s is None else max_wait_s
        deadline = self.clock() + limit
        hard = time.monotonic() + limit  # also on the real clock: an injected clock may stand still
        while not tx.done:
            now = self.clock()
            if now >= deadline or time.monotonic() >= hard:
                tx.state, tx.error = TxState.FAILED, "wait deadline passed"
                break
            self.service(now)
            self.wait_readable(min(0.02, max(0.0, deadline - now)))
            self.poll()
        return tx.ok
