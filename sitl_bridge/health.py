"""Counters of the simulator's MAVLink endpoint and the rejections they record.

Every input the endpoint drops is counted under a key (``rx_bad_crc``, ``setpoint_rejected_*``
...); the first occurrence of each rejection kind is logged as a warning. The keys that start
with one of :data:`WARN_COUNTERS_PREFIX` are rejections: their sum is what SYS_STATUS reports as
``errors_comm`` and what the periodic health report carries.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

log = logging.getLogger(__name__)

WARN_COUNTERS_PREFIX = ("rx_bad", "rx_unknown", "rx_mavlink1", "rx_truncated", "rx_handler",
                        "rx_foreign", "rx_shed", "rx_rate_limited", "setpoint_rejected",
                        "param_unknown", "cmd_unsupported")
"""Counter keys that are rejections of bad or unwanted input."""


def is_rejection(key: str) -> bool:
    """True for a counter that counts rejected input."""
    return key.startswith(WARN_COUNTERS_PREFIX)


@dataclass
class Counters:
    """Named integer counters; ``add(key, warn=True)`` logs the first occurrence of ``key``."""

    values: dict[str, int] = field(default_factory=dict)
    seen: set[str] = field(default_factory=set)

    def add(self, key: str, n: int = 1, warn: bool = False) -> None:
        self.values[key] = self.values.get(key, 0) + n
        if warn and key not in self.seen:
            self.seen.add(key)
            log.warning("rejected input: %s (counted; further ones are not logged)", key)

    def get(self, key: str) -> int:
        return self.values.get(key, 0)

    def rejections(self) -> dict[str, int]:
        """The rejection counters (``WARN_COUNTERS_PREFIX``) that are not zero."""
        return {k: v for k, v in self.values.items() if v and is_rejection(k)}

    def rejected_total(self) -> int:
        return sum(self.rejections().values())


@dataclass(frozen=True)
class HealthReport:
    """One periodic report: the rejection total so far and what each kind added since the last
    report (empty if nothing new), with the STATUSTEXT line that names them."""

    time_us: int
    total: int
    new: dict[str, int]

    @property
    def text(self) -> str:
        """``rx_bad +N: <kind> <count> ...`` (largest first; STATUSTEXT cuts it at 50 chars)."""
        kinds = sorted(self.new.items(), key=lambda kv: (-kv[1], kv[0]))
        return f"rx_bad +{sum(self.new.values())}: " + " ".join(
            f"{k.removeprefix('rx_')} {v}" for k, v in kinds)


class HealthReporter:
    """Decides when the endpoint reports its rejections: every ``period_s`` of simulation time
    (on its multiples), once anything has been rejected (silent while the input is clean)."""

    def __init__(self, period_s: float, start_us: int = 0) -> None:
        self.period_us = int(round(period_s * 1e6))
        self._next_us = start_us + self.period_us
        self._last: dict[str, int] = {}

    def poll(self, now_us: int, counters: Counters) -> HealthReport | None:
        """The report due at ``now_us``, or None (not due, disabled, or nothing rejected)."""
        period = self.period_us
        if period <= 0 or now_us < self._next_us:
            return None
        self._next_us = (now_us // period + 1) * period
        rej = counters.rejections()
        total = sum(rej.values())
        if total == 0:
            return None
        last = self._last
        new = {k: v - last.get(k, 0) for k, v in sorted(rej.items()) if v > last.get(k, 0)}
        self._last = dict(rej)
        counters.add("health_reports")
        return HealthReport(now_us, total, new)


__all__ = ["Counters", "HealthReport", "HealthReporter", "WARN_COUNTERS_PREFIX", "is_rejection"]
