"""The link's health: rejected input counted by kind, ``rx_bad``, and every counter.

:class:`HealthMixin` is the part of :class:`companion.link.CompanionLink` that counts validator
rejections (:meth:`_reject`) and reports them with the transports' own counts.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from companion.link.transport import Transport

log = logging.getLogger("companion.link")  # the package's one logger, as before the split


class HealthMixin:
    """Rejections and counters of the link; the state lives on :class:`CompanionLink`."""

    if TYPE_CHECKING:
        rejected: dict[str, int]
        counters: dict[str, int]

        @property
        def transports(self) -> list[Transport]: ...

    def _reject(self, mtype: str, why: str) -> None:
        key = f"{mtype}:{why}"
        n = self.rejected.get(key, 0) + 1
        self.rejected[key] = n
        if n == 1:
            log.warning("rejected %s: %s (counted from now on)", mtype, why)

    def rejections(self) -> dict[str, int]:
        """Every rejected input by kind (non-zero only): frames that did not parse (by reason,
        signature failures included), ids outside the dialect, MAVLink 1 frames, messages from
        other systems, and validator rejections (``<MESSAGE>:<reason>``)."""
        out: dict[str, int] = {}
        for t in self.transports:
            for k, v in t.bad_data.items():
                out[k] = out.get(k, 0) + v
            if t.counters.get("truncated"):
                out["truncated"] = out.get("truncated", 0) + t.counters["truncated"]
        for k in ("unknown_id", "mavlink1", "foreign"):
            if self.counters[k]:
                out[k] = self.counters[k]
        out.update({k: v for k, v in self.rejected.items() if v})
        return out

    def rx_bad(self) -> int:
        """Total rejected input (the health message's ``rx_bad``)."""
        return sum(self.rejections().values())

    def health(self) -> dict[str, Any]:
        """All counters, for the log and the periodic health message."""
        out: dict[str, Any] = dict(self.counters)
        for t in self.transports:
            for k, v in t.counters.items():
                out[f"{t.name}.{k}"] = v
            for k, v in t.bad_data.items():
                out[f"{t.name}.bad_data.{k}"] = v
            for k, v in t.signing_counters().items():
                out[f"{t.name}.signing.{k}"] = v
        out["rejected"] = dict(self.rejected)
        out["rx_bad"] = self.rx_bad()
        return out
