"""No import cycle in the project's packages (issue 15).

The module import graph of ``companion/``, ``sitl_bridge/``, ``gains/`` and ``tools/`` is built
from the source (AST, nothing is imported): every ``import`` and ``from ... import`` counts,
at module level, under ``if TYPE_CHECKING:`` and inside functions alike (a cycle that only a
lazy import breaks is still a cycle). ``from pkg import name`` is an edge to ``pkg.name`` when
that is a module of the project, otherwise to ``pkg`` (its ``__init__``). A strongly connected
component of more than one module is a cycle and fails the test
with the modules named.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("companion", "sitl_bridge", "gains", "tools")

def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        base = ROOT / pkg
        if not base.is_dir():
            continue
        for path in sorted(base.rglob("*.py")):
            if any(part.startswith(".") or part == "__pycache__" for part in path.parts):
                continue
            out[_module_name(path)] = path
    return out


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The project module that importing ``name`` loads (the longest known prefix)."""
    parts = name.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in modules:
            return cand
        parts.pop()
    return None


def imports_of(module: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Every project module ``module`` imports, wherever the import statement is."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                tgt = _resolve(alias.name, modules)
                if tgt is not None:
                    out.add(tgt)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                pkg_parts = module.split(".") if is_pkg else module.split(".")[:-1]
                up = node.level - 1
                if up > len(pkg_parts):
                    continue
                base_parts = pkg_parts[:len(pkg_parts) - up] if up else pkg_parts
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            for alias in node.names:
                sub = f"{base}.{alias.name}" if base else alias.name
                tgt = sub if sub in modules else _resolve(base, modules)
                if tgt is not None:
                    out.add(tgt)
    out.discard(module)  # ``from pkg import attr`` inside pkg/__init__.py is no cycle
    return out


def import_graph() -> dict[str, set[str]]:
    modules = project_modules()
    return {m: imports_of(m, p, modules) for m, p in modules.items()}


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm (iterative): the SCCs of ``graph``."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work: list[tuple[str, list[str]]] = [(root, sorted(graph[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, todo = work[-1]
            if todo:
                w = todo.pop()
                if w not in graph:
                    continue
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, sorted(graph[w])))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                u = work[-1][0]
                low[u] = min(low[u], low[v])
            if low[v] == index[v]:
                comp: list[str] = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(sorted(comp))
    return out


def find_cycles(graph: dict[str, set[str]]) -> list[tuple[str, ...]]:
    return sorted(tuple(c) for c in strongly_connected(graph) if len(c) > 1)


def _describe(cycle: tuple[str, ...], graph: dict[str, set[str]]) -> str:
    members = set(cycle)
    edges = [f"{a} -> {b}" for a in cycle for b in sorted(graph[a]) if b in members]
    return f"{' <-> '.join(cycle)}  ({'; '.join(edges)})"


def test_the_graph_sees_every_kind_of_import() -> None:
    graph = import_graph()
    assert "sitl_bridge.server" in graph and "companion" in graph
    # a module-level import, and one inside a function (cli imports the server lazily)
    assert "sitl_bridge.dispatch" in graph["sitl_bridge.server"]
    assert "sitl_bridge.server" in graph["sitl_bridge.cli"]


def test_the_check_finds_cycles_through_type_checking_and_function_imports(tmp_path) -> None:
    a = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg import b\n"
    b = "def f():\n    from pkg.a import x\n"
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "__init__.py").write_text("")
    (tmp_path / "pkg" / "a.py").write_text(a)
    (tmp_path / "pkg" / "b.py").write_text(b)
    modules = {"pkg": tmp_path / "pkg" / "__init__.py", "pkg.a": tmp_path / "pkg" / "a.py",
               "pkg.b": tmp_path / "pkg" / "b.py"}
    graph = {m: imports_of(m, p, modules) for m, p in modules.items()}
    assert graph["pkg.a"] == {"pkg.b"} and graph["pkg.b"] == {"pkg.a"}
    assert find_cycles(graph) == [("pkg.a", "pkg.b")]


def test_no_import_cycle() -> None:
    graph = import_graph()
    cycles = find_cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(_describe(c, graph) for c in cycles)
