"""MAVLink 2 signing on the companion's side (issue 8, item 4), over UDP loopback.

* In process (:class:`companion.link.CompanionLink` on a ``udpin:`` connection, a pymavlink peer
  signing with :func:`companion.signing.setup_signing`): with the right key the telemetry is
  accepted and everything the companion sends is signed (the setpoint's fast packer is bypassed);
  unsigned, wrong-key and replayed frames are rejected and counted, except the ids PX4 accepts
  unsigned (HEARTBEAT, ...).
* The companion as a process (``--signing-key``) against the scripted autopilot signing with the
  same key: it engages and flies, every frame it sends is signed, ``run.json`` counts the good
  signatures; with another key it gets no telemetry and exits 3, the peer counting its frames as
  wrongly signed.
* Key files: wrong length, wrong permissions, not a file: one line on stderr, exit status 2.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the helpers beside us
from test_shutdown import QUICK, last_phase, short_profile, start_companion, stop  # noqa: E402
from udp_peer import ScriptedAutopilot, encoder, free_udp_port  # noqa: E402

from companion.link import CompanionLink, Transport  # noqa: E402
from companion.mav import connect, mavlink2  # noqa: E402
from companion.signing import setup_signing  # noqa: E402

KEY = bytes(range(1, 33))
OTHER = bytes(range(101, 133))


class Wire:
    """Frames to the companion's port, captured as bytes (to be replayed)."""

    def __init__(self, port: int):
        import socket

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dest = ("127.0.0.1", port)
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))
        self.sock.sendto(bytes(buf), self.dest)

    def recv_all(self, parser, timeout_s: float = 0.5) -> list:  # noqa: ANN001
        self.sock.settimeout(0.05)
        out = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                data, _ = self.sock.recvfrom(65536)
            except OSError:
                continue
            out.extend(m for m in (parser.parse_buffer(data) or []) if m.get_type() != "BAD_DATA")
        return out

    def close(self) -> None:
        self.sock.close()


def pump(link: CompanionLink, seconds: float = 0.3) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        link.wait_readable(0.02)
        link.poll()


@pytest.fixture
def signed_link():
    port = free_udp_port()
    conn = connect(f"udpin:127.0.0.1:{port}", 1, 191)
    link = CompanionLink(Transport(conn))
    monitor = link.ap.enable_signing(KEY)
    wire = Wire(port)
    try:
        yield link, monitor, wire
    finally:
        wire.close()
        conn.close()


@pytest.mark.slow
def test_right_key_accepted_and_everything_sent_is_signed(signed_link):
    link, monitor, wire = signed_link
    peer = encoder(1, 1, KEY, wire)
    peer.heartbeat_send(2, 12, 129, 6 << 16, 4)
    peer.local_position_ned_send(20, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0)
    pump(link)
    assert link.heartbeat is not None and link.position is not None and link.position.time_boot_ms == 20
    assert monitor.counts["signed_ok"] == 2 and monitor.rejected == 0
    # what the companion sends is signed with the key: the peer's checker accepts it
    parser = mavlink2.MAVLink(None, srcSystem=250, srcComponent=1)
    parser.robust_parsing = True
    check = setup_signing(parser, KEY, 0, allow_unsigned=None, sign_outgoing=False)
    link.service()  # HEARTBEAT
    link.send_setpoint(20, [1, 0, 0, 0], [0, 0, 0], 0.5, 7)
    link.send_named_value_int(20, "rx_bad", 0)
    got = wire.recv_all(parser)
    types = sorted(m.get_type() for m in got)
    assert types == ["HEARTBEAT", "NAMED_VALUE_INT", "SET_ATTITUDE_TARGET"], types
    assert all(m._signed for m in got) and check.counts["signed_ok"] == 3 and check.rejected == 0
    assert link.ap.signing_counters()["signed_ok"] == 2


@pytest.mark.slow
def test_unsigned_wrong_key_and_replayed_frames_are_rejected_and_counted(signed_link):
    link, monitor, wire = signed_link
    unsigned = encoder(1, 1, None, wire)
    unsigned.heartbeat_send(2, 12, 129, 6 << 16, 4)  # PX4 accepts HEARTBEAT unsigned
    unsigned.local_position_ned_send(20, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0)
    pump(link)
    assert link.heartbeat is not None and link.position is None
    assert monitor.counts["unsigned_accepted"] == 1 and monitor.counts["unsigned_rejected"] == 1

    wrong = encoder(1, 1, OTHER, wire)
    wrong.local_position_ned_send(40, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0)
    wrong.attitude_quaternion_send(40, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ship = encoder(2, 1, OTHER, wire)
    ship.odometry_send(1, 1, 1, 0, 0, -1, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [0.0] * 21, [0.0] * 21, 0, 0, 100)
    pump(link)
    assert link.position is None and link.attitude is None and link.deck is None
    assert monitor.counts["bad_wrong_key"] == 3

    good = encoder(1, 1, KEY, wire)
    good.local_position_ned_send(60, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0)
    pump(link)
    assert link.position is not None and link.position.time_boot_ms == 60
    recorded = wire.frames[-1]
    wire.sock.sendto(recorded, wire.dest)  # the same signed frame again: a replay
    good.local_position_ned_send(40, 9.0, 9.0, -3.0, 0.0, 0.0, 0.0)  # fresh, but the telemetry goes back
    pump(link)
    assert monitor.counts["bad_replay"] == 1
    assert link.position.time_boot_ms == 60 and link.rejected.get("LOCAL_POSITION_NED:stale_time") == 1
    # counted where the health report looks
    rej = link.rejections()
    assert rej["bad_signature"] == monitor.rejected == 1 + 3 + 1
    assert link.rx_bad() == 5 + 1
    h = link.health()
    assert h["autopilot.signing.bad_wrong_key"] == 3 and h["autopilot.signing.bad_replay"] == 1


def _key_file(tmp: Path, data: bytes | str, mode: int = 0o600) -> Path:
    p = tmp / "mavlink.key"
    if isinstance(data, str):
        p.write_text(data)
    else:
        p.write_bytes(data)
    p.chmod(mode)
    return p


class SteadyClockAutopilot(ScriptedAutopilot):
    """The scripted autopilot with a strictly increasing ``time_boot_ms``, like a real one.

    The peer is a thread of this test process: on a loaded machine it is descheduled, then sends
    the frames it missed in a burst, within one millisecond, all stamped with the same
    ``time_boot_ms``; the companion rejects every repeat (``LOCAL_POSITION_NED:stale_time``,
    counted in ``rx_bad``: 5 to 250 of them with the CPUs busy). Here each frame is stamped at
    least 1 ms after the previous one, so ``rx_bad`` counts only what this test is about."""

    _tb_last = -1

    def _frame(self, n: int, now: float) -> None:
        tb = max(int(round((now - self.t0) * 1000.0)), self._tb_last + 1)
        self._tb_last = tb
        super()._frame(n, self.t0 + tb / 1000.0)


@pytest.mark.slow  # a companion process over UDP
def test_companion_process_signs_end_to_end_with_the_right_key(tmp_path):
    port = free_udp_port()
    key = _key_file(tmp_path, KEY.hex() + "\n")
    prof = short_profile(tmp_path, **QUICK)
    with SteadyClockAutopilot(port, key=KEY) as peer:
        proc = start_companion(port, tmp_path, "--profile", str(prof), "--signing-key", str(key))
        try:
            ok = peer.wait_for(lambda p: last_phase(tmp_path) == "TRACK" or proc.poll() is not None, 120.0)  # generous
            assert ok and proc.poll() is None, (tmp_path / "companion.err").read_text()[-2000:]
            proc.terminate()
            code = proc.wait(timeout=60)  # generous: a guard against a hang
        finally:
            stop(proc)
        got = [r.msg for r in peer.received]
    assert code == 4
    assert {"HEARTBEAT", "SET_ATTITUDE_TARGET", "COMMAND_LONG"} <= {m.get_type() for m in got}
    assert all(m._signed for m in got)  # every frame the companion sent
    assert peer.monitor.rejected == 0 and peer.monitor.counts["signed_ok"] == len(got)
    run = json.loads((tmp_path / "logs" / "run.json").read_text())
    assert run["signing"] is True and run["link"]["autopilot.signing.signed_ok"] > 100
    assert run["link"]["autopilot.signing.rejected"] == 0 and run["rx_bad"] == 0
    assert KEY.hex() not in (tmp_path / "logs" / "run.json").read_text()  # the key is never logged


@pytest.mark.slow  # a companion process over UDP
def test_companion_process_with_another_key_gets_nothing_and_exits_3(tmp_path):
    port = free_udp_port()
    key = _key_file(tmp_path, OTHER)
    prof = short_profile(tmp_path, **QUICK, setup_timeout_s=2.0)
    with ScriptedAutopilot(port, key=KEY) as peer:
        proc = start_companion(port, tmp_path, "--profile", str(prof), "--signing-key", str(key))
        try:
            code = proc.wait(timeout=120)  # generous: a guard against a hang
        finally:
            stop(proc)
        assert peer.monitor.counts["bad_wrong_key"] > 0
        assert not [r for r in peer.received if r.type != "HEARTBEAT"]  # only HEARTBEAT passes unsigned-like
    assert code == 3
    run = json.loads((tmp_path / "logs" / "run.json").read_text())
    assert run["phase"] == "FAILED" and "telemetry" in run["reason"]
    assert run["link"]["autopilot.signing.bad_wrong_key"] > 10
    assert run["rejections"]["bad_signature"] == run["link"]["autopilot.signing.rejected"] > 10


@pytest.mark.parametrize("data,mode,needle", [
    (b"short", 0o600, "neither 32 raw bytes nor 64 hex digits"),
    (KEY.hex()[:-1], 0o600, "neither 32 raw bytes nor 64 hex digits"),
    (KEY, 0o644, "chmod 600"),
    (KEY, 0o640, "chmod 600"),
], ids=["5-bytes", "63-hex-digits", "mode-644", "mode-640"])
def test_bad_key_files_are_refused_with_one_line(tmp_path, data, mode, needle):
    key = _key_file(tmp_path, data, mode)
    proc = subprocess.run([sys.executable, "-m", "companion", "--signing-key", str(key), "--no-log",
                           "--link-timeout", "0.2"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and str(key) in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_key_that_is_not_a_file_is_refused(tmp_path):
    d = tmp_path / "dir.key"
    d.mkdir()
    os.chmod(d, 0o700)
    proc = subprocess.run([sys.executable, "-m", "companion", "--signing-key", str(d), "--no-log"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "not a regular file" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
