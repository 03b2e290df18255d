"""Receive: drain the transports, validate, dispatch by source, keep the latest valid samples.

:class:`ReceiveMixin` is the part of :class:`companion.link.CompanionLink` on the hot path: a
message from the autopilot (system and component of :class:`LinkConfig`) or the ship becomes a
sample, a transaction's answer or a :class:`LinkEvent`; a rejected one is counted by kind (bad
input). Well-formed traffic that is not for the companion (ids outside the dialect, messages it
does not use, other systems' and components' messages, acknowledgements addressed to others, its
own echo) is counted as ignored (:data:`companion.link.validate.IGNORED_KINDS`), never as bad.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from companion.autopilot import MAV_AUTOPILOT_INVALID, AutopilotKind
from companion.link.fastdecode import FastMessage
from companion.link.fastpath import SkippedFrame
from companion.link.samples import AttitudeSample, DeckSample, HeartbeatInfo, PositionSample
from companion.link.validate import (
    MAVLINK1_ACCEPTED_IDS,
    MAX_ASSIGNED_MSG_ID,
    TIME_RESET_BACKWARDS_S,
    Rejected,
    frame_msg_id,
    parse_attitude_quaternion,
    parse_heartbeat,
    parse_local_position,
    parse_odometry,
)
from companion.mav import mavlink2  # type: ignore[attr-defined, unused-ignore]

if TYPE_CHECKING:
    from collections import deque

    from companion.deck_source import DeckSourceSelector
    from companion.link.config import LinkConfig
    from companion.link.transport import Transport

log = logging.getLogger("companion.link")  # the package's one logger, as before the split

_ID = {name: int(getattr(mavlink2, "MAVLINK_MSG_ID_" + name)) for name in (
    "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "HEARTBEAT", "EXTENDED_SYS_STATE", "COMMAND_ACK", "PARAM_VALUE",
    "GPS_GLOBAL_ORIGIN", "STATUSTEXT", "ODOMETRY", "GLOBAL_POSITION_INT", "ATTITUDE", "FOLLOW_TARGET",
    "COMMAND_LONG")}
AUTOPILOT_READ_IDS = frozenset(_ID[n] for n in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "HEARTBEAT",
                                                "EXTENDED_SYS_STATE", "COMMAND_ACK", "PARAM_VALUE",
                                                "GPS_GLOBAL_ORIGIN", "STATUSTEXT"))
"""The ids :meth:`ReceiveMixin._from_autopilot` reads; the autopilot's others are ``unhandled``."""
SHIP_READ_IDS = frozenset(_ID[n] for n in ("ODOMETRY", "GLOBAL_POSITION_INT", "ATTITUDE", "FOLLOW_TARGET",
                                           "HEARTBEAT"))
"""The ids :meth:`ReceiveMixin._from_ship` may read (whatever the deck source); others ``unhandled``."""
_COMMAND_LONG_ID = _ID["COMMAND_LONG"]

_BEACON_HANDLERS = {"GLOBAL_POSITION_INT": "on_position", "ATTITUDE": "on_attitude",
                    "FOLLOW_TARGET": "on_follow_target"}
"""The ship beacon's messages and the :class:`companion.deck_source.BeaconDeck` method of each."""


@dataclass
class LinkEvent:
    """What :meth:`CompanionLink.poll` reports, in arrival order."""

    kind: str
    """``position`` (a valid LOCAL_POSITION_NED: a control tick), ``repeat`` (the same frame
    again, with the kept sample), ``heartbeat`` (the autopilot's first one), ``statustext``."""
    sample: Any = None


class ReceiveMixin:
    """Receive and the samples' freshness; the state lives on :class:`CompanionLink`."""

    if TYPE_CHECKING:
        cfg: LinkConfig
        clock: Callable[[], float]
        kind: AutopilotKind | None
        counters: dict[str, int]
        ignored: dict[str, int]
        unknown_ids: dict[int, int]
        position: PositionSample | None
        attitude: AttitudeSample | None
        deck: DeckSample | None
        deck_source: DeckSourceSelector
        heartbeat: HeartbeatInfo | None
        ship_heartbeat: HeartbeatInfo | None
        landed_state: int | None
        landed_state_rx_s: float | None
        last_autopilot_rx_s: float | None
        heartbeat_rx_telemetry_s: float | None
        status_texts: list[tuple[int, str]]
        rx_observers: list[Callable[[Any, float], None]]
        commands_in: deque[Any]
        _telemetry_s: float

        @property
        def transports(self) -> list[Transport]: ...

        def _reject(self, mtype: str, why: str) -> None: ...

        def _on_command_ack(self, msg: Any) -> None: ...

        def _on_param_value(self, msg: Any) -> None: ...

    def poll(self, budget_s: float | None = None) -> list[LinkEvent]:
        """Drain every transport without blocking, validate, update the samples.

        ``budget_s`` bounds the time spent reading (wall): under a flood the loop reads that much,
        ticks on what it has, and reads on at its next iteration, so the ticks keep their rate.
        Returns the events in arrival order; of several LOCAL_POSITION_NED in one drain only the
        last becomes a ``position`` event (the others are stale: counted as ``ticks_skipped``).
        """
        clock = self.clock  # the budget on the link's clock (transport.drain)
        deadline = None if budget_s is None else clock() + float(budget_s)
        transports = self.transports
        if len(transports) == 1:
            msgs = transports[0].drain(deadline, clock)
        else:
            msgs = []
            for t in transports:
                msgs.extend(t.drain(deadline, clock))
        now = self.clock()
        if not msgs:
            return []
        events: list[LinkEvent] = []
        last_pos_index = -1
        observers = self.rx_observers
        dispatch = self._dispatch
        ignored = self.ignored
        cfg = self.cfg
        ap_sys, ap_comp = cfg.vehicle_system_id, cfg.autopilot_component_id
        for msg in msgs:
            for observe in observers:
                observe(msg, now)
            if msg.__class__ is SkippedFrame:  # :meth:`_skipped` inlined (most frames are these)
                if msg.src_sys == ap_sys and msg.src_comp == ap_comp:
                    self.last_autopilot_rx_s = now
                ignored[msg.kind] += 1
                continue
            ev = dispatch(msg, now)
            if ev is not None:
                if ev.kind == "position":
                    if last_pos_index >= 0:
                        events[last_pos_index] = LinkEvent("skipped")
                        self.counters["ticks_skipped"] += 1
                    last_pos_index = len(events)
                events.append(ev)
        return [e for e in events if e.kind != "skipped"]

    def skip_kind(self, src_sys: int, src_comp: int, msg_id: int) -> str | None:
        """The ignored kind :meth:`_dispatch` would give a frame from this source with this id
        (a dialect id) without reading its fields, or None if it reads the frame: the rule of the
        transports' fast path (:mod:`companion.link.fastpath`), which then skips its decode.
        Mirrors the order of :meth:`_dispatch` (tests/companion/test_link_fastpath.py holds the
        two equal for every id of the dialect); off while a pre-flight observer watches."""
        if self.rx_observers:
            return None
        cfg = self.cfg
        if src_sys == cfg.vehicle_system_id and src_comp == cfg.autopilot_component_id:
            return None if msg_id in AUTOPILOT_READ_IDS else "unhandled"
        if src_sys == cfg.ship_system_id:
            return None if msg_id in SHIP_READ_IDS else "unhandled"
        if src_sys == cfg.vehicle_system_id and src_comp == cfg.companion_component_id:
            return "own_echo"
        return None if msg_id == _COMMAND_LONG_ID else "foreign"

    def _skipped(self, msg: SkippedFrame, now: float) -> None:
        """A frame the fast path did not decode (CRC checked): liveness and its ignored kind,
        as :meth:`_dispatch` counts it."""
        cfg = self.cfg
        if msg.src_sys == cfg.vehicle_system_id and msg.src_comp == cfg.autopilot_component_id:
            self.last_autopilot_rx_s = now
        self.ignored[msg.kind] += 1

    def _dispatch(self, msg: Any, now: float) -> LinkEvent | None:
        if msg.__class__ is SkippedFrame:
            self._skipped(msg, now)
            return None
        if isinstance(msg, FastMessage):  # decoded by the fast path: a MAVLink 2 frame of the dialect
            mtype, src_sys, src_comp, v1 = msg._type, msg._src_sys, msg._src_comp, False
        else:
            try:
                mtype = msg.get_type()
                src_sys = msg.get_srcSystem()
                src_comp = msg.get_srcComponent()
            except Exception:  # noqa: BLE001
                self._reject("?", "malformed")
                return None
            if mtype[:8] == "UNKNOWN_":
                self._unknown_id(msg)
                return None
            buf: Any = getattr(msg, "_msgbuf", None)
            v1 = bool(buf) and buf[0] == 0xFE and msg.get_msgId() not in MAVLINK1_ACCEPTED_IDS
        cfg = self.cfg
        try:
            if src_sys == cfg.vehicle_system_id and src_comp == cfg.autopilot_component_id:
                if v1:
                    self._mavlink1(mtype, src_sys)
                    return None
                self.last_autopilot_rx_s = now
                return self._from_autopilot(mtype, msg, now)
            if src_sys == cfg.ship_system_id:
                if v1:
                    self._mavlink1(mtype, src_sys)
                    return None
                return self._from_ship(mtype, msg, now)
        except Rejected as r:
            self._reject(mtype, str(r))
            return None
        except (AttributeError, TypeError, ValueError, OverflowError):
            self._reject(mtype, "malformed")
            return None
        if src_sys == cfg.vehicle_system_id and src_comp == cfg.companion_component_id:
            self.ignored["own_echo"] += 1  # a loopback or a router
            return None
        if mtype == "COMMAND_LONG" and int(getattr(msg, "target_system", -1)) == cfg.vehicle_system_id \
                and int(getattr(msg, "target_component", -1)) == cfg.companion_component_id:
            # a ground station's command addressed to the companion (the service's landing
            # request, companion.service): queued for the loop, answered there with COMMAND_ACK
            self.commands_in.append(msg)
            return None
        self.ignored["foreign"] += 1  # another system's or component's traffic, forwarded
        return None

    def _mavlink1(self, mtype: str, src_sys: int) -> None:
        """A MAVLink 1 frame (other than HEARTBEAT) from the autopilot or the ship: bad input,
        counted as ``mavlink1`` (its link is set to the wrong version: the companion loses data).
        Another system's MAVLink 1 traffic is ``foreign``, ignored."""
        self.counters["mavlink1"] += 1
        if self.counters["mavlink1"] == 1:
            log.warning("rejected a MAVLink 1 %s from system %s (counted from now on): the "
                        "contract is MAVLink 2, set the autopilot's link to MAVLink 2", mtype, src_sys)

    def _unknown_id(self, msg: Any) -> None:
        """A frame whose id is outside the dialect: its CRC cannot be checked (CRC_EXTRA is per
        message), so one with valid framing is ignored (``unknown_id``), counted by id; an id no
        dialect assigns (above :data:`MAX_ASSIGNED_MSG_ID`) is garbage that parsed: bad."""
        try:
            msg_id = frame_msg_id(msg.get_msgbuf())
        except Exception:  # noqa: BLE001 - not a pymavlink frame
            self._reject(msg.get_type(), "malformed")
            return
        if msg_id > MAX_ASSIGNED_MSG_ID:
            self.counters["unassigned_id"] += 1
            if self.counters["unassigned_id"] == 1:
                log.warning("rejected a frame with message id %d, which no dialect assigns: garbage that "
                            "parsed (counted from now on)", msg_id)
            return
        self.ignored["unknown_id"] += 1
        n = self.unknown_ids.get(msg_id, 0) + 1
        self.unknown_ids[msg_id] = n
        if n == 1:
            log.info("ignoring message id %d (outside the dialect; counted as rx_ignored unknown_id)", msg_id)

    def _from_autopilot(self, mtype: str, msg: Any, now: float) -> LinkEvent | None:
        if mtype == "LOCAL_POSITION_NED":
            s = parse_local_position(msg, now)
            if self.position is not None:
                dt_ms = s.time_boot_ms - self.position.time_boot_ms
                if dt_ms == 0:  # the same frame again (a held lockstep world, a router): not bad
                    self.ignored["repeat"] += 1
                    return LinkEvent("repeat", self.position)
                if dt_ms < 0 and -dt_ms < TIME_RESET_BACKWARDS_S * 1e3:
                    raise Rejected("stale_time")
            self.position = s
            self._telemetry_s = s.time_s
            if self.deck_source.uses_beacon:
                self._beacon_tick(s.time_s, now)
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
            ts, tc = msg.target_system, msg.target_component  # 0: not filled in (MAVLink 1 senders)
            if (ts and ts != self.cfg.vehicle_system_id) or (tc and tc != self.cfg.companion_component_id):
                self.ignored["not_for_us"] += 1  # the answer to another system's command
                return None
            self._on_command_ack(msg)
            return None
        if mtype == "PARAM_VALUE":
            self._on_param_value(msg)
            return None
        if mtype == "GPS_GLOBAL_ORIGIN":
            # the local frame of the beacon's global position and of the home on the pad
            self.deck_source.beacon.on_origin(msg)
            return None
        if mtype == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
            text = text.rstrip("\x00")
            self.status_texts.append((int(msg.severity), text))
            del self.status_texts[:-100]
            log.info("autopilot: %s", text)
            return LinkEvent("statustext", (int(msg.severity), text))
        self.ignored["unhandled"] += 1
        return None

    def _from_ship(self, mtype: str, msg: Any, now: float) -> LinkEvent | None:
        src = self.deck_source
        if mtype == "ODOMETRY" and src.wants("odometry"):
            s = parse_odometry(msg, now, self._telemetry_s)
            if self.deck is not None and s.time_usec < self.deck.time_usec and \
                    self.deck.time_usec - s.time_usec < TIME_RESET_BACKWARDS_S * 1e6:
                raise Rejected("stale_time")
            if src.accepts("odometry"):
                self.deck = src.odometry_sample(s)
            return None
        if mtype in _BEACON_HANDLERS and src.wants("beacon"):
            getattr(src.beacon, _BEACON_HANDLERS[mtype])(msg)  # validated: Rejected counts as rx_bad
            return None
        if mtype == "HEARTBEAT":
            self.ship_heartbeat = parse_heartbeat(msg, now)
            return None
        self.ignored["unhandled"] += 1
        return None

    def _beacon_tick(self, telemetry_s: float, now: float) -> None:
        """At a tick: the beacon's deck sample carried forward to it (companion.deck_source)."""
        src = self.deck_source
        src.beacon.on_tick(telemetry_s)
        if src.wants("beacon"):
            smp = src.beacon.sample_at(telemetry_s, now)
            if smp is not None and src.accepts("beacon"):
                self.deck = smp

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
