"""MAVLink 2 signing on the simulator's side: what the autopilot and the ship send is signed;
what arrives is accepted with the right key and rejected (and counted) when unsigned (except
PX4's four ids), wrongly signed or replayed. Directly through an in-process link, then over UDP
loopback with the command line's ``--signing-key``."""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

import pytest

from companion.mav import connect, mavlink2
from companion.signing import make_allow_unsigned_callback, setup_signing, signing_timestamp

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib
from server_fakes import LoopLink, make_server  # noqa: E402

M = mavlink2
KEY = bytes(range(100, 132))
OTHER = bytes(32)


def companion(key: bytes | None = KEY, **kw) -> M.MAVLink:
    mav = M.MAVLink(None, srcSystem=1, srcComponent=191)
    if key is not None:
        setup_signing(mav, key, 0, **kw)
    return mav


def pack(mav, msg) -> bytes:
    data = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return data


def request_version(mav) -> bytes:
    return pack(mav, mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                             M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))


def acks(link: LoopLink, start: int = 0) -> list:
    p = M.MAVLink(None)
    out = []
    for _, data in link.sent[start:]:
        out += [m for m in p.parse_buffer(data) or [] if m.get_type() == "COMMAND_ACK"]
    return out


@pytest.fixture
def signed_server():
    link = LoopLink()
    srv = make_server(link)
    srv.setup_signing(KEY, allow_unsigned=make_allow_unsigned_callback())
    srv.start()
    srv.run(max_iterations=30)
    yield srv, link
    srv.close()


@pytest.mark.slow
def test_everything_sent_is_signed_and_verifies(signed_server):
    srv, link = signed_server
    srv.run(max_iterations=2000)   # > 1 s simulated: both systems' HEARTBEATs, deck ODOMETRY
    rx = M.MAVLink(None)
    rx.robust_parsing = True
    mon = setup_signing(rx, KEY, 0, allow_unsigned=None, sign_outgoing=False)
    msgs = []
    for _, data in link.sent:
        assert data[0] == 0xFD and data[2] & M.MAVLINK_IFLAG_SIGNED
        msgs += rx.parse_buffer(data) or []
    assert msgs and all(m.get_type() != "BAD_DATA" for m in msgs)
    assert mon.counts["signed_ok"] == len(link.sent) and mon.rejected == 0
    kinds = {(m.get_srcSystem(), m.get_type()) for m in msgs}
    assert {(1, "HEARTBEAT"), (2, "HEARTBEAT"), (2, "ODOMETRY"), (1, "LOCAL_POSITION_NED")} <= kinds


def test_right_key_accepted_unsigned_wrong_key_and_replay_rejected(signed_server):
    srv, link = signed_server
    good = companion()
    n0 = len(link.sent)
    first = request_version(good)
    srv.handle_datagram(first, link)
    assert [a.result for a in acks(link, n0)] == [M.MAV_RESULT_ACCEPTED]

    before = dict(srv.stats)
    n1 = len(link.sent)
    srv.handle_datagram(request_version(companion(None)), link)       # unsigned
    srv.handle_datagram(request_version(companion(OTHER)), link)      # wrong key
    srv.handle_datagram(first, link)                                  # replayed
    stale = companion(KEY, initial_timestamp=signing_timestamp() - 300 * 100_000)
    stale.srcComponent = 190                                          # a new stream, 5 min old
    srv.handle_datagram(request_version(stale), link)
    assert acks(link, n1) == []
    st = srv.stats
    assert st["rx_bad_signature"] - before.get("rx_bad_signature", 0) == 4
    assert st["rx_sig_unsigned_rejected"] == 1 and st["rx_sig_bad_wrong_key"] == 1
    assert st["rx_sig_bad_replay"] == 1 and st["rx_sig_bad_stale"] == 1
    assert st["rx_sig_signed_ok"] >= 1
    # the genuine stream still works after all that
    n2 = len(link.sent)
    srv.handle_datagram(request_version(good), link)
    assert [a.result for a in acks(link, n2)] == [M.MAV_RESULT_ACCEPTED]


def test_unsigned_heartbeat_accepted_unsigned_setpoint_rejected(signed_server):
    srv, link = signed_server
    plain = companion(None)
    hb0 = srv.stats.get("rx_heartbeats", 0)
    srv.handle_datagram(pack(plain, plain.heartbeat_encode(18, 8, 0, 0, 4)), link)
    assert srv.stats["rx_heartbeats"] == hb0 + 1 and srv.stats["rx_sig_unsigned_accepted"] == 1
    sp = plain.set_attitude_target_encode(0, 1, 1, 7, (1.0, 0, 0, 0), 0, 0, 0, 0.5)
    srv.handle_datagram(pack(plain, sp), link)
    st = srv.stats
    assert st["rx_sig_unsigned_rejected"] == 1
    assert st.get("setpoint_stored", 0) + st.get("setpoint_applied", 0) == 0
    good = companion()
    srv.handle_datagram(pack(good, good.set_attitude_target_encode(0, 1, 1, 7, (1.0, 0, 0, 0),
                                                                   0, 0, 0, 0.5)), link)
    st = srv.stats
    assert st.get("setpoint_stored", 0) + st.get("setpoint_applied", 0) == 1


def test_signing_off_by_default_accepts_unsigned():
    link = LoopLink()
    srv = make_server(link)
    srv.start()
    srv.run(max_iterations=5)
    assert all(not d[2] & M.MAVLINK_IFLAG_SIGNED for _, d in link.sent)
    n = len(link.sent)
    srv.handle_datagram(request_version(companion(None)), link)
    assert [a.result for a in acks(link, n)] == [M.MAV_RESULT_ACCEPTED]
    assert not any(k.startswith("rx_sig_") for k in srv.stats)
    srv.close()


# ---------------------------------------------------------------------------------------------
# the command line and UDP


def write_key(tmp_path, data: bytes, mode: int = 0o600) -> Path:
    p = tmp_path / "sitl.key"
    p.write_bytes(data)
    os.chmod(p, mode)
    return p


@pytest.mark.parametrize("data, mode, needle", [
    (KEY, 0o644, "mode 0644"),
    (KEY, 0o640, "mode 0640"),
    (KEY[:31], 0o600, "31 bytes"),
    (KEY.hex().encode() + b"00", 0o600, "66 bytes"),
])
def test_cli_refuses_bad_key_files_one_line_exit_2(tmp_path, capsys, data, mode, needle):
    from sitl_bridge.cli import main

    p = write_key(tmp_path, data, mode)
    assert main(["--signing-key", str(p), "--clock", "selfstep", "--duration", "0.01"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and str(p) in err and len(err.splitlines()) == 1
    assert "Traceback" not in err


def test_cli_signing_over_udp_loopback(tmp_path):
    from sitl_bridge.cli import build, build_parser

    key_file = write_key(tmp_path, KEY.hex().encode() + b"\n")
    conn = connect("udpin:127.0.0.1:0", 1, 191)
    port = conn.port.getsockname()[1]
    mon = setup_signing(conn, KEY, 0)
    args = build_parser().parse_args(["--signing-key", str(key_file), "--url",
                                      f"udpout:127.0.0.1:{port}", "--clock", "speedup",
                                      "--speedup", "2", "--duration", "600",
                                      "--log-level", "warning"])
    srv, _world = build(args)
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()

    def expect(pred, timeout=5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = conn.recv_match(blocking=True, timeout=0.05)
            if m is not None and m.get_type() != "BAD_DATA" and pred(m):
                return m
        return None

    try:
        hb = expect(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1)
        assert hb is not None and hb._signed
        ship = expect(lambda m: m.get_type() == "ODOMETRY" and m.get_srcSystem() == 2)
        assert ship is not None and ship._signed
        conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                   M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        ack = expect(lambda m: m.get_type() == "COMMAND_ACK")
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        sock, addr = conn.port, next(iter(conn.clients))
        sock.sendto(request_version(companion(None)), addr)      # unsigned: no answer
        sock.sendto(request_version(companion(OTHER)), addr)     # wrong key: no answer
        assert expect(lambda m: m.get_type() == "COMMAND_ACK", timeout=0.5) is None
    finally:
        srv.request_stop()
        th.join(10)
        srv.close()
        conn.close()
    assert not th.is_alive()
    st = srv.stats
    assert st["rx_sig_unsigned_rejected"] == 1 and st["rx_sig_bad_wrong_key"] == 1
    assert st["rx_bad_signature"] == 2 and st["rx_sig_signed_ok"] >= 1
    assert mon.counts["signed_ok"] > 10 and mon.rejected == 0
