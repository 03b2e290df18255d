"""Bad input against the simulator's parser and handlers: no exception escapes, every rejection
is counted, the loop keeps its rate.

* hypothesis: arbitrary datagrams (random bytes, frames with the MAVLink 2 / 1 magic,
  mutations of valid frames) straight into ``SitlServer.handle_datagram``;
* a seeded campaign of structurally valid frames of every message type with hostile field
  values (NaN, infinity, extremes, other system ids, ship and own system ids), truncated,
  bit-flipped, concatenated, MAVLink 1, between steps of the simulation (point-mass plant, and
  the real world in OFFBOARD);
* a stall check in selfstep: an input that never dries up does not stop the loop;
* a flood of 10,000 datagrams per second over UDP loopback from another process while the
  simulator runs in real time: no stream instant is lost (every step in simulation time the
  nominal one) and the clock keeps up (the frames sent in the flood's window cover at least
  half of it): counts, not wall-clock intervals, which a loaded machine stretches.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.mav import mavlink2
from sitl_bridge.clock import ClockConfig, ClockMode, SimClock
from sitl_bridge.links import Link, UdpLink
from sitl_bridge.server import MAX_DATAGRAM_BYTES, ServerConfig, SitlServer

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib
from server_fakes import VEH, LoopLink, PointMassPlant, frame, make_server  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))
from procs import udp_drops  # noqa: E402

M = mavlink2
ROOT = Path(__file__).resolve().parents[2]

HANDLED = [M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, M.MAVLINK_MSG_ID_COMMAND_LONG,
           M.MAVLINK_MSG_ID_COMMAND_INT, M.MAVLINK_MSG_ID_SET_MODE,
           M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM, M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
           M.MAVLINK_MSG_ID_PARAM_REQUEST_READ, M.MAVLINK_MSG_ID_PARAM_SET,
           M.MAVLINK_MSG_ID_TIMESYNC, M.MAVLINK_MSG_ID_HEARTBEAT]
COMMANDS = [176, 400, 21, 511, 510, 512, 520, 410, 246, 0, 65535]
FLOATS = np.array([math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 3.4e38, -3.4e38,
                   1e-38, 0.5, 6.0, 4.0, 21196.0, 1e6, -1.0, 31.0, 32.0, 148.0, 242.0, 20000.0],
                  dtype=np.float32)
INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
              "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1),
              "uint64_t": (0, 2**64 - 1), "int64_t": (-2**63, 2**63 - 1)}


def _scalar(rng: np.random.Generator, ftype: str, name: str):
    if ftype in ("float", "double"):
        if rng.random() < 0.6:
            return float(rng.choice(FLOATS))
        return float(np.float32(rng.normal(0.0, 10.0 ** rng.integers(0, 6))))
    lo, hi = INT_RANGES[ftype]
    if name == "command":
        return int(rng.choice(COMMANDS))
    if name.startswith("target_system"):
        return int(rng.choice([0, 1, 2, 5, 255]))
    if name.startswith("target_component"):
        return int(rng.choice([0, 1, 191, 250]))
    r = rng.random()
    if r < 0.3:
        return int(rng.choice([lo, hi, 0, 1]))
    return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo == 0 and hi > 2**62 else np.int64))


def random_message(rng: np.random.Generator, msg_id: int):
    cls = M.mavlink_map[msg_id]
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    values = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths.get(name, 0)
        if ftype == "char":
            size = n or 1
            values.append(bytes(rng.integers(0, 256, int(rng.integers(0, size + 1))).astype(np.uint8))
                          if rng.random() < 0.5 else
                          rng.choice([b"MPC_THR_HOVER", b"GUID_OPTIONS", b"COM_OF_LOSS_T", b"X"]))
        elif n:
            values.append([_scalar(rng, ftype, name) for _ in range(n)])
        else:
            values.append(_scalar(rng, ftype, name))
    return cls(*values)


class Encoders:
    def __init__(self) -> None:
        self.by_src = {src: M.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
                       for src in ((1, 191), (1, 1), (2, 1), (5, 1), (255, 190))}

    def pack(self, rng, msg, v1: bool = False) -> bytes:
        src = list(self.by_src)[int(rng.choice(5, p=[0.6, 0.05, 0.05, 0.15, 0.15]))]
        mav = self.by_src[src]
        data = bytes(msg.pack(mav, force_mavlink1=v1))
        mav.seq = (mav.seq + 1) % 256
        return data


def hostile_datagrams(rng: np.random.Generator, n: int) -> list[bytes]:
    enc = Encoders()
    all_ids = sorted(M.mavlink_map)
    out: list[bytes] = []
    while len(out) < n:
        msg_id = int(rng.choice(HANDLED)) if rng.random() < 0.7 else int(rng.choice(all_ids))
        try:
            msg = random_message(rng, msg_id)
            data = enc.pack(rng, msg, v1=rng.random() < 0.05 and msg_id < 256)
        except Exception:  # noqa: BLE001 - a value pymavlink cannot pack: draw again
            continue
        r = rng.random()
        if r < 0.55:
            out.append(data)
        elif r < 0.65:
            out.append(data[: int(rng.integers(1, len(data)))])                 # truncated
        elif r < 0.75:
            b = bytearray(data)
            b[int(rng.integers(0, len(b)))] ^= 1 << int(rng.integers(0, 8))     # a bit flipped
            out.append(bytes(b))
        elif r < 0.82:
            out.append(data + out[-1] if out else data)                           # two frames
        elif r < 0.88:
            out.append(frame(int(rng.integers(20000, 2**24)), data[10:-2]))      # unknown id
        elif r < 0.94:
            out.append(bytes(rng.integers(0, 256, int(rng.integers(1, 400))).astype(np.uint8)))
        else:
            out.append(b"\xfd" + bytes(rng.integers(0, 256, int(rng.integers(0, 40))).astype(np.uint8)))
    return out


def assert_alive(srv: SitlServer, t0_us: int) -> None:
    srv.run(max_iterations=40)
    assert srv.time_us > t0_us
    assert srv.stats.get("rx_handler_errors", 0) == 0


# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def hyp_server():
    srv = make_server(LoopLink())
    srv.start()
    yield srv
    srv.close()


_valid = M.MAVLink(None, srcSystem=1, srcComponent=191)
_SEED_FRAMES = [bytes(_valid.set_attitude_target_encode(5, 1, 1, 7, (1.0, 0, 0, 0), 0, 0, 0, 0.5).pack(_valid)),
                bytes(_valid.command_long_encode(1, 1, 511, 0, 32, 20000, 0, 0, 0, 0, 0).pack(_valid)),
                bytes(_valid.param_set_encode(1, 1, b"COM_OF_LOSS_T", 2.0, 9).pack(_valid))]


@st.composite
def datagrams(draw):
    kind = draw(st.integers(0, 3))
    if kind == 0:
        return draw(st.binary(max_size=700))
    if kind == 1:
        return draw(st.sampled_from([b"\xfd", b"\xfe"])) + draw(st.binary(max_size=300))
    base = bytearray(draw(st.sampled_from(_SEED_FRAMES)))
    if kind == 2:  # flips at chosen places
        for i in draw(st.lists(st.integers(0, len(base) - 1), max_size=4)):
            base[i] = draw(st.integers(0, 255))
        return bytes(base)
    cut = draw(st.integers(0, len(base)))
    return bytes(base[:cut]) + draw(st.binary(max_size=50))


@pytest.mark.slow
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=datagrams())
def test_hypothesis_datagrams_never_escape(hyp_server, data):
    srv = hyp_server
    link = srv.links["autopilot"]
    before = srv.counters.get("rx_datagrams")
    srv.handle_datagram(data, link)  # must not raise
    assert srv.counters.get("rx_datagrams") == before + 1
    assert srv.counters.get("rx_handler_errors") == 0
    srv.run(max_iterations=1)


@pytest.mark.slow
def test_seeded_campaign_every_message_type_hostile_values():
    rng = np.random.default_rng(2024)
    link = LoopLink()
    srv = make_server(link)
    srv.start()
    data = hostile_datagrams(rng, 6000)
    t0 = srv.time_us
    for k, d in enumerate(data):
        srv.handle_datagram(d, link)
        if k % 25 == 0:
            srv.run(max_iterations=3)
            v = srv.plant.vehicle_view()
            assert np.all(np.isfinite(v.pos_ned_m)) and np.all(np.isfinite(v.vel_ned_m_s))
    assert_alive(srv, t0)
    st_ = srv.stats
    assert st_["rx_datagrams"] == len(data)
    for key in ("rx_bad_crc", "rx_bad_prefix", "rx_unknown_id", "rx_mavlink1", "rx_truncated",
                "setpoint_rejected_not_finite", "setpoint_rejected_wrong_target",
                "rx_foreign_target", "rx_own_echo", "cmd_unsupported", "param_unknown"):
        assert st_.get(key, 0) > 0, key
    assert st_.get("rx_handler_errors", 0) == 0
    # every rejection kind is in the rejection total that SYS_STATUS and the health report carry
    assert srv.counters.rejected_total() >= st_["rx_bad_crc"] + st_["rx_unknown_id"]


def test_oversize_and_many_frame_datagrams_are_bounded():
    link = LoopLink()
    srv = make_server(link)
    srv.start()
    srv.handle_datagram(b"\xfd" * (MAX_DATAGRAM_BYTES + 1), link)
    assert srv.stats["rx_bad_oversize"] == 1
    mav = M.MAVLink(None, srcSystem=1, srcComponent=191)
    hbs = b""
    for _ in range(60):
        hbs += bytes(mav.heartbeat_encode(18, 8, 0, 0, 4).pack(mav))
        mav.seq = (mav.seq + 1) % 256
    assert len(hbs) <= MAX_DATAGRAM_BYTES
    srv.handle_datagram(hbs, link)
    st_ = srv.stats
    assert st_["rx_heartbeats"] == 32 and st_["rx_shed"] == 28
    # a flood of parameter lists is served once per second of simulation time
    for _ in range(50):
        srv.handle_datagram(bytes(mav.param_request_list_encode(1, 1).pack(mav)), link)
    n_params = len(srv.persona.params)
    values = [m for m in link.decoded() if m.get_type() == "PARAM_VALUE"]
    assert len(values) == n_params and srv.stats["rx_rate_limited"] == 49


@pytest.mark.slow
def test_hostile_setpoints_in_offboard_keep_the_real_world_finite():
    from sitl_bridge.plant import WorldPlant
    from sitl_bridge.world import World, WorldConfig

    world = World(WorldConfig(vehicle=VEH, seed=1))
    link = LoopLink(answer=True)
    srv = make_server(link, plant=WorldPlant(world), mode=ClockMode.LOCKSTEP)
    srv.start()
    mav = link.mav
    link.queue_msg(mav.command_long_encode(1, 1, 511, 0, 32, 20000, 0, 0, 0, 0, 0))
    while srv.time_s < 1.3:
        srv.run(max_iterations=1)
    link.queue_msg(mav.command_long_encode(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
    srv.run(max_iterations=5)
    assert srv.persona.mode_name == "OFFBOARD"
    link.answer = False
    rng = np.random.default_rng(7)
    for _ in range(300):  # 3 s of hostile setpoints at the control rate
        q = [float(rng.choice(FLOATS)) if rng.random() < 0.3 else float(rng.normal()) for _ in range(4)]
        rates = [float(rng.choice(FLOATS)) for _ in range(3)]
        thrust = float(rng.choice(FLOATS))
        link.queue_msg(mav.set_attitude_target_encode(int(srv.time_us // 1000), 1, 1,
                                                      int(rng.choice([0, 7, 64, 128, 255])),
                                                      q, *rates, thrust))
        t = srv.time_us
        while srv.time_us < t + 10000:
            srv.run(max_iterations=1)
    s = world.state if hasattr(world, "state") else None
    v = srv.plant.vehicle_view()
    assert np.all(np.isfinite(v.pos_ned_m)) and np.all(np.isfinite(v.q_ned_to_frd))
    assert np.all(np.isfinite(v.omega_frd_rad_s)) and s is not None
    st_ = srv.stats
    assert st_["setpoint_applied"] > 10 and st_.get("rx_handler_errors", 0) == 0
    assert sum(v for k, v in st_.items() if k.startswith("setpoint_rejected")) > 10


@pytest.mark.slow
def test_health_report_on_the_wire_only_once_something_was_rejected():
    link = LoopLink()
    srv = make_server(link, duration_s=16.0)
    srv.start()
    while srv.time_s < 6.0:                       # clean input: no report at t = 5 s
        srv.run(max_iterations=50)
    assert not [m for m in link.decoded() if m.get_type() == "NAMED_VALUE_INT"]
    for d in (b"garbage", frame(0xABCD1, b"\x01\x02"), frame(0, bytes(9), crc_ok=False)):
        srv.handle_datagram(d, link)
    srv.run()                                      # to t = 16 s: reports at 10 and 15 s
    msgs = link.decoded()
    nvi = [m for m in msgs if m.get_type() == "NAMED_VALUE_INT"]
    assert [(m.name, m.value, m.time_boot_ms) for m in nvi] == [("rx_bad", 3, 10000), ("rx_bad", 3, 15000)]
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (1, 1) for m in nvi)
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT" and m.text.startswith("rx_bad")]
    assert texts == ["rx_bad +3: bad_crc 1 bad_prefix 1 unknown_id 1"]   # only when it grew
    assert srv.stats["health_reports"] == 2
    sys_status = [m for m in msgs if m.get_type() == "SYS_STATUS"]
    assert sys_status[-1].errors_comm == 3


class EndlessLink(Link):
    """Input that never dries up: every recv returns as many hostile datagrams as asked."""

    name = "endless"

    def __init__(self, pool: list[bytes]) -> None:
        self.pool = pool
        self.k = 0
        self.sent: list[bytes] = []

    def send(self, data: bytes) -> None:
        self.sent.append(data)

    def recv(self, max_datagrams: int = 256) -> list[bytes]:
        out = [self.pool[(self.k + i) % len(self.pool)] for i in range(max_datagrams)]
        self.k += max_datagrams
        return out


def test_endless_input_does_not_stall_the_selfstepping_loop():
    pool = hostile_datagrams(np.random.default_rng(3), 500)
    link = EndlessLink(pool)
    srv = make_server(link, duration_s=0.5)
    stats = srv.run()
    srv.close()
    assert srv.time_s == pytest.approx(0.5)
    p = M.MAVLink(None)
    att = [m for d in link.sent for m in p.parse_buffer(d) or [] if m.get_type() == "ATTITUDE"]
    assert len(att) == 50 and np.all(np.diff([m.time_boot_ms for m in att]) == 10)
    assert stats["rx_datagrams"] > 1000 and stats.get("rx_handler_errors", 0) == 0


# ---------------------------------------------------------------------------------------------
# a flood over UDP, in real time

FLOODER = textwrap.dedent("""
    import json, os, socket, sys, time
    import numpy as np
    sys.path.insert(0, sys.argv[3])
    os.nice(10)  # the flooder shares the machine's 2 cores: let the simulator have them first
    from tests.sitl_bridge.test_fuzz_server import hostile_datagrams
    port, total = int(sys.argv[1]), int(sys.argv[2])  # a count, not a duration: a starved flooder sends
    # the same flood, later (a time-boxed flood sent fewer datagrams on a loaded machine)
    pool = hostile_datagrams(np.random.default_rng(11), 3000)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    rate, burst = 10000.0, 20
    t0 = time.monotonic(); n = 0; k = 0
    while n < total:
        now = time.monotonic()
        if now - t0 >= 150.0:  # a guard against a hang, far beyond the 3 s of a 10 kHz flood (niced
            # on a loaded machine it took over 40 s)
            break
        due = min(total, int((now - t0) * rate))
        while n < due:
            for _ in range(burst):
                try:
                    s.sendto(pool[k % len(pool)], ("127.0.0.1", port))
                except OSError:
                    pass
                k += 1; n += 1
        time.sleep(burst / rate / 2)
    print(json.dumps({"t0": t0, "t1": time.monotonic(), "sent": n}))
""")


class StampLink(UdpLink):
    """Notes the wall time at which each ATTITUDE / LOCAL_POSITION_NED leaves."""

    def __init__(self, url: str) -> None:
        super().__init__(url, name="autopilot")
        self.stamps: dict[int, list[tuple[float, int]]] = {30: [], 32: []}

    def send(self, data: bytes) -> None:
        super().send(data)
        if len(data) >= 14 and data[0] == 0xFD and data[5] == 1:
            mid = data[7] | (data[8] << 8) | (data[9] << 16)
            if mid in self.stamps:
                payload = bytes(data[10:10 + data[1]]).ljust(4, b"\x00")  # trailing zeros trimmed
                self.stamps[mid].append((time.monotonic(), int.from_bytes(payload[:4], "little")))


@pytest.mark.integration
def test_flood_of_10000_datagrams_per_second_keeps_the_telemetry_rate():
    link = StampLink("udpin:127.0.0.1:0")
    clock = SimClock(ClockConfig(mode=ClockMode.REALTIME, duration_s=600.0))
    srv = SitlServer(ServerConfig(url="udpin:127.0.0.1:0", health_period_s=1.0), PointMassPlant(),
                     VEH, clock=clock, links={"autopilot": link})
    srv.open()
    port = link.local_address[1]
    errors: list[BaseException] = []

    def target():
        try:
            srv.run()
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    th = threading.Thread(target=target, daemon=True)
    th.start()
    try:
        proc = subprocess.run([sys.executable, "-c", FLOODER, str(port), "30000", str(ROOT)],
                              capture_output=True, text=True, timeout=240, cwd=ROOT)  # generous: ends with the flood
    finally:
        srv.request_stop()
        th.join(10)
        drops = udp_drops(port)  # before the socket closes
        srv.close()
    assert proc.returncode == 0, proc.stderr
    assert not th.is_alive() and not errors, errors
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    assert info["sent"] == 30000  # the whole flood went out
    st_ = srv.stats
    for mid, nominal_ms in ((30, 10.0), (32, 1000.0 / 30.0)):
        rows = [(w, ms) for w, ms in link.stamps[mid] if info["t0"] + 0.2 <= w <= info["t1"]]
        assert len(rows) > 40, mid
        wall = np.array([w for w, _ in rows])
        sim_ms = np.array([ms for _, ms in rows], dtype=float)
        assert np.all(np.diff(sim_ms) > 0)
        # counts, not wall-clock intervals (a loaded machine stretches those): no instant of
        # the stream is lost to the flood (every step in simulation time is the nominal one,
        # 1 ms physics grid), and the clock kept up: the frames sent in the flood's window
        # cover at least half of it in simulation time (a server stalled by the flood falls
        # behind, re-anchors, skips)
        steps_ms = np.diff(sim_ms)
        assert np.all(np.abs(steps_ms - nominal_ms) <= 1.0), (mid, sorted(set(steps_ms))[-5:])
        window_ms = (wall[-1] - wall[0]) * 1e3
        assert sim_ms[-1] - sim_ms[0] >= 0.5 * window_ms, (mid, sim_ms[-1] - sim_ms[0], window_ms)
        assert len(rows) >= 0.5 * window_ms / nominal_ms, (mid, len(rows), window_ms)
    # at least half of what reached the socket (all of the flood on an idle machine; with the CPUs
    # busy the kernel drops what a full receive buffer cannot take: 14179 of 30000 were received
    # at a load average of 14, the rest never reached the server)
    assert st_["rx_datagrams"] >= 0.5 * (info["sent"] - drops), (st_["rx_datagrams"], info["sent"], drops)
    assert st_.get("rx_handler_errors", 0) == 0
    assert st_["rx_bad_crc"] > 0 and st_["rx_unknown_id"] > 0 and st_["rx_mavlink1"] > 0
    assert st_["setpoint_rejected_wrong_target"] > 0 and st_["health_reports"] >= 2
