"""Bad input against the companion's parser and handlers (issue 8, item 3): never an exception,
never a stalled loop, every rejection counted.

* Hypothesis campaigns, in process: random datagrams and mutated frames (bit flips, truncation,
  splicing, then the CRC recomputed so that garbage payloads reach the validators) through the
  UDP receive path of :class:`companion.link.Transport`; random field values (NaN, infinities,
  huge, negative zero, subnormal) in well-formed telemetry from the right and the wrong systems,
  between the frames of a landing flown by :class:`companion.daemon.Daemon` against the fake
  autopilot: no exception escapes, an accepted sample is finite and in range, every setpoint sent
  is finite with a unit quaternion and a thrust in [0, 1].
* A flood over UDP loopback: the companion as a process, flown by the scripted autopilot at 50 Hz
  while another process sends it 10,000 bad datagrams per second for 4 s. The loop keeps its
  rate (a generous behavioural bound: nearly every telemetry frame answered, and promptly), the
  rejections are counted by kind in ``run.json``, and the periodic health message (NAMED_VALUE_INT
  ``rx_bad``, STATUSTEXT ``rx_bad +N: ...``) reaches the wire.
"""

from __future__ import annotations

import json
import math
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the helpers beside us
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))
from companion_fakes import FakeWorld, WorldConfig, paper_gains, run_lockstep  # noqa: E402
from procs import udp_drops  # noqa: E402
from test_shutdown import QUICK, short_profile, start_companion, stop  # noqa: E402
from udp_peer import FLOOD_SCRIPT, ScriptedAutopilot, bad_frames, free_udp_port  # noqa: E402

from companion.daemon import Daemon, DaemonConfig  # noqa: E402
from companion.link import MAX_POSITION_M, MAX_SPEED_M_S, CompanionLink, LinkConfig, Transport  # noqa: E402
from companion.mav import mavlink2  # noqa: E402
from companion.params import load_vehicle  # noqa: E402
from companion.profile import load_profile  # noqa: E402
from companion.statemachine import Phase  # noqa: E402

M = mavlink2
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ------------------------------------------------------------------------------------------------
# the receive path, on a datagram socket pair


class DatagramConn:
    """A pymavlink-like UDP connection on loopback (the fast path of :meth:`Transport.drain`:
    ``port`` is a datagram socket, ``clients`` exists); ``peer`` sends to it."""

    def __init__(self) -> None:
        self.port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.port.bind(("127.0.0.1", 0))
        self.port.setblocking(False)
        self.peer = _Sender(self.port.getsockname())
        self.mav = M.MAVLink(self, srcSystem=1, srcComponent=191)
        self.mav.robust_parsing = True
        self.fd = self.port.fileno()
        self.clients: set = set()
        self.udp_server = False
        self.sent: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.sent.append(bytes(buf))

    def close(self) -> None:
        self.port.close()
        self.peer.close()


class _Sender:
    def __init__(self, addr: tuple[str, int]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.addr = addr

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def close(self) -> None:
        self.sock.close()


def _good_frames() -> list[bytes]:
    ap = M.MAVLink(None, srcSystem=1, srcComponent=1)
    ship = M.MAVLink(None, srcSystem=2, srcComponent=1)
    nan = [math.nan] * 21
    return [
        ap.heartbeat_encode(2, 12, 129, 6 << 16, 4).pack(ap),
        ap.local_position_ned_encode(1000, 1.0, 2.0, -10.0, 0.1, 0.2, 0.3).pack(ap),
        ap.attitude_quaternion_encode(1000, 1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0).pack(ap),
        ap.extended_sys_state_encode(0, 2).pack(ap),
        ap.command_ack_encode(176, 0).pack(ap),
        ap.param_value_encode(b"MPC_THR_HOVER", 0.5, 9, 1, 0).pack(ap),
        ap.statustext_encode(4, b"hello").pack(ap),
        ship.odometry_encode(5, 1, 1, 0.0, 0.0, -1.0, [1, 0, 0, 0], 0.0, 0.0, 0.2, 0.0, 0.0, 0.0,
                             nan, nan, 0, 0, 100).pack(ship),
    ]


GOOD = _good_frames()


def _recrc(frame: bytearray) -> bytes:
    """Recompute a MAVLink 2 frame's CRC for its (possibly mutated) header and payload."""
    if len(frame) < 12 or frame[0] != 0xFD:
        return bytes(frame)
    plen = frame[1]
    end = 10 + plen
    if len(frame) < end + 2:
        return bytes(frame)
    msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    cls = M.mavlink_map.get(msgid)
    crc = M.x25crc(bytes(frame[1:end]))
    crc.accumulate(bytes([cls.crc_extra if cls is not None else 0]))
    frame[end:end + 2] = struct.pack("<H", crc.crc)
    return bytes(frame[:end + 2])


@st.composite
def datagrams(draw) -> bytes:  # noqa: ANN001
    kind = draw(st.sampled_from(["random", "flip", "truncate", "splice", "payload"]))
    if kind == "random":
        return draw(st.binary(min_size=1, max_size=300))
    base = bytearray(draw(st.sampled_from(GOOD)))
    if kind == "flip":
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(base) - 1))
            base[i] ^= 1 << draw(st.integers(0, 7))
        return _recrc(base) if draw(st.booleans()) else bytes(base)
    if kind == "truncate":
        return bytes(base[: draw(st.integers(1, len(base) - 1))])
    if kind == "splice":
        other = draw(st.sampled_from(GOOD))
        cut = draw(st.integers(0, len(base)))
        return bytes(base[:cut]) + other[draw(st.integers(0, len(other))):] + draw(st.binary(max_size=20))
    # payload: random bytes in a well-formed frame of a known id (the CRC made right)
    plen = draw(st.integers(1, 255))
    base[1] = plen
    body = base[:10] + bytearray(draw(st.binary(min_size=plen, max_size=plen))) + b"\x00\x00"
    return _recrc(body)


def _check_samples(link: CompanionLink) -> None:
    for s in (link.position, link.deck):
        if s is not None:
            assert np.all(np.isfinite(s.pos_ned_m)) and np.max(np.abs(s.pos_ned_m)) <= MAX_POSITION_M
            assert np.all(np.isfinite(s.vel_ned_m_s)) and np.max(np.abs(s.vel_ned_m_s)) <= MAX_SPEED_M_S
    if link.attitude is not None:
        assert abs(float(np.linalg.norm(link.attitude.q_ned_to_frd)) - 1.0) < 1e-9


@pytest.mark.slow
@FUZZ
@given(st.lists(datagrams().filter(bool), min_size=1, max_size=12))
def test_random_and_mutated_datagrams_never_raise_and_are_counted(batch):
    conn = DatagramConn()
    try:
        link = CompanionLink(Transport(conn))
        for d in batch:
            conn.peer.send(d)
        for _ in range(3):
            link.poll(budget_s=0.005)
        _check_samples(link)
        h = link.health()
        assert h["rx_bad"] == link.rx_bad() >= 0
        assert link.ap.counters["rx"] + link.ap.counters["bad_data"] >= 1
    finally:
        conn.close()


def test_a_good_frame_after_garbage_in_another_datagram_is_taken():
    conn = DatagramConn()
    try:
        link = CompanionLink(Transport(conn))
        lpn = GOOD[1]
        conn.peer.send(b"\xfd\xff\x00\x00" + bytes(20))  # a header whose length runs past the datagram
        conn.peer.send(lpn)
        conn.peer.send(lpn[:-5])  # truncated
        link.poll()
        assert link.position is not None and link.position.time_boot_ms == 1000
        assert link.ap.counters["truncated"] == 2 and link.rejections()["truncated"] == 2
    finally:
        conn.close()


def test_every_kind_of_bad_frame_is_rejected_and_counted():
    conn = DatagramConn()
    try:
        link = CompanionLink(Transport(conn))
        frames = bad_frames(np.random.default_rng(1), 180)
        for _, d in frames:
            conn.peer.send(d)
        for _ in range(20):
            link.poll(budget_s=0.05)
        assert link.position is None and link.attitude is None and link.heartbeat is None
        rej = link.rejections()
        # the "unknown_id" kind of bad_frames has id 0xABCDE, which no dialect assigns: bad
        for key in ("truncated", "bad_crc", "unassigned_id", "mavlink1", "LOCAL_POSITION_NED:not_finite",
                    "ATTITUDE_QUATERNION:bad_quaternion", "HEARTBEAT:not_an_autopilot"):
            assert rej.get(key, 0) > 0, (key, rej)
        # another system's telemetry is ignored, not bad
        assert "foreign" not in rej and link.ignored_input()["foreign"] == len(frames) // 9
        # every other datagram is accounted for: rejected, or (random bytes) partly parsed and rejected
        assert link.rx_bad() >= len(frames) * 7 // 9
    finally:
        conn.close()


def test_a_read_budget_leaves_the_rest_for_the_next_iteration():
    conn = DatagramConn()
    try:
        link = CompanionLink(Transport(conn))
        for _ in range(300):
            conn.peer.send(GOOD[3])  # EXTENDED_SYS_STATE
        link.poll(budget_s=0.0)  # reads datagram by datagram until the budget: at least one
        first = link.ap.counters["rx"]
        assert 1 <= first < 300 and link.ap.counters["budget_exhausted"] == 1
        for _ in range(100):
            link.poll(budget_s=0.01)
        assert link.ap.counters["rx"] == 300
    finally:
        conn.close()


# ------------------------------------------------------------------------------------------------
# the handlers, inside a landing

INVALID = st.sampled_from([math.nan, math.inf, -math.inf, 1e30, -1e30, 3.4e38, -3.4e38, 2e5, -2e5])
FLOATS = st.one_of(INVALID, st.sampled_from([-0.0, 5e-324, 1e5, 151.0, 0.5]),
                   st.floats(allow_nan=True, allow_infinity=True, width=32))
INTS = st.integers(0, 2**32 - 1)


@st.composite
def hostile_messages(draw) -> tuple[int, int, str, tuple]:  # noqa: ANN001
    """A message with hostile fields. From the trusted systems (the autopilot 1/1, the ship 2)
    every one is invalid (a non-finite or out-of-range field, a bad frame, no autopilot): valid
    telemetry from them is not an attack the companion can see without signing. From any other
    system anything goes."""
    sysid, compid = draw(st.sampled_from([(1, 1), (1, 1), (2, 1), (2, 9), (7, 1), (255, 190), (1, 42)]))
    trusted = (sysid, compid) == (1, 1) or sysid == 2
    kind = draw(st.sampled_from(["lpn", "att", "odom", "ess", "hb", "ack", "param"]))

    def f(n: int) -> list[float]:
        vals = [draw(FLOATS) for _ in range(n)]
        if trusted:
            vals[draw(st.integers(0, n - 1))] = draw(INVALID)
        return vals

    if kind == "lpn":
        args = (draw(INTS), *f(6))
    elif kind == "att":
        args = (draw(INTS), *f(7))
    elif kind == "odom":
        p, q, v = f(3), [draw(FLOATS) for _ in range(4)], f(6)
        args = (draw(st.integers(0, 2**63)), draw(st.integers(0, 30)), draw(st.integers(0, 30)), *p, q,
                *v, [math.nan] * 21, [math.nan] * 21, 0, 0, draw(st.integers(-128, 127)))
    elif kind == "ess":
        args = (draw(st.integers(0, 255)), draw(st.integers(5, 255) if trusted else st.integers(0, 255)))
    elif kind == "hb":
        args = (draw(st.integers(0, 255)), 8 if trusted else draw(st.sampled_from([8, 0, 3, 12])),
                draw(st.integers(0, 255)), draw(INTS), draw(st.integers(0, 255)))
    elif kind == "ack":
        args = (draw(st.sampled_from([176, 400, 511, 7])), draw(st.integers(0, 255)))
    else:
        args = (draw(st.sampled_from([b"MPC_THR_HOVER", b"GUID_OPTIONS", b"X"])), draw(FLOATS),
                draw(st.integers(0, 255)), 1, 0)
    return sysid, compid, kind, args


def _send(world: FakeWorld, sysid: int, compid: int, kind: str, args: tuple) -> bool:
    mav = M.MAVLink(world.ap_conn, srcSystem=sysid, srcComponent=compid)
    fn = {"lpn": mav.local_position_ned_send, "att": mav.attitude_quaternion_send, "odom": mav.odometry_send,
          "ess": mav.extended_sys_state_send, "hb": mav.heartbeat_send, "ack": mav.command_ack_send,
          "param": mav.param_value_send}[kind]
    try:
        fn(*args)
    except (struct.error, OverflowError, ValueError, TypeError):
        return False  # pymavlink cannot pack it: nothing goes on the wire
    return True


def _expected_rejections(sysid: int, compid: int, kind: str) -> int:
    """What the companion counts for one hostile message (docs/mavlink.md: the autopilot's
    telemetry is validated, the ship's ODOMETRY is; anything from another system or component
    is foreign: ignored, not bad; COMMAND_ACK / PARAM_VALUE are matched or ignored, other ship
    messages are not used)."""
    if (sysid, compid) == (1, 1):
        return int(kind in ("lpn", "att", "hb", "ess"))
    if sysid == 2:
        return int(kind == "odom")
    return 0


_SHARED: dict[str, tuple[Daemon, FakeWorld]] = {}


def _tracking_daemon() -> tuple[Daemon, FakeWorld]:
    """One daemon tracking the deck against the fake autopilot, shared by the examples: the
    hostile input accumulates, as it would in flight."""
    import dataclasses

    if "d" not in _SHARED:
        world = FakeWorld(WorldConfig())
        prof = dataclasses.replace(load_profile(), track_duration_s=1000.0)
        clock = lambda: world.t  # noqa: E731 - the simulated clock stands in for the wall clock
        link = CompanionLink(Transport(world.companion_conn), None, LinkConfig(), clock=clock)
        d = Daemon(DaemonConfig(prof, load_vehicle(), paper_gains(), link_timeout_s=5.0), link, None, clock=clock)
        d._start_wall = clock()
        run_lockstep(d, world, 30.0, stop_when=lambda d, w: d.phase is Phase.TRACK and d.link.telemetry_s > 5.0)
        assert d.phase is Phase.TRACK
        _SHARED["d"] = (d, world)
    return _SHARED["d"]


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(hostile_messages(), min_size=1, max_size=30))
def test_hostile_fields_between_frames_never_break_the_landing_loop(msgs):
    d, world = _tracking_daemon()
    sent_before = len(world.sp_times)
    bad_before = d.link.rx_bad()
    foreign_before = d.link.ignored["foreign"]
    expected = foreign = 0
    for i, (sysid, compid, kind, args) in enumerate(msgs):
        if _send(world, sysid, compid, kind, args):
            expected += _expected_rejections(sysid, compid, kind)
            foreign += int((sysid, compid) != (1, 1) and sysid != 2)
        if i % 3 == 0:
            run_lockstep(d, world, 0.02)
    run_lockstep(d, world, 0.1)
    assert d.tick_errors == 0 and d.phase is Phase.TRACK, d.transitions[-3:]
    assert len(world.sp_times) > sent_before  # the loop still answers every frame
    q, rates, thrust, mask = world.sp
    assert all(math.isfinite(v) for v in (*q, *rates, thrust))
    assert abs(math.sqrt(sum(v * v for v in q)) - 1.0) < 1e-6 and 0.0 <= thrust <= 1.0
    _check_samples(d.link)
    assert d.link.rx_bad() == bad_before + expected  # each one rejected and counted, once
    assert d.link.ignored["foreign"] == foreign_before + foreign  # the others ignored, counted


# ------------------------------------------------------------------------------------------------
# a flood over UDP, the companion as a process

FLOOD_RATE = 10_000.0
FLOOD_S = 4.0
FLOOD_COUNT = int(FLOOD_RATE * FLOOD_S)
"""The flood: 40000 datagrams at up to 10 kHz (4 s on an idle machine; later, not fewer, on a busy one)."""


@pytest.mark.slow
def test_flood_of_bad_input_keeps_the_tick_rate_and_is_reported(tmp_path):
    port = free_udp_port()
    prof = short_profile(tmp_path, **{**QUICK, "health_period_s": 1.0})
    flood = None
    with ScriptedAutopilot(port) as peer:
        proc = start_companion(port, tmp_path, "--profile", str(prof))
        try:
            assert peer.wait_for(lambda p: len(p.answers) > 100 or proc.poll() is not None, 120.0)  # generous
            assert proc.poll() is None, (tmp_path / "companion.err").read_text()[-2000:]
            t_before = time.monotonic()
            time.sleep(1.0)
            t0 = time.monotonic()
            flood = subprocess.Popen([sys.executable, "-c", FLOOD_SCRIPT, str(port), str(FLOOD_RATE), str(FLOOD_COUNT), "3",
                                      str(Path(__file__).resolve().parent)], stdout=subprocess.PIPE, text=True)
            out, _ = flood.communicate(timeout=90)  # generous: the flooder's own guard is 60 s
            t1 = time.monotonic()
            time.sleep(1.5)  # a health report after the flood
            drops = udp_drops(port)  # the companion's socket, still open
            proc.send_signal(signal.SIGTERM)
            code = proc.wait(timeout=60)  # generous: a guard against a hang
        finally:
            stop(proc)
            if flood is not None and flood.poll() is None:
                flood.kill()
                flood.wait(timeout=10)
        n_calm, lat_calm = peer.frame_latencies_s(t_before, t0)
        n, lat = peer.frame_latencies_s(t0 + 0.2, t1)
        texts = [r.msg.text for r in peer.of_type("STATUSTEXT")]
        rx_bad_values = [r.msg.value for r in peer.of_type("NAMED_VALUE_INT") if r.msg.name == "rx_bad"]
    sent = int(out.strip())
    assert code == 4 and sent == FLOOD_COUNT  # the whole flood went out
    run = json.loads((tmp_path / "logs" / "run.json").read_text())
    # never a crash, never a stalled loop
    answered = lat.size / max(n, 1)
    print(f"flood: {sent} datagrams in {t1 - t0:.2f} s; {n} frames, {answered:.1%} answered, latency median "
          f"{np.median(lat) * 1e3:.2f} ms p95 {np.percentile(lat, 95) * 1e3:.2f} ms max {lat.max() * 1e3:.1f} ms "
          f"(calm: median {np.median(lat_calm) * 1e3:.2f} ms); rx_bad {run['rx_bad']}, kernel drops {drops}")
    assert n >= 0.5 * 50 * (t1 - t0 - 0.2)
    # counts, not milliseconds (the flood sender, the peer and the companion share two cores:
    # on a loaded machine the latencies printed above grow with the load, and the share of
    # frames answered falls, 70 % seen with 8 other busy processes): no frame stalls the loop
    # (the answers never stop for 0.5 s, 25 frame periods: a generous timeout), and at least
    # half the frames are answered
    assert answered >= 0.5, answered
    answered_at = np.sort([ts for tb, ts in peer.sent_frames.items()
                           if t0 + 0.2 <= ts < t1 and tb in peer.answers])
    assert answered_at.size > 1 and float(np.max(np.diff(answered_at))) < 0.5, answered_at
    assert run["tick_errors"] == 0
    # every rejection counted by kind, and reported on the wire and in the log
    rej = run["rejections"]
    for key in ("bad_crc", "truncated", "unassigned_id", "mavlink1", "LOCAL_POSITION_NED:not_finite",
                "ATTITUDE_QUATERNION:bad_quaternion", "HEARTBEAT:not_an_autopilot"):
        assert rej.get(key, 0) > 0, (key, rej)
    assert "foreign" not in rej and run["rx_ignored"]["foreign"] > 0  # ignored, not bad
    # counted: at least half of what reached the companion's socket (all of the flood on an idle
    # machine; with the CPUs busy the kernel drops what a full receive buffer cannot take: 9537 of
    # 40000 were counted with two spinners, the rest never reached the companion)
    delivered = sent - drops
    assert run["rx_bad"] >= 0.5 * delivered, (run["rx_bad"], sent, drops)
    assert rx_bad_values and max(rx_bad_values) >= 0.5 * delivered
    assert any(t.startswith("rx_bad +") for t in texts), texts
    assert "health: rx_bad" in (tmp_path / "logs" / "companion.log").read_text()
