"""Test tiers (issue 15, item 3).

``python -m pytest -m "not slow"`` is the fast tier (under a minute on an idle two-core machine);
``-m slow`` is the rest; together they are the whole suite (a test is in exactly one of them).
The README runs both in pytest-xdist workers (``-n 4 --dist worksteal``, ``-n auto`` for the fast
tier); the order set here (the files of the longest tests, then the other files with slow tests,
dealt to the workers' first shares, :func:`_dealt`) lets every worker start with long ones.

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
    # The files of the longest tests first (LONGEST_FILES), then the files with processes over UDP,
    # then the files with other slow tests, then the rest (a stable sort of whole files: each
    # file's tests stay together and in their order); with pytest-xdist, dealt to the workers.
    # With ``-n`` (pytest-xdist) the workers take the long tests at the start and fill in with
    # the short ones, so that no worker is left running a landing alone at the end.
    rank: dict[Path, int] = {}
    for item in items:
        r = 0 if item.get_closest_marker("integration") else 1 if item.get_closest_marker("slow") else 2
        rank[item.path] = min(r, rank.get(item.path, 2))
    first = {HERE / f: i for i, f in enumerate(LONGEST_FILES)}

    def key(it: pytest.Item) -> tuple[int, int]:
        path = Path(str(it.path)).resolve()
        return (-1, first[path]) if path in first else (rank[it.path], 0)

    items.sort(key=key)


class _Dealer:
    """With pytest-xdist: the order dealt to the workers (:func:`_dealt`), after the ``-m``
    selection (``trylast``), so that the shares are of what runs."""

    @pytest.hookimpl(trylast=True)
    def pytest_collection_modifyitems(self, items: list[pytest.Item]) -> None:
        workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0") or 0)  # set in xdist's workers
        if workers > 1:
            slow = {it.path for it in items if it.get_closest_marker("slow")}
            items[:] = _dealt(items, workers, lambda it: it.path in slow)


def pytest_configure(config: pytest.Config) -> None:
    config.pluginmanager.register(_Dealer(), "shipdeck-test-dealer")


LONGEST_FILES = ("gains/test_integral_design.py", "tools/test_campaign_ship.py", "tools/test_campaign.py",
                 "integration/test_faults_udp.py", "gains/test_optimize_gain.py", "tools/test_campaign_integral.py",
                 "sitl_bridge/test_fuzz_server.py", "integration/test_service.py")
"""The files of the longest single tests (the integral design, the campaigns, the fault landings, the
flood, the service; from a whole run's ``--durations``), first in the order, each at the head of a
worker's share."""


def _dealt(items: list[pytest.Item], workers: int, slow) -> list[pytest.Item]:  # noqa: ANN001
    """``items`` (files whole, slow ones first) re-ordered for pytest-xdist's ``worksteal``: its
    first distribution gives each worker a contiguous share of the order (``n // workers``, then
    the rest evenly), and a worker that runs out steals the tail of another's share. The slow
    files are dealt one at a time to the shares, in order (each share starts with slow work), and
    the fast tests fill each share up to its size: every worker starts on a long test and ends on
    short ones, which are what gets stolen."""
    files: dict[Path, list[pytest.Item]] = {}
    for it in items:
        files.setdefault(it.path, []).append(it)
    slow_files = [v for v in files.values() if slow(v[0])]
    fast = [it for v in files.values() if not slow(v[0]) for it in v]
    sizes, left = [], len(items)
    for k in range(workers):
        sizes.append(left // (workers - k))
        left -= sizes[-1]
    shares: list[list[pytest.Item]] = [[] for _ in range(workers)]
    for f in slow_files:  # to the share with the fewest slow tests so far (ties: the first)
        k = min(range(workers), key=lambda j: len(shares[j]))
        shares[k].extend(f)
    out: list[pytest.Item] = []
    for k in range(workers):
        take = max(sizes[k] - len(shares[k]), 0)
        out += shares[k] + fast[:take]
        fast = fast[take:]
    return out + fast
