"""Fault plans: what :class:`sitl_bridge.faults.FaultLink` does to the frames, and how a plan is
read (YAML file, mapping or command-line shorthand) and validated.

A :class:`FaultPlan` has ``to_companion`` rules (applied to what the simulator sends: the
autopilot's and the ship's frames) and ``from_companion`` rules (to what it receives). A rule
may be restricted to frames whose MAVLink header names given source systems (``systems``: 1 the
autopilot, 2 the ship; for received frames the sender, e.g. the companion) and/or message ids
(``messages``). Every rule that matches a frame applies, in the order written:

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

Errors are :class:`FaultPlanError` (one line naming the key, the expected range and the value).
Re-exported by :mod:`sitl_bridge.faults`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.errors import ConfigError
from companion.mav import mavlink2
from companion.params import from_mapping, param, read_yaml

__all__ = ["DIRECTIONS", "FaultPlan", "FaultPlanError", "FaultRule", "GilbertElliott", "JITTER_DISTS",
           "Outage", "fault_plan_from_mapping", "load_fault_plan", "rule_from_mapping", "shorthand_plan",
           "shorthand_rule"]

M = mavlink2

DIRECTIONS = ("to_companion", "from_companion")
"""The two directions of a plan (``both`` in a plan file means each of them)."""


class FaultPlanError(ConfigError):
    """A fault plan (YAML file or command-line shorthand) is malformed or out of range."""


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
