"""``companion --check``: the pre-flight check, everything short of arming (issue 16, item 2).

Rooms, each importing only rooms listed above it:

* :mod:`~companion.check.report`: :class:`CheckItem`, :class:`CheckReport`, the lines, the summary,
  the JSON report, the exit status.
* :mod:`~companion.check.noise`: the white-noise level of a smooth signal (local polynomial fit).
* :mod:`~companion.check.collect`: :class:`Collector`, the link observer that records every sample.
* :mod:`~companion.check.items`: one function per item and its rule.
* :mod:`~companion.check.run`: :func:`run_check` on an open :class:`companion.link.CompanionLink`
  (the entry point of the CLI and of the service's readiness).
* :mod:`~companion.check.cli`: ``companion --check``'s printing, JSON file and exit status.
"""

from __future__ import annotations

from companion.check.report import CHECK_FAILED_EXIT as CHECK_FAILED_EXIT
from companion.check.report import CheckItem as CheckItem
from companion.check.report import CheckReport as CheckReport
from companion.check.report import Status as Status
from companion.check.run import ITEM_NAMES as ITEM_NAMES
from companion.check.run import CheckOptions as CheckOptions
from companion.check.run import run_check as run_check

__all__ = ["CHECK_FAILED_EXIT", "ITEM_NAMES", "CheckItem", "CheckOptions", "CheckReport", "Status", "run_check"]
