"""The package layering of DESIGN §1, read from the sources' import statements.

planner imports neither link nor sitl_mock; link and sitl_mock never import each
other. Read with `ast`, so the rule holds for code that is never executed in a test.
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("planner", "link", "sitl_mock")
FORBIDDEN = {
    "planner": {"link", "sitl_mock"},
    "link": {"sitl_mock"},
    "sitl_mock": {"link"},
}


def imported_top_levels(source: str) -> set[str]:
    """Top-level package names a module's source imports (absolute imports only)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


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


@pytest.mark.parametrize("package", PACKAGES)
def test_every_module_imports(package: str) -> None:
    pkg = importlib.import_module(package)
    for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{package}."):
        importlib.import_module(info.name)
