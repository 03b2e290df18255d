"""The layering of ../shared/docs/style.md: the runtime needs numpy, scipy, pymavlink and pyyaml
only, and imports neither the simulator nor the design side."""

import ast
import subprocess
import sys
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN_IN_RUNTIME = {"sitl_bridge", "gains", "tools", "cvxpy", "matplotlib", "dask", "distributed"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def test_runtime_sources_import_no_design_or_simulator_code():
    offenders = {}
    for path in sorted((ROOT / "companion").rglob("*.py")):
        bad = _imports(path) & FORBIDDEN_IN_RUNTIME
        if bad:
            offenders[str(path.relative_to(ROOT))] = sorted(bad)
    assert offenders == {}


def test_simulator_uses_no_companion_controllers():
    offenders = {}
    for path in sorted((ROOT / "sitl_bridge").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            mod = node.module if isinstance(node, ast.ImportFrom) else None
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            for m in ([mod] if mod else []) + names:
                if m.startswith(("companion.control", "companion.daemon", "companion.statemachine", "gains")):
                    offenders.setdefault(str(path.relative_to(ROOT)), []).append(m)
    assert offenders == {}


def test_importing_the_runtime_loads_no_heavy_optional_package():
    code = (
        "import sys, pkgutil, importlib, companion\n"
        "for m in pkgutil.walk_packages(companion.__path__, 'companion.'):\n"
        "    if m.name.endswith('__main__'): continue\n"
        "    importlib.import_module(m.name)\n"
        f"bad = sorted(k for k in sys.modules if k.split('.')[0] in {FORBIDDEN_IN_RUNTIME!r})\n"
        f"print(','.join(bad))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == ""


def test_runtime_dependencies_are_the_four():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = {d.split(">")[0].split("=")[0].split("<")[0].strip() for d in meta["dependencies"]}
    assert names == {"numpy", "scipy", "pymavlink", "pyyaml"}
    assert any(d.startswith("cvxpy") for d in meta["optional-dependencies"]["design"])
    assert not any("cvxpy" in d for d in meta["dependencies"])


def test_mavlink2_is_forced():
    code = "from companion.mav import mavutil, mavlink2; import os; print(os.environ['MAVLINK20'], mavlink2.WIRE_PROTOCOL_VERSION)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["1", "2.0"]
