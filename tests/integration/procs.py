"""Helpers shared by the integration tests: find a console script, a free loopback UDP port,
and stop a process (SIGTERM, then SIGKILL), each with a timeout."""

from __future__ import annotations

import itertools
import os
import random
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


PORTS_LO, PORTS_PER_WORKER, WORKERS = 20000, 1500, 8
"""Each pytest-xdist worker hands out its own loopback ports, 20000 + 1500 k onwards, below
the kernel's ephemeral range (32768-60999 here): a port handed out here and bound a moment
later by a child process is then never the one the kernel picks meanwhile for another
socket's ``bind(0)`` or first ``sendto``, nor one another worker hands out. Each process starts
at its own place in the range (two pytest runs on one machine do not walk it in step)."""
_handed_out = itertools.count(random.Random(os.getpid()).randrange(PORTS_PER_WORKER))


def free_udp_port() -> int:
    """A loopback UDP port free now, from this worker's own range (see :data:`PORTS_LO`)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:]
    lo = PORTS_LO + (int(worker) % WORKERS if worker.isdigit() else 0) * PORTS_PER_WORKER
    for _ in range(PORTS_PER_WORKER):
        port = lo + next(_handed_out) % PORTS_PER_WORKER
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:  # in use (another run on this machine): the next one
                continue
            return port
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # the whole range busy: the kernel's pick
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def udp_drops(port: int) -> int:
    """Datagrams the kernel dropped at the socket bound to ``127.0.0.1:port`` because its receive
    buffer was full (the ``drops`` column of Linux's /proc/net/udp; 0 where there is none): a
    flood test counts what reached the socket, not what its flooder sent."""
    try:
        rows = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return 0
    want = f"0100007F:{port:04X}"
    return sum(int(r.split()[-1]) for r in rows if r.split()[1] == want)


def wait_udp_bound(port: int, timeout_s: float = 120.0) -> bool:
    """Wait until a socket is bound to ``127.0.0.1:port`` (Linux's /proc/net/udp), at most
    ``timeout_s``: a listener started just before its sender (its start under load took longer
    than the sender's first datagrams, which the kernel then dropped). True once bound."""
    import time

    want = f"0100007F:{port:04X}"
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            rows = Path("/proc/net/udp").read_text().splitlines()[1:]
        except OSError:
            return False
        if any(r.split()[1] == want for r in rows):
            return True
        time.sleep(0.05)
    return False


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
