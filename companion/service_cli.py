"""``companion --service`` (or ``mode: service`` in ``--config``): the command line's start of the
landing service (:mod:`companion.service`).

The links are opened as for a one-shot landing (:mod:`companion.cli`); the logs are the service's
(``--log DIR``, default ``./companion-logs``: ``companion.log`` rotated by size, ``service.json``,
one ``sortie-NNNN-<time>/`` per sortie, bounded by ``--log-keep-sorties`` and
``--log-max-total-mb``). SIGINT / SIGTERM stop it (a sortie in flight: the safe setpoint and the
autopilot's hold, as the one-shot daemon). Exit status: 0 stopped after serving, 2 bad option,
3 the link could not be opened or no set-up ever succeeded, 1 internal error.
"""

from __future__ import annotations

import argparse
import gc
import logging
import math
import signal
import sys
from pathlib import Path
from typing import Any

from companion import __version__

log = logging.getLogger("companion.service")


def _check(args: argparse.Namespace) -> str | None:
    """A one-line problem with the service's options, or None."""
    if not (isinstance(args.log_keep_sorties, int) and args.log_keep_sorties >= 1):
        return f"--log-keep-sorties {args.log_keep_sorties!r}: expected an integer >= 1"
    for name in ("log_max_total_mb", "log_max_file_mb", "ready_period"):
        v = getattr(args, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            unit = "s" if name == "ready_period" else "MB"
            return f"--{name.replace('_', '-')} {v!r}: expected a number > 0 ({unit})"
    if not (isinstance(args.max_sorties, int) and args.max_sorties >= 0):
        return f"--max-sorties {args.max_sorties!r}: expected an integer >= 0 (0: no limit)"
    return None


def _setup_logging(verbose: int, handler: logging.Handler | None) -> None:
    root = logging.getLogger()
    root.setLevel(logging.DEBUG)
    console = logging.StreamHandler(sys.stderr)
    console.setLevel(logging.WARNING if verbose <= 0 else (logging.INFO if verbose == 1 else logging.DEBUG))
    console.setFormatter(logging.Formatter("companion: %(levelname)s %(message)s"))
    root.addHandler(console)
    if handler is not None:
        handler.setLevel(logging.INFO)
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        root.addHandler(handler)


def run_service(args: argparse.Namespace, loaded: dict[str, Any]) -> int:
    """Open the links (:func:`companion.link_open.open_link`), run
    :class:`companion.service.LandingService` until stopped."""
    from companion.daemon import DaemonConfig, ExitCode
    from companion.errors import LinkError
    from companion.link_open import attach_profile_hooks, open_link
    from companion.logs import SortieLogs
    from companion.service import LandingService, ServiceConfig

    problem = _check(args)
    if problem:
        sys.stderr.write(f"companion: error: {problem}\n")
        return 2
    logs: SortieLogs | None = None
    if not args.no_log:
        logs = SortieLogs(Path(args.log) if args.log else Path("companion-logs"), keep_sorties=args.log_keep_sorties,
                          max_total_bytes=int(args.log_max_total_mb * 1e6),
                          max_file_bytes=int(args.log_max_file_mb * 1e6))
        try:
            handler: logging.Handler | None = logs.service_log_handler()
        except OSError as exc:
            sys.stderr.write(f"companion: error: --log {str(logs.root)!r}: cannot create the directory: {exc.strerror}\n")
            return 2
    else:
        handler = None
    _setup_logging(args.verbose, handler)
    profile = loaded["profile"]
    try:
        link = open_link(args, loaded)
    except LinkError as exc:
        sys.stderr.write(f"companion: error: {exc}\n")
        return int(ExitCode.LINK)
    ap, ship = link.ap, link.ship
    identity = {"files": loaded["files"], "autopilot_url": args.autopilot, "ship_url": args.ship or args.autopilot,
                "signing": loaded["key"] is not None, "version": __version__, "altitude_law": args.controller,
                "mode": "service", "deck_source": profile.deck_source}
    cfg = DaemonConfig(profile, loaded["vehicle"], loaded["gains"], link_timeout_s=args.link_timeout,
                       forced_kind=loaded["kind"], controller=args.controller, identity=identity,
                       time_source=args.time_source, rx_nap=not args.no_rx_nap)
    service = LandingService(cfg, link, logs, ServiceConfig(ready_period_s=float(args.ready_period),
                                                           max_sorties=int(args.max_sorties),
                                                           check=not args.no_service_check,
                                                           key_path=args.signing_key))

    # the profile's link options as for a one-shot landing (companion.link_open): the home on the
    # pad while a sortie commands; the unused streams off once the service's set-up is done (asked
    # at a loop iteration: while it waits, the service answers no frame)
    attach_profile_hooks(
        link, profile,
        commanding=lambda: service.sortie is not None and service.state == "landing" and service.sortie.phase.commanding,
        setup_ready=lambda: service.prep.setup_done, at_frames=False)

    def on_signal(signum: int, _frame: Any) -> None:
        service.request_stop(f"signal {signal.Signals(signum).name}")

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    gc.collect()
    gc.freeze()  # as the one-shot daemon (companion.cli): the loaded modules out of the collector's way
    gc.set_threshold(10000, 20, 20)
    log.info("service: companion %s on %s (logs %s)", __version__, args.autopilot,
             logs.root if logs is not None else "off")
    try:
        code = service.run(max_wall_s=args.max_time)
    except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, status 1
        log.exception("internal error")
        sys.stderr.write(f"companion: internal error: {exc}\n")
        return int(ExitCode.ERROR)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for t in (ap, ship):
            if t is not None:
                t.close()
    n = len(service.sorties)
    landed = sum(1 for s in service.sorties if s.get("outcome") == "DONE")
    print(f"companion: service stopped ({service.stop_reason or 'stopped'}): {n} sorties, {landed} landed")
    return int(code)


__all__ = ["run_service"]
