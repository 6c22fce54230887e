"""The compile pipeline: check -> task model -> PDDL -> plan -> behaviour tree -> scenario.

`compile_file` never raises for bad input: problems are diagnostics in the result. The back
ends only read the task model; `write_outputs` writes every artefact deterministically.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from skilang.ast import Span
from skilang.bt.spec import TreeSpec, build_tree
from skilang.check import is_task
from skilang.diagnostics import Diagnostic, DiagnosticBag, SourceCache
from skilang.frontend import CheckResult, check_file
from skilang.model import TaskModel
from skilang.pddl import PddlTask, emit_pddl, plan_to_text
from skilang.plan import Plan
from skilang.scenario import Scenario, build_scenario

OUTPUT_FILES = ("domain.pddl", "problem.pddl", "plan.txt", "bt.xml", "bt.txt", "scenario.json")


@dataclass
class CompileResult:
    check: CheckResult
    diagnostics: list[Diagnostic]
    pddl: PddlTask | None = None
    plan: Plan | None = None
    tree: TreeSpec | None = None
    scenario: Scenario | None = None
    planning_s: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def task(self) -> TaskModel | None:
        return self.check.task

    @property
    def sources(self) -> SourceCache:
        return self.check.sources

    @property
    def ok(self) -> bool:
        return self.scenario is not None and not any(
            d.severity == "error" for d in self.diagnostics
        )


def _goal_span(check: CheckResult) -> Span | None:
    root = check.program.root
    if root is not None and root.goals:
        return root.goals[0].span
    return None


def compile_file(
    path: str,
    text: str | None = None,
    planner: str = "fast-downward",
    timeout_s: float | None = None,
    prepared: object = None,
    search: str = "iterated",
    search_path: Sequence[str] | None = None,
) -> CompileResult:
    """Compiles `path` (or `text`) with `planner` (one of skilang.planners.PLANNERS) and its
    `search` (one of SEARCH_MODES); `search_path`: folders `use` may find modules in (default:
    SKILANG_PATH). `timeout_s`: the planner's time limit in seconds (None: no
    limit; the default search's effort is bounded without the clock, see docs/planning.md; a
    limit that cuts it is warning W105). ValueError for a bad planner, search or timeout.

    `prepared`: what `get_planner(planner).prepare()` returned, started before this call so
    that the planner warms up while the task is checked (the CLI does; it pays there because
    the process starts cold). Nothing is started here otherwise."""
    from skilang.planners import PlanningError, SearchCut, check_timeout, get_planner

    check_timeout(timeout_s)
    solver = get_planner(planner, search=search)
    t0 = time.perf_counter()
    check = check_file(path, text, search_path=search_path)
    result = CompileResult(check=check, diagnostics=list(check.diagnostics))
    result.timings["check"] = time.perf_counter() - t0
    task = check.task
    if task is not None and check.ok and not is_task(check.program):
        bag = DiagnosticBag()
        bag.error(
            "E606",
            "this is a library module (no world block): `skilang compile` needs a task with a "
            "world and a goal; `skilang check` checks modules",
            task.file,
            None,
        )
        result.diagnostics.extend(bag.items)
        task = None
    if task is None or not check.ok:
        if prepared is not None:
            prepared.close()  # type: ignore[attr-defined]
        return result
    bag = DiagnosticBag()
    t1 = time.perf_counter()
    pddl = emit_pddl(task)
    result.pddl = pddl
    result.timings["pddl"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    notes: list[SearchCut] = []
    try:
        plan = solver.solve(task, pddl, timeout_s=timeout_s, prepared=prepared, notes=notes)
    except PlanningError as exc:
        bag.error(exc.code, exc.message, task.file, _goal_span(check))
        result.diagnostics.extend(bag.sorted())
        return result
    for note in notes:
        bag.warning("W105", note.message(), task.file, _goal_span(check))
    result.planning_s = time.perf_counter() - t2
    result.timings["plan"] = result.planning_s
    result.plan = plan
    t3 = time.perf_counter()
    result.tree = build_tree(task, plan)
    _warn_missing_implementations(task, plan, bag)
    result.scenario = build_scenario(task, plan)
    result.timings["backends"] = time.perf_counter() - t3
    result.diagnostics.extend(bag.sorted())
    return result


def _warn_missing_implementations(task: TaskModel, plan: Plan, bag: DiagnosticBag) -> None:
    from skilang.registry import has_implementation

    for name in sorted({s.skill for s in plan.steps}):
        if not has_implementation(name):
            skill = task.skill(name)
            assert skill is not None
            src = skill.source
            span = Span(
                line=src.line, column=src.column, end_line=src.line, end_column=src.column + 4
            )
            bag.warning(
                "W103",
                f"skill '{name}' has no registered implementation (entry-point group "
                "'skilang.skills'): the behaviour tree can be exported but not executed",
                src.file,
                span,
            )


def write_outputs(result: CompileResult, out: Path) -> list[Path]:
    """Writes the artefacts of a successful compilation into `out` (created if need be), all
    or none (skilang.fileio.atomic_write_many: each to a temporary file beside it, renamed
    once every one is written); returns the paths written. Raises OSError naming the file it
    failed on (a FIFO or a directory where an artefact goes is refused before anything is
    written); a folder this call created is removed again then."""
    from skilang.bt.btcpp import to_btcpp_xml
    from skilang.bt.text import render_text
    from skilang.fileio import atomic_write_many

    assert result.pddl is not None and result.plan is not None
    assert result.tree is not None and result.scenario is not None
    contents = {
        "domain.pddl": result.pddl.domain,
        "problem.pddl": result.pddl.problem,
        "plan.txt": plan_to_text(result.plan, result.pddl),
        "bt.xml": to_btcpp_xml(result.tree),
        "bt.txt": render_text(result.tree),
        "scenario.json": result.scenario.model_dump_json(indent=2) + "\n",
    }
    made = _missing_folders(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        if exc.filename is None:
            exc.filename = str(out)
        raise
    try:
        return atomic_write_many(
            {out / name: contents[name].encode("utf-8") for name in OUTPUT_FILES}
        )
    except BaseException:
        for folder in made:  # deepest first; one that is not empty stays
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


def _missing_folders(path: Path) -> list[Path]:
    """The folders of `path` (itself included) that do not exist yet, deepest first."""
    missing: list[Path] = []
    for folder in (path, *path.parents):
        try:
            if folder.exists():
                break
        except OSError:
            break
        missing.append(folder)
    return missing
