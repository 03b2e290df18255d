"""Link fault injection at run time: :class:`FaultLink` applies a fault plan to a :class:`Link`.

:class:`FaultLink` wraps the link the simulator talks to the companion on (a
:class:`sitl_bridge.links.UdpLink`) and applies a :class:`FaultPlan` to each datagram: loss
(independent or in bursts), delay and jitter, duplication, reordering and outages, per direction
and per MAVLink system. The plan -- its rules, their models and the YAML schema -- is
:mod:`sitl_bridge.fault_plan` (its names are importable from here too).

**Clock.** Every time of a fault is simulation time, read through the server's
:class:`sitl_bridge.links.LinkHost` (:meth:`FaultLink.attach`). In lockstep and selfstep that
is the time the world has reached, so a seeded run is deterministic: the world stops at each
held frame's release instant (:meth:`FaultLink.next_event_sim_s`), a delayed LOCAL_POSITION_NED
starts the lockstep wait only when it is really sent (``defers_frames``; a lost one starts
none), and a held or lost SET_ATTITUDE_TARGET from the companion releases the wait when it
arrives (the companion has answered; the setpoint itself is applied at its release instant). In
``realtime`` / ``speedup`` the simulation time is the one the pacing maps the wall clock to, and
held frames leave at the wall time of their instant (:meth:`FaultLink.next_event_wall_s` wakes
the loop, :meth:`FaultLink.service` sends). Random numbers come from the ``numpy`` Generator
passed in (one child stream per rule: adding a rule does not change the draws of the others).

Counters (:attr:`FaultLink.stats`, prefixed ``fault_tx_`` for frames to the companion and
``fault_rx_`` for frames from it): ``frames``, ``lost`` (loss model), ``outage``, ``delayed``,
``reordered``, ``duplicated``, ``delivered``, ``held`` (waiting now), ``overflow`` (held frames
dropped beyond :data:`MAX_HELD`); the wrapped link's own counters are passed through.
"""

from __future__ import annotations

import heapq
import logging
import math
import struct
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from statistics import NormalDist

import numpy as np

from companion.mav import mavlink2
from sitl_bridge.fault_plan import (
    DIRECTIONS,
    FaultPlan,
    FaultPlanError,
    FaultRule,
    GilbertElliott,
    Outage,
    fault_plan_from_mapping,
    load_fault_plan,
    rule_from_mapping,
    shorthand_plan,
    shorthand_rule,
)
from sitl_bridge.links import Link, LinkHost

log = logging.getLogger(__name__)

M = mavlink2

TIME_EPS_S = 1e-9
"""A held frame is due when its release time is within this of now (float rounding of sums)."""

MAX_HELD = 20000
"""Most datagrams held back per direction; beyond, new ones are dropped (``overflow``)."""

LPN_ID = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_STD_NORMAL = NormalDist()
SET_ATTITUDE_TARGET_ID = M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET


def frame_header(data: bytes) -> tuple[int | None, int | None]:
    """(source system id, message id) from a MAVLink 2 or 1 header; (None, None) if neither."""
    n = len(data)
    if n >= 10 and data[0] == 0xFD:
        return data[5], data[7] | (data[8] << 8) | (data[9] << 16)
    if n >= 6 and data[0] == 0xFE:
        return data[3], data[5]
    return None, None


def _payload_u32(data: bytes, offset: int) -> int:
    plen = data[1]
    payload = bytes(data[10:10 + plen]).ljust(offset + 4, b"\x00")
    return struct.unpack_from("<I", payload, offset)[0]


@dataclass
class _RuleState:
    rule: FaultRule
    rng: np.random.Generator
    chain: GilbertElliott | None
    bad: bool = False
    last_release_s: float = -math.inf
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("matched", "lost", "outage", "delayed", "reordered", "duplicated"), 0))

    def matches(self, sysid: int | None, msgid: int | None) -> bool:
        r = self.rule
        if r.systems and sysid not in r.systems:
            return False
        if r.messages and msgid not in r.messages:
            return False
        return True

    def in_outage(self, now_s: float) -> bool:
        return any(w.start_s <= now_s < w.end_s for w in self.rule.outage)

    def jitter_s(self, u: float) -> float:
        r = self.rule
        j = r.jitter_ms * 1e-3
        if j <= 0.0:
            return 0.0
        if r.jitter == "uniform":
            return j * u
        if r.jitter == "normal":  # |N(0, j^2)| by the inverse CDF of the half-normal
            return j * _STD_NORMAL.inv_cdf(0.5 + 0.5 * min(u, 1.0 - 1e-12))
        return -j * math.log1p(-min(u, 1.0 - 1e-12))  # exponential, mean j


class FaultLink(Link):
    """A :class:`Link` that applies a :class:`FaultPlan` to the link it wraps.

    ``rng`` seeds the draws (one child Generator per rule, :meth:`numpy.random.Generator.spawn`).
    ``now_sim_s`` is the clock when no server is attached (tests, tools); the server's
    :class:`LinkHost` replaces it in :meth:`attach`.
    """

    defers_frames = True

    def __init__(self, inner: Link, plan: FaultPlan, rng: np.random.Generator,
                 name: str | None = None, now_sim_s: Callable[[], float] | None = None) -> None:
        self.inner = inner
        self.plan = plan
        self.name = str(name or getattr(inner, "name", None) or "faults")
        self._host: LinkHost | None = None
        self._now_fn = now_sim_s or time.monotonic
        n_tx, n_rx = len(plan.to_companion), len(plan.from_companion)
        children = rng.spawn(n_tx + n_rx) if n_tx + n_rx else []
        self._rules = {
            "to_companion": [_RuleState(r, g, r.loss_chain)
                             for r, g in zip(plan.to_companion, children[:n_tx], strict=True)],
            "from_companion": [_RuleState(r, g, r.loss_chain)
                               for r, g in zip(plan.from_companion, children[n_tx:], strict=True)],
        }
        self._held: dict[str, list[tuple[float, int, bytes]]] = {d: [] for d in DIRECTIONS}
        self._seq = 0
        self._last_frame_ms = -1
        self._counts = {f"fault_{p}_{k}": 0 for p in ("tx", "rx")
                        for k in ("frames", "lost", "outage", "delayed", "reordered",
                                  "duplicated", "delivered", "overflow")}

    # -- clock -----------------------------------------------------------------------------------
    def attach(self, host: LinkHost) -> None:
        self._host = host
        self.inner.attach(host)

    def now_s(self) -> float:
        """Simulation time now (the host's, or the clock given at construction)."""
        return self._host.now_sim_s() if self._host is not None else self._now_fn()

    # -- Link ------------------------------------------------------------------------------------
    def open(self) -> None:
        self.inner.open()

    def fileno(self) -> int | None:
        return self.inner.fileno()

    def close(self) -> None:
        self.inner.close()
        for d in DIRECTIONS:
            self._held[d].clear()

    def send(self, data: bytes) -> None:
        now = self.now_s()
        for delay in self._apply("to_companion", data, now):
            if delay <= 0.0:
                self._deliver_tx(data)
            else:
                self._hold("to_companion", now + delay, data)

    def recv(self, max_datagrams: int = 256) -> list[bytes]:
        now = self.now_s()
        out = self._release("from_companion", now, max_datagrams)
        for data in self.inner.recv(max(0, max_datagrams - len(out))):
            delays = self._apply("from_companion", data, now)
            if (not delays or min(delays) > 0.0) and self._host is not None:
                sysid, msgid = frame_header(data)
                if msgid == SET_ATTITUDE_TARGET_ID:
                    self._host.setpoint_seen(data)
            for delay in delays:
                if delay <= 0.0:
                    out.append(data)
                    self._counts["fault_rx_delivered"] += 1
                else:
                    self._hold("from_companion", now + delay, data)
        return out

    def service(self, now_wall_s: float) -> None:
        self.inner.service(now_wall_s)
        now = self.now_s()
        held = self._held["to_companion"]
        while held and held[0][0] <= now + TIME_EPS_S:
            _, _, data = heapq.heappop(held)
            self._deliver_tx(data)

    def next_event_sim_s(self) -> float | None:
        heads = [h[0][0] for h in self._held.values() if h]
        inner = self.inner.next_event_sim_s()
        if inner is not None:
            heads.append(inner)
        return min(heads) if heads else None

    def next_event_wall_s(self) -> float | None:
        evs = []
        t = self.next_event_sim_s()
        if t is not None:
            w = self._host.wall_at_sim_s(t) if self._host is not None else None
            if w is not None:
                evs.append(w)
        inner = self.inner.next_event_wall_s()
        if inner is not None:
            evs.append(inner)
        return min(evs) if evs else None

    @property
    def stats(self) -> dict[str, int]:
        out = dict(self.inner.stats)
        out.update(self._counts)
        out["fault_tx_held"] = len(self._held["to_companion"])
        out["fault_rx_held"] = len(self._held["from_companion"])
        return out

    def rule_stats(self, direction: str) -> list[dict[str, int]]:
        """Per-rule counters of ``direction`` (matched, lost, outage, delayed, reordered,
        duplicated), in the plan's order."""
        return [dict(rs.counts) for rs in self._rules[direction]]

    # -- the faults ------------------------------------------------------------------------------
    def _apply(self, direction: str, data: bytes, now: float) -> list[float]:
        """The delays (s) of the copies of ``data`` to deliver; empty: dropped."""
        p = "tx" if direction == "to_companion" else "rx"
        c = self._counts
        c[f"fault_{p}_frames"] += 1
        states = self._rules[direction]
        if not states:
            return [0.0]
        sysid, msgid = frame_header(data)
        delays = [0.0]
        for rs in states:
            if not rs.matches(sysid, msgid):
                continue
            rs.counts["matched"] += 1
            u = rs.rng.random(6)  # a fixed block per frame: the draws stay aligned
            if rs.in_outage(now):
                rs.counts["outage"] += 1
                c[f"fault_{p}_outage"] += 1
                return []
            if self._lost(rs, float(u[0]), float(u[1])):
                rs.counts["lost"] += 1
                c[f"fault_{p}_lost"] += 1
                return []
            rule = rs.rule
            if rule.duplicate and u[4] < rule.duplicate:
                rs.counts["duplicated"] += 1
                c[f"fault_{p}_duplicated"] += 1
                delays = delays + delays
                jit = [float(u[2])] * (len(delays) // 2) + [float(u[5])] * (len(delays) // 2)
            else:
                jit = [float(u[2])] * len(delays)
            new = []
            for i, (d, uj) in enumerate(zip(delays, jit, strict=True)):
                extra = rule.delay_ms * 1e-3 + rs.jitter_s(uj)
                reordered = bool(rule.reorder and i == 0 and u[3] < rule.reorder)
                if reordered:
                    extra += rule.reorder_ms * 1e-3
                    rs.counts["reordered"] += 1
                    c[f"fault_{p}_reordered"] += 1
                elif rule.keep_order and i == 0:
                    extra = max(extra, rs.last_release_s - now - d)
                    rs.last_release_s = now + d + extra
                if extra > 0.0:
                    rs.counts["delayed"] += 1
                new.append(d + extra)
            delays = new
        if max(delays) > 0.0:
            c[f"fault_{p}_delayed"] += sum(1 for d in delays if d > 0.0)
        return delays

    @staticmethod
    def _lost(rs: _RuleState, u_state: float, u_loss: float) -> bool:
        chain = rs.chain
        if chain is None:
            return bool(rs.rule.loss and u_loss < rs.rule.loss)
        if rs.bad:
            rs.bad = not u_state < chain.p_bad_good
        else:
            rs.bad = u_state < chain.p_good_bad
        share = chain.loss_bad if rs.bad else chain.loss_good
        return u_loss < share

    def _hold(self, direction: str, release_s: float, data: bytes) -> None:
        held = self._held[direction]
        if len(held) >= MAX_HELD:
            self._counts[f"fault_{'tx' if direction == 'to_companion' else 'rx'}_overflow"] += 1
            return
        self._seq += 1
        heapq.heappush(held, (release_s, self._seq, bytes(data)))

    def _release(self, direction: str, now: float, limit: int) -> list[bytes]:
        held = self._held[direction]
        out: list[bytes] = []
        while held and held[0][0] <= now + TIME_EPS_S and len(out) < limit:
            out.append(heapq.heappop(held)[2])
        self._counts["fault_rx_delivered"] += len(out)
        return out

    def _deliver_tx(self, data: bytes) -> None:
        self.inner.send(data)
        self._counts["fault_tx_delivered"] += 1
        if self._host is not None and len(data) >= 14 and data[0] == 0xFD:
            if (data[7] | (data[8] << 8) | (data[9] << 16)) == LPN_ID:
                frame_ms = _payload_u32(data, 0)
                if frame_ms > self._last_frame_ms:
                    self._last_frame_ms = frame_ms
                    self._host.frame_delivered(frame_ms)


def fault_rng(seed: int) -> np.random.Generator:
    """The Generator of a plan's draws, independent of the world's streams of the same seed."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0xFA0175]))


def wrap_links(links: Mapping[str, Link], plan: FaultPlan, seed: int) -> dict[str, Link]:
    """Wrap each distinct link of ``links`` in a :class:`FaultLink` (the same object shared by
    the autopilot and the ship stays shared), each with its own child stream of ``seed``."""
    if plan.empty:
        return dict(links)
    gens = fault_rng(seed).spawn(len(links))
    wrapped: dict[int, Link] = {}
    out: dict[str, Link] = {}
    for (name, link), g in zip(links.items(), gens, strict=True):
        if id(link) not in wrapped:
            wrapped[id(link)] = FaultLink(link, plan, g, name=getattr(link, "name", name))
        out[name] = wrapped[id(link)]
    return out


__all__ = ["FaultLink", "FaultPlan", "FaultPlanError", "FaultRule", "GilbertElliott", "MAX_HELD",
           "Outage", "fault_plan_from_mapping", "fault_rng", "frame_header", "load_fault_plan",
           "rule_from_mapping", "shorthand_plan", "shorthand_rule", "wrap_links"]
