"""The import graph of the project's own modules, read from the source with ``ast`` (nothing is imported).

Every import counts, wherever it is written: module level, inside a function, under ``TYPE_CHECKING``. A circle
among them means two modules that cannot be understood, tested or moved apart; a lazy import only hides one.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def packages() -> list[str]:
    """The top-level packages pyproject.toml installs (``include = ["policy*", ...]``; no tomllib on Python 3.10)."""
    line = re.search(r"^include = \[(.*)\]$", (ROOT / "pyproject.toml").read_text(), re.MULTILINE)
    return re.findall(r'"(\w+)\*"', line.group(1))


def modules() -> dict[str, tuple[Path, bool]]:
    """Dotted name -> (file, whether it is a package's ``__init__``)."""
    found = {}
    for package in packages():
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            found[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return found


def imported(name: str, path: Path, is_package: bool) -> set[tuple[str, str | None]]:
    """Every ``(module, name or None)`` the file imports, relative imports resolved against ``name``."""
    package = name if is_package else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {(alias.name, None) for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                target = ".".join(parts[: len(parts) - node.level + 1] + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found |= {(target, alias.name) for alias in node.names}
    return found


def imports_of(name: str, path: Path, is_package: bool, known: set[str]) -> set[str]:
    """The project modules ``name`` imports: ``from a import b`` is ``a.b`` when that is a module, else ``a``."""
    found = set()
    for module, attr in imported(name, path, is_package):
        if attr is not None and f"{module}.{attr}" in known:
            found.add(f"{module}.{attr}")
        elif module in known:
            found.add(module)
    found.discard(name)
    return found


# Imports that still close a circle, each to be moved out (none now); the test below fails for one that is gone.
TOLERATED: set[tuple[str, str]] = set()


def import_graph(tolerated: set[tuple[str, str]] = frozenset()) -> dict[str, set[str]]:
    mods = modules()
    graph = {name: imports_of(name, path, is_package, set(mods)) for name, (path, is_package) in mods.items()}
    for source, target in tolerated:
        graph[source].discard(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle ``[a, b, ..., a]`` of the graph, or None (depth-first search, colouring modules on the stack)."""
    state: dict[str, str] = {}  # "open": on the current path; "done": every path from it explored

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = "open"
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt, path)):
                return cycle
        path.pop()
        state[node] = "done"
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start, [])):
            return cycle
    return None


def test_the_cycle_finder_finds_circles_through_lazy_and_type_checking_imports(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .b import B\n")
    (pkg / "b.py").write_text("def f():\n    from . import c\n")
    (pkg / "c.py").write_text("import pkg.a\n")
    known = {"pkg", "pkg.a", "pkg.b", "pkg.c"}
    graph = {m: imports_of(m, pkg / f"{m.partition('.')[2] or '__init__'}.py", m == "pkg", known) for m in known}
    assert graph == {"pkg": set(), "pkg.a": {"pkg.b"}, "pkg.b": {"pkg.c"}, "pkg.c": {"pkg.a"}}
    assert find_cycle(graph) == ["pkg.a", "pkg.b", "pkg.c", "pkg.a"]
    graph["pkg.c"] = set()
    assert find_cycle(graph) is None


def test_no_module_of_the_project_imports_itself_in_a_circle():
    graph = import_graph(TOLERATED)
    assert {"policy.registry", "policy.train", "stick_data.suspects", "nets.resnet"} <= set(graph)
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_every_tolerated_import_still_exists():
    """Once one is moved out, its entry goes too, so the exception list cannot outlive its reason."""
    graph = import_graph()
    assert not {(source, target) for source, target in TOLERATED if target not in graph.get(source, ())}


def imports_between(package: str, forbidden: tuple[str, ...]) -> list[str]:
    """``"module imports target"`` for every import of a ``forbidden`` package by a module of ``package``."""
    return sorted(
        {
            f"{name} imports {module}"
            for name, (path, is_package) in modules().items()
            if name.split(".")[0] == package
            for module, _ in imported(name, path, is_package)
            if module.split(".")[0] in forbidden
        }
    )


def test_stick_data_does_not_import_policy():
    """The dataset tools sit below the policy; the network code both run is ``nets``."""
    assert not imports_between("stick_data", ("policy",))


def test_nets_imports_neither_policy_nor_stick_data():
    assert not imports_between("nets", ("policy", "stick_data"))
