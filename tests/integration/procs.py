"""Helpers shared by the integration tests: find a console script, a free loopback UDP port,
and stop a process (SIGTERM, then SIGKILL), each with a timeout."""

from __future__ import annotations

import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


def exe(name: str) -> list[str]:
    """The command line of console script ``name`` (the venv's first); skips if missing."""
    path = BIN / name
    if path.exists():
        return [str(path)]
    found = shutil.which(name)
    if found:
        return [found]
    pytest.skip(f"{name} is not installed")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def kill(proc: subprocess.Popen | None) -> None:
    if proc is None or proc.poll() is not None:
        return
    try:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)


def short_profile(tmp: Path) -> Path:
    """The paper's profile with 20 s of tracking instead of 50 (t0 of eq. 33): the same phases and
    checks in some 50 s of simulated flight instead of 80 (for the tests about a link)."""
    from companion.profile import PAPER_PROFILE_PATH

    lines = [("track_duration_s: 20.0" if ln.startswith("track_duration_s:") else ln)
             for ln in PAPER_PROFILE_PATH.read_text().splitlines()]
    assert "track_duration_s: 20.0" in lines
    tmp.mkdir(parents=True, exist_ok=True)
    path = tmp / "profile_short.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path
