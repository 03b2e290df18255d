"""``sitl-bridge``: the simulated PX4 / ArduPilot vehicle and its ship, on MAVLink 2 over UDP.

Defaults that work: ``sitl-bridge`` alone simulates the paper's vehicle hovering at (1, 1, -10)
in AUTO.LOITER over the paper's sea (state 6 at 30 kt) with the 15.4 m/s wind, as PX4 on its
offboard port: it sends to ``udp 127.0.0.1:14540`` (the companion listens there with
``udpin:127.0.0.1:14540``) in real time until stopped with Ctrl-C / SIGTERM.

Bad options print one line on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
from collections.abc import Sequence
from typing import Any

from companion.constants import KNOT_M_S
from companion.errors import ConfigError, LinkError
from sitl_bridge.record import RecordError
from sitl_bridge.ship import add_ship_arguments, ship_world_fields

log = logging.getLogger("sitl_bridge")

PROG = "sitl-bridge"


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return v


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def _share(text: str) -> float:
    v = _float(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a share in 0..1")
    return v


def _nonneg(text: str) -> float:
    v = _float(text)
    if v < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number >= 0")
    return v


def _positive(text: str) -> float:
    v = _float(text)
    if v <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number > 0")
    return v


def _outage(text: str) -> tuple[float, float]:
    parts = text.replace(":", ",").split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{text!r}: expected START_S,DURATION_S (s, simulation time)")
    start, dur = (_float(p) for p in parts)
    if start < 0 or dur <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected START_S >= 0 and DURATION_S > 0 (s)")
    return start, dur


def _systems(text: str) -> tuple[int, ...]:
    try:
        ids = tuple(int(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected system ids such as 1,2") from None
    if not ids or not all(1 <= i <= 255 for i in ids):
        raise argparse.ArgumentTypeError(f"{text!r}: expected system ids in 1..255, e.g. 1,2")
    return ids


def _pair(text: str) -> tuple[float, float]:
    parts = text.split(",")
    if len(parts) != 2 or any(_float(p) <= 0.0 for p in parts):
        raise argparse.ArgumentTypeError(f"{text!r}: expected two numbers > 0, HEIGHT_M,SPEED_M_S")
    return _float(parts[0]), _float(parts[1])


def _triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r}: expected three numbers N,E,D (m)")
    return tuple(_float(p) for p in parts)  # type: ignore[return-value]


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a default only where there is one and the help does not already say it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default is None or "default" in text or action.default is argparse.SUPPRESS:
            return text
        return super()._get_help_string(action) or text


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG,
        description="Simulated quadrotor with a PX4 or ArduPilot persona and a ship broadcasting "
                    "its landing pad, on MAVLink 2 over UDP (docs/mavlink.md, docs/world.md).",
        formatter_class=_Formatter,
    )
    g = p.add_argument_group("autopilot and links")
    g.add_argument("--autopilot-type", choices=("px4", "ardupilot"), default="px4",
                   help="firmware persona: HEARTBEAT autopilot id, modes, parameters, streams, "
                        "thrust mapping, failsafes")
    g.add_argument("--url", default="udpout:127.0.0.1:14540",
                   help="MAVLink link: udpout:HOST:PORT sends to the companion (PX4 SITL's offboard "
                        "port 14540), udpin:HOST:PORT binds and answers the peers it hears; a serial "
                        "port /dev/PATH,BAUD (a pseudo-terminal too), tcp:HOST:PORT connects, "
                        "tcpin:HOST:PORT listens (docs/mavlink.md, \"Links\")")
    g.add_argument("--ship-url", default=None,
                   help="a separate link for the ship system (default: the ship shares --url)")
    g.add_argument("--gcs-url", default=None,
                   help="the autopilot's ground-station link, as PX4 SITL's to 14550, e.g. "
                        "udpout:127.0.0.1:14550: HEARTBEAT, low-rate streams, and the companion's "
                        "STATUSTEXT / NAMED_VALUE_* forwarded as the persona's firmware routes "
                        "them (docs/world.md) (default: off)")
    g.add_argument("--sysid", type=_int, default=1, help="the vehicle's (autopilot's) system id")
    g.add_argument("--ship-sysid", type=_int, default=2, help="the ship's system id (component 1)")
    g.add_argument("--ship-rate-hz", type=_float, default=50.0,
                   help="rate of the ship's deck ODOMETRY")
    g.add_argument("--autopilot-rate-hz", type=_float, default=100.0,
                   help="rate of the persona's update (mode logic, failsafes, land detector); "
                        "setpoints and commands are also applied as they arrive")
    g.add_argument("--outer-rate-hz", type=_float, default=50.0,
                   help="rate of the autopilot's own position / climb-rate loops (hold, land, "
                        "ArduPilot's thrust as climb rate)")
    c = p.add_argument_group("clock")
    c.add_argument("--clock", choices=("realtime", "speedup", "lockstep", "selfstep"),
                   default="realtime",
                   help="realtime: wall clock; speedup: --speedup times the wall clock; lockstep: "
                        "advance a telemetry frame only when the setpoint for the last "
                        "LOCAL_POSITION_NED has arrived (or after --lockstep-timeout), held at "
                        "t = 0 until the first setpoint (deterministic); selfstep: "
                        "as fast as possible, never waits (benchmark)")
    c.add_argument("--speedup", type=_float, default=1.0,
                   help="pacing factor of --clock speedup, of lockstep after 3 timeouts in a "
                        "row, and of lockstep's re-sending of the t = 0 telemetry while it holds "
                        "the world before the first setpoint")
    c.add_argument("--lockstep-timeout", type=_float, default=0.2,
                   help="longest wait for a frame's setpoint in lockstep (s, wall)")
    c.add_argument("--duration", type=_float, default=None,
                   help="stop after this much simulated time (s) (default: run until stopped)")
    w = p.add_argument_group("world")
    w.add_argument("--vehicle", default=None,
                   help="vehicle parameter YAML (default: the paper's Table I vehicle)")
    w.add_argument("--physics-rate-hz", type=_float, default=1000.0, help="physics rate")
    w.add_argument("--seed", type=_int, default=0, help="seed of the sea, the wind and the noise")
    w.add_argument("--sea-state", default="paper",
                   help="'paper' (sea state 6 at 30 kt, fully developed) or a WMO code 0-8")
    w.add_argument("--wind-kt", type=_float, default=None,
                   help="mean wind (kt) (default: the paper's 15.4 m/s, 29.9 kt)")
    w.add_argument("--wind-from-deg", type=_float, default=0.0,
                   help="where the wind comes from, clockwise from north (deg)")
    w.add_argument("--deck", choices=("sines", "stochastic"), default="sines",
                   help="deck heave: the sum of sines of eq. 32, or the stochastic deck (IV.D)")
    add_ship_arguments(w, _float)  # --ship, --ship-speed-kn, ... (sitl_bridge/ship.py)
    w.add_argument("--start", choices=("airborne", "landed"), default="airborne",
                   help="airborne: armed, hovering at --initial-pos in the hold mode; landed: "
                        "disarmed on the pad")
    w.add_argument("--initial-pos", type=_triple, default=(1.0, 1.0, -10.0),
                   help="start position N,E,D in the local NED frame (m)")
    w.add_argument("--estimator-error", choices=("off", "px4", "ardupilot"), default="off",
                   help="the autopilot's EKF-like estimator error on LOCAL_POSITION_NED and "
                        "ATTITUDE_QUATERNION (sitl_bridge.estimator_error defaults); off: the truth "
                        "plus white noise")
    w.add_argument("--pad-sensor-url", default=None, metavar="URL",
                   help="a downward camera seeing the pad's marker sends LANDING_TARGET to the companion on "
                        "this UDP link, e.g. udpout:127.0.0.1:14590 (sitl_bridge.pad_sensor; default: off)")
    w.add_argument("--deck-noise", type=_pair, default=None, metavar="HEIGHT_M,SPEED_M_S",
                   help="bound E of the deck's height and vertical-speed measurement noise (drawn with "
                        "sigma E/3, clipped at E; sitl_bridge.noise) [the paper's 0.141,0.141]")
    w.add_argument("--hover-thrust-error", type=float, default=None, metavar="FRACTION",
                   help="the persona's hover parameter (MPC_THR_HOVER / MOT_THST_HOVER) is the true hover thrust "
                        "times 1 + FRACTION, as on a real aircraft (the true value in the record's metadata) [0]")
    w.add_argument("--hover-thrust-error-sd", type=float, default=None, metavar="SD",
                   help="draw the hover-thrust error from N(0, SD^2) with --seed (clipped to +-0.5) [off]")
    f = p.add_argument_group(
        "link faults (docs/safety.md; times are simulation time, deterministic in lockstep)")
    f.add_argument("--faults", default=None, metavar="FILE.yaml",
                   help="fault plan: per direction (to_companion, from_companion, both) rules of "
                        "loss, bursts, delay, jitter, duplication, reordering and outages, "
                        "optionally per system id (default: none)")
    f.add_argument("--loss", type=_share, default=0.0,
                   help="shorthand rule: share of frames lost (0..1)")
    f.add_argument("--burst-length", type=_nonneg, default=0.0,
                   help="mean run of consecutive losses in frames (>= 1, simple Gilbert model; "
                        "0: independent losses)")
    f.add_argument("--delay-ms", type=_nonneg, default=0.0, help="fixed delay of every frame (ms)")
    f.add_argument("--jitter-ms", type=_nonneg, default=0.0,
                   help="random extra delay per frame (ms; see --jitter-dist)")
    f.add_argument("--jitter-dist", choices=("uniform", "normal", "exponential"), default="uniform",
                   help="jitter: uniform on [0, J], |N(0, J^2)|, or exponential of mean J")
    f.add_argument("--duplicate", type=_share, default=0.0, help="share of frames sent twice (0..1)")
    f.add_argument("--reorder", type=_share, default=0.0,
                   help="share of frames held back --reorder-ms so that later ones overtake them")
    f.add_argument("--reorder-ms", type=_positive, default=10.0, help="hold-back of a reordered frame (ms)")
    f.add_argument("--outage", type=_outage, action="append", default=None, metavar="START_S,DURATION_S",
                   help="drop every frame in this window of simulation time (repeatable) "
                        "(default: none)")
    f.add_argument("--fault-direction", choices=("both", "to-companion", "from-companion"),
                   default="both", help="which direction the shorthand rule applies to")
    f.add_argument("--fault-systems", type=_systems, default=None, metavar="IDS",
                   help="restrict the shorthand rule to frames from these system ids, e.g. 2 "
                        "for the ship's (default: all)")
    f.add_argument("--fault-seed", type=_int, default=None,
                   help="seed of the fault draws (default: the plan's seed, else --seed)")
    sg = p.add_argument_group("security and health")
    sg.add_argument("--signing-key", default=None, metavar="FILE",
                    help="MAVLink 2 signing key (32 raw bytes or 64 hex digits, mode 0600): the "
                         "autopilot and the ship sign what they send; unsigned frames other than "
                         "HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE, COLLISION, wrong-key and replayed "
                         "frames are rejected and counted (default: signing off)")
    sg.add_argument("--health-period", type=_nonneg, default=5.0,
                    help="period (s, simulation time) of the health report once input has been "
                         "rejected: NAMED_VALUE_INT rx_bad and a STATUSTEXT (0: off)")
    o = p.add_argument_group("output")
    o.add_argument("--record", default=None, metavar="DIR",
                   help="write the ground-truth record of the run (sitl_bridge.record: a "
                        "directory with record.npz, record.json, events.jsonl) (default: none)")
    o.add_argument("--log-level", choices=("debug", "info", "warning", "error"), default="info",
                   help="logging level (stderr)")
    return p


def build(args: argparse.Namespace, links: dict[str, Any] | None = None) -> tuple[Any, Any]:
    """(server, world) from parsed options; raises ConfigError on a bad value (no I/O yet).

    ``links`` replaces the UDP links of ``--url`` / ``--ship-url`` (``{"autopilot": Link,
    "ship": Link}``, see :class:`sitl_bridge.server.Link`): a fault injector or a test harness."""
    from companion.params import load_vehicle
    from companion.signing import (
        PX4_UNSIGNED_ALLOWED,
        load_signing_key,
        make_allow_unsigned_callback,
    )
    from sitl_bridge.clock import ClockConfig, ClockMode, SimClock
    from sitl_bridge.estimator_error import estimator_error_preset
    from sitl_bridge.faults import wrap_links
    from sitl_bridge.links import UdpLink
    from sitl_bridge.personas import AutopilotType
    from sitl_bridge.sea import paper_sea, sea_state
    from sitl_bridge.server import ServerConfig, SitlServer, WorldPlant
    from sitl_bridge.world import World, WorldConfig

    vehicle = load_vehicle(args.vehicle)
    if str(args.sea_state).lower() == "paper":
        sea = paper_sea()
    else:
        try:
            code = int(args.sea_state)
        except ValueError:
            raise ConfigError(f"--sea-state {args.sea_state!r}: expected 'paper' or a WMO code 0-8") from None
        try:
            sea = sea_state(code)
        except ValueError as exc:
            raise ConfigError(f"--sea-state {args.sea_state!r}: {exc}") from None
    if args.wind_kt is not None and args.wind_kt < 0:
        raise ConfigError(f"--wind-kt {args.wind_kt!r}: expected a speed >= 0 (kt)")
    if args.seed < 0:
        raise ConfigError(f"--seed {args.seed!r}: expected an integer >= 0")
    kw: dict[str, Any] = {}
    if args.wind_kt is not None:
        kw["wind_mean_m_s"] = args.wind_kt * KNOT_M_S
    if getattr(args, "deck_noise", None) is not None:
        kw["noise_bound"] = tuple(args.deck_noise)
    try:
        wcfg = WorldConfig(vehicle=vehicle, physics_rate_hz=args.physics_rate_hz, sea=sea,
                           deck_mode=args.deck, wind_direction_from_rad=math.radians(args.wind_from_deg),
                           initial_pos_ned_m=tuple(args.initial_pos),
                           start="hover" if args.start == "airborne" else "landed",
                           seed=args.seed, estimator_error=estimator_error_preset(
                               getattr(args, "estimator_error", "off")),
                           **ship_world_fields(args), **kw)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    steps = 1e6 / args.physics_rate_hz
    if abs(steps - round(steps)) > 1e-9:
        raise ConfigError(f"--physics-rate-hz {args.physics_rate_hz!r}: expected a rate whose step is "
                          "a whole number of microseconds (e.g. 500, 1000, 2000)")
    scfg = ServerConfig(autopilot=AutopilotType.parse(args.autopilot_type), url=args.url,
                        ship_url=args.ship_url, gcs_url=getattr(args, "gcs_url", None),
                        sysid=args.sysid, ship_sysid=args.ship_sysid,
                        ship_odometry_rate_hz=args.ship_rate_hz,
                        autopilot_rate_hz=args.autopilot_rate_hz,
                        start_airborne=args.start == "airborne",
                        health_period_s=getattr(args, "health_period", 5.0))
    plan = fault_plan(args)
    key = load_signing_key(args.signing_key) if getattr(args, "signing_key", None) else None
    ccfg = ClockConfig(mode=ClockMode.parse(args.clock), speedup=args.speedup,
                       lockstep_timeout_s=args.lockstep_timeout, duration_s=args.duration)
    world = World(wcfg)
    plant = WorldPlant(world, outer_rate_hz=args.outer_rate_hz)
    args.hover_thrust_error_used = hover_thrust_error(args)
    recorder = _make_recorder(args.record, world, scfg, args) if args.record else None
    from sitl_bridge.pad_sensor import make_tap  # the pad camera (off: the recorder as it is)
    recorder = make_tap(getattr(args, "pad_sensor_url", None), recorder, world, args.seed, args.sysid)
    if not plan.empty:
        if links is None:
            ap_link = UdpLink(scfg.url, name="autopilot")
            links = {"autopilot": ap_link,
                     "ship": UdpLink(scfg.ship_url, name="ship") if scfg.ship_url else ap_link}
        seed = args.fault_seed if getattr(args, "fault_seed", None) is not None else \
            plan.seed if plan.seed is not None else args.seed
        if seed < 0:
            raise ConfigError(f"--fault-seed {seed!r}: expected an integer >= 0")
        links = wrap_links(links, plan, seed)
        log.info("link faults: %d rule(s) to the companion, %d from it, seed %d",
                 len(plan.to_companion), len(plan.from_companion), seed)
    server = SitlServer(scfg, plant, vehicle, clock=SimClock(ccfg), links=links, recorder=recorder)
    if key is not None:
        server.setup_signing(key, allow_unsigned=make_allow_unsigned_callback(PX4_UNSIGNED_ALLOWED))
    if args.hover_thrust_error_used != 0.0:
        store = server.persona.params
        name = HOVER_PARAMS[scfg.autopilot.value]
        want = vehicle.hover_thrust_norm * (1.0 + args.hover_thrust_error_used)
        if not store.set(name, want):
            raise ConfigError(f"--hover-thrust-error {args.hover_thrust_error_used:g}: {name} = {want:.3f} is out of "
                              f"range ({store.spec(name).minimum:g} to {store.spec(name).maximum:g})")
        log.info("%s = %.4f, the true hover thrust %.4f (error %+.1f %%)", name, want, vehicle.hover_thrust_norm,
                 100 * args.hover_thrust_error_used)
    return server, world


HOVER_PARAMS = {"px4": "MPC_THR_HOVER", "ardupilot": "MOT_THST_HOVER"}
"""The hover-thrust parameter of each persona."""


def hover_thrust_error(args: argparse.Namespace) -> float:
    """The hover-thrust error of ``--hover-thrust-error`` or, seeded, ``--hover-thrust-error-sd``."""
    fixed = getattr(args, "hover_thrust_error", None)
    sd = getattr(args, "hover_thrust_error_sd", None)
    if fixed is not None and sd is not None:
        raise ConfigError("--hover-thrust-error and --hover-thrust-error-sd: expected one of them, not both")
    if fixed is not None:
        if not (math.isfinite(fixed) and -0.5 <= fixed <= 0.5):
            raise ConfigError(f"--hover-thrust-error {fixed!r}: expected a fraction in -0.5..0.5")
        return float(fixed)
    if sd is not None:
        if not (math.isfinite(sd) and 0.0 <= sd <= 0.5):
            raise ConfigError(f"--hover-thrust-error-sd {sd!r}: expected 0..0.5")
        import numpy as np

        draw = float(np.random.default_rng([int(args.seed), 0x4807]).normal()) * sd
        return min(max(draw, -0.5), 0.5)
    return 0.0


def fault_plan(args: argparse.Namespace) -> Any:
    """The fault plan of ``--faults FILE`` followed by the shorthand rule of ``--loss``,
    ``--jitter-ms`` ... (empty if neither); raises FaultPlanError (one line) if invalid."""
    from sitl_bridge.faults import FaultPlan, load_fault_plan, shorthand_plan, shorthand_rule

    plan = load_fault_plan(args.faults) if getattr(args, "faults", None) else FaultPlan()
    rule = shorthand_rule(loss=getattr(args, "loss", 0.0),
                          burst_length=getattr(args, "burst_length", 0.0),
                          delay_ms=getattr(args, "delay_ms", 0.0),
                          jitter_ms=getattr(args, "jitter_ms", 0.0),
                          jitter=getattr(args, "jitter_dist", "uniform"),
                          duplicate=getattr(args, "duplicate", 0.0),
                          reorder=getattr(args, "reorder", 0.0),
                          reorder_ms=getattr(args, "reorder_ms", 10.0),
                          outages=getattr(args, "outage", None) or (),
                          systems=getattr(args, "fault_systems", None) or (),
                          source="fault options (--loss, --jitter-ms, ...)")
    direction = str(getattr(args, "fault_direction", "both")).replace("-", "_")
    return plan.merged(shorthand_plan(rule, direction))


class ServerRecord:
    """The server's recorder hook on :class:`sitl_bridge.record.GroundTruthRecorder`.

    Every control period (``period_s``, on the simulation-time grid) it records the world (the
    state now and the inner setpoint held until now) with the autopilot's view as extras:
    ``extra_ap_custom_mode``, ``extra_ap_armed``, ``extra_ap_landed_state`` (the persona's land
    detector), ``extra_ap_failsafe``, ``extra_sp_time_boot_ms``, ``extra_sp_thrust`` (the last
    SET_ATTITUDE_TARGET's ``thrust`` as sent, NaN before the first) and ``extra_sp_q``.
    """

    def __init__(self, recorder: Any, period_s: float) -> None:
        self.recorder = recorder
        self.period_us = max(1, int(round(period_s * 1e6)))
        self._next_us = 0

    def sample(self, time_s: float, server: Any) -> None:
        t_us = int(round(time_s * 1e6))
        if t_us < self._next_us:
            return
        self._next_us = (t_us // self.period_us + 1) * self.period_us
        p = server.persona
        sp = p.last_setpoint
        self.recorder.sample(extra={
            "ap_custom_mode": p.custom_mode, "ap_armed": p.armed, "ap_landed_state": p.landed_state,
            "ap_failsafe": p.in_failsafe,
            "sp_time_boot_ms": -1 if sp is None else sp.time_boot_ms,
            "sp_thrust": math.nan if sp is None else sp.thrust,
            "sp_q": (math.nan,) * 4 if sp is None else sp.q,
        })

    def close(self) -> None:
        self.recorder.close()


def _make_recorder(path: str, world: Any, scfg: Any, args: argparse.Namespace) -> ServerRecord:
    """The ground-truth record of the run (a directory, see :mod:`sitl_bridge.record`)."""
    from sitl_bridge.record import GroundTruthRecorder

    meta = {"sitl_bridge": {"autopilot": scfg.autopilot.value, "sysid": scfg.sysid,
                            "ship_sysid": scfg.ship_sysid, "url": scfg.url, "ship_url": scfg.ship_url,
                            "clock": args.clock, "speedup": args.speedup, "seed": args.seed,
                            "sea_state": str(args.sea_state), "argv": sys.argv[1:],
                            "hover_thrust_true": float(world.config.vehicle.hover_thrust_norm),
                            "hover_thrust_error": float(getattr(args, "hover_thrust_error_used", 0.0)),
                            "hover_thrust_param": float(world.config.vehicle.hover_thrust_norm)
                            * (1.0 + float(getattr(args, "hover_thrust_error_used", 0.0)))}}
    rec = GroundTruthRecorder(path, world, metadata=meta)
    return ServerRecord(rec, 1.0 / args.autopilot_rate_hz)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the simulator; 0 on a normal stop, 2 on bad input (one line on stderr)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2, one line already printed)
        return int(exc.code or 0)
    logging.basicConfig(level=getattr(logging, args.log_level.upper()),
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        server, _world = build(args)
        server.open()
        if server.recorder is not None:
            server.recorder.recorder.open()
    except (ConfigError, LinkError, RecordError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2

    def _stop(signum: int, _frame: Any) -> None:
        log.info("signal %d: stopping", signum)
        server.request_stop()

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        stats = server.run()
    finally:
        server.close()  # flushes and closes the record
        for s, h in old.items():
            signal.signal(s, h)
    from sitl_bridge.health import is_rejection

    rejected = {k: v for k, v in stats.items() if v and is_rejection(k)}
    log.info("stopped at t=%.3f s simulated; rejected input: %s", server.time_s, rejected or "none")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
