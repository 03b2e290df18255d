"""The link's package (issue 15): its rooms stay small, pymavlink stays behind companion.mav,
and ``companion.link`` keeps re-exporting the API the daemon, the CLI, the tools and tests use."""

from __future__ import annotations

import ast
import importlib
import logging
from pathlib import Path

import companion.link as link

PKG = Path(link.__file__).resolve().parent
MODULES = sorted(p.stem for p in PKG.glob("*.py") if p.stem != "__init__")


def test_every_module_is_under_500_lines():
    sizes = {p.name: len(p.read_text(encoding="utf-8").splitlines()) for p in PKG.glob("*.py")}
    assert sizes and all(n <= 500 for n in sizes.values()), sizes


def test_no_module_of_the_link_imports_pymavlink():
    for path in PKG.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] == "pymavlink" for n in names), path.name


def test_the_public_api_is_re_exported():
    used = ("MAV_CMD_COMPONENT_ARM_DISARM", "MAV_CMD_DO_SET_MODE", "MAV_LANDED_STATE_ON_GROUND",
            "MAV_SEVERITY_INFO", "MAV_SEVERITY_WARNING", "MSG_ID", "MAX_POSITION_M", "MAX_SPEED_M_S",
            "SetpointPacker", "AttitudeSample", "DeckSample", "HeartbeatInfo", "PositionSample",
            "Rejected", "BAD_DATA_REASONS", "RX_BUDGET_FRAMES", "UNSIGNED_ACCEPTED_IDS",
            "MAVLINK1_ACCEPTED_IDS", "TIME_RESET_BACKWARDS_S", *link.__all__)
    missing = [n for n in used if not hasattr(link, n)]
    assert not missing, missing
    assert [c.__module__ for c in link.CompanionLink.__mro__[:4]] == [
        "companion.link.core", "companion.link.receive", "companion.link.transactions", "companion.link.health"]


def test_every_module_logs_as_companion_link():
    for name in MODULES:
        mod = importlib.import_module(f"companion.link.{name}")
        log = getattr(mod, "log", None)
        assert log is None or log is logging.getLogger("companion.link"), name
