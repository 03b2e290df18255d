"""Link fault injection: loss (independent or in bursts), delay and jitter, duplication,
reordering and outages, per direction and per MAVLink system, as a :class:`Link` wrapper.

:class:`FaultLink` wraps the link the simulator talks to the companion on (a
:class:`sitl_bridge.links.UdpLink`) and applies a :class:`FaultPlan` to each datagram:
``to_companion`` rules to what the simulator sends (the autopilot's and the ship's frames),
``from_companion`` rules to what it receives. A rule may be restricted to frames whose MAVLink
header names given source systems (``systems``: 1 the autopilot, 2 the ship; for received
frames the sender, e.g. the companion) and/or message ids (``messages``). Every rule that
matches a frame applies, in the order written:

* ``outage``: windows ``[start_s, start_s + duration_s)`` of simulation time in which every
  matching frame is dropped;
* loss: ``loss`` alone drops each frame independently with that probability (Bernoulli);
  with ``burst_length`` L it is the simple Gilbert model, a two-state Markov chain in which
  the bad state loses every frame, with ``P(bad -> good) = r = 1/L`` and
  ``P(good -> bad) = p = r loss / (1 - loss)``, so that the stationary loss share is
  ``p / (p + r) = loss`` and losses come in runs of mean length L (geometric); the general
  Gilbert-Elliott chain is ``gilbert_elliott: {p_good_bad, p_bad_good, loss_good, loss_bad}``
  (stationary loss ``(p_bg loss_good + p_gb loss_bad) / (p_gb + p_bg)``);
* delay: ``delay_ms`` plus a jitter drawn per frame: ``uniform`` on ``[0, jitter_ms]`` (mean
  ``jitter_ms / 2``), ``normal`` as ``|N(0, jitter_ms^2)|`` (half-normal, mean
  ``jitter_ms sqrt(2/pi)``) or ``exponential`` with mean ``jitter_ms``. Frames may overtake each
  other when the jitter exceeds their spacing (as on a real network) unless ``keep_order``;
* ``reorder``: a share of frames is held back ``reorder_ms`` more, so that the frames after it
  overtake it (exempt from ``keep_order``);
* ``duplicate``: a share of frames is sent twice, the copy with its own jitter.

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

import dataclasses
import heapq
import logging
import math
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from statistics import NormalDist
from typing import Any

import numpy as np

from companion.errors import ConfigError
from companion.mav import mavlink2
from companion.params import from_mapping, param, read_yaml
from sitl_bridge.links import Link, LinkHost

log = logging.getLogger(__name__)

M = mavlink2

TIME_EPS_S = 1e-9
"""A held frame is due when its release time is within this of now (float rounding of sums)."""

MAX_HELD = 20000
"""Most datagrams held back per direction; beyond, new ones are dropped (``overflow``)."""

DIRECTIONS = ("to_companion", "from_companion")
LPN_ID = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_STD_NORMAL = NormalDist()
SET_ATTITUDE_TARGET_ID = M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET


class FaultPlanError(ConfigError):
    """A fault plan (YAML file or command-line shorthand) is malformed or out of range."""


# ==============================================================================================
# The plan


@dataclass(frozen=True)
class Outage:
    """A full outage: every matching frame is dropped for ``duration_s`` from ``start_s``."""

    start_s: float = param("s", ge=0.0, doc="start, simulation time")
    duration_s: float = param("s", gt=0.0, doc="length of the window")

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


@dataclass(frozen=True)
class GilbertElliott:
    """The two-state loss chain: per frame the state moves (good -> bad with ``p_good_bad``,
    bad -> good with ``p_bad_good``), then the frame is lost with the state's loss share."""

    p_good_bad: float = param("-", ge=0.0, le=1.0, doc="P(good -> bad) per frame")
    p_bad_good: float = param("-", gt=0.0, le=1.0, doc="P(bad -> good) per frame")
    loss_good: float = param("-", default=0.0, ge=0.0, le=1.0, doc="loss share in the good state")
    loss_bad: float = param("-", default=1.0, ge=0.0, le=1.0, doc="loss share in the bad state")

    @property
    def stationary_loss(self) -> float:
        p, r = self.p_good_bad, self.p_bad_good
        return (r * self.loss_good + p * self.loss_bad) / (p + r) if p + r > 0 else self.loss_good


JITTER_DISTS = ("uniform", "normal", "exponential")


@dataclass(frozen=True)
class FaultRule:
    """One rule of a fault plan (see the module docstring for the models).

    ``systems`` / ``messages`` empty: every frame matches. ``burst_length`` 0: independent loss.
    """

    loss: float = param("-", default=0.0, ge=0.0, le=1.0, doc="share of frames lost")
    burst_length: float = param("frames", default=0.0, ge=0.0,
                                doc="mean run of consecutive losses (0: independent)")
    delay_ms: float = param("ms", default=0.0, ge=0.0, le=60000.0, doc="fixed delay")
    jitter_ms: float = param("ms", default=0.0, ge=0.0, le=60000.0, doc="random extra delay")
    jitter: str = param("-", default="uniform", choices=JITTER_DISTS, doc="jitter distribution")
    keep_order: bool = param("-", default=False, doc="never let a frame overtake the previous one")
    duplicate: float = param("-", default=0.0, ge=0.0, le=1.0, doc="share of frames sent twice")
    reorder: float = param("-", default=0.0, ge=0.0, le=1.0, doc="share of frames held back")
    reorder_ms: float = param("ms", default=10.0, gt=0.0, le=60000.0,
                              doc="how long a reordered frame is held back")
    systems: tuple[int, ...] = ()
    messages: tuple[int, ...] = ()
    outage: tuple[Outage, ...] = ()
    gilbert_elliott: GilbertElliott | None = None

    def validate(self) -> str | None:
        if self.burst_length:
            if self.burst_length < 1.0:
                return (f"key burst_length: expected 0 (independent loss) or a number >= 1 "
                        f"(frames), got {self.burst_length!r}")
            if not 0.0 < self.loss < 1.0:
                return f"key loss: expected a number in (0, 1) with burst_length (-), got {self.loss!r}"
            if self.loss / (1.0 - self.loss) > self.burst_length:
                return (f"key loss: expected at most burst_length / (burst_length + 1) = "
                        f"{self.burst_length / (self.burst_length + 1):.3f} (-) for bursts of mean "
                        f"length {self.burst_length:g}, got {self.loss!r}")
        return None

    @property
    def loss_chain(self) -> GilbertElliott | None:
        """The Markov loss chain of this rule (None: independent loss or none)."""
        if self.gilbert_elliott is not None:
            return self.gilbert_elliott
        if self.burst_length and self.loss > 0:
            r = 1.0 / self.burst_length
            return GilbertElliott(p_good_bad=min(1.0, r * self.loss / (1.0 - self.loss)),
                                  p_bad_good=r, loss_good=0.0, loss_bad=1.0)
        return None

    @property
    def expected_loss(self) -> float:
        chain = self.loss_chain
        return chain.stationary_loss if chain is not None else self.loss

    @property
    def is_null(self) -> bool:
        return (self.expected_loss == 0 and not self.delay_ms and not self.jitter_ms
                and not self.duplicate and not self.reorder and not self.outage)


@dataclass(frozen=True)
class FaultPlan:
    """Rules per direction, and the seed of their random draws (None: the simulator's seed)."""

    to_companion: tuple[FaultRule, ...] = ()
    from_companion: tuple[FaultRule, ...] = ()
    seed: int | None = None

    def rules(self, direction: str) -> tuple[FaultRule, ...]:
        return self.to_companion if direction == "to_companion" else self.from_companion

    @property
    def empty(self) -> bool:
        return not (self.to_companion or self.from_companion)

    def merged(self, other: FaultPlan) -> FaultPlan:
        """This plan's rules followed by ``other``'s (its seed wins if set)."""
        return FaultPlan(self.to_companion + other.to_companion,
                         self.from_companion + other.from_companion,
                         other.seed if other.seed is not None else self.seed)


_RULE_FIELDS = tuple(f.name for f in dataclasses.fields(FaultRule))
_SPECIAL = ("systems", "messages", "outage", "gilbert_elliott")


def _message_id(value: Any, where: str) -> int:
    if isinstance(value, bool):
        raise FaultPlanError(f"{where}: expected a message name or id, got {value!r}")
    if isinstance(value, int):
        if 0 <= value < 2**24:
            return value
        raise FaultPlanError(f"{where}: expected a message id in 0..16777215, got {value!r}")
    if isinstance(value, str):
        mid = getattr(M, f"MAVLINK_MSG_ID_{value.strip().upper()}", None)
        if isinstance(mid, int):
            return mid
        raise FaultPlanError(f"{where}: unknown MAVLink message {value!r} "
                             "(expected a name such as LOCAL_POSITION_NED, or an id)")
    raise FaultPlanError(f"{where}: expected a message name or id, got {value!r}")


def _as_list(value: Any) -> list[Any]:
    return list(value) if isinstance(value, (list, tuple)) else [value]


def rule_from_mapping(data: Any, source: str, prefix: str) -> FaultRule:
    """Validate one rule (``prefix`` names it in errors, e.g. ``to_companion[0].``)."""
    if not isinstance(data, Mapping):
        raise FaultPlanError(f"{source}: key {prefix.rstrip('.')}: expected a mapping of fault "
                             f"settings ({', '.join(_RULE_FIELDS)}), got {data!r}")
    unknown = sorted(set(map(str, data)) - set(_RULE_FIELDS))
    if unknown:
        raise FaultPlanError(f"{source}: unknown key {prefix}{unknown[0]!r} "
                             f"(expected one of: {', '.join(_RULE_FIELDS)})")
    scalars = {k: v for k, v in data.items() if k not in _SPECIAL}
    try:
        rule = from_mapping(FaultRule, scalars, source, prefix)
    except FaultPlanError:
        raise
    except ConfigError as exc:
        raise FaultPlanError(str(exc)) from None
    extra: dict[str, Any] = {}
    if "systems" in data:
        systems = []
        for i, v in enumerate(_as_list(data["systems"])):
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 255:
                raise FaultPlanError(f"{source}: key {prefix}systems[{i}]: expected a MAVLink "
                                     f"system id, an integer in 1..255, got {v!r}")
            systems.append(v)
        extra["systems"] = tuple(systems)
    if "messages" in data:
        extra["messages"] = tuple(_message_id(v, f"{source}: key {prefix}messages[{i}]")
                                  for i, v in enumerate(_as_list(data["messages"])))
    if "outage" in data:
        windows = []
        for i, v in enumerate(_as_list(data["outage"])):
            try:
                windows.append(from_mapping(Outage, v, source, f"{prefix}outage[{i}]."))
            except ConfigError as exc:
                raise FaultPlanError(str(exc)) from None
        extra["outage"] = tuple(sorted(windows, key=lambda w: w.start_s))
    if "gilbert_elliott" in data:
        if rule.burst_length:
            raise FaultPlanError(f"{source}: key {prefix}gilbert_elliott: expected either "
                                 "burst_length or gilbert_elliott, not both")
        if rule.loss:
            raise FaultPlanError(f"{source}: key {prefix}loss: expected no loss share with "
                                 "gilbert_elliott (its loss_good / loss_bad set the losses)")
        try:
            extra["gilbert_elliott"] = from_mapping(GilbertElliott, data["gilbert_elliott"], source,
                                                    f"{prefix}gilbert_elliott.")
        except ConfigError as exc:
            raise FaultPlanError(str(exc)) from None
    return dataclasses.replace(rule, **extra) if extra else rule


def fault_plan_from_mapping(data: Any, source: str = "<fault plan>") -> FaultPlan:
    """Validate a fault plan mapping (the YAML schema of ``docs/safety.md``)."""
    if data is None:
        return FaultPlan()
    if not isinstance(data, Mapping):
        raise FaultPlanError(f"{source}: expected a mapping with to_companion, from_companion, "
                             f"both, seed; got {type(data).__name__}")
    allowed = ("seed", "both", *DIRECTIONS)
    unknown = sorted(set(map(str, data)) - set(allowed))
    if unknown:
        raise FaultPlanError(f"{source}: unknown key {unknown[0]!r} (expected one of: "
                             f"{', '.join(allowed)})")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise FaultPlanError(f"{source}: key seed: expected an integer >= 0, got {seed!r}")
    rules: dict[str, list[FaultRule]] = {d: [] for d in DIRECTIONS}
    for key in ("both", *DIRECTIONS):
        if key not in data or data[key] is None:
            continue
        items = data[key] if isinstance(data[key], (list, tuple)) else [data[key]]
        for i, item in enumerate(items):
            prefix = f"{key}[{i}]." if isinstance(data[key], (list, tuple)) else f"{key}."
            rule = rule_from_mapping(item, source, prefix)
            for d in (DIRECTIONS if key == "both" else (key,)):
                rules[d].append(rule)
    return FaultPlan(tuple(rules["to_companion"]), tuple(rules["from_companion"]), seed)


def load_fault_plan(path: str | Path) -> FaultPlan:
    """Load and validate a fault-plan YAML file; :class:`FaultPlanError` (one line) if bad."""
    try:
        data = read_yaml(path)
    except ConfigError as exc:
        text = str(exc).replace("expected a YAML parameter file", "expected a fault-plan YAML file")
        raise FaultPlanError(text.replace("expected a YAML mapping", "expected a fault plan")) from None
    return fault_plan_from_mapping(data, source=str(path))


# ==============================================================================================
# The link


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


# ==============================================================================================
# Building from the command line


def shorthand_rule(*, loss: float = 0.0, burst_length: float = 0.0, delay_ms: float = 0.0,
                   jitter_ms: float = 0.0, jitter: str = "uniform", duplicate: float = 0.0,
                   reorder: float = 0.0, reorder_ms: float = 10.0,
                   outages: Sequence[tuple[float, float]] = (), systems: Sequence[int] = (),
                   source: str = "fault options") -> FaultRule | None:
    """The rule of the ``--loss --jitter-ms ...`` options (None if they ask for nothing)."""
    data: dict[str, Any] = {"loss": loss, "burst_length": burst_length, "delay_ms": delay_ms,
                            "jitter_ms": jitter_ms, "jitter": jitter, "duplicate": duplicate,
                            "reorder": reorder, "reorder_ms": reorder_ms}
    if outages:
        data["outage"] = [{"start_s": s, "duration_s": d} for s, d in outages]
    if systems:
        data["systems"] = list(systems)
    rule = rule_from_mapping(data, source, "")
    return None if rule.is_null else rule


def shorthand_plan(rule: FaultRule | None, direction: str = "both") -> FaultPlan:
    """A plan of one rule for ``direction`` (``both``, ``to_companion``, ``from_companion``)."""
    if rule is None:
        return FaultPlan()
    if direction not in ("both", *DIRECTIONS):
        raise FaultPlanError(f"fault direction {direction!r}: expected both, to_companion or "
                             "from_companion")
    tx = (rule,) if direction in ("both", "to_companion") else ()
    rx = (rule,) if direction in ("both", "from_companion") else ()
    return FaultPlan(tx, rx)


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
