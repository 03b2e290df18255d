"""The layout of :mod:`sitl_bridge.personas`: one module per firmware over a shared base."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import sitl_bridge.personas as P
from companion.params import load_vehicle

PKG = Path(P.__file__).parent
FIRMWARE_MODULES = {"px4", "px4_rtl", "ardupilot"}


def _imported_modules(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


@pytest.mark.parametrize("shared", ["base", "params", "constants"])
def test_shared_modules_import_no_firmware_module(shared):
    mods = _imported_modules(PKG / f"{shared}.py")
    assert not {m for m in mods if m.rsplit(".", 1)[-1] in FIRMWARE_MODULES}, mods


def test_ardupilot_does_not_import_px4_and_back():
    assert not any("px4" in m for m in _imported_modules(PKG / "ardupilot.py"))
    assert not any("ardupilot" in m for m in _imported_modules(PKG / "px4.py"))
    assert not any("ardupilot" in m for m in _imported_modules(PKG / "px4_rtl.py"))


def test_no_module_over_500_lines():
    for f in PKG.glob("*.py"):
        assert len(f.read_text().splitlines()) <= 500, f.name


def test_every_exported_name_resolves():
    for name in P.__all__:
        assert hasattr(P, name), name


def test_registry_covers_every_autopilot_type_and_make_persona_uses_it():
    veh = load_vehicle()
    assert set(P.PERSONAS) == set(P.AutopilotType)
    for kind, cls in P.PERSONAS.items():
        p = P.make_persona(kind, veh)
        assert type(p) is cls and p.autopilot_type is kind
        assert type(P.make_persona(kind.value.upper(), veh)) is cls


def test_unknown_autopilot_type_message_lists_the_types():
    with pytest.raises(P.PersonaError, match="expected one of px4, ardupilot"):
        P.AutopilotType.parse("betaflight")


def test_px4_persona_is_a_px4_return():
    assert issubclass(P.Px4Persona, P.Px4Return) and issubclass(P.Px4Return, P.Persona)
    assert not issubclass(P.ArduPilotPersona, P.Px4Return)
