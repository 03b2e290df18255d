"""``ship-landing``: the paper's Section IV.B landing, end to end, with real processes over UDP.

Starts ``sitl-bridge`` (the simulated PX4 / ArduPilot vehicle and its ship) and ``companion`` (the
landing daemon) as two processes talking MAVLink 2 on UDP loopback (a free port), in lockstep by
default (``--realtime``: the wall clock), waits with deadlines for the landing to end, then reads
the simulator's ground-truth record and the companion's tick log and prints the figures of
:mod:`tools.landing_metrics` (touchdown time, relative vertical speed and impulse at touchdown,
the gain file's impulse bound, max |e1| and |e2| after the attraction time, the share of samples
inside the P_noise ellipsoid, thrust saturation share, lateral error at touchdown, mean pitch
during tracking). It writes the same numbers to ``metrics.json`` and the paper's Figs. 7-9
(:mod:`tools.plot_landing`) into the run directory (``--out``, default ``./runs/<time>``)::

    <out>/record/       the simulator's ground-truth record (sitl_bridge.record)
    <out>/companion/    ticks.csv, companion.tlog, run.json, companion.log
    <out>/sitl-bridge.log, <out>/companion.out
    <out>/metrics.json  {"metrics": {...}, "scenario": {...}, "exit": ...}
    <out>/fig7_phase_plane.png, fig8_vertical.png, fig9_lateral.png

Defaults are the paper's scenario: the fully developed sea of 30 kt (sea state 6), start at
(1, 1) m from the pad and 10 m above mean sea level, pad 1 m above the deck's mean, 50 s of
tracking at H0 = 10 m, the sigmoid of eq. 33 to Hf = 1 m over 30 s, wind 15.4 m/s plus a random
part bounded by 0.5 m/s, noise E = diag(0.141, 0.141), the gain file ``gains/paper_ss6.yaml``.

``--link pty`` runs the two processes over a serial link instead: two pseudo-terminals joined as
a crossed cable (:class:`sitl_bridge.stream_pty.PtyCable`) at a nominal 921600 baud, each process
opening its end as a serial port (``metrics.json`` then holds the bytes moved and the line's load
per simulated second); ``--link tcp`` over TCP (the companion listens). Lockstep and the metrics
are the same (``docs/mavlink.md``, "Links").

``--deck stochastic --hold`` is the Section IV.D run: the stochastic deck, a constant relative
height of 10 m held for ``--hold-time`` seconds (a landing profile whose tracking phase outlasts
the run), and Figs. 10-13 (the states inside the ellipsoid scaled to the largest disturbance
seen in a window, gamma = (max |w|)^2).

Shutdown: on every exit path (the end, a timeout, an error, Ctrl-C / SIGTERM) both children get
SIGINT, then SIGTERM, then SIGKILL, each after a bounded wait. Exit status: 0 a landing within the
bound (``--hold``: the run completed), 1 a failed landing (or a child failed), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

PROG = "ship-landing"
LOCKSTEP_TIMEOUT_S = 2.0
"""The simulator's longest wait for a frame's setpoint (wall seconds; sitl-bridge's default is
0.2 s). A companion that is only slow (shared CPUs) then never makes the world step without its
setpoint; one that is gone costs 3 such waits before the world runs on by itself."""
PTY_BAUD = 921600
"""The nominal baud of ``--link pty`` (a flight controller's TELEM2 at PX4's and ArduPilot's usual
companion rate)."""
SEA_CHOICES = ("paper", "0", "1", "2", "3", "4", "5", "6", "7", "8")


class ShipLandingUsageError(ValueError):
    """A bad option value: the message names it and the valid range."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="The paper's Section IV.B ship-deck landing with sitl-bridge and "
                                       "companion as separate processes on UDP loopback.",
                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--sea-state", default="paper", choices=SEA_CHOICES,
                   help="'paper' (the fully developed 30 kt sea, sea state 6) or a WMO code")
    p.add_argument("--wind-kt", type=float, default=None, help="mean wind (kt) (default: the paper's 15.4 m/s)")
    p.add_argument("--seed", type=int, default=1, help="seed of the sea, the wind and the noise")
    p.add_argument("--autopilot-type", choices=("px4", "ardupilot"), default="px4", help="the simulated firmware")
    p.add_argument("--estimator-error", choices=("off", "px4", "ardupilot"), default="off",
                   help="the simulated autopilot's estimator error (sitl-bridge --estimator-error)")
    p.add_argument("--gains", default=None, help="gain file (default: gains/paper_ss6.yaml)")
    p.add_argument("--profile", default=None, help="landing profile for companion --profile (default: the paper's, "
                   "companion/data/profile_paper.yaml; e.g. relative_estimator: true, touchdown_rule: predicted)")
    p.add_argument("--hover-thrust-error", type=float, default=None, metavar="FRACTION",
                   help="the simulated autopilot's hover parameter is the true hover thrust times 1 + FRACTION")
    p.add_argument("--pad-sensor", action="store_true",
                   help="a downward camera sees the pad's marker: LANDING_TARGET on its own UDP link (sitl-bridge "
                        "--pad-sensor-url, companion --pad-sensor); needs a profile with pad_sensor: true, e.g. "
                        "companion/data/profile_beyond_pad.yaml")
    p.add_argument("--accept-gains-outside-limits", action="store_true",
                   help="let the companion fly a gain file outside the vehicle's limits (companion.gain_fit)")
    p.add_argument("--gcs-url", default=None,
                   help="passed to sitl-bridge --gcs-url: a ground-station link, e.g. udpout:127.0.0.1:14550")
    p.add_argument("--controller", choices=("ie", "pid"), default="ie",
                   help="the companion's altitude law: ie (invariant ellipsoid) or pid (the baseline)")
    p.add_argument("--realtime", action="store_true", help="run on the wall clock instead of lockstep")
    p.add_argument("--link", choices=("udp", "pty", "tcp"), default="udp",
                   help="the autopilot link: udp (loopback), pty (a serial link at 921600 baud over two "
                        "pseudo-terminals joined as a crossed cable), tcp (the companion listens on "
                        "tcpin:, sitl-bridge connects)")
    p.add_argument("--deck", choices=("sines", "stochastic"), default="sines",
                   help="deck heave: eq. 32's sum of sines, or the stochastic deck of Section IV.D")
    p.add_argument("--hold", action="store_true",
                   help="Section IV.D: hold the relative height H0 (no descent) for --hold-time s")
    p.add_argument("--hold-time", type=float, default=130.0, help="simulated seconds of --hold")
    p.add_argument("--duration", type=float, default=130.0,
                   help="simulated seconds at most (the paper's figures span 130 s)")
    p.add_argument("--timeout", type=float, default=600.0, help="wall seconds at most for the run")
    p.add_argument("--out", default=None, help="run directory (default ./runs/<time>)")
    p.add_argument("--no-plots", action="store_true", help="no figures")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON instead of the table")
    p.add_argument("-v", "--verbose", action="count", default=0)
    from sitl_bridge.ship import add_ship_arguments

    # passed through to sitl-bridge (issue 13): --ship, --ship-speed-kn, --ship-course-deg, ...
    add_ship_arguments(p.add_argument_group("ship underway (sitl-bridge's options)"), float)
    return p


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago on ``host``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago on ``host``."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class Children:
    """The child processes of a run, stopped on every exit path (SIGINT, SIGTERM, SIGKILL)."""

    def __init__(self) -> None:
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._files: list[Any] = []

    def start(self, name: str, argv: list[str], log_path: Path) -> subprocess.Popen[bytes]:
        f = open(log_path, "wb")  # noqa: SIM115 - closed in stop_all
        self._files.append(f)
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        proc = subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=env, start_new_session=True)
        self.procs[name] = proc
        log.info("started %s (pid %d): %s", name, proc.pid, " ".join(argv))
        return proc

    def stop(self, name: str, grace_s: float = 10.0) -> int | None:
        """SIGINT, wait; SIGTERM, wait; SIGKILL. Returns the exit code."""
        proc = self.procs.get(name)
        if proc is None:
            return None
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if proc.poll() is not None:
                break
            try:
                proc.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) still running after %s", name, proc.pid, signal.Signals(sig).name)
        return proc.poll()

    def stop_all(self, grace_s: float = 10.0) -> dict[str, int | None]:
        codes = {}
        for name in list(self.procs)[::-1]:
            codes[name] = self.stop(name, grace_s)
        for f in self._files:
            try:
                f.close()
            except OSError:
                pass
        self._files = []
        return codes


def hold_profile(path: Path, hold_s: float) -> Path:
    """A copy of the paper's landing profile whose tracking phase lasts ``hold_s`` (no descent)."""
    import yaml

    from companion.profile import PAPER_PROFILE_PATH, load_profile

    data = yaml.safe_load(PAPER_PROFILE_PATH.read_text(encoding="utf-8"))
    data["track_duration_s"] = float(hold_s) + 1000.0
    data["retry_track_duration_s"] = float(hold_s) + 1000.0
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    load_profile(path)  # validated like any profile
    return path


def run(args: argparse.Namespace) -> int:
    from companion.errors import ConfigError
    from companion.gainfile import default_gain_file_path, load_gain_file
    from tools import landing_metrics as lm

    if args.seed < 0:
        raise ShipLandingUsageError(f"--seed {args.seed}: expected an integer >= 0")
    if args.wind_kt is not None and not (0.0 <= args.wind_kt <= 100.0):
        raise ShipLandingUsageError(f"--wind-kt {args.wind_kt}: expected 0..100 kt")
    if not (10.0 <= args.duration <= 3600.0):
        raise ShipLandingUsageError(f"--duration {args.duration}: expected 10..3600 s")
    if not (5.0 <= args.timeout <= 86400.0):
        raise ShipLandingUsageError(f"--timeout {args.timeout}: expected 5..86400 s")
    if args.hold and not (5.0 <= args.hold_time <= 3600.0):
        raise ShipLandingUsageError(f"--hold-time {args.hold_time}: expected 5..3600 s")
    gains_path = Path(args.gains) if args.gains else default_gain_file_path()
    try:
        gains = load_gain_file(gains_path)
    except ConfigError as exc:
        raise ShipLandingUsageError(str(exc)) from None

    out = Path(args.out) if args.out else Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    if (out / lm.RUN_RECORD_DIR).exists():
        raise ShipLandingUsageError(f"--out {out}: already holds a run (expected a new or empty directory)")
    out.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    sim_s = float(args.hold_time) if args.hold else float(args.duration)
    cable = None
    sim_url, comp_url = f"udpout:127.0.0.1:{port}", f"udpin:127.0.0.1:{port}"
    if args.link == "pty":
        from sitl_bridge.stream_pty import PtyCable

        cable = PtyCable(baud=PTY_BAUD).open()
        sim_url, comp_url = cable.url(0), cable.url(1)
    elif args.link == "tcp":
        port = free_tcp_port()  # the companion listens (bound at once, as on UDP), the simulator connects
        sim_url, comp_url = f"tcp:127.0.0.1:{port}", f"tcpin:127.0.0.1:{port}"
    sim = [sys.executable, "-m", "sitl_bridge.cli", "--clock", "realtime" if args.realtime else "lockstep",
           "--url", sim_url, "--autopilot-type", args.autopilot_type, "--seed", str(args.seed),
           "--sea-state", args.sea_state, "--deck", args.deck, "--duration", f"{sim_s:g}",
           "--record", str(out / lm.RUN_RECORD_DIR), "--log-level", "info" if args.verbose > 1 else "warning"]
    if not args.realtime:
        # a frame's setpoint may be late when the CPUs are shared: a timeout would step the world
        # without it and the run would no longer repeat (LOCKSTEP_TIMEOUT_S)
        sim += ["--lockstep-timeout", f"{LOCKSTEP_TIMEOUT_S:g}"]
    if args.wind_kt is not None:
        sim += ["--wind-kt", f"{args.wind_kt:g}"]
    if args.estimator_error != "off":
        sim += ["--estimator-error", args.estimator_error]
    if args.ship != "paper":
        sim += ["--ship", args.ship, "--ship-speed-kn", f"{args.ship_speed_kn:g}", "--ship-course-deg",
                f"{args.ship_course_deg:g}", "--ship-turn-rate-deg-s", f"{args.ship_turn_rate_deg_s:g}"]
        if args.wave_from_deg is not None:
            sim += ["--wave-from-deg", f"{args.wave_from_deg:g}"]
    if args.hover_thrust_error is not None:
        sim += [f"--hover-thrust-error={args.hover_thrust_error:g}"]
    if args.gcs_url:
        sim += ["--gcs-url", args.gcs_url]
    comp = [sys.executable, "-m", "companion", "--autopilot", comp_url, "--gains", str(gains_path),
            "--autopilot-type", args.autopilot_type, "--controller", args.controller,
            *(["--accept-gains-outside-limits"] if args.accept_gains_outside_limits else []),
            "--log", str(out / lm.RUN_COMPANION_DIR),
            "--link-timeout", "30", "--max-time", f"{args.timeout:g}", "-v"]
    if not args.realtime:
        comp += ["--time-source", "telemetry"]  # every decision at a frame: a seeded run repeats
    if getattr(args, "pad_sensor", False):  # the pad camera's own link (sitl_bridge/pad_sensor.py, companion/pad_sensor.py)
        pad_port = free_udp_port()
        sim += ["--pad-sensor-url", f"udpout:127.0.0.1:{pad_port}"]
        comp += ["--pad-sensor", f"udpin:127.0.0.1:{pad_port}"]
    if args.hold:
        comp += ["--profile", str(hold_profile(out / "profile_hold.yaml", args.hold_time))]
    elif args.profile:
        comp += ["--profile", str(Path(args.profile).resolve())]
    scenario = {"sea_state": args.sea_state, "wind_kt": args.wind_kt, "seed": args.seed, "autopilot": args.autopilot_type,
                "controller": args.controller,
                "gains": str(gains_path), "gains_sha256": gains.sha256, "clock": "realtime" if args.realtime else "lockstep",
                "deck": args.deck, "hold": bool(args.hold), "duration_s": sim_s, "port": port,
                "sitl_bridge_argv": sim[1:], "companion_argv": comp[1:]}
    if args.link != "udp":
        scenario["link"] = args.link
    if args.ship != "paper":
        scenario["ship"] = {"preset": args.ship, "speed_kn": args.ship_speed_kn, "course_deg": args.ship_course_deg,
                            "turn_rate_deg_s": args.ship_turn_rate_deg_s, "wave_from_deg": args.wave_from_deg}

    kids = Children()
    deadline = time.monotonic() + args.timeout
    timed_out = False
    codes: dict[str, int | None] = {}
    try:
        kids.start("companion", comp, out / "companion.out")  # binds the UDP port (listens on TCP) first
        time.sleep(0.3)
        kids.start("sitl-bridge", sim, out / "sitl-bridge.log")
        while True:
            c, s = kids.procs["companion"].poll(), kids.procs["sitl-bridge"].poll()
            if c is not None or s is not None:
                break
            if time.monotonic() > deadline:
                timed_out = True
                log.warning("timeout after %.0f s: stopping both processes", args.timeout)
                break
            time.sleep(0.1)
        if not args.hold and kids.procs["companion"].poll() is not None:
            # the landing ended: let the simulator record a moment on the deck, then stop it
            time.sleep(0.2)
    finally:
        # the companion first (safe setpoint, hold mode), then the simulator (closes the record);
        # a second Ctrl-C must not cut the clean-up short (every wait in it is bounded)
        old_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            codes = kids.stop_all()
        finally:
            signal.signal(signal.SIGINT, old_int)
            if cable is not None:
                cable.close()
    log.info("exit codes: %s", codes)

    try:
        run_data = lm.load_run(out)
        row = lm.metrics_from_run(run_data, lm.Bounds.from_gains(gains))
    except Exception as exc:  # noqa: BLE001 - report what is missing, exit 1
        print(f"{PROG}: no metrics: {exc} (see {out}/companion.out and {out}/sitl-bridge.log)", file=sys.stderr)
        _write_json(out / "metrics.json", {"metrics": None, "scenario": scenario, "exit_codes": codes,
                                           "timed_out": timed_out, "error": str(exc)})
        return 1
    landed_ok = bool(row.get("success"))
    status = 0 if (landed_ok or (args.hold and not timed_out)) else 1
    doc: dict[str, Any] = {"metrics": row, "scenario": scenario, "exit_codes": codes, "timed_out": timed_out,
                           "exit": status}
    if cable is not None:
        # the traffic against the line's capacity per second of simulated flight (a lockstep run is
        # faster than real time: its wall-clock rate says nothing about a real 921600-baud line)
        t_sim = float(run_data["arrays"]["time_s"][-1]) if len(run_data["arrays"]["time_s"]) else math.nan
        doc["pty"] = {"baud": cable.baud, "bytes_sim_to_companion": cable.bytes_moved[0],
                      "bytes_companion_to_sim": cable.bytes_moved[1], "dropped": sum(cable.dropped),
                      "simulated_s": t_sim,
                      "line_load": [b / t_sim / (cable.baud / 10.0) for b in cable.bytes_moved]}
    if args.hold:
        from tools.plot_landing import stochastic_analysis

        try:
            sa = stochastic_analysis(run_data["arrays"], gains, t_attr=row.get("attraction_time_s") or 0.0)
            doc["stochastic"] = {k: v for k, v in sa.items() if not k.startswith("_")}
        except lm.MetricsError as exc:
            print(f"{PROG}: no stochastic analysis: {exc}", file=sys.stderr)
    _write_json(out / "metrics.json", doc)
    if args.json:
        print(json.dumps(row, indent=1))
    else:
        keys = lm.HOLD_KEYS if args.hold else lm.TABLE_KEYS
        print(f"{PROG}: {args.autopilot_type}, sea {args.sea_state}, seed {args.seed}, gains {gains_path.name}, "
              f"{'realtime' if args.realtime else 'lockstep'}; run directory {out}")
        print(lm.format_table(row, keys))
        for k, v in doc.get("stochastic", {}).items():
            print(f"{k:<53} {v:.4g}" if isinstance(v, float) else f"{k:<53} {v}")
    if not args.no_plots:
        try:
            from tools import plot_landing

            paths = plot_landing.plot_run(out, run_data=run_data, gains=gains, stochastic=args.hold)
            log.info("figures: %s", ", ".join(str(p) for p in paths))
        except ImportError as exc:
            print(f"{PROG}: no figures: {exc}", file=sys.stderr)
    if timed_out:
        print(f"{PROG}: timed out after {args.timeout:g} s", file=sys.stderr)
    return status


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name("." + path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=lambda v: None if isinstance(v, float) and not math.isfinite(v) else str(v)),
                   encoding="utf-8")
    os.replace(tmp, path)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ship-landing`` (exit status in the module docstring)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)

    def _term(signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _term)
    # Ctrl-C stops both processes whatever this process inherited: a non-interactive shell starts
    # a background job with SIGINT ignored, and Python then leaves it ignored (a suite run in the
    # background sent its SIGINT to a ship-landing that flew on); a parent may also have blocked it.
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        return run(args)
    except ShipLandingUsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; both processes stopped", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, old)
        signal.signal(signal.SIGINT, old_int)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
