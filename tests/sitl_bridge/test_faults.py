"""Link fault injection (sitl_bridge.faults): each fault's statistics with a seed, the plan's
validation, and the fault link inside a lockstep run (deterministic, no sockets, no sleeps).

The unit tests drive a :class:`FaultLink` with a manual simulation clock: frames are sent at
known instants and the clock jumps from event to event (the next send or the link's
``next_event_sim_s``), so that a delayed frame's delivery time is exactly its release time.
"""

from __future__ import annotations

import math
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.errors import ConfigError
from companion.mav import mavlink2
from sitl_bridge.faults import (
    FaultLink,
    FaultPlan,
    FaultPlanError,
    fault_plan_from_mapping,
    load_fault_plan,
    shorthand_plan,
    shorthand_rule,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib
from server_fakes import LoopLink  # noqa: E402

M = mavlink2


class ManualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


_ENC = {s: M.MAVLink(None, srcSystem=s, srcComponent=1) for s in (1, 2, 7)}


def lpn(i: int, sysid: int = 1) -> bytes:
    """A LOCAL_POSITION_NED from ``sysid`` whose time_boot_ms is the frame's index ``i``."""
    enc = _ENC[sysid]
    data = bytes(enc.local_position_ned_encode(i, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0).pack(enc))
    enc.seq = (enc.seq + 1) % 256
    return data


def index(data: bytes) -> int:
    return struct.unpack_from("<I", bytes(data[10:10 + data[1]]).ljust(4, b"\0"))[0]


def plan(**directions) -> FaultPlan:
    return fault_plan_from_mapping({"seed": 1, **directions}, "test")


def make(p: FaultPlan, seed: int = 1):
    clock = ManualClock()
    inner = LoopLink(clock=clock)
    return FaultLink(inner, p, np.random.default_rng(seed), now_sim_s=clock), inner, clock


def drive_tx(link: FaultLink, clock: ManualClock, frames: list[bytes], period_s: float):
    """Send ``frames`` one every ``period_s`` to the companion; return {index: [delays]} and the
    delivery order (indices), with every held frame released at its exact instant."""
    sent_at = {}
    k = 0
    while True:
        t_send = k * period_s if k < len(frames) else math.inf
        t_ev = link.next_event_sim_s()
        t = min(t_send, t_ev if t_ev is not None else math.inf)
        if math.isinf(t):
            break
        clock.t = t
        link.service(0.0)
        if k < len(frames) and t_send <= t:
            sent_at[index(frames[k])] = t
            link.send(frames[k])
            k += 1
    delays: dict[int, list[float]] = {}
    order = []
    for t, data in link.inner.sent:
        i = index(data)
        delays.setdefault(i, []).append(t - sent_at[i])
        order.append(i)
    return delays, order


def drive_rx(link: FaultLink, clock: ManualClock, frames: list[bytes], period_s: float):
    """Frames arriving from the companion one every ``period_s``; {index: [delays]}."""
    arrived = {}
    delays: dict[int, list[float]] = {}
    k = 0
    while True:
        t_arr = k * period_s if k < len(frames) else math.inf
        t_ev = link.next_event_sim_s()
        t = min(t_arr, t_ev if t_ev is not None else math.inf)
        if math.isinf(t):
            break
        clock.t = t
        if k < len(frames) and t_arr <= t:
            arrived[index(frames[k])] = t
            link.inner.queue(frames[k])
            k += 1
        for data in link.recv(10_000):
            delays.setdefault(index(data), []).append(t - arrived[index(data)])
    return delays


def runs_of_losses(delivered: set[int], n: int) -> list[int]:
    runs, cur = [], 0
    for i in range(n):
        if i in delivered:
            if cur:
                runs.append(cur)
            cur = 0
        else:
            cur += 1
    if cur:
        runs.append(cur)
    return runs


# ---------------------------------------------------------------------------------------------
# loss


def test_independent_loss_share_and_runs():
    n = 20000
    link, _, clock = make(plan(to_companion={"loss": 0.1}))
    delays, _ = drive_tx(link, clock, [lpn(i) for i in range(n)], 0.001)
    share = 1 - len(delays) / n
    assert share == pytest.approx(0.1, abs=0.012)            # ~5 binomial sigmas
    runs = runs_of_losses(set(delays), n)
    assert np.mean(runs) == pytest.approx(1 / 0.9, abs=0.06)  # geometric runs of independent loss
    st = link.stats
    assert st["fault_tx_lost"] == n - len(delays) and st["fault_tx_frames"] == n
    assert st["fault_tx_delivered"] == len(delays)


@pytest.mark.slow
def test_burst_loss_simple_gilbert_share_and_mean_burst_length():
    n = 60000
    link, _, clock = make(plan(to_companion={"loss": 0.1, "burst_length": 5}))
    delays, _ = drive_tx(link, clock, [lpn(i) for i in range(n)], 0.001)
    share = 1 - len(delays) / n
    assert share == pytest.approx(0.1, abs=0.02)
    runs = runs_of_losses(set(delays), n)
    assert np.mean(runs) == pytest.approx(5.0, rel=0.12)
    assert max(runs) >= 15                        # bursts, not isolated losses


@pytest.mark.slow
def test_gilbert_elliott_stationary_loss():
    ge = {"p_good_bad": 0.02, "p_bad_good": 0.2, "loss_good": 0.01, "loss_bad": 0.5}
    expected = (0.2 * 0.01 + 0.02 * 0.5) / 0.22
    n = 60000
    link, _, clock = make(plan(to_companion={"gilbert_elliott": ge}))
    assert link.plan.to_companion[0].expected_loss == pytest.approx(expected)
    delays, _ = drive_tx(link, clock, [lpn(i) for i in range(n)], 0.001)
    assert 1 - len(delays) / n == pytest.approx(expected, abs=0.012)


# ---------------------------------------------------------------------------------------------
# delay, jitter, order


@pytest.mark.parametrize("dist, mean_extra_ms", [
    ("uniform", 10.0), ("normal", 20.0 * math.sqrt(2 / math.pi)), ("exponential", 20.0)])
def test_delay_and_jitter_distribution_released_on_time(dist, mean_extra_ms):
    n = 6000
    link, _, clock = make(plan(to_companion={"delay_ms": 5, "jitter_ms": 20, "jitter": dist}))
    delays, order = drive_tx(link, clock, [lpn(i) for i in range(n)], 0.002)
    d_ms = np.array([v[0] for v in delays.values()]) * 1e3
    assert len(d_ms) == n and d_ms.min() >= 5.0 - 1e-9
    assert d_ms.mean() == pytest.approx(5.0 + mean_extra_ms, rel=0.04)
    if dist == "uniform":
        assert d_ms.max() <= 25.0 + 1e-9
        q = np.quantile(d_ms, [0.1, 0.5, 0.9])
        assert q == pytest.approx([7.0, 15.0, 23.0], abs=0.6)
    assert order != sorted(order)                 # 20 ms of jitter at 2 ms spacing reorders
    assert link.stats["fault_tx_delayed"] == n


def test_keep_order_jitter_without_reordering():
    n = 3000
    link, _, clock = make(plan(to_companion={"jitter_ms": 20, "keep_order": True}))
    delays, order = drive_tx(link, clock, [lpn(i) for i in range(n)], 0.002)
    assert order == sorted(order) and len(order) == n
    assert max(v[0] for v in delays.values()) > 0.015


def test_reorder_share_and_hold_back():
    n = 10000
    link, _, clock = make(plan(to_companion={"reorder": 0.1, "reorder_ms": 5}))
    delays, order = drive_tx(link, clock, [lpn(i) for i in range(n)], 0.001)
    held = [i for i, v in delays.items() if v[0] > 0]
    assert len(held) / n == pytest.approx(0.1, abs=0.012)
    assert all(delays[i][0] == pytest.approx(0.005) for i in held)
    # each held frame is overtaken by the frames sent in the next 5 ms
    pos = {i: k for k, i in enumerate(order)}
    late = sum(1 for i in range(n - 1) if pos[i] > pos[i + 1])
    assert late / n == pytest.approx(0.1, abs=0.015)
    assert link.stats["fault_tx_reordered"] == len(held)


def test_duplication_share_and_copies_identical():
    n = 10000
    link, inner, clock = make(plan(to_companion={"duplicate": 0.05, "jitter_ms": 3}))
    delays, _ = drive_tx(link, clock, [lpn(i) for i in range(n)], 0.001)
    copies = [i for i, v in delays.items() if len(v) == 2]
    assert len(copies) / n == pytest.approx(0.05, abs=0.008)
    assert all(len(v) in (1, 2) for v in delays.values())
    by_index: dict[int, set[bytes]] = {}
    for _, data in inner.sent:
        by_index.setdefault(index(data), set()).add(data)
    assert all(len(v) == 1 for v in by_index.values())    # a duplicate is the same bytes
    assert link.stats["fault_tx_duplicated"] == len(copies)


def test_outage_window_in_simulation_time():
    n = 4000  # 4 s at 1 kHz
    link, _, clock = make(plan(to_companion={"outage": [{"start_s": 1.0, "duration_s": 0.5},
                                                        {"start_s": 3.0, "duration_s": 0.25}]}))
    delays, _ = drive_tx(link, clock, [lpn(i) for i in range(n)], 0.001)
    lost = sorted(set(range(n)) - set(delays))
    assert lost == list(range(1000, 1500)) + list(range(3000, 3250))
    assert link.stats["fault_tx_outage"] == 750 and link.stats["fault_tx_lost"] == 0


# ---------------------------------------------------------------------------------------------
# per direction, per system, per message


def test_directions_are_independent():
    n = 5000
    link, _, clock = make(plan(from_companion={"loss": 0.2, "delay_ms": 7}))
    tx, _ = drive_tx(link, clock, [lpn(i) for i in range(n)], 0.001)
    assert len(tx) == n and all(v == [0.0] for v in tx.values())     # to the companion: untouched
    link2, _, clock2 = make(plan(from_companion={"loss": 0.2, "delay_ms": 7}))
    rx = drive_rx(link2, clock2, [lpn(i, sysid=7) for i in range(n)], 0.001)
    assert 1 - len(rx) / n == pytest.approx(0.2, abs=0.02)
    assert all(v[0] == pytest.approx(0.007) for v in rx.values())
    assert link2.stats["fault_rx_lost"] == n - len(rx)


def test_per_system_filter_by_source_system():
    n = 4000
    link, _, clock = make(plan(to_companion=[{"systems": [2], "loss": 1.0},
                                             {"systems": [1], "delay_ms": 3}]))
    frames = [lpn(i, sysid=1 if i % 2 else 2) for i in range(n)]
    delays, _ = drive_tx(link, clock, frames, 0.001)
    assert set(delays) == {i for i in range(n) if i % 2}          # the ship's frames all lost
    assert all(v == [pytest.approx(0.003)] for v in delays.values())
    assert link.rule_stats("to_companion")[0]["matched"] == n // 2


def test_message_filter():
    enc = _ENC[1]
    hb = bytes(enc.heartbeat_encode(2, 12, 0, 0, 4).pack(enc))
    link, inner, clock = make(plan(to_companion={"messages": ["LOCAL_POSITION_NED"], "loss": 1.0}))
    for i in range(50):
        link.send(lpn(i + 1))
        link.send(hb)
    assert [d for _, d in inner.sent] == [hb] * 50


def test_seeded_runs_repeat_and_seeds_differ():
    p = plan(to_companion={"loss": 0.1, "jitter_ms": 10, "duplicate": 0.05, "reorder": 0.05})
    frames = [lpn(i) for i in range(3000)]
    runs = []
    for seed in (5, 5, 6):
        link, _, clock = make(p, seed)
        runs.append(drive_tx(link, clock, frames, 0.001))
    assert runs[0] == runs[1] and runs[0] != runs[2]


def test_adding_a_rule_for_the_other_system_keeps_the_draws():
    frames = [lpn(i) for i in range(3000)]
    a, _, ca = make(plan(to_companion=[{"loss": 0.3}]))
    b, _, cb = make(plan(to_companion=[{"loss": 0.3}, {"systems": [2], "loss": 0.5}]))
    assert drive_tx(a, ca, frames, 0.001) == drive_tx(b, cb, frames, 0.001)


# ---------------------------------------------------------------------------------------------
# the plan: schema and validation


def test_plan_file_round_trip(tmp_path):
    f = tmp_path / "plan.yaml"
    f.write_text("""
seed: 42
both:
  loss: 0.1
  jitter_ms: 20
to_companion:
  - systems: [2]
    messages: [ODOMETRY, 0]
    outage: {start_s: 60, duration_s: 3}
  - systems: [1]
    loss: 0.05
    burst_length: 4
    delay_ms: 5
    jitter: exponential
    keep_order: true
from_companion:
  - duplicate: 0.01
    reorder: 0.02
    reorder_ms: 15
  - gilbert_elliott: {p_good_bad: 0.01, p_bad_good: 0.25}
""")
    p = load_fault_plan(f)
    assert p.seed == 42 and len(p.to_companion) == 3 and len(p.from_companion) == 3
    both, ship, ap = p.to_companion
    assert both.loss == 0.1 and both.jitter_ms == 20 and p.from_companion[0] is both
    assert ship.systems == (2,) and ship.messages == (M.MAVLINK_MSG_ID_ODOMETRY, 0)
    assert ship.outage[0].start_s == 60 and ship.outage[0].end_s == 63
    assert ap.loss_chain.p_bad_good == pytest.approx(0.25) and ap.keep_order
    assert p.from_companion[2].gilbert_elliott.loss_bad == 1.0


@pytest.mark.parametrize("text, needle", [
    ("to_companion: {loss: 1.5}", "key to_companion.loss: expected a number >= 0 and <= 1"),
    ("to_companion: [{los: 0.1}]", "unknown key to_companion[0].'los'"),
    ("from_companion: {systems: [0]}", "from_companion.systems[0]: expected a MAVLink system id"),
    ("to_companion: {messages: [NOT_A_MESSAGE]}", "unknown MAVLink message 'NOT_A_MESSAGE'"),
    ("to_companion: {outage: {start_s: 1}}", "key to_companion.outage[0].duration_s is missing"),
    ("to_companion: {outage: {start_s: 1, duration_s: -2}}", "duration_s: expected a number > 0 (s)"),
    ("to_companion: {loss: 0.9, burst_length: 2}", "expected at most burst_length / (burst_length + 1)"),
    ("to_companion: {loss: 0.1, burst_length: 0.5}", "key burst_length: expected 0"),
    ("to_companion: {jitter: gaussian}", "key to_companion.jitter: expected one of"),
    ("to_companion: {delay_ms: .nan}", "key to_companion.delay_ms: expected a number"),
    ("seed: -1", "key seed: expected an integer >= 0"),
    ("sideways: {}", "unknown key 'sideways'"),
    ("to_companion: {loss: 0.1, gilbert_elliott: {p_good_bad: 0.1, p_bad_good: 0.2}}",
     "expected no loss share with gilbert_elliott"),
    ("to_companion: [1, 2]", "key to_companion[0]: expected a mapping"),
    ("to_companion: {loss: [0.1}", "malformed YAML"),
])
def test_bad_plans_are_one_line_errors_naming_the_key(tmp_path, text, needle):
    f = tmp_path / "bad.yaml"
    f.write_text(text + "\n")
    with pytest.raises(FaultPlanError) as exc:
        load_fault_plan(f)
    msg = str(exc.value)
    assert needle in msg and str(f) in msg and "\n" not in msg
    assert isinstance(exc.value, ConfigError)


def test_shorthand_rule_and_directions():
    assert shorthand_rule() is None
    r = shorthand_rule(loss=0.1, jitter_ms=20, systems=(2,), outages=[(60.0, 3.0)])
    assert r.loss == 0.1 and r.systems == (2,) and r.outage[0].duration_s == 3.0
    assert shorthand_plan(r, "from_companion").to_companion == ()
    assert shorthand_plan(r, "both").to_companion == (r,)
    with pytest.raises(FaultPlanError, match="burst_length"):
        shorthand_rule(loss=0.99, burst_length=2)


@pytest.mark.parametrize("argv, needle", [
    (["--loss", "1.2"], "--loss"),
    (["--outage", "5"], "--outage"),
    (["--fault-systems", "0"], "--fault-systems"),
    (["--loss", "0.9", "--burst-length", "1.5"], "burst_length"),
    (["--faults", "/nonexistent/plan.yaml"], "file not found"),
])
def test_cli_fault_options_bad_input_is_one_line_exit_2(argv, needle, capsys):
    from sitl_bridge.cli import main

    assert main(["--clock", "selfstep", "--duration", "0.01"] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err


# ---------------------------------------------------------------------------------------------
# inside the simulator: lockstep, deterministic


def _run_lockstep(extra: list[str], duration: float = 3.0):
    from sitl_bridge.cli import build, build_parser

    args = build_parser().parse_args(["--clock", "lockstep", "--speedup", "1000", "--duration",
                                      str(duration), "--log-level", "warning", "--wind-kt", "0"]
                                     + extra)
    holder = {}
    comp = LoopLink(answer=True, clock=lambda: holder["srv"].time_s)
    srv, _world = build(args, links={"autopilot": comp})
    holder["srv"] = srv
    for mid in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION):
        comp.queue_msg(comp.mav.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                    mid, 20000, 0, 0, 0, 0, 0))
    stats = srv.run()
    view = srv.plant.vehicle_view()
    srv.close()
    return stats, comp, np.array(view.pos_ned_m), np.array(view.vel_ned_m_s)


@pytest.mark.slow
def test_lockstep_with_faults_is_deterministic_and_never_times_out():
    extra = ["--loss", "0.1", "--jitter-ms", "20", "--duplicate", "0.02", "--fault-seed", "3"]
    a = _run_lockstep(extra)
    b = _run_lockstep(extra)
    st = a[0]
    assert st["autopilot_fault_tx_lost"] > 0 and st["autopilot_fault_rx_lost"] > 0
    assert st["autopilot_fault_tx_duplicated"] > 0
    assert st["lockstep_timeouts"] == 0 and st["lockstep_frames"] > 100
    assert st["lockstep_setpoints_in_flight"] > 0
    assert np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3])
    assert [d for _, d in a[1].sent] == [d for _, d in b[1].sent]   # the same bytes, in order
    c = _run_lockstep(extra[:-1] + ["4"])
    assert [d for _, d in c[1].sent] != [d for _, d in a[1].sent]


def test_lockstep_delayed_frames_leave_at_their_instant(tmp_path):
    f = tmp_path / "plan.yaml"
    f.write_text("to_companion: {systems: [1], delay_ms: 7}\n")
    st, comp, _, _ = _run_lockstep(["--faults", str(f)], duration=2.0)
    lpn_sent = [(t, index(d)) for t, d in comp.sent
                if d[0] == 0xFD and (d[7] | d[8] << 8 | d[9] << 16) == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED]
    assert len(lpn_sent) > 50
    lags = np.array([t * 1000 - ms for t, ms in lpn_sent])
    assert lags == pytest.approx(7.0, abs=1e-6)           # sent exactly 7 ms after their time
    assert st["lockstep_timeouts"] == 0


def test_ship_outage_only_drops_deck_odometry():
    st, comp, _, _ = _run_lockstep(["--outage", "1.0,0.5", "--fault-systems", "2",
                                    "--fault-direction", "to-companion"], duration=2.5)
    msgs = [(t, m) for (t, _), m in zip(comp.sent, comp.decoded(), strict=True)]
    deck = [t for t, m in msgs if m.get_type() == "ODOMETRY" and m.get_srcSystem() == 2]
    ap = [t for t, m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert deck and not any(1.0 <= t < 1.5 for t in deck)
    assert any(t < 1.0 for t in deck) and any(t >= 1.5 for t in deck)
    assert sum(1 for t in ap if 1.0 <= t < 1.5) >= 24     # 50 Hz frames go on
    # 0.5 s of 50 Hz deck ODOMETRY and the ship's HEARTBEAT at t = 1 s
    assert st["autopilot_fault_tx_outage"] == 25 + 1
    assert st["lockstep_timeouts"] == 0
