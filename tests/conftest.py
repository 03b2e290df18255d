"""Test tiers (issue 15, item 3).

``python -m pytest -m "not slow"`` is the fast tier (under a minute on an idle two-core machine);
``-m slow`` is the rest; together they are the whole suite (a test is in exactly one of them).
The README runs both in pytest-xdist workers (``-n 4 --dist worksteal``, ``-n auto`` for the fast
tier); the order set here (files with slow tests first) lets the workers start with the long ones.

``slow`` is added here, by path and by marker, to what runs real processes over UDP loopback:

* every test under ``tests/integration/`` (sitl-bridge and companion as processes: landings,
  faults, the determinism pair);
* every test marked ``integration`` elsewhere (a real companion process against a peer);
* every test of :data:`SLOW_FILES`.

Slow tests that are neither carry ``@pytest.mark.slow`` (or a ``pytestmark``) in their file:
long in-process simulations and campaigns, flood and fuzz runs measured in wall time, the
heavier convex designs.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

# Byte-code caches on, whatever PYTHONDONTWRITEBYTECODE says (this machine sets it): without them
# every pytest worker rewrites and compiles every test module again at collection (some 6 s of
# CPU each), and every sitl-bridge and companion process a test starts compiles the project's
# modules again (some 0.3 s each, a few hundred processes a run). The caches are __pycache__
# directories beside the sources, ignored by git; Python writes them atomically, so concurrent
# workers are safe.
sys.dont_write_bytecode = False
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)

HERE = Path(__file__).resolve().parent
SLOW_DIRS = (HERE / "integration",)
"""Directories whose every test is slow."""
SLOW_FILES = (HERE / "sitl_bridge" / "test_server_udp.py", HERE / "companion" / "test_single_path.py")
"""Files whose every test is slow: the simulator's endpoint over real UDP sockets with its own
threads and wall-clock waits; the one-vehicle float path swept against its reference over
thousands of seeded ticks."""
SLOW_MARKERS = ("integration",)
"""Markers that make a test slow (``integration``: real processes over UDP loopback)."""


@pytest.hookimpl(tryfirst=True)  # before the ``-m`` selection reads the markers
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        path = Path(str(item.path)).resolve()
        if (any(d in path.parents for d in SLOW_DIRS) or path in SLOW_FILES
                or any(item.get_closest_marker(m) for m in SLOW_MARKERS)):
            item.add_marker(pytest.mark.slow)
    # The files with processes over UDP first, then the files with other slow tests, then the
    # rest (a stable sort of whole files: each file's tests stay together and in their order).
    # With ``-n`` (pytest-xdist) the workers take the long tests at the start and fill in with
    # the short ones, so that no worker is left running a landing alone at the end.
    rank: dict[Path, int] = {}
    for item in items:
        r = 0 if item.get_closest_marker("integration") else 1 if item.get_closest_marker("slow") else 2
        rank[item.path] = min(r, rank.get(item.path, 2))
    items.sort(key=lambda it: rank[it.path])
