"""Benchmarks of the companion: control computation per tick, and telemetry-in to setpoint-out
latency on UDP loopback against the real ``companion`` process.

    python tools/bench_companion.py                 # both, default sizes
    python tools/bench_companion.py --ticks 20000 --latency-seconds 30
    python tools/bench_companion.py --skip-latency
    python tools/bench_companion.py --repeats 3 --latency-seconds 10 --landing-seconds 30

Targets (issue 6): control computation median < 100 us per tick; latency p99 < 1 ms.
Targets (issue 15, as ratios to a reference measured in the same run, so that a loaded machine
moves both): latency p99 <= 3x and median <= 2x a bare pymavlink echo; the companion process
in a real-time landing <= 5 % of one core, with the defaults (measured alternated with
``--no-rx-nap``, the wake-up per datagram of before :mod:`companion.daemon_nap`, and with
``quiet_unused_streams: true``, :mod:`companion.daemon_streams`; wake-ups a second from the
process's context switches). Latency: the companion with its defaults and with ``--no-rx-nap``.

1. **Control**: :meth:`companion.control.law.LandingController.update` with batch shape ``()``
   (the daemon's), on varied inputs; also a batch of 500 (the campaign's) per call.
2. **Latency**: this script plays a minimal PX4 (HEARTBEAT, COMMAND_ACK, PARAM_VALUE, and at
   ``--rate`` Hz the frame deck ODOMETRY, ATTITUDE_QUATERNION, LOCAL_POSITION_NED as the
   simulator sends it) on a UDP socket; ``companion`` runs as its own process with its logs on.
   Latency is the wall time from the LOCAL_POSITION_NED datagram leaving this process to the
   SET_ATTITUDE_TARGET echoing its ``time_boot_ms`` arriving back (measured with raw sockets,
   before any parsing on this side). It includes the companion's parsing, its tick, its send.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np

from tools.bench_load import cpu_busy, load_since


def bench_control(n_ticks: int, estimator: bool = False) -> dict[str, float]:
    """The tick's control computation; ``estimator``: with the relative-state estimator and the
    touchdown rule's deck predictor on (its per-tick sample, ``TouchdownProcedure.feed``)."""
    import dataclasses

    from companion import frames
    from companion.autopilot import AutopilotKind
    from companion.control.law import LandingController, Measurement, Reference
    from companion.control.reference import landing_descent
    from companion.control.thrust import ThrustMapping
    from companion.gainfile import default_gain_file_path, load_gain_file
    from companion.params import load_vehicle
    from companion.profile import load_profile

    gains, veh, prof = load_gain_file(default_gain_file_path()), load_vehicle(), load_profile()
    feed = None
    if estimator:
        from companion.control.touchdown import TouchdownParams, TouchdownProcedure

        prof = dataclasses.replace(prof, relative_estimator=True, touchdown_rule="predicted")
        feed = TouchdownProcedure(TouchdownParams.from_profile(prof, veh), 1).feed
    ok = np.ones(1, dtype=bool)
    ctl = LandingController(gains, veh, prof, ThrustMapping(AutopilotKind.PX4, 0.5, veh.mass_kg))
    rng = np.random.default_rng(0)
    samples = []
    for _ in range(256):
        q = frames.quat_from_euler(rng.normal() * 0.05, -0.26 + rng.normal() * 0.05, 0.1)
        samples.append(Measurement(np.array([1.0, 1.0, -10.0]) + rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.2, q,
                                   np.array([0.0, 0.0, -1.5]) + rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.3))
    ctl.reset(samples[0].q_ned_to_frd)
    times = np.empty(n_ticks)
    for i in range(n_ticks):
        t = 0.02 * i
        h = landing_descent(t % 90.0, 10.0, 1.0, 50.0, 30.0, 1.25, 0.15, 0.5)
        ref = Reference(h.height_m, h.rate_m_s, h.accel_m_s2, np.float64(0.1))
        m = samples[i % len(samples)]
        t0 = time.perf_counter()
        ctl.update(t, m, ref)
        if feed is not None:
            feed(t, m.pad_pos_ned_m[2], ok)
        times[i] = time.perf_counter() - t0
    # the campaign's shape: 500 landings per call
    nb = 500
    bctl = LandingController(gains, veh, prof, ThrustMapping(AutopilotKind.PX4, 0.5, veh.mass_kg), batch_shape=(nb,))
    q = frames.quat_from_euler(rng.normal(size=nb) * 0.05, -0.26 + rng.normal(size=nb) * 0.05, np.zeros(nb))
    bm = Measurement(rng.normal(size=(nb, 3)) + [1, 1, -10], rng.normal(size=(nb, 3)), q,
                     rng.normal(size=(nb, 3)) * 0.05 + [0, 0, -1.5], rng.normal(size=(nb, 3)) * 0.3)
    bref = Reference(np.full(nb, 10.0), np.zeros(nb), np.zeros(nb), np.zeros(nb))
    bctl.reset(q)
    bt = []
    for i in range(200):
        t0 = time.perf_counter()
        bctl.update(0.02 * i, bm, bref)
        bt.append(time.perf_counter() - t0)
    return {"median_us": float(np.median(times) * 1e6), "p99_us": float(np.percentile(times, 99) * 1e6),
            "batch500_median_us": float(np.median(bt) * 1e6)}


class FakePx4:
    """Just enough PX4 for the companion to reach its control loop (raw UDP, pymavlink encoding)."""

    def __init__(self, port: int):
        from companion.mav import mavlink2

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.dest = ("127.0.0.1", port)

        class _Buf:
            def __init__(self):
                self.data = b""

            def write(self, b):
                self.data += bytes(b)

        self._buf = _Buf()
        self.ap = mavlink2.MAVLink(self._buf, srcSystem=1, srcComponent=1)
        self.ship = mavlink2.MAVLink(self._buf, srcSystem=2, srcComponent=1)
        self.parser = mavlink2.MAVLink(None, srcSystem=255, srcComponent=0)
        self.parser.robust_parsing = True
        self.mode = (4 << 16) | (3 << 24)
        self.nan = [math.nan] * 21

    def _send(self, build) -> float:
        self._buf.data = b""
        build()
        data = self._buf.data
        t = time.perf_counter()
        self.sock.sendto(data, self.dest)
        return t

    def heartbeat(self) -> None:
        self._send(lambda: self.ap.heartbeat_send(2, 12, 1 | 128, self.mode, 4))
        self._send(lambda: self.ship.heartbeat_send(11, 8, 0, 0, 4))

    def frame(self, t_ms: int, heave: float) -> float:
        self._send(lambda: self.ship.odometry_send(t_ms * 1000, 1, 1, 0.0, 0.0, -(heave + 1.0), [1, 0, 0, 0],
                                                   0.0, 0.0, 0.0, 0, 0, 0, self.nan, self.nan, 0, 0, 100))
        self._send(lambda: self.ap.attitude_quaternion_send(t_ms, 0.9914, 0.0, -0.1305, 0.0, 0.0, 0.0, 0.0))
        return self._send(lambda: self.ap.local_position_ned_send(t_ms, 1.0, 1.0, -(heave + 10.0), 0.0, 0.0, 0.0))

    def handle(self, data: bytes, latencies: dict[int, float]) -> int | None:
        """Answer what the companion asked; return the echoed time of a SET_ATTITUDE_TARGET."""
        echoed = None
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001
            return None
        for m in msgs:
            t = m.get_type()
            if t == "SET_ATTITUDE_TARGET":
                echoed = int(m.time_boot_ms)
            elif t == "COMMAND_LONG":
                if m.command == 176:
                    self.mode = 6 << 16
                self._send(lambda m=m: self.ap.command_ack_send(m.command, 0))
            elif t == "PARAM_REQUEST_READ":
                self._send(lambda m=m: self.ap.param_value_send(m.param_id.encode(), 0.5, 9, 1, 0))
        return echoed


ECHO_SRC = r"""
import socket, sys
from companion.mav import mavlink2
port = int(sys.argv[1])
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", port))
mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=191)
mav.robust_parsing = True
LPN = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
q, rates = [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
while True:
    data, addr = sock.recvfrom(65535)
    for m in mav.parse_buffer(data) or []:
        if m.get_msgId() == LPN:
            out = mav.set_attitude_target_encode(m.time_boot_ms, 1, 1, 7, q, 0.0, 0.0, 0.0, 0.5)
            sock.sendto(out.pack(mav), addr)
"""
"""The reference: a bare pymavlink echo (run as ``python -c ECHO_SRC PORT``)."""


def _proc_cpu_s(pid: int) -> float:
    """user + sys CPU seconds of a process (Linux ``/proc/<pid>/stat``), NaN elsewhere."""
    try:
        f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return math.nan


def _proc_wakes(pid: int) -> float:
    """Context switches of a process so far (Linux ``/proc/<pid>/status``, voluntary and not; all
    its threads' main one): each wait that blocks and wakes again is one, NaN elsewhere."""
    try:
        n = 0
        for line in open(f"/proc/{pid}/status"):
            if line.startswith(("voluntary_ctxt_switches:", "nonvoluntary_ctxt_switches:")):
                n += int(line.split()[1])
        return float(n)
    except (OSError, ValueError):
        return math.nan


def _proc_rss_mb(pid: int) -> float:
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError):
        pass
    return math.nan


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


def bench_latency(seconds: float, rate_hz: float, target: str = "companion") -> dict[str, float]:
    """Loopback latency (and the target's CPU) against ``companion``, ``companion-no-nap`` (its
    ``--no-rx-nap``) or the bare ``echo``."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    fake = FakePx4(port)
    logdir = tempfile.mkdtemp(prefix="bench_companion_")
    if target == "echo":
        cmd = [sys.executable, "-c", ECHO_SRC, str(port)]
    else:
        cmd = [sys.executable, "-m", "companion", "--autopilot", f"udpin:127.0.0.1:{port}",
               "--log", logdir, "--link-timeout", "10"] + (["--no-rx-nap"] if target == "companion-no-nap" else [])
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    sent: dict[int, float] = {}
    lat: list[float] = []
    cpu0 = wall0 = math.nan
    try:
        time.sleep(0.5)  # the companion binds its socket
        period = 1.0 / rate_hz
        t_start = time.perf_counter()
        next_frame = t_start
        next_hb = t_start
        k = 0
        t_first = math.inf  # the first setpoint back: the set-up is over; measure from 1 s later
        while time.perf_counter() - min(t_first, t_start + 60.0) < seconds + 1.0:
            now = time.perf_counter()
            if now >= next_hb:
                fake.heartbeat()
                next_hb += 1.0
            if now >= next_frame:
                t_ms = 20 * k + 20
                sent[t_ms] = fake.frame(t_ms, 0.5 * math.sin(0.7 * k * period))
                k += 1
                next_frame += period
            r, _, _ = select.select([fake.sock], [], [], max(0.0, min(next_frame, next_hb) - time.perf_counter()))
            if r:
                data, _ = fake.sock.recvfrom(65535)
                t_rx = time.perf_counter()
                echoed = fake.handle(data, {})
                if echoed is not None and echoed in sent:
                    t_first = min(t_first, t_rx)
                    if t_rx - t_first > 1.0:  # skip the start-up
                        lat.append(t_rx - sent.pop(echoed))
                    else:
                        sent.pop(echoed)
            if math.isnan(wall0) and time.perf_counter() - t_first > 1.0:
                cpu0, wall0 = _proc_cpu_s(proc.pid), time.perf_counter()
        cpu1, wall1, rss = _proc_cpu_s(proc.pid), time.perf_counter(), _proc_rss_mb(proc.pid)
    finally:
        _stop(proc)
        fake.sock.close()
    a = np.array(lat) * 1e6
    return {"samples": float(a.size), "median_us": float(np.median(a)) if a.size else math.nan,
            "p99_us": float(np.percentile(a, 99)) if a.size else math.nan,
            "max_us": float(np.max(a)) if a.size else math.nan, "log_dir": logdir,
            "cpu_pct": 100.0 * (cpu1 - cpu0) / (wall1 - wall0), "rss_mb": rss,
            "cpu_per_frame_us": 1e6 * (cpu1 - cpu0) / max(a.size, 1)}


def _quiet_profile(logdir: str) -> list[str]:
    """``--profile`` of the paper's profile with ``quiet_unused_streams: true`` (companion.daemon_streams)."""
    from companion.profile import PAPER_PROFILE_PATH

    path = os.path.join(logdir, "profile_quiet.yaml")
    with open(path, "w", encoding="utf-8") as f:
        f.write(open(PAPER_PROFILE_PATH, encoding="utf-8").read() + "\nquiet_unused_streams: true\n")
    return ["--profile", path]


def bench_landing(seconds: float, warmup_s: float = 2.0, quiet: bool = False, nap: bool = True) -> dict[str, float]:
    """The companion's CPU % of one core, wake-ups a second and RSS in a real-time landing against
    sitl-bridge; ``quiet``: with the profile's ``quiet_unused_streams`` (the streams it does not
    read, off); ``nap``: False runs it with ``--no-rx-nap`` (a wake-up per datagram,
    :mod:`companion.daemon_nap`)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    logdir = tempfile.mkdtemp(prefix="bench_companion_rt_")
    comp = subprocess.Popen([sys.executable, "-m", "companion", "--autopilot", f"udpin:127.0.0.1:{port}",
                             "--log", logdir, "--link-timeout", "30", "--autopilot-type", "px4",
                             "--max-time", str(seconds + 120)] + (_quiet_profile(logdir) if quiet else [])
                            + ([] if nap else ["--no-rx-nap"]),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(0.5)
    sim = subprocess.Popen([sys.executable, "-m", "sitl_bridge", "--clock", "realtime", "--url",
                            f"udpout:127.0.0.1:{port}", "--autopilot-type", "px4", "--seed", "3",
                            "--sea-state", "paper", "--deck", "sines", "--duration", str(seconds + 120),
                            "--log-level", "warning"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ticks_csv = os.path.join(logdir, "ticks.csv")
    try:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 60.0 and comp.poll() is None:  # until the companion ticks
            time.sleep(0.2)
            try:
                if os.path.getsize(ticks_csv) > 2000:
                    break
            except OSError:
                pass
        time.sleep(warmup_s)
        rows0 = _rows(ticks_csv)
        cpu0, w0, wk0 = _proc_cpu_s(comp.pid), time.perf_counter(), _proc_wakes(comp.pid)
        sim0 = _proc_cpu_s(sim.pid)
        rss = []
        while time.perf_counter() - w0 < seconds and comp.poll() is None:
            time.sleep(0.5)
            rss.append(_proc_rss_mb(comp.pid))
        cpu1, w1, sim1 = _proc_cpu_s(comp.pid), time.perf_counter(), _proc_cpu_s(sim.pid)
        wk1 = _proc_wakes(comp.pid)
        rows1 = _rows(ticks_csv)
    finally:
        _stop(sim)
        _stop(comp)
    ticks = max(rows1 - rows0, 1)
    return {"cpu_pct": 100.0 * (cpu1 - cpu0) / (w1 - w0), "wakes_s": (wk1 - wk0) / (w1 - w0), "rss_mb": float(np.nanmax(rss)) if rss else math.nan,
            "sim_cpu_pct": 100.0 * (sim1 - sim0) / (w1 - w0), "tick_hz": ticks / (w1 - w0),
            "cpu_per_tick_us": 1e6 * (cpu1 - cpu0) / ticks, "log_dir": logdir}


def _rows(path: str) -> int:
    try:
        with open(path, "rb") as f:
            return f.read().count(b"\n")
    except OSError:
        return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=10000, help="control ticks timed [10000]")
    ap.add_argument("--latency-seconds", type=float, default=20.0, help="seconds of 50 Hz loopback traffic [20]")
    ap.add_argument("--rate", type=float, default=50.0, help="telemetry rate of the fake autopilot (Hz) [50]")
    ap.add_argument("--skip-latency", action="store_true")
    ap.add_argument("--repeats", type=int, default=3, help="alternations of the variants (medians) [3]")
    ap.add_argument("--landing-seconds", type=float, default=30.0,
                    help="wall seconds of the real-time landing (CPU); 0 skips it [30]")
    ap.add_argument("--skip-control", action="store_true")
    args = ap.parse_args(argv)
    if args.skip_control:
        args.ticks = 0
    load0 = cpu_busy()
    c = bench_control(args.ticks) if args.ticks > 0 else None
    if c is not None:
        print(f"control per tick (batch ()):  median {c['median_us']:7.1f} us   p99 {c['p99_us']:7.1f} us   "
          f"(target median < 100 us; {load_since(load0)})")
        print(f"control per call (batch 500): median {c['batch500_median_us']:7.1f} us "
              f"({c['batch500_median_us'] / 500:.2f} us per landing)")
        ce = bench_control(args.ticks, estimator=True)
        print(f"with estimator + predictor:   median {ce['median_us']:7.1f} us   "
              f"(+{ce['median_us'] - c['median_us']:.1f} us; target <= +30 us)   batch 500 {ce['batch500_median_us']:7.1f} us")
    if not args.skip_latency:
        load0 = cpu_busy()
        targets = ("echo", "companion", "companion-no-nap")
        runs: dict[str, list[dict[str, float]]] = {t: [] for t in targets}
        for _ in range(args.repeats):
            for target in targets:  # alternated: a change of the machine's load moves all three
                r = bench_latency(args.latency_seconds, args.rate, target)
                runs[target].append(r)
                print(f"  {target:16s} latency median {r['median_us']:7.1f} us  p99 {r['p99_us']:7.1f} us  "
                      f"max {r['max_us']:8.1f} us  ({int(r['samples'])} frames)  CPU {r['cpu_pct']:5.1f} % "
                      f"of one core = {r['cpu_per_frame_us']:5.0f} us per frame answered  RSS {r['rss_mb']:5.1f} MB")
        med = {t: {k: float(np.median([r[k] for r in rs])) for k in ("median_us", "p99_us", "cpu_pct", "rss_mb", "cpu_per_frame_us")}
               for t, rs in runs.items()}
        e = med["echo"]
        print(f"loopback latency LOCAL_POSITION_NED -> SET_ATTITUDE_TARGET (medians of {args.repeats} runs of "
              f"{args.latency_seconds:g} s at {args.rate:g} Hz; {load_since(load0)}):")
        print(f"  bare pymavlink echo: median {e['median_us']:7.1f} us  p99 {e['p99_us']:7.1f} us  "
              f"CPU {e['cpu_pct']:.1f} % ({e['cpu_per_frame_us']:.0f} us per frame)  RSS {e['rss_mb']:.0f} MB")
        for t, label in (("companion", "companion:"), ("companion-no-nap", "--no-rx-nap:")):
            cpn = med[t]
            print(f"  {label:20s} median {cpn['median_us']:7.1f} us  p99 {cpn['p99_us']:7.1f} us  "
                  f"CPU {cpn['cpu_pct']:.1f} % ({cpn['cpu_per_frame_us']:.0f} us per frame)  RSS {cpn['rss_mb']:.0f} MB")
            print(f"    RATIO to the echo: p99 {cpn['p99_us'] / e['p99_us']:.2f}x (target <= 3)   "
                  f"median {cpn['median_us'] / e['median_us']:.2f}x (target <= 2)   "
                  f"CPU per frame {cpn['cpu_per_frame_us'] / max(e['cpu_per_frame_us'], 1e-9):.1f}x")
    if args.landing_seconds > 0:
        load0 = cpu_busy()
        n = max(1, args.repeats)
        variants = {"defaults": {}, "--no-rx-nap (the wake per datagram)": {"nap": False},
                    "quiet_unused_streams: true": {"quiet": True}}
        both: dict[str, list[dict[str, float]]] = {v: [] for v in variants}
        for _ in range(n):  # alternated, so that a change of the machine's load moves all
            for v, kw in variants.items():
                both[v].append(bench_landing(args.landing_seconds, **kw))
        print(f"real-time landing ({n} x {args.landing_seconds:g} s wall each, sitl-bridge --clock realtime, "
              f"logs on; {load_since(load0)}):")
        for v, ls in both.items():
            m = {k: float(np.median([r[k] for r in ls])) for k in ("cpu_pct", "wakes_s", "rss_mb", "sim_cpu_pct",
                                                                   "tick_hz", "cpu_per_tick_us")}
            each = ", ".join(f"{r['cpu_pct']:.1f}" for r in ls)
            print(f"  {v}:")
            print(f"    companion CPU {m['cpu_pct']:.1f} % of one core (runs {each})  {m['wakes_s']:.0f} wake-ups/s  "
                  f"RSS {m['rss_mb']:.0f} MB  at {m['tick_hz']:.1f} ticks/s (sitl-bridge {m['sim_cpu_pct']:.0f} %)")
            print(f"    companion CPU per tick {m['cpu_per_tick_us']:.0f} us -> at 50 Hz "
                  f"{m['cpu_per_tick_us'] * 50e-4:.1f} % of one core (target <= 5; the projection counts when a "
                  f"loaded machine keeps the simulator below real time)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
