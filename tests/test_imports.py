"""The package's import graph has no cycle.

Every ``import`` and ``from ... import`` of ``usv_formation_env/**.py`` counts, at module
level and inside functions (a lazy import still closes a circle the day someone moves it
up), with relative imports resolved. Two kinds of statement are left out, as they never
run an import at run time or never close one:

- imports under ``if TYPE_CHECKING:`` (read by type checkers only);
- the implicit import of parent packages (``from .guidance.nsb import f`` runs
  ``guidance/__init__.py`` first, but a package's ``__init__`` importing its own
  submodules is how packages are built, not a circle).

``from .pkg import name`` is an edge to ``pkg.name`` when that is a module of the package,
else to ``pkg`` itself.
"""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

PACKAGE = "usv_formation_env"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(path): path for path in sorted(ROOT.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _runtime_imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement of ``tree`` outside ``if TYPE_CHECKING:`` blocks."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def import_graph() -> dict[str, dict[str, int]]:
    """``{module: {imported module of the package: line of the first such import}}``."""
    modules = _modules()
    graph: dict[str, dict[str, int]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges: dict[str, int] = {}
        for node in _runtime_imports(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                if node.level:
                    base_parts = package.split(".")
                    base = ".".join(base_parts[: len(base_parts) - (node.level - 1)])
                    source = f"{base}.{node.module}" if node.module else base
                else:
                    source = node.module or ""
                targets = [f"{source}.{alias.name}" if f"{source}.{alias.name}" in modules else source for alias in node.names]
            for target in targets:
                while target and target not in modules:  # `import a.b.c` of a non-module name: its module
                    target = target.rpartition(".")[0]
                if target and target != name:
                    edges.setdefault(target, node.lineno)
        graph[name] = edges
    return graph


def cyclic_components(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module, each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return components


def find_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """One shortest cycle (``[a, b, ..., a]``) per component of :func:`cyclic_components`."""
    cycles = []
    for component in cyclic_components(graph):
        members = set(component)
        start = component[0]
        # Breadth-first search inside the component for the shortest path back to start.
        parents: dict[str, str] = {}
        frontier = [start]
        while start not in parents:
            following = []
            for v in frontier:
                for w in sorted(graph[v]):
                    if w in members and w not in parents:
                        parents[w] = v
                        following.append(w)
            frontier = following
        path = [start]
        while path[-1] != start or len(path) == 1:
            path.append(parents[path[-1]])
        cycles.append(path[::-1])
    return cycles


def _describe(cycle: list[str], graph: dict[str, dict[str, int]]) -> str:
    component = next(c for c in cyclic_components(graph) if cycle[0] in c)
    steps = "".join(f"\n    {a}, line {graph[a][b]}: imports {b}" for a, b in itertools.pairwise(cycle))
    others = sorted(set(component) - set(cycle))
    tail = f"\n    (other modules on circles through these: {', '.join(others)})" if others else ""
    return " -> ".join(cycle) + steps + tail


def test_the_scan_sees_the_package():
    graph = import_graph()
    assert f"{PACKAGE}.simulation" in graph and f"{PACKAGE}.guidance.nsb" in graph
    assert f"{PACKAGE}.config" in graph[f"{PACKAGE}.simulation"]
    assert f"{PACKAGE}.guidance.nsb" in graph[f"{PACKAGE}.simulation"]


def test_find_cycles_reports_a_circle():
    graph = {"a": {"b": 1}, "b": {"c": 2}, "c": {"a": 3, "d": 4}, "d": {}}
    assert find_cycles(graph) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": {"b": 1}, "b": {}}) == []


def test_package_has_no_import_cycle():
    graph = import_graph()
    cycles = find_cycles(graph)
    assert not cycles, "import cycles in the package:\n  " + "\n  ".join(_describe(c, graph) for c in cycles)
