"""The companion's MAVLink link against a fake (in-memory) peer and a UDP loopback peer."""

import math
import os
import socket
import sys
import time
from pathlib import Path

import pytest

from companion.autopilot import AutopilotKind
from companion.errors import ConfigError, LinkError
from companion.link import (
    CompanionLink,
    LinkConfig,
    Transport,
    TxState,
    decode_param_value,
    encode_param_value,
    load_signing_key,
)
from companion.mav import connect, mavlink2

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from companion_fakes import pipe  # noqa: E402


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def fake_link(**cfg):
    comp, peer = pipe(1, 191, 1, 1)
    clock = Clock()
    link = CompanionLink(Transport(comp), None, LinkConfig(**cfg), clock=clock)
    return link, peer, clock


def peer_messages(peer):
    out = []
    while (m := peer.recv_match()) is not None:
        out.append(m)
    return out


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- heartbeat ------------------------------------------------------------------------------


def test_heartbeat_deadline_on_a_dead_udp_link():
    port = free_port()
    conn = connect(f"udpin:127.0.0.1:{port}", 1, 191)
    try:
        link = CompanionLink(Transport(conn))
        t0 = time.monotonic()
        with pytest.raises(LinkError, match="no HEARTBEAT"):
            link.wait_heartbeat(0.3)
        # it waited its timeout and then gave up (a generous upper bound: a loaded machine may
        # not run this process for a second or more)
        assert 0.3 <= time.monotonic() - t0 < 10.0
    finally:
        conn.close()


def test_heartbeat_both_ways_over_udp_loopback():
    port = free_port()
    comp = connect(f"udpin:127.0.0.1:{port}", 1, 191)
    ap = connect(f"udpout:127.0.0.1:{port}", 1, 1)
    try:
        link = CompanionLink(Transport(comp))
        ap.mav.heartbeat_send(2, 12, 128 | 1, 6 << 16, 4)
        hb = link.wait_heartbeat(2.0)
        assert hb.kind is AutopilotKind.PX4 and hb.armed and link.kind is AutopilotKind.PX4
        link.send_heartbeat()  # to the peer it heard from (udpin learns its peers)
        deadline = time.monotonic() + 2.0
        got = None
        while got is None and time.monotonic() < deadline:
            got = ap.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        assert got is not None
        assert got.type == 18 and got.autopilot == 8
        assert got.get_srcSystem() == 1 and got.get_srcComponent() == 191
    finally:
        comp.close()
        ap.close()


def test_forced_type_wins_and_invalid_autopilot_heartbeats_are_ignored():
    link, peer, _ = fake_link(forced_kind=AutopilotKind.ARDUPILOT)
    peer.mav.heartbeat_send(6, 8, 0, 0, 4)  # a GCS-like heartbeat from the autopilot's ids
    link.poll()
    assert link.heartbeat is None and link.rejected.get("HEARTBEAT:not_an_autopilot") == 1
    peer.mav.heartbeat_send(2, 12, 0, 0, 4)
    ev = link.poll()
    assert [e.kind for e in ev] == ["heartbeat"] and link.kind is AutopilotKind.ARDUPILOT


# --- commands -------------------------------------------------------------------------------


def test_command_accepted_rejected_in_progress_and_retries():
    link, peer, clock = fake_link(command_timeout_s=0.5, command_retries=2)
    tx = link.command(176, (1, 6), "offboard")
    (m,) = peer_messages(peer)
    assert m.get_type() == "COMMAND_LONG" and m.command == 176 and m.param2 == 6 and m.confirmation == 0
    assert m.target_system == 1 and m.target_component == 1
    peer.mav.command_ack_send(176, 0)
    link.poll()
    assert tx.ok and tx.result == 0

    tx2 = link.command(400, (1, 0), "arm")
    peer_messages(peer)
    peer.mav.command_ack_send(400, 2)  # DENIED
    link.poll()
    assert tx2.state is TxState.FAILED and "DENIED" in tx2.error

    tx3 = link.command(511, (32, 20000), "interval")
    peer_messages(peer)
    clock.t = 0.4
    peer.mav.command_ack_send(511, 5)  # IN_PROGRESS: wait longer
    link.poll()
    clock.t = 0.8
    link.service()
    assert not tx3.done  # no resend: the deadline moved
    assert not [m for m in peer_messages(peer) if m.get_type() == "COMMAND_LONG"]
    clock.t = 1.0
    link.service()
    resent = [m for m in peer_messages(peer) if m.get_type() == "COMMAND_LONG"]
    assert len(resent) == 1 and resent[0].confirmation == 1
    for t in (1.6, 2.2):
        clock.t = t
        link.service()
    assert tx3.state is TxState.FAILED and "no COMMAND_ACK after 3 attempts" in tx3.error


def test_same_command_id_is_queued_until_the_first_is_acked():
    link, peer, _ = fake_link()
    a = link.set_message_interval(32, 50.0)
    b = link.set_message_interval(31, 50.0)
    first = peer_messages(peer)
    assert [m.param1 for m in first if m.get_type() == "COMMAND_LONG"] == [32.0]
    peer.mav.command_ack_send(511, 0)
    link.poll()
    second = peer_messages(peer)
    assert a.ok and not b.done and [m.param1 for m in second if m.get_type() == "COMMAND_LONG"] == [31.0]
    assert second[0].param2 == pytest.approx(20000.0)
    peer.mav.command_ack_send(511, 0)
    link.poll()
    assert b.ok
    peer.mav.command_ack_send(511, 0)  # a stray ACK
    link.poll()
    assert link.counters["acks_unmatched"] == 1


def test_frame_driven_link_holds_the_queued_command_until_the_frame():
    """defer_replies (lockstep): the command queued behind an answer goes out at send_deferred(),
    not when the answer arrives; it is not retried before it has been sent."""
    link, peer, clock = fake_link(command_timeout_s=0.5)
    link.defer_replies = True
    a = link.set_message_interval(32, 50.0)
    b = link.set_message_interval(31, 50.0)
    peer_messages(peer)
    peer.mav.command_ack_send(511, 0)
    link.poll()
    assert a.ok and not b.done
    clock.t = 5.0
    link.service()  # far past the timeout: nothing sent yet, so nothing to retry
    assert not [m for m in peer_messages(peer) if m.get_type() == "COMMAND_LONG"]
    assert b.attempts == 0 and not b.done
    assert link.send_deferred() == 1
    (m,) = [m for m in peer_messages(peer) if m.get_type() == "COMMAND_LONG"]
    assert m.param1 == 31.0 and b.attempts == 1
    assert link.send_deferred() == 0


# --- parameters -----------------------------------------------------------------------------


def test_param_read_and_set_verify():
    link, peer, clock = fake_link(command_timeout_s=0.5, command_retries=1)
    link.kind = AutopilotKind.PX4
    rd = link.read_param("MPC_THR_HOVER")
    (m,) = peer_messages(peer)
    assert m.get_type() == "PARAM_REQUEST_READ" and m.param_id == "MPC_THR_HOVER" and m.param_index == -1
    peer.mav.param_value_send(b"MPC_THR_HOVER", 0.42, 9, 100, 3)
    link.poll()
    assert rd.ok and rd.result == pytest.approx(0.42)

    link.kind = AutopilotKind.ARDUPILOT
    st = link.set_param("GUID_OPTIONS", 8.0, 2)
    (m,) = peer_messages(peer)
    assert m.get_type() == "PARAM_SET" and m.param_value == 8.0 and m.param_type == 2
    peer.mav.param_value_send(b"GUID_OPTIONS", 0.0, 2, 100, 5)  # not taken: resent
    link.poll()
    assert not st.done and len(peer_messages(peer)) == 1
    peer.mav.param_value_send(b"GUID_OPTIONS", 0.0, 2, 100, 5)
    link.poll()
    assert st.state is TxState.FAILED and "reads back 0" in st.error

    st2 = link.set_param("GUID_OPTIONS", 8.0, 2)
    peer_messages(peer)
    peer.mav.param_value_send(b"GUID_OPTIONS", 8.0, 2, 100, 5)
    link.poll()
    assert st2.ok

    rd2 = link.read_param("NOPE")
    for t in (1.0, 2.0):
        clock.t = t
        link.service()
    assert rd2.state is TxState.FAILED and "no PARAM_VALUE" in rd2.error


def test_px4_integer_parameters_are_bytewise():
    wire = encode_param_value(8, 6, AutopilotKind.PX4)
    assert wire != 8.0 and decode_param_value(wire, 6, AutopilotKind.PX4) == 8.0
    assert encode_param_value(8, 6, AutopilotKind.ARDUPILOT) == 8.0
    assert decode_param_value(0.5, 9, AutopilotKind.PX4) == 0.5


# --- validation and bad packets -------------------------------------------------------------


def test_bad_packets_are_counted_never_raised():
    link, peer, _ = fake_link()
    ship = mavlink2.MAVLink(peer, srcSystem=2, srcComponent=1)
    other = mavlink2.MAVLink(peer, srcSystem=7, srcComponent=1)
    nan = [math.nan] * 21
    peer.mav.local_position_ned_send(100, math.nan, 0, -10, 0, 0, 0)
    peer.mav.local_position_ned_send(120, 0, 0, -10, 0, 0, math.inf)
    peer.mav.local_position_ned_send(140, 1e7, 0, -10, 0, 0, 0)
    peer.mav.attitude_quaternion_send(100, 2.0, 0, 0, 0, 0, 0, 0)
    ship.odometry_send(1, 8, 1, 0, 0, -1, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan, nan, 0, 0, 100)
    ship.odometry_send(2, 1, 1, 0, 0, -1, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan, nan, 0, 0, 0)
    other.local_position_ned_send(100, 0, 0, -10, 0, 0, 0)
    peer.mav.extended_sys_state_send(0, 9)
    peer.write(b"\xfd\x05\x00\x00\x00\x01\x01 not mavlink at all \xfe")
    peer.write(bytes(300))  # let the parser resynchronise after the garbage
    events = link.poll()
    assert events == [] and link.position is None and link.deck is None and link.attitude is None
    rej = link.rejected
    assert rej["LOCAL_POSITION_NED:not_finite"] == 2 and rej["LOCAL_POSITION_NED:out_of_range"] == 1
    assert rej["ATTITUDE_QUATERNION:bad_quaternion"] == 1
    assert rej["ODOMETRY:bad_frame"] == 1 and rej["ODOMETRY:quality_zero"] == 1
    assert rej["EXTENDED_SYS_STATE:out_of_range"] == 1
    # another system's telemetry is ignored, not bad input
    assert link.ignored["foreign"] == 1 and link.ap.counters["bad_data"] >= 1
    # the garbage parsed as a frame with an id no dialect assigns (0x6f6e20): bad, not ignored
    assert link.counters["unassigned_id"] == 1 and link.ignored["unknown_id"] == 0
    assert "foreign" not in link.rejections() and link.rejections()["unassigned_id"] == 1
    # good samples after the bad ones are taken; an older timestamp is rejected
    peer.mav.local_position_ned_send(200, 1, 2, -10, 0, 0, 0.5)
    peer.mav.local_position_ned_send(180, 1, 2, -10, 0, 0, 0.5)
    ship.odometry_send(3, 1, 1, 0, 0, -1.2, [1, 0, 0, 0], 0, 0, 0.3, 0, 0, 0, nan, nan, 0, 0, 100)
    events = link.poll()
    assert [e.kind for e in events] == ["position"] and link.position.time_boot_ms == 200
    assert rej["LOCAL_POSITION_NED:stale_time"] == 1
    assert link.deck is not None and link.deck.pos_ned_m[2] == pytest.approx(-1.2)
    assert link.deck_age_s() == 0.0


def test_several_positions_in_one_drain_tick_once():
    link, peer, _ = fake_link()
    for t in (20, 40, 60):
        peer.mav.local_position_ned_send(t, 0, 0, -10, 0, 0, 0)
    events = link.poll()
    assert [e.sample.time_boot_ms for e in events] == [60] and link.counters["ticks_skipped"] == 2


def test_garbage_datagrams_over_udp_are_counted():
    port = free_port()
    comp = connect(f"udpin:127.0.0.1:{port}", 1, 191)
    try:
        link = CompanionLink(Transport(comp))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for i in range(20):
                s.sendto(os.urandom(40 + i), ("127.0.0.1", port))
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and link.ap.counters["bad_data"] < 5:
            link.wait_readable(0.05)
            link.poll()
        assert link.ap.counters["bad_data"] >= 5 and link.position is None
    finally:
        comp.close()


# --- signing --------------------------------------------------------------------------------


def test_signing_key_files(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(bytes(range(32)))
    raw.chmod(0o600)
    assert load_signing_key(raw) == bytes(range(32))
    hexf = tmp_path / "hex.key"
    hexf.write_text(bytes(range(32)).hex() + "\n")
    hexf.chmod(0o600)
    assert load_signing_key(hexf) == bytes(range(32))
    short = tmp_path / "short.key"
    short.write_bytes(b"abc")
    short.chmod(0o600)
    with pytest.raises(ConfigError, match="32 raw bytes"):
        load_signing_key(short)
    hexf.chmod(0o644)
    with pytest.raises(ConfigError, match="chmod 600"):
        load_signing_key(hexf)
    with pytest.raises(ConfigError, match="not found"):
        load_signing_key(tmp_path / "missing.key")


@pytest.mark.slow
def test_signing_hook_signs_and_a_wrong_key_rejects():
    port = free_port()
    comp = connect(f"udpin:127.0.0.1:{port}", 1, 191)
    ap = connect(f"udpout:127.0.0.1:{port}", 1, 1)
    try:
        key = bytes(range(32))
        link = CompanionLink(Transport(comp))
        link.ap.enable_signing(key)
        ap.setup_signing(bytes(32), sign_outgoing=True)  # the peer signs with a different key
        ap.mav.heartbeat_send(2, 12, 0, 0, 4)
        ap.mav.local_position_ned_send(20, 0, 0, -10, 0, 0, 0)
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            link.wait_readable(0.05)
            link.poll()
        assert link.position is None  # wrong key: dropped
        assert link.ap.signing_counters()["badsig_count"] >= 1
    finally:
        comp.close()
        ap.close()


def test_setpoint_packer_is_byte_identical_to_pymavlink():
    from companion.link import SetpointPacker

    class Buf:
        def __init__(self):
            self.data = []

        def write(self, b):
            self.data.append(bytes(b))

    ref_out, fast_out = Buf(), Buf()
    ref = mavlink2.MAVLink(ref_out, srcSystem=1, srcComponent=191)
    fast = mavlink2.MAVLink(fast_out, srcSystem=1, srcComponent=191)
    packer = SetpointPacker(mavlink2)
    cases = [(20, 0, [0.99, 0.01, -0.13, 0.02], [0.1, -0.2, 0.0], 0.51),
             (0, 7, [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0),  # trailing zeros stripped
             (0xFFFFFFFF, 0, [-0.5, 0.5, -0.5, 0.5], [3.0, -3.0, 1.0], 1.0)]
    for _ in range(3):  # sequence numbers advance the same way
        for tb, mask, q, r, thr in cases:
            ref.send(ref.set_attitude_target_encode(tb, 1, 1, mask, q, r[0], r[1], r[2], thr))
            fast_out.write(packer.pack(fast, tb, 1, 1, mask, q, r, thr))
            fast.seq = (fast.seq + 1) % 256
    assert fast_out.data == ref_out.data
    parser = mavlink2.MAVLink(None)
    m = parser.parse_char(fast_out.data[0])
    assert m.get_type() == "SET_ATTITUDE_TARGET" and m.time_boot_ms == 20 and m.thrust == pytest.approx(0.51)


def test_send_setpoint_fast_path_reaches_the_peer_and_counts_sequence():
    link, peer, _ = fake_link()
    seq0 = link.ap.mav.seq
    link.send_setpoint(40, [1, 0, 0, 0], [0.0, 0.1, 0.0], 0.5, 0)
    link.send_statustext("hello")
    msgs = peer_messages(peer)
    assert [m.get_type() for m in msgs] == ["SET_ATTITUDE_TARGET", "STATUSTEXT"]
    assert msgs[0].time_boot_ms == 40 and msgs[0].target_system == 1 and msgs[0].target_component == 1
    assert msgs[1].get_seq() == (msgs[0].get_seq() + 1) % 256 and link.ap.mav.seq == (seq0 + 2) % 256
