"""Rooms a reader can hold: no module of the runtime or of the world is over 500 lines."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", ["companion", "sitl_bridge"])
def test_no_module_is_over_500_lines(package: str) -> None:
    mods = _modules(package)
    assert mods, f"no modules found under {package}/"
    too_big = {str(p.relative_to(ROOT)): n for p in mods
               if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not too_big, f"modules over {MAX_LINES} lines: {too_big}"


def test_every_module_is_listed_in_the_architecture_doc() -> None:
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    missing = []
    for package in ("companion", "sitl_bridge", "gains"):
        for p in _modules(package):
            rel = p.relative_to(ROOT / package).as_posix()
            if f"`{rel}`" not in doc and f"`{p.name}`" not in doc:
                missing.append(f"{package}/{rel}")
    assert not missing, f"modules missing from docs/architecture.md's module list: {missing}"
