"""The pre-flight check's result: one :class:`CheckItem` per item, the :class:`CheckReport`, its
lines, its summary and its JSON (schema ``shipdeck-check/1``, ``docs/safety.md``)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

SCHEMA = "shipdeck-check/1"

CHECK_FAILED_EXIT = 5
"""Exit status of ``companion --check`` when an item failed or was skipped (0: every item passed
or warned)."""


class Status(Enum):
    """PASS; WARN (passes, with a note); FAIL; SKIP (not checked: what it needs failed first)."""

    PASS = "PASS"
    WARN = "WARN"
    FAIL = "FAIL"
    SKIP = "SKIP"


@dataclass(frozen=True)
class CheckItem:
    """One item: ``name`` (stable: ``link``, ``identity``, ``rate-position``, ...), its status,
    one line of numbers and reasons, and the numbers for the JSON report."""

    name: str
    status: Status
    text: str
    data: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        return f"{self.status.value}  {self.name:<14} {self.text}"


def _jsonable(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (str, int, bool)) or v is None:
        return v
    return str(v)


@dataclass(frozen=True)
class CheckReport:
    """Every item in order, and what the check ran against (``context``: URLs, files, times)."""

    items: tuple[CheckItem, ...]
    context: dict[str, Any] = field(default_factory=dict)
    duration_s: float = 0.0

    @property
    def ok(self) -> bool:
        """True when every item passed or warned (a skipped one is not a pass)."""
        return all(i.status in (Status.PASS, Status.WARN) for i in self.items)

    @property
    def failed(self) -> list[str]:
        return [i.name for i in self.items if i.status is Status.FAIL]

    def item(self, name: str) -> CheckItem | None:
        return next((i for i in self.items if i.name == name), None)

    @property
    def exit_code(self) -> int:
        return 0 if self.ok else CHECK_FAILED_EXIT

    def summary(self) -> str:
        n = {s: sum(1 for i in self.items if i.status is s) for s in Status}
        head = "check: PASS" if self.ok else "check: FAIL"
        tail = f": {', '.join(self.failed)}" if self.failed else ""
        skipped = f", {n[Status.SKIP]} not checked" if n[Status.SKIP] else ""
        wait = self.context.get("heartbeat_wait_s")
        waited = f" (after {wait:.1f} s for the HEARTBEAT)" if isinstance(wait, float) and wait >= 0.05 else ""
        return (f"{head} ({n[Status.PASS]} pass, {n[Status.WARN]} warn, {n[Status.FAIL]} fail"
                f"{skipped}{tail}) in {self.duration_s:.1f} s{waited}")

    def lines(self) -> list[str]:
        return [i.line() for i in self.items] + [self.summary()]

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "schema": SCHEMA, "ok": self.ok, "summary": self.summary(), "failed": self.failed,
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "duration_s": self.duration_s, "context": self.context,
            "items": [{"name": i.name, "status": i.status.value, "text": i.text, "data": i.data}
                      for i in self.items],
        }
        result: dict[str, Any] = _jsonable(out)
        return result

    def write_json(self, path: str | Path) -> Path:
        p = Path(path)
        p.write_text(json.dumps(self.as_dict(), indent=2) + "\n", encoding="utf-8")
        return p
