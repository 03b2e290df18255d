"""``companion`` command line: bad files and options and a dead link give one line and a status."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from companion.cli import main
from companion.gainfile import default_gain_file_path

PAPER = default_gain_file_path()


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(capsys, *argv):
    """main() in-process: its return value, or argparse's SystemExit code."""
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    return code, err


def one_line(err):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def edited_gain_file(tmp_path, edit):
    data = yaml.safe_load(PAPER.read_text())
    edit(data)
    p = tmp_path / "gains.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_malformed_gain_file_as_a_process(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("K: [1, 2\nP_nominal: :\n")
    proc = subprocess.run([sys.executable, "-m", "companion", "--gains", str(bad), "--no-log"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    line = one_line(proc.stderr)
    assert str(bad) in line and "malformed YAML" in line


def test_unstable_gain_file(tmp_path, capsys):
    p = edited_gain_file(tmp_path, lambda d: d.__setitem__("K", [22.3, -9.5]))
    code, err = run(capsys, "--gains", str(p), "--no-log")
    assert code == 2 and "does not stabilise" in one_line(err)


def test_gain_file_for_another_vehicle(tmp_path, capsys):
    p = edited_gain_file(tmp_path, lambda d: d["bounds"].__setitem__("mass_kg", 1.0))
    code, err = run(capsys, "--gains", str(p), "--no-log")
    assert code == 2 and "1 kg vehicle" in one_line(err)


def test_missing_and_bad_profile(tmp_path, capsys):
    code, err = run(capsys, "--profile", str(tmp_path / "nope.yaml"), "--no-log")
    assert code == 2 and "file not found" in one_line(err)
    prof = yaml.safe_load((Path(__file__).resolve().parents[2] / "companion/data/profile_paper.yaml").read_text())
    prof["deck_timeout_s"] = -1
    p = tmp_path / "profile.yaml"
    p.write_text(yaml.safe_dump(prof))
    code, err = run(capsys, "--profile", str(p), "--no-log")
    assert code == 2 and "deck_timeout_s" in one_line(err)


@pytest.mark.parametrize("argv,needle", [
    (["--autopilot", "udpin:127.0.0.1"], "HOST:PORT"),
    (["--autopilot", "carrier-pigeon"], "expected udpin"),
    (["--link-timeout", "-3"], "--link-timeout"),
    (["--autopilot-type", "inav"], "invalid choice"),
    (["--no-such-option"], "unrecognized"),
])
def test_bad_options(capsys, argv, needle):
    code, err = run(capsys, *argv, "--no-log")
    assert code == 2
    assert needle in one_line(err)


def test_bad_signing_key(tmp_path, capsys):
    k = tmp_path / "k"
    k.write_bytes(b"short")
    os.chmod(k, 0o600)
    code, err = run(capsys, "--signing-key", str(k), "--no-log")
    assert code == 2 and "signing key" in one_line(err)


@pytest.mark.slow
def test_dead_link_at_start_as_a_process(tmp_path):
    port = free_port()
    proc = subprocess.run([sys.executable, "-m", "companion", "--autopilot", f"udpin:127.0.0.1:{port}",
                           "--link-timeout", "0.5", "--log", str(tmp_path / "logs")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 3
    line = one_line(proc.stderr)
    assert "no HEARTBEAT" in line and str(port) in line
    assert (tmp_path / "logs" / "run.json").exists()


def test_help():
    proc = subprocess.run([sys.executable, "-m", "companion", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "--autopilot" in proc.stdout and "Exit status" in proc.stdout


def test_every_socket_binds_to_loopback_unless_told_otherwise(caplog):
    """Issue 8, item 6: the default udpin binds 127.0.0.1; a udpout socket is bound to 127.0.0.1
    before its first datagram (pymavlink alone would leave it to the kernel: every interface);
    listening on every interface takes an explicit 0.0.0.0 and is logged."""
    from companion.cli import DEFAULT_AUTOPILOT_URL, build_parser
    from companion.link_open import bind_outbound
    from companion.mav import connect

    assert build_parser().parse_args([]).autopilot == DEFAULT_AUTOPILOT_URL == "udpin:127.0.0.1:14540"
    port = free_port()
    conn = connect(f"udpin:127.0.0.1:{port}", 1, 191)
    try:
        assert conn.port.getsockname() == ("127.0.0.1", port)
    finally:
        conn.close()
    out = connect(f"udpout:127.0.0.1:{free_port()}", 1, 191)
    try:
        assert out.port.getsockname()[1] == 0  # unbound until it sends
        bind_outbound(f"udpout:127.0.0.1:{port}", out)
        addr = out.port.getsockname()
        assert addr[0] == "127.0.0.1" and addr[1] != 0
        out.mav.heartbeat_send(18, 8, 0, 0, 4)
        assert out.port.getsockname() == addr  # sending keeps it on loopback
    finally:
        out.close()
    url = f"udpin:0.0.0.0:{free_port()}"
    anyif = connect(url, 1, 191)
    try:
        with caplog.at_level("WARNING"):
            bind_outbound(url, anyif)
        assert "every network interface" in caplog.text
    finally:
        anyif.close()
