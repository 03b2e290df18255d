"""The link's health: bad input counted by kind (``rx_bad``), ignored input by kind
(``rx_ignored``), and every counter.

:class:`HealthMixin` is the part of :class:`companion.link.CompanionLink` that counts validator
rejections (:meth:`_reject`) and reports them with the transports' own counts. Bad input is
malformed (bad CRC, length, prefix, flags, truncated, an id no dialect assigns), unsafe
(non-finite or out-of-range values, stale time, MAVLink 1 telemetry) or forged (signature); the
well-formed traffic that is not for the companion is only ignored
(:data:`companion.link.validate.IGNORED_KINDS`): it is neither in ``rx_bad`` nor warned about.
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
        ignored: dict[str, int]
        unknown_ids: dict[int, int]

        @property
        def transports(self) -> list[Transport]: ...

    def _reject(self, mtype: str, why: str) -> None:
        key = f"{mtype}:{why}"
        n = self.rejected.get(key, 0) + 1
        self.rejected[key] = n
        if n == 1:
            log.warning("rejected %s: %s (counted from now on)", mtype, why)

    def rejections(self) -> dict[str, int]:
        """Every bad input by kind (non-zero only): frames that did not parse (by reason,
        signature failures included), frames with an id no dialect assigns, MAVLink 1 frames
        from the autopilot or the ship, and validator rejections (``<MESSAGE>:<reason>``).
        Ignored traffic is not here (:meth:`ignored_input`)."""
        out: dict[str, int] = {}
        for t in self.transports:
            for k, v in t.bad_data.items():
                out[k] = out.get(k, 0) + v
            if t.counters.get("truncated"):
                out["truncated"] = out.get("truncated", 0) + t.counters["truncated"]
        for k in ("mavlink1", "unassigned_id"):
            if self.counters[k]:
                out[k] = self.counters[k]
        out.update({k: v for k, v in self.rejected.items() if v})
        return out

    def rx_bad(self) -> int:
        """Total bad input (the health message's ``rx_bad``)."""
        return sum(self.rejections().values())

    def ignored_input(self) -> dict[str, int]:
        """Well-formed input that is not for the companion, by kind (non-zero only): ``rx_ignored``
        of ``run.json``, never counted as bad nor warned about."""
        return {k: v for k, v in self.ignored.items() if v}

    def rx_ignored(self) -> int:
        """Total ignored input."""
        return sum(self.ignored.values())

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
        out["rx_ignored"] = self.ignored_input()
        out["unknown_ids"] = {str(k): v for k, v in sorted(self.unknown_ids.items())}
        return out
