"""The companion's link: receive, dispatch, samples, sends, and the bounded waits.

:class:`CompanionLink` is the companion's side: the autopilot (and optionally a separate ship
link), the latest valid samples, the companion's HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER,
MAV_AUTOPILOT_INVALID, component 191, the vehicle's system id), the autopilot's HEARTBEAT with
its type detection, MAV_CMD_SET_MESSAGE_INTERVAL requests, STATUSTEXT and NAMED_VALUE_FLOAT. Its
transactions are :class:`companion.link.transactions.TransactionsMixin`, its counts
:class:`companion.link.health.HealthMixin`.

No I/O happens in constructors: connections are injected, and nothing is sent before the first
call to :meth:`CompanionLink.service` or a ``send_*`` method.
"""

from __future__ import annotations

import logging
import math
import select
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from companion.autopilot import MAV_AUTOPILOT_INVALID, AutopilotKind
from companion.errors import LinkError
from companion.link.config import LinkConfig
from companion.link.health import HealthMixin
from companion.link.packer import SetpointPacker
from companion.link.protocol import MAV_SEVERITY_INFO, MAV_STATE_ACTIVE, MAV_TYPE_ONBOARD_CONTROLLER
from companion.link.samples import AttitudeSample, DeckSample, HeartbeatInfo, PositionSample
from companion.link.transactions import (
    CommandTransaction,
    ParamTransaction,
    TransactionsMixin,
    TxState,
)
from companion.link.transport import Transport
from companion.link.validate import (
    MAVLINK1_ACCEPTED_IDS,
    TIME_RESET_BACKWARDS_S,
    Rejected,
    parse_attitude_quaternion,
    parse_heartbeat,
    parse_local_position,
    parse_odometry,
)

log = logging.getLogger("companion.link")  # the package's one logger, as before the split


@dataclass
class LinkEvent:
    """What :meth:`CompanionLink.poll` reports, in arrival order."""

    kind: str
    """``position`` (a valid LOCAL_POSITION_NED: a control tick), ``heartbeat`` (the autopilot's
    first one), ``statustext``."""
    sample: Any = None


class CompanionLink(TransactionsMixin, HealthMixin):
    """The companion's MAVLink side: autopilot (and ship) transports, samples, transactions.

    ``clock`` is the wall clock used for heartbeats, timeouts and sample receive times.
    """

    def __init__(self, autopilot: Transport, ship: Transport | None = None, config: LinkConfig | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.ap = autopilot
        self.ship = ship if ship is not None and ship is not autopilot else None
        self.cfg = config or LinkConfig()
        self.clock = clock
        self.position: PositionSample | None = None
        self.attitude: AttitudeSample | None = None
        self.deck: DeckSample | None = None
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
        self.counters: dict[str, int] = {"foreign": 0, "unknown_id": 0, "mavlink1": 0, "ticks_skipped": 0,
                                         "acks_unmatched": 0}
        self._commands: dict[int, CommandTransaction] = {}
        self._queued: dict[int, list[CommandTransaction]] = {}
        self._params: dict[str, ParamTransaction] = {}
        self._next_heartbeat_s: float | None = None
        self._telemetry_s: float = 0.0
        self._packer = self._make_packer()
        self.defer_replies = False
        """Frame-driven (a lockstep simulator): what the link would send on its own when an answer
        arrives (the next queued command, a PARAM_SET repeated after a wrong read-back) waits for
        :meth:`send_deferred`, which the daemon calls at each frame before its setpoint; sent at
        once, it would act at a frame that depends on how the datagrams batched."""
        self._deferred: list[Callable[[], None]] = []

    # -- transports ----------------------------------------------------------------------------

    def _make_packer(self) -> SetpointPacker | None:
        try:
            from companion.mav import mavlink2  # type: ignore[attr-defined, unused-ignore]

            if isinstance(self.ap.mav, mavlink2.MAVLink):
                return SetpointPacker(mavlink2)
        except Exception:  # noqa: BLE001 - no fast path, pymavlink's encoder is used
            pass
        return None

    @property
    def transports(self) -> list[Transport]:
        return [self.ap] + ([self.ship] if self.ship is not None else [])

    @property
    def factory(self) -> Any:
        """The pymavlink MAVLink object used to build messages."""
        return self.ap.mav

    def fileno_list(self) -> list[int]:
        return [fd for t in self.transports if (fd := t.fileno()) is not None]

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

    # -- receive -------------------------------------------------------------------------------

    def poll(self, budget_s: float | None = None) -> list[LinkEvent]:
        """Drain every transport without blocking, validate, update the samples.

        ``budget_s`` bounds the time spent reading (wall): under a flood the loop reads that much,
        ticks on what it has, and reads on at its next iteration, so the ticks keep their rate.
        Returns the events in arrival order; of several LOCAL_POSITION_NED in one drain only the
        last becomes a ``position`` event (the others are stale: counted as ``ticks_skipped``).
        """
        deadline = None if budget_s is None else time.monotonic() + float(budget_s)
        msgs: list[Any] = []
        for t in self.transports:
            msgs.extend(t.drain(deadline))
        now = self.clock()
        events: list[LinkEvent] = []
        last_pos_index = -1
        for msg in msgs:
            ev = self._dispatch(msg, now)
            if ev is not None:
                if ev.kind == "position":
                    if last_pos_index >= 0:
                        events[last_pos_index] = LinkEvent("skipped")
                        self.counters["ticks_skipped"] += 1
                    last_pos_index = len(events)
                events.append(ev)
        return [e for e in events if e.kind != "skipped"]

    def _dispatch(self, msg: Any, now: float) -> LinkEvent | None:
        try:
            mtype = msg.get_type()
            src_sys = msg.get_srcSystem()
            src_comp = msg.get_srcComponent()
        except Exception:  # noqa: BLE001
            self._reject("?", "malformed")
            return None
        if mtype.startswith("UNKNOWN"):
            # an id outside the dialect (pymavlink cannot check its CRC): counted, ignored
            self.counters["unknown_id"] += 1
            return None
        buf = getattr(msg, "_msgbuf", None)
        if buf and buf[0] == 0xFE and msg.get_msgId() not in MAVLINK1_ACCEPTED_IDS:
            self.counters["mavlink1"] += 1
            if self.counters["mavlink1"] == 1:
                log.warning("rejected a MAVLink 1 %s from system %s (counted from now on): the "
                            "contract is MAVLink 2, set the autopilot's link to MAVLink 2", mtype, src_sys)
            return None
        cfg = self.cfg
        try:
            if src_sys == cfg.vehicle_system_id and src_comp == cfg.autopilot_component_id:
                self.last_autopilot_rx_s = now
                return self._from_autopilot(mtype, msg, now)
            if src_sys == cfg.ship_system_id:
                return self._from_ship(mtype, msg, now)
        except Rejected as r:
            self._reject(mtype, str(r))
            return None
        except (AttributeError, TypeError, ValueError, OverflowError):
            self._reject(mtype, "malformed")
            return None
        if src_sys == cfg.vehicle_system_id and src_comp == cfg.companion_component_id:
            return None  # our own echo (a loopback or a router)
        self.counters["foreign"] += 1
        return None

    def _from_autopilot(self, mtype: str, msg: Any, now: float) -> LinkEvent | None:
        if mtype == "LOCAL_POSITION_NED":
            s = parse_local_position(msg, now)
            if self.position is not None:
                dt_ms = s.time_boot_ms - self.position.time_boot_ms
                if dt_ms <= 0 and -dt_ms < TIME_RESET_BACKWARDS_S * 1e3:
                    raise Rejected("stale_time")
            self.position = s
            self._telemetry_s = s.time_s
            return LinkEvent("position", s)
        if mtype == "ATTITUDE_QUATERNION":
            self.attitude = parse_attitude_quaternion(msg, now)
            return None
        if mtype == "HEARTBEAT":
            hb = parse_heartbeat(msg, now)
            if hb.autopilot == MAV_AUTOPILOT_INVALID:
                raise Rejected("not_an_autopilot")
            first = self.heartbeat is None
            self.heartbeat = hb
            self.heartbeat_rx_telemetry_s = self._telemetry_s
            detected = hb.kind
            if self.cfg.forced_kind is None:
                if detected is not None and self.kind is None:
                    self.kind = detected
            elif detected is not None and detected is not self.cfg.forced_kind and first:
                log.warning("autopilot reports %s but %s was forced", detected.value, self.cfg.forced_kind.value)
            return LinkEvent("heartbeat", hb) if first else None
        if mtype == "EXTENDED_SYS_STATE":
            ls = int(msg.landed_state)
            if not 0 <= ls <= 4:
                raise Rejected("out_of_range")
            self.landed_state = ls
            self.landed_state_rx_s = now
            return None
        if mtype == "COMMAND_ACK":
            self._on_command_ack(msg)
            return None
        if mtype == "PARAM_VALUE":
            self._on_param_value(msg)
            return None
        if mtype == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
            text = text.rstrip("\x00")
            self.status_texts.append((int(msg.severity), text))
            del self.status_texts[:-100]
            log.info("autopilot: %s", text)
            return LinkEvent("statustext", (int(msg.severity), text))
        return None

    def _from_ship(self, mtype: str, msg: Any, now: float) -> LinkEvent | None:
        if mtype == "ODOMETRY":
            s = parse_odometry(msg, now, self._telemetry_s)
            if self.deck is not None and s.time_usec < self.deck.time_usec and \
                    self.deck.time_usec - s.time_usec < TIME_RESET_BACKWARDS_S * 1e6:
                raise Rejected("stale_time")
            self.deck = s
            return None
        if mtype == "HEARTBEAT":
            self.ship_heartbeat = parse_heartbeat(msg, now)
            return None
        return None

    # -- freshness -----------------------------------------------------------------------------

    @property
    def telemetry_s(self) -> float:
        """The autopilot's telemetry clock: the latest LOCAL_POSITION_NED time (s)."""
        return self._telemetry_s

    def autopilot_age_s(self, now: float | None = None) -> float:
        """Wall seconds since any message from the autopilot (inf before the first)."""
        if self.last_autopilot_rx_s is None:
            return math.inf
        return (self.clock() if now is None else now) - self.last_autopilot_rx_s

    def deck_age_s(self) -> float:
        """Telemetry-clock seconds since the latest valid deck sample arrived (inf if none)."""
        if self.deck is None:
            return math.inf
        return max(0.0, self._telemetry_s - self.deck.rx_telemetry_s)

    def attitude_age_s(self) -> float:
        """Telemetry-clock age of the attitude relative to the latest position (inf if none)."""
        if self.attitude is None or self.position is None:
            return math.inf
        return abs(self.position.time_boot_ms - self.attitude.time_boot_ms) * 1e-3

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

    def send_named_value_float(self, time_boot_ms: int, name: str, value: float) -> None:
        self._send(self.factory.named_value_float_encode(int(time_boot_ms) & 0xFFFFFFFF, name.encode("ascii")[:10],
                                                         float(value)))

    def send_named_value_int(self, time_boot_ms: int, name: str, value: int) -> None:
        self._send(self.factory.named_value_int_encode(int(time_boot_ms) & 0xFFFFFFFF, name.encode("ascii")[:10],
                                                       max(-2**31, min(2**31 - 1, int(value)))))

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
