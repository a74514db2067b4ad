"""The package's shape: no import cycles among rawk's modules, no module over 400 lines."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "rawk"
MAX_LINES = 400


def _modules() -> dict[str, Path]:
    """Every module of the rawk package by its dotted name (a package by its __init__)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _module_level(body: list[ast.stmt]):
    """The import statements run when the module is imported: not those in functions, nor
    those under ``if TYPE_CHECKING:``."""
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else \
                test.attr if isinstance(test, ast.Attribute) else None
            if name != "TYPE_CHECKING":
                yield from _module_level(node.body)
            yield from _module_level(node.orelse)
        elif isinstance(node, ast.Try):
            for block in (node.body, node.orelse, node.finalbody,
                          *(h.body for h in node.handlers)):
                yield from _module_level(block)
        elif isinstance(node, (ast.With, ast.ClassDef)):
            yield from _module_level(node.body)


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The rawk modules that ``name`` imports at module level (relative imports resolved;
    ``from package import module`` counts as importing the module)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in _module_level(ast.parse(path.read_text(encoding="utf-8")).body):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
            continue
        base = node.module or ""
        if node.level:
            parent = package.split(".")[:len(package.split(".")) - (node.level - 1)]
            base = ".".join(parent + ([base] if base else []))
        for alias in node.names:
            found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
    return {m for m in found if m in modules and m != name}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle through each strongly connected group of modules (Tarjan's algorithm),
    as the list of its modules with the first repeated at the end."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    groups: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            visit(v)

    cycles = []
    for group in groups:
        start = min(group)
        # The shortest way back to the start inside the group, breadth first.
        came_from = {start: None}
        frontier = [start]
        end = None
        while frontier and end is None:
            following = []
            for v in frontier:
                for w in sorted(graph[v] & group):
                    if w == start:
                        end = v
                        break
                    if w not in came_from:
                        came_from[w] = v
                        following.append(w)
                if end is not None:
                    break
            frontier = following
        path = [start]
        v = end
        while v != start:
            path.insert(1, v)
            v = came_from[v]
        cycles.append(path + [start])
    return cycles


def test_no_import_cycles_among_rawk_modules():
    modules = _modules()
    graph = {name: _imports(name, path, modules) for name, path in modules.items()}
    cycles = _cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_cycle_finder_sees_a_cycle_and_skips_function_and_type_checking_imports(tmp_path):
    graph = {"rawk.a": {"rawk.b"}, "rawk.b": {"rawk.c"}, "rawk.c": {"rawk.a"}, "rawk.d": {"rawk.a"}}
    assert _cycles(graph) == [["rawk.a", "rawk.b", "rawk.c", "rawk.a"]]
    path = tmp_path / "rawk" / "pkg" / "mod.py"
    path.parent.mkdir(parents=True)
    path.write_text("from typing import TYPE_CHECKING\nfrom . import sibling\nfrom .. import top\n"
                    "from ..other import thing\nif TYPE_CHECKING:\n    from .. import hidden\n"
                    "def f():\n    from .. import later\n")
    modules = dict.fromkeys(["rawk.pkg.mod", "rawk.pkg.sibling", "rawk.top", "rawk.other",
                             "rawk.hidden", "rawk.later"], path)
    assert _imports("rawk.pkg.mod", path, modules) == {"rawk.pkg.sibling", "rawk.top", "rawk.other"}


def test_no_module_over_400_lines():
    sizes = {path.relative_to(ROOT).as_posix(): len(path.read_text(encoding="utf-8").splitlines())
             for path in _modules().values()}
    over = {name: n for name, n in sizes.items() if n > MAX_LINES}
    assert not over, f"modules over {MAX_LINES} lines (split them by concern): {over}"
