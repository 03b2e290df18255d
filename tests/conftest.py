"""Test tiers (issue 15, item 3).

``python -m pytest -m "not slow"`` is the fast tier (under a minute on an idle two-core machine);
``-m slow`` is the rest; together they are the whole suite (a test is in exactly one of them).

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

from pathlib import Path

import pytest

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
