"""The task view: a task file compiled as `skilang compile` does, as one JSON document.

Source, diagnostics (the codes and positions of `skilang check`, plus the rendered text with
its caret line), the plan, the behaviour tree (the TreeSpec, which the page draws), the
learnable parameters (SI ranges, units, priors, defaults), the objectives with their reward
terms, the success requirement, the randomisation and the learn block's budget. Compiling
runs the real planner; results are kept per (file, size, mtime) so that opening a task twice
does not plan twice (a cache of what the file says, never state of its own).
"""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path
from typing import Any

from skilang.bt.btcpp import BtcppExportError, to_btcpp_xml
from skilang.compiler import CompileResult, compile_file
from skilang.console.paths import Root
from skilang.diagnostics import diagnostic_dicts, render_text
from skilang.loader import SourceError, read_task_file

_CACHE_SIZE = 32
_cache: dict[tuple[str, int, int], dict[str, Any]] = {}
_lock = threading.Lock()


def list_tasks(root: Root) -> list[dict[str, Any]]:
    """Every `.sk` file under the root (tasks and library modules), by name (a symbolic link
    by its own name; `Root.walk` leaves out those that lead out of the root)."""
    out: list[dict[str, Any]] = []
    for folder, _dirs, files in root.walk():
        where = folder.relative_to(root.path)  # walk's folders are real ones under the root
        out.extend(
            {"path": (where / f).as_posix(), "name": f[:-3]} for f in files if f.endswith(".sk")
        )
    return sorted(out, key=lambda t: t["path"])


def task_document(root: Root, name: str) -> dict[str, Any]:
    """The view of task `name` (relative to the root). FileNotFoundError / PathRefused for a
    name that is not a file there."""
    path = root.resolve(name)
    if not path.is_file() or path.suffix != ".sk":
        raise FileNotFoundError(name)
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    with _lock:
        if key in _cache:
            return _cache[key]
    document = _build(root, name, path)
    with _lock:
        if len(_cache) >= _CACHE_SIZE:
            _cache.pop(next(iter(_cache)))
        _cache[key] = document
    return document


def _source(path: Path) -> str:
    try:
        return read_task_file(str(path))
    except SourceError as exc:
        return f"(cannot be shown: {exc})"


def _build(root: Root, name: str, path: Path) -> dict[str, Any]:
    result = compile_file(str(path))
    diagnostics = diagnostic_dicts(result.diagnostics)
    for d, diag in zip(diagnostics, result.diagnostics, strict=True):
        d["text"] = render_text(diag, result.sources)
        with contextlib.suppress(ValueError):  # a standard-library module keeps its name
            d["file"] = root.name_of(Path(diag.file))
    document: dict[str, Any] = {
        "path": name,
        "source": _source(path),
        "diagnostics": diagnostics,
        "ok": result.ok,
        "planning_s": result.planning_s,
    }
    document.update(_compiled_parts(result))
    return document


def _compiled_parts(result: CompileResult) -> dict[str, Any]:
    parts: dict[str, Any] = {}
    if result.plan is not None:
        parts["plan"] = {
            "planner": result.plan.planner,
            "steps": [
                {"index": s.index, "text": s.text(), **s.model_dump()} for s in result.plan.steps
            ],
        }
    if result.tree is not None:
        parts["tree"] = result.tree.model_dump(mode="json")
        try:
            parts["btcpp_xml"] = to_btcpp_xml(result.tree)
        except BtcppExportError as exc:
            parts["btcpp_error"] = str(exc)
    scenario = result.scenario
    if scenario is not None:
        parts["scenario"] = {
            "task_name": scenario.task_name,
            "budget": scenario.budget.model_dump(mode="json"),
            "optimizer": scenario.optimizer.model_dump(mode="json"),
            "parameters": [p.model_dump(mode="json") for p in scenario.parameters],
            "fixed": [p.model_dump(mode="json") for p in scenario.fixed],
            "objectives": [o.model_dump(mode="json") for o in scenario.objectives],
            "require_success": scenario.require_success,
            "limits": [limit.text() for limit in scenario.limits],
            "randomization": scenario.randomization.model_dump(mode="json"),
        }
    return parts
