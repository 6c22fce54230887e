"""Packaging and the direction of dependencies: everything installs under the `skilang`
namespace, pyproject's package list names every package folder, the compiler (the `skilang`
package outside `skilang.runtime` and `skilang.stdlib`) never imports the runtime, and the
runtime's modules import one another one way only (no import circle)."""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import itertools
import os
import subprocess
import sys
import tomllib
from pathlib import Path
from types import ModuleType

import networkx as nx
import pytest
from helpers import ROOT

#: Folder of each installed namespace, as pyproject's package-dir maps it.
FOLDERS = {
    "skilang": "skilang",
    "skilang.runtime": "runtime",
    "skilang.stdlib": "stdlib_skills",
    "skilang.console": "console",
}
#: What the compiler must never import: the runtime, the skills' code and the heavy libraries
#: only the runtime needs.
FORBIDDEN = (
    "skilang.runtime",
    "skilang.stdlib",
    "skilang.console",
    "mujoco",
    "pinocchio",
    "numba",
    "optuna",
    "ray",
    "starlette",
    "uvicorn",
)


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _package_folders() -> dict[str, Path]:
    """Every package (a folder with __init__.py) below the mapped folders, by dotted name."""
    found: dict[str, Path] = {}
    for namespace, folder in FOLDERS.items():
        base = ROOT / folder
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base)
            if (
                namespace == "skilang"
                and rel.parts
                and rel.parts[0] in ("runtime", "stdlib", "console")
            ):
                continue
            found[".".join((namespace, *rel.parts))] = init.parent
    return found


def test_pyproject_lists_every_package_and_maps_the_folders() -> None:
    tool = _pyproject()["tool"]["setuptools"]
    assert sorted(tool["packages"]) == sorted(_package_folders())
    assert tool["package-dir"] == {k: v for k, v in FOLDERS.items() if k != "skilang"}


def test_the_distribution_installs_only_the_skilang_namespace() -> None:
    dist = importlib.metadata.distribution("skilang")
    top = (dist.read_text("top_level.txt") or "").split()
    assert top == ["skilang"]
    # Entry points name classes and functions under the namespace only.
    for ep in dist.entry_points:
        assert ep.value.split(":")[0].split(".")[0] == "skilang", ep


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def _forbidden(name: str) -> bool:
    return any(name == f or name.startswith(f + ".") for f in FORBIDDEN)


def test_the_compiler_source_never_imports_the_runtime() -> None:
    """Static: no module of the compiler names the runtime or its libraries, at any depth
    (imports inside functions included)."""
    offenders = {
        str(p.relative_to(ROOT)): sorted(n for n in _imports(p) if _forbidden(n))
        for p in (ROOT / "skilang").rglob("*.py")
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_compiling_and_checking_load_no_runtime_module() -> None:
    """Dynamic: importing every compiler module and compiling a task loads none of them
    (skilang.__path__ is the compiler's folder alone: the runtime and the standard library are
    mapped in from their own folders)."""
    code = f"""
import pkgutil, sys, importlib
import skilang
for m in pkgutil.walk_packages(skilang.__path__, "skilang."):
    importlib.import_module(m.name)
from skilang.compiler import compile_file
result = compile_file({str(ROOT / "tasks" / "peg_in_hole.sk")!r})
assert result.ok, [d.message for d in result.diagnostics]
bad = sorted(n for n in sys.modules if n.split(".")[0] in {{"mujoco", "pinocchio", "numba",
    "optuna", "ray"}} or n.startswith(("skilang.runtime", "skilang.stdlib")))
print(bad)
sys.exit(1 if bad else 0)
"""
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.slow
def test_importing_skilang_changes_nothing_in_the_environment() -> None:
    """Every module of the compiler, the runtime and the standard library imported: the
    process environment is as it was (the runtime used to set OPENBLAS_NUM_THREADS)."""
    code = """
import importlib, os, pkgutil
before = dict(os.environ)
for top in ("skilang", "skilang.runtime", "skilang.stdlib"):
    package = importlib.import_module(top)
    for m in pkgutil.walk_packages(package.__path__, top + "."):
        if not m.name.endswith(("hypermapper_child", ".bench")):
            importlib.import_module(m.name)
changed = sorted(k for k in {*before, *os.environ} if before.get(k) != os.environ.get(k))
print(changed)
raise SystemExit(1 if changed else 0)
"""
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_typecheck_tree_holds_every_module_of_the_package(tmp_path: Path) -> None:
    """mypy checks the layout .ci/layout.py builds from pyproject's tables: every Python file of
    every package folder (console/ too) appears in it under its installed name."""
    spec = importlib.util.spec_from_file_location("skilang_ci_layout", ROOT / ".ci" / "layout.py")
    assert spec is not None and spec.loader is not None
    layout = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layout)
    layout.tree(tmp_path)
    seen = {}
    for folder, _, names in os.walk(tmp_path, followlinks=True):  # as mypy follows the links
        for name in names:
            if name.endswith(".py"):
                path = Path(folder, name)
                parts = path.relative_to(tmp_path).with_suffix("").parts
                seen[".".join(parts).removesuffix(".__init__")] = path
    expected = layout.files()
    assert set(seen) == set(expected)
    for name, source in expected.items():
        assert seen[name].resolve() == source.resolve(), name
    for folder in FOLDERS.values():
        for path in (ROOT / folder).rglob("*.py"):
            assert path.resolve() in {p.resolve() for p in expected.values()}, path


def _layout() -> ModuleType:
    """.ci/layout.py, the installed layout read from pyproject's tables."""
    spec = importlib.util.spec_from_file_location("skilang_ci_layout", ROOT / ".ci" / "layout.py")
    assert spec is not None and spec.loader is not None
    layout = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layout)
    return layout


def _import_graph() -> nx.DiGraph:
    """Every module of the installed package (its installed name: .ci/layout.py) -> the modules
    of the package it imports, read from the source with `ast`: every import statement at any
    depth (inside functions and `if TYPE_CHECKING:` too). `from P import N` is an edge to the
    module P.N where N is a submodule, else to P (a package's `__init__` where P is one);
    `import P.Q` to the deepest module of the package it names. Importing a submodule also runs
    its parents' `__init__`, which is not drawn: that way a package whose `__init__` gathers its
    submodules is no circle."""
    modules: dict[str, Path] = _layout().files()
    graph: nx.DiGraph = nx.DiGraph()

    def module_of(name: str) -> str | None:
        parts = name.split(".")
        for cut in range(len(parts), 0, -1):
            if ".".join(parts[:cut]) in modules:
                return ".".join(parts[:cut])
        return None

    for name, path in modules.items():
        graph.add_node(name)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str | None] = []
            if isinstance(node, ast.Import):
                targets = [module_of(a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the package `level - 1` above this one's
                    above = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*above, *([node.module] if node.module else [])])
                targets = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in modules else module_of(base)
                    for a in node.names
                ]
            graph.add_edges_from((name, t) for t in targets if t is not None and t != name)
    return graph


def _is_runtime(name: str) -> bool:
    return name == "skilang.runtime" or name.startswith("skilang.runtime.")


def test_the_runtime_modules_import_one_another_one_way_only() -> None:
    """No module of skilang.runtime takes part in an import circle, not even through a
    function-level import (it only postpones the circle) or through a module outside the
    runtime: the runtime's module graph is a DAG."""
    graph = _import_graph()
    # the reading sees deferred imports too (skilang run's --policy reads a learning run)
    assert graph.has_edge("skilang.runtime.cli", "skilang.runtime.learning.cli")
    assert graph.has_edge(
        "skilang.runtime.learning.validation", "skilang.runtime.learning.assessment"
    )
    circles = [
        sorted(component)
        for component in nx.strongly_connected_components(graph)
        if len(component) > 1 and any(_is_runtime(m) for m in component)
    ]
    assert circles == [], "import circles, e.g. " + "; ".join(
        " -> ".join([*c, c[0]])
        for c in itertools.islice(nx.simple_cycles(graph.subgraph(itertools.chain(*circles))), 10)
    )
    assert nx.is_directed_acyclic_graph(graph.subgraph(filter(_is_runtime, graph)))
