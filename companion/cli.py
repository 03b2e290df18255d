"""``companion``: the landing daemon's command line.

Defaults land on the bundled simulator (``sitl-bridge`` with its defaults): the PX4 offboard
link ``udpin:127.0.0.1:14540``, the ship on the same link, the paper's gain file, vehicle
(Table I) and landing profile (Section IV.B).

Exit status: 0 landed and disarmed; 2 bad option or file (one line on stderr); 3 no usable link
at start (no HEARTBEAT within ``--link-timeout``, setup refused, a connection that cannot be
opened); 4 landing not completed (failed in flight, hold, stopped by a signal); 1 internal error.

Network exposure (``docs/safety.md``): every socket the companion opens is bound to the loopback
interface unless the URL says otherwise. ``udpin:HOST:PORT`` binds HOST (the default
``udpin:127.0.0.1:14540``; ``udpin:0.0.0.0:PORT`` is the explicit way to listen on every
interface, and is logged as a warning); ``udpout:HOST:PORT`` is bound before its first datagram
to 127.0.0.1 when HOST is a loopback address, else to the one local address that routes to HOST
(pymavlink would let the kernel bind it to every interface); ``tcp:`` connects out and listens on
nothing; ``tcpin:HOST:PORT`` binds HOST.
"""

from __future__ import annotations

import argparse
import gc
import logging
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

from companion import __version__

DEFAULT_AUTOPILOT_URL = "udpin:127.0.0.1:14540"
URL_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")
MASS_TOLERANCE = 0.05


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"companion: error: {message} (see companion --help)\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="companion",
        description="Invariant-ellipsoid ship-deck landing over MAVLink (PX4 / ArduPilot companion computer).",
        epilog="Exit status: 0 landed, 2 bad option or file, 3 no usable link at start, "
               "4 landing not completed, 5 --check found a failure (the report names it), 1 internal error.",
    )
    p.add_argument("--autopilot", metavar="URL", default=DEFAULT_AUTOPILOT_URL,
                   help=f"autopilot connection (pymavlink string: udpin:, udpout:, tcp:, tcpin:, a serial device /dev/PATH,BAUD) [{DEFAULT_AUTOPILOT_URL}]")
    p.add_argument("--ship", metavar="URL", default=None,
                   help="ship deck reference connection [default: the autopilot's link]")
    p.add_argument("--gains", metavar="FILE", default=None, help="gain file [gains/paper_ss6.yaml]")
    p.add_argument("--pad-sensor", metavar="URL", default=None,
                   help="the downward camera's LANDING_TARGET link, udpin:HOST:PORT (needs a profile with pad_sensor: "
                        "true; companion/pad_sensor.py) [none]")
    p.add_argument("--accept-gains-outside-limits", action="store_true",
                   help="fly a gain file whose closed loop the control rate cannot carry or whose noise-driven "
                        "command exceeds the thrust margin (experts; companion.gain_fit) [refuse it]")
    p.add_argument("--vehicle", metavar="FILE", default=None, help="vehicle parameters [companion/data/vehicle_table1.yaml]")
    p.add_argument("--profile", metavar="FILE", default=None, help="landing profile [companion/data/profile_paper.yaml]")
    p.add_argument("--autopilot-type", choices=("auto", "px4", "ardupilot"), default="auto",
                   help="flight stack; auto: from HEARTBEAT.autopilot [auto]")
    p.add_argument("--controller", choices=("ie", "pid"), default="ie",
                   help="altitude law: ie (invariant ellipsoid, the gain file's K) or pid (the baseline) [ie]")
    p.add_argument("--log", metavar="DIR", default=None,
                   help="log directory (companion.tlog, ticks.csv, run.json, companion.log) [./companion-logs/<time>]")
    p.add_argument("--no-log", action="store_true", help="write no log files")
    p.add_argument("--signing-key", metavar="FILE", default=None,
                   help="MAVLink 2 signing key (32 bytes raw or 64 hex digits, mode 600)")
    p.add_argument("--link-timeout", metavar="S", type=float, default=10.0,
                   help="seconds to wait for the autopilot's first HEARTBEAT [10]")
    p.add_argument("--max-time", metavar="S", type=float, default=None,
                   help="stop (safe setpoint, hold mode) after this many wall seconds")
    p.add_argument("--time-source", choices=("wall", "telemetry"), default="wall",
                   help="clock of the set-up and engage decisions: wall (a real autopilot) or telemetry "
                        "(a lockstep simulator: every decision at a frame, so a seeded run repeats exactly) [wall]")
    p.add_argument("--no-rx-nap", action="store_true",
                   help="wake for every datagram: no nap after a tick on a frame that came at a real-time pace "
                        "(by default the loop sleeps until shortly before the next frame and reads what came "
                        "meanwhile at once: companion/daemon_nap.py; never with --time-source telemetry)")
    p.add_argument("--check", action="store_true",
                   help="pre-flight check, short of arming (companion.check, docs/safety.md): link, identity, rates, "
                        "parameters (read only), hover thrust and the gain file's fit, the deck's rate and noise, "
                        "signing; one line each, then exit (0 no failure, 5 a failure)")
    p.add_argument("--check-json", metavar="FILE", default=None,
                   help="--check: write the JSON report to FILE [check.json in the log directory]")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more console output (-v info, -vv debug)")
    p.add_argument("--version", action="version", version=f"companion {__version__}")
    # the landing service (companion.service, docs/deploy.md) and the configuration file
    p.add_argument("--config", metavar="FILE", default=None,
                   help="every option in one YAML file (companion.config_file); options given here override it")
    p.add_argument("--service", dest="mode", action="store_const", const="service", default="once",
                   help="run as a service: set up, report ready, land on a ground station's request "
                        "(MAV_CMD_USER_1 to component 191, docs/mavlink.md), wait again [land now and exit]")
    p.add_argument("--log-keep-sorties", metavar="N", type=int, default=100,
                   help="service: sortie log directories kept [100]")
    p.add_argument("--log-max-total-mb", metavar="MB", type=float, default=4000.0,
                   help="service: the log directory's size cap, oldest sorties deleted first [4000]")
    p.add_argument("--log-max-file-mb", metavar="MB", type=float, default=20.0,
                   help="service: companion.log rotated at this size [20]")
    p.add_argument("--ready-period", metavar="S", type=float, default=30.0,
                   help="service: the ready STATUSTEXT repeated this often while waiting [30]")
    p.add_argument("--max-sorties", metavar="N", type=int, default=0, help="service: stop after N sorties [0: never]")
    p.add_argument("--no-service-check", action="store_true",
                   help="service: no pre-flight check (companion.check) before the first ready report")
    return p


def _check_url(url: str, option: str) -> str:
    from companion.errors import ConfigError

    if url.startswith(URL_PREFIXES):
        rest = url.split(":", 1)[1]
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(f"{option} {url!r}: expected HOST:PORT after the scheme, e.g. udpin:127.0.0.1:14540")
        return url
    if url.startswith(("/dev/", "COM")) or url.lower().startswith("serial:"):
        # pymavlink's /dev/PATH,BAUD (and serial:/dev/PATH:BAUD, rewritten to it; docs/mavlink.md, "Links")
        import importlib.util

        from companion.link.stream import parse_link_url

        parsed = parse_link_url(url, option).url
        if importlib.util.find_spec("serial") is None:
            raise ConfigError(f"{option} {url!r}: a serial link needs pyserial "
                              "(expected it installed: pip install 'shipdeck-landing[serial]')")
        return parsed
    raise ConfigError(f"{option} {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial device")


def _setup_logging(verbose: int, log_dir: Path | None) -> None:
    root = logging.getLogger()
    root.setLevel(logging.DEBUG)
    for h in [h for h in root.handlers if getattr(h, "_companion", False)]:
        root.removeHandler(h)
        h.close()
    console = logging.StreamHandler(sys.stderr)
    console._companion = True  # type: ignore[attr-defined]
    console.setLevel(logging.WARNING if verbose <= 0 else (logging.INFO if verbose == 1 else logging.DEBUG))
    console.setFormatter(logging.Formatter("companion: %(levelname)s %(message)s"))
    root.addHandler(console)
    if log_dir is not None:
        fh = logging.FileHandler(log_dir / "companion.log", encoding="utf-8")
        fh._companion = True  # type: ignore[attr-defined]
        fh.setLevel(logging.INFO)
        fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        root.addHandler(fh)


def _load(args: argparse.Namespace) -> dict[str, Any]:
    """Load and cross-check every file; ConfigError (one line) on the first problem."""
    from companion.autopilot import AutopilotKind
    from companion.errors import ConfigError
    from companion.gainfile import default_gain_file_path, load_gain_file
    from companion.logs import sha256_of
    from companion.params import DATA_DIR, load_vehicle
    from companion.profile import PAPER_PROFILE_PATH, load_profile
    from companion.signing import load_signing_key

    if not (math.isfinite(args.link_timeout) and args.link_timeout > 0):
        raise ConfigError(f"--link-timeout {args.link_timeout!r}: expected a number > 0 (s)")
    if args.max_time is not None and not (math.isfinite(args.max_time) and args.max_time > 0):
        raise ConfigError(f"--max-time {args.max_time!r}: expected a number > 0 (s)")
    args.autopilot = _check_url(args.autopilot, "--autopilot")
    if args.ship is not None:
        args.ship = _check_url(args.ship, "--ship")
    vehicle_path = Path(args.vehicle) if args.vehicle else DATA_DIR / "vehicle_table1.yaml"
    profile_path = Path(args.profile) if args.profile else PAPER_PROFILE_PATH
    gains_path = Path(args.gains) if args.gains else default_gain_file_path()
    vehicle = load_vehicle(vehicle_path)
    profile = load_profile(profile_path)
    gains = load_gain_file(gains_path)
    from companion.gain_fit import check_estimator_loop, check_gain_limits

    # The expert's override refuses nothing; --check refuses nothing either: it reports a file
    # outside the limits as its gain-fit item (companion.check) instead.
    lenient = bool(getattr(args, "accept_gains_outside_limits", False)) or bool(getattr(args, "check", False))
    check_gain_limits(gains, vehicle, profile.control_rate_hz, accept_outside_limits=lenient)
    # with the relative estimator on, the file's certificate must cover the loop with the filter inside
    check_estimator_loop(gains, profile, accept_outside_limits=lenient)
    if abs(gains.mass_kg - vehicle.mass_kg) > MASS_TOLERANCE * vehicle.mass_kg:
        raise ConfigError(f"{gains_path}: made for a {gains.mass_kg:g} kg vehicle, but {vehicle_path} says "
                          f"{vehicle.mass_kg:g} kg (expected within {MASS_TOLERANCE:.0%}: its impulse bound would not hold)")
    u_avail = (vehicle.thrust_to_weight * math.cos(profile.max_tilt_rad) - 1.0) * 9.80665
    if gains.u_max_m_s2 > u_avail:
        logging.getLogger(__name__).warning(
            "gain file u_max %.2f m/s^2 exceeds what the vehicle gives at the tilt limit (%.2f m/s^2)",
            gains.u_max_m_s2, u_avail)
    from companion.pad_sensor import check_pad_sensor_options

    check_pad_sensor_options(getattr(args, "pad_sensor", None), profile, str(getattr(args, "mode", "once")))
    key = load_signing_key(args.signing_key) if args.signing_key else None
    kind = AutopilotKind.parse(args.autopilot_type)
    files = {"gains": (str(gains_path), gains.sha256), "vehicle": (str(vehicle_path), sha256_of(vehicle_path)),
             "profile": (str(profile_path), sha256_of(profile_path))}
    return {"vehicle": vehicle, "profile": profile, "gains": gains, "key": key, "kind": kind, "files": files}


def main(argv: list[str] | None = None) -> int:
    """Run the companion; returns the exit status (see the module docstring)."""
    from companion.config_file import apply_to_parser
    from companion.errors import ConfigError, LinkError

    parser = build_parser()
    try:
        apply_to_parser(parser, argv if argv is not None else sys.argv[1:])
    except ConfigError as exc:
        sys.stderr.write(f"companion: error: --config {exc}\n")
        return 2
    args = parser.parse_args(argv)
    try:
        loaded = _load(args)
    except ConfigError as exc:
        sys.stderr.write(f"companion: error: {exc}\n")
        return 2
    if args.mode == "service" and not getattr(args, "check", False):  # --check wins: a one-off action
        from companion.service_cli import run_service

        return run_service(args, loaded)

    from companion.daemon import Daemon, DaemonConfig, ExitCode
    from companion.link_open import attach_profile_hooks, open_link
    from companion.logs import RunLogs

    log_dir: Path | None = None
    if not args.no_log:
        log_dir = Path(args.log) if args.log else Path("companion-logs") / time.strftime("%Y%m%d-%H%M%S")
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            sys.stderr.write(f"companion: error: --log {str(log_dir)!r}: cannot create the directory: {exc.strerror}\n")
            return 2
    _setup_logging(args.verbose, log_dir)
    profile = loaded["profile"]
    logs = RunLogs(log_dir).open()
    try:
        link = open_link(args, loaded, tlog=logs.tlog)
    except LinkError as exc:
        logs.close()
        sys.stderr.write(f"companion: error: {exc}\n")
        return int(ExitCode.LINK)
    ap, ship = link.ap, link.ship
    if args.check:  # everything short of arming, then exit (companion.check)
        from companion.check.cli import run_check_command

        try:
            return run_check_command(link, loaded, args, log_dir)
        finally:
            for t in (ap, ship):
                if t is not None:
                    t.close()
            logs.close()
    identity = {"files": loaded["files"], "autopilot_url": args.autopilot, "ship_url": args.ship or args.autopilot,
                "signing": loaded["key"] is not None, "version": __version__, "altitude_law": args.controller,
                "deck_source": profile.deck_source}
    daemon = Daemon(DaemonConfig(profile, loaded["vehicle"], loaded["gains"], link_timeout_s=args.link_timeout,
                                 forced_kind=loaded["kind"], controller=args.controller, identity=identity,
                                 time_source=args.time_source, rx_nap=not args.no_rx_nap),
                    link, logs)
    # the profile's link options (home on the pad, quiet_unused_streams): companion.link_open
    attach_profile_hooks(link, profile, commanding=lambda: daemon.phase.commanding,
                         setup_ready=lambda: daemon.setup_done and daemon.ticks >= 2,
                         at_frames=args.time_source == "telemetry")
    pad_rx = None
    if args.pad_sensor is not None:  # the pad camera's LANDING_TARGET, fused by the estimator (companion/pad_sensor.py)
        from companion.pad_sensor import attach_pad_sensor

        try:
            pad_rx = attach_pad_sensor(args.pad_sensor, profile, link, lambda: getattr(daemon.controller, "estimator", None))
        except (ConfigError, LinkError) as exc:
            sys.stderr.write(f"companion: error: {exc}\n")
            return int(ExitCode.LINK)

    def on_signal(signum: int, _frame: Any) -> None:
        daemon.request_stop(f"signal {signal.Signals(signum).name}")

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    # The loaded modules (numpy, pymavlink's dialect: some 10^5 objects) live as long as the
    # process: out of the collector's generations with them, so that the collections the ticks'
    # allocations trigger scan only what the loop made; and the young generation less often.
    gc.collect()
    gc.freeze()
    gc.set_threshold(10000, 20, 20)
    try:
        code = daemon.run(max_wall_s=args.max_time)
    except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, status 1
        logging.getLogger(__name__).exception("internal error")
        sys.stderr.write(f"companion: internal error: {exc}\n")
        return int(ExitCode.ERROR)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for t in (ap, ship):
            if t is not None:
                t.close()
        if pad_rx is not None:
            pad_rx.close()
    if code == ExitCode.LANDED:
        td = daemon.touchdown or {}
        print(f"companion: landed at t = {td.get('t_s', float('nan')):.2f} s, e2 = {td.get('e2_m_s', float('nan')):.3f} m/s, "
              f"lateral error {td.get('lateral_error_m', float('nan')):.3f} m")
    elif code == ExitCode.LINK:
        sys.stderr.write(f"companion: error: {daemon.phase_reason} on {args.autopilot}"
                         + (f" within {args.link_timeout:g} s" if "HEARTBEAT" in daemon.phase_reason else "") + "\n")
    else:
        sys.stderr.write(f"companion: landing not completed: {daemon.phase.value}: "
                         f"{daemon.stop_reason or daemon.phase_reason}\n")
    return int(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
