"""The package layering, read from the sources' import statements.

Between the top-level packages: planner imports neither link nor sitl_mock; link and
sitl_mock never import each other. Inside planner (docs/architecture.md):

- the offline harness `planner.sim` may import the rest of planner, and nothing
  outside planner.sim imports it;
- `planner.geometry` imports only itself, `planner.errors` and `planner.units`;
- no import cycles among planner's modules.

Read with `ast` (every import statement, also those inside functions), so the rules
hold for code that is never executed in a test. The planted-import tests run the same
checks on a copy of planner/ with one bad import added, so the checks are seen to fail.
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("planner", "link", "sitl_mock")
FORBIDDEN = {
    "planner": {"link", "sitl_mock"},
    "link": {"sitl_mock"},
    "sitl_mock": {"link"},
}
HARNESS = "planner.sim"
GEOMETRY = "planner.geometry"
GEOMETRY_MAY_IMPORT = ("planner.geometry", "planner.errors", "planner.units")


def imported_top_levels(source: str) -> set[str]:
    """Top-level package names a module's source imports (absolute imports only)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def _under(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the nodes inside `if TYPE_CHECKING:` blocks (imports for annotations only)."""
    inside: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else getattr(test, "attr", "")
            if name == "TYPE_CHECKING":
                for child in node.body:
                    inside.update(id(n) for n in ast.walk(child))
    return inside


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def planner_imports(root: Path) -> dict[str, dict[str, bool]]:
    """planner module -> {planner module it imports: whether only under TYPE_CHECKING}.

    `from planner.x import y` names planner.x.y when that is a module, else planner.x;
    relative imports are resolved against the importing module's package.
    """
    paths = sorted((root / "planner").rglob("*.py"))
    modules = {module_name(root, p) for p in paths}
    graph: dict[str, dict[str, bool]] = {}
    for path in paths:
        me = module_name(root, path)
        package = me if path.name == "__init__.py" else me.rpartition(".")[0]
        tree = ast.parse(path.read_text(encoding="utf-8"))
        typing_only = _type_checking_nodes(tree)
        edges: dict[str, bool] = {}

        def add(
            target: str,
            node: ast.AST,
            edges: dict[str, bool] = edges,
            me: str = me,
            typing_only: set[int] = typing_only,
        ) -> None:
            if target == me or not _under(target, "planner"):
                return
            only_typing = id(node) in typing_only
            edges[target] = edges.get(target, True) and only_typing

        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    add(alias.name, node)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    base = ".".join([*anchor, *([base] if base else [])])
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    add(sub if sub in modules else base, node)
        graph[me] = edges
    return graph


def back_imports(graph: dict[str, dict[str, bool]]) -> list[str]:
    """Imports that point against the layering inside planner."""
    bad = []
    for me, edges in sorted(graph.items()):
        for target in sorted(edges):
            if _under(target, HARNESS) and not _under(me, HARNESS):
                bad.append(f"{me} imports the harness module {target}")
            if _under(me, GEOMETRY) and not any(_under(target, p) for p in GEOMETRY_MAY_IMPORT):
                bad.append(f"{me} (geometry) imports {target}")
    return bad


def cycles(graph: dict[str, dict[str, bool]]) -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan), runtime imports only."""
    runtime = {
        m: sorted(t for t, typing in e.items() if not typing and t in graph)
        for m, e in graph.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in runtime[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(runtime):
        if v not in index:
            visit(v)
    return found


def test_reader_sees_every_import_form() -> None:
    src = "import link\nfrom sitl_mock.vehicle import X\nimport os.path as p\nfrom . import y\n"
    assert imported_top_levels(src) == {"link", "sitl_mock", "os"}


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_in_the_forbidden_direction(package: str) -> None:
    offenders = []
    for path in sorted((ROOT / package).rglob("*.py")):
        bad = imported_top_levels(path.read_text(encoding="utf-8")) & FORBIDDEN[package]
        if bad:
            offenders.append(f"{path.relative_to(ROOT)} imports {sorted(bad)}")
    assert not offenders, "; ".join(offenders)


def test_planner_core_never_imports_its_harness_and_geometry_stays_below() -> None:
    graph = planner_imports(ROOT)
    assert "planner.sim.simulator" in graph and "planner.geometry.avoid" in graph
    assert back_imports(graph) == []


def test_no_import_cycle_among_planner_modules() -> None:
    assert cycles(planner_imports(ROOT)) == []


@pytest.fixture
def planted(tmp_path: Path) -> Path:
    """A copy of planner/ to plant bad imports in."""
    shutil.copytree(ROOT / "planner", tmp_path / "planner", ignore=shutil.ignore_patterns("*.pyc"))
    return tmp_path


def _plant(root: Path, module_path: str, line: str) -> None:
    path = root / module_path
    source = path.read_text(encoding="utf-8")
    # Inside a function, as a lazy import would be: the check reads those too.
    path.write_text(source + f"\n\ndef _planted() -> None:\n    {line}\n", encoding="utf-8")


def test_a_planted_back_import_into_the_harness_fails_the_check(planted: Path) -> None:
    _plant(planted, "planner/world.py", "from planner.sim import metrics  # noqa")
    assert back_imports(planner_imports(planted)) == [
        "planner.world imports the harness module planner.sim.metrics"
    ]


def test_a_planted_relative_back_import_fails_the_check(planted: Path) -> None:
    _plant(planted, "planner/geometry/dubins.py", "from ..sim.simulator import run  # noqa")
    bad = back_imports(planner_imports(planted))
    assert "planner.geometry.dubins imports the harness module planner.sim.simulator" in bad


def test_a_planted_upward_import_from_geometry_fails_the_check(planted: Path) -> None:
    _plant(planted, "planner/geometry/avoid.py", "import planner.world  # noqa")
    assert back_imports(planner_imports(planted)) == [
        "planner.geometry.avoid (geometry) imports planner.world"
    ]


def test_a_planted_import_cycle_fails_the_check(planted: Path) -> None:
    _plant(planted, "planner/geometry/_compiled.py", "from planner.geometry import avoid  # noqa")
    assert cycles(planner_imports(planted)) == [
        ["planner.geometry._compiled", "planner.geometry.avoid"]
    ]


def test_imports_for_annotations_only_make_no_cycle(planted: Path) -> None:
    path = planted / "planner/geometry/_compiled.py"
    source = path.read_text(encoding="utf-8")
    typed = (
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import planner.geometry.avoid\n"
    )
    path.write_text(source + "\n" + typed, encoding="utf-8")
    assert cycles(planner_imports(planted)) == []


@pytest.mark.parametrize("package", PACKAGES)
def test_every_module_imports(package: str) -> None:
    pkg = importlib.import_module(package)
    for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{package}."):
        importlib.import_module(info.name)
