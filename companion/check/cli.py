"""``companion --check``: run :func:`companion.check.run.run_check` on the link the CLI opened,
print one line per item and the summary on stdout, write the JSON report, return the status.

The JSON report goes to ``--check-json FILE`` when given, else to ``check.json`` in the log
directory (``--log DIR`` or the default ``companion-logs/<time>``), and nowhere with
``--no-log`` and no ``--check-json``. Exit status: 0 when every item passed or warned,
:data:`companion.check.report.CHECK_FAILED_EXIT` (5) when one failed or was not checked, 2 when
the JSON file cannot be written.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from companion.check.report import CheckReport
from companion.check.run import CheckOptions, run_check
from companion.link import CompanionLink

log = logging.getLogger(__name__)


def report_path(args: argparse.Namespace, log_dir: Path | None) -> Path | None:
    if getattr(args, "check_json", None):
        return Path(args.check_json)
    return log_dir / "check.json" if log_dir is not None else None


def run_check_command(link: CompanionLink, loaded: dict[str, Any], args: argparse.Namespace,
                      log_dir: Path | None) -> int:
    """The ``--check`` branch of :func:`companion.cli.main`: returns the exit status."""
    options = CheckOptions(link_timeout_s=float(args.link_timeout), key_path=args.signing_key)
    report: CheckReport = run_check(link, loaded["vehicle"], loaded["profile"], loaded["gains"], options)
    report.context.update({"autopilot_url": args.autopilot, "ship_url": args.ship or args.autopilot,
                           "files": {k: v[0] for k, v in loaded.get("files", {}).items()}})
    for line in report.lines():
        print(line)
    out = report_path(args, log_dir)
    if out is not None:
        try:
            report.write_json(out)
        except OSError as exc:
            sys.stderr.write(f"companion: error: --check-json {str(out)!r}: cannot write the report: {exc.strerror}\n")
            return 2
        log.info("check report written to %s", out)
    return report.exit_code
