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

from skilang.ast import Module, Span
from skilang.bt.spec import TreeSpec, build_tree
from skilang.check import is_task
from skilang.diagnostics import Diagnostic, DiagnosticBag, SourceCache
from skilang.frontend import CheckResult, check_file
from skilang.model import StringValue, TaskModel, WorldObject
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
    _warn_nothing_to_learn(check, result.scenario, bag)
    _warn_bare_peg_tool(check, task, plan, bag)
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


def _warn_nothing_to_learn(check: CheckResult, scenario: Scenario, bag: DiagnosticBag) -> None:
    """W108 when the plan has nothing to learn, and the task looks meant to learn (it has a
    learn block) or could (its planned skills have fixed parameters a `free` would open):
    `skilang learn` refuses such a plan, so say it at compile time, with the `free` line that
    makes one learnable. A planning-only task (no learn block, no parameters) gets nothing."""
    if scenario.parameters:
        return
    task = scenario.task
    root = check.program.root
    learn_block = root.learn[0].span if root is not None and root.learn else None
    if learn_block is None and not scenario.fixed:
        return
    span = learn_block or _goal_span(check)
    if not scenario.fixed:
        skills = ", ".join(dict.fromkeys(s.skill for s in scenario.plan.steps))
        bag.warning(
            "W108",
            f"the plan has no learnable parameter, and its skills ({skills}) have none to free: "
            "`skilang learn` has nothing to tune",
            task.file,
            span,
        )
        return
    fixed = [f.name for f in scenario.fixed]

    def free_line(name: str) -> str | None:
        skill, _, parameter = name.partition(".")
        declared = task.skill(skill)
        domain = None if declared is None else declared.parameter(parameter)
        if domain is None:
            return None
        if domain.type == "choice" or domain.low is not None:
            return f"free {name}"  # its declared range (or choices) is what it learns in
        return None

    example = next((line for n in fixed if (line := free_line(n)) is not None), None)
    if example is None:  # no declared range: `free` must give one
        example = f"free {fixed[0]} in [LOW, HIGH] UNIT"
    where = "in the learn block" if learn_block is not None else "in a learn block"
    bag.warning(
        "W108",
        "the plan has no learnable parameter: `skilang learn` has nothing to tune; to learn a "
        f"fixed parameter of a planned skill, free it {where}, e.g. `{example}` (fixed: "
        f"{', '.join(fixed)})",
        task.file,
        span,
    )


def _tool_of(obj: WorldObject) -> str:
    """The tool an arm carries: the one it names, else the default one (skilang/plugins.py)."""
    from skilang.plugins import TOOL_PLUGINS

    value = obj.properties.get("tool")
    name = value.value if isinstance(value, StringValue) else None
    return name or TOOL_PLUGINS.default or ""


def _warn_bare_peg_tool(
    check: CheckResult, task: TaskModel, plan: Plan, bag: DiagnosticBag
) -> None:
    """W109 for an arm whose tool is `peg` and which holds no peg in the world facts: the peg
    tool is the peg of a `holding(arm, PEG)` fact, mounted rigidly on the flange
    (runtime/tools.py), so without one the flange is bare. Warned where the task names the
    tool, or, for the default tool, where a planned step would grasp (adds `holding(arm,
    ...)`, which only a gripper can do): otherwise the run fails in that step with a tool
    the task never named."""
    root = check.program.root
    for arm in task.objects_of_type("Arm"):
        if _tool_of(arm) != "peg":
            continue
        held = [
            f.args[1]
            for f in task.facts
            if f.predicate == "holding" and len(f.args) == 2 and f.args[0] == arm.name
        ]
        if any((o := task.object(h)) is not None and task.is_subtype(o.type, "Peg") for h in held):
            continue
        grasps = [
            step
            for step in plan.steps
            if (skill := task.skill(step.skill)) is not None
            and any(
                c.predicate == "holding"
                and not c.negated
                and c.args
                and step.args.get(c.args[0], c.args[0]) == arm.name
                for c in skill.post
            )
        ]
        named = _tool_span(root, arm.name)
        if named is None and not grasps:
            continue  # the default tool, never used to grasp: a bare flange is what it is
        pegs = [o.name for o in task.objects_of_type("Peg")]
        peg = pegs[0] if pegs else "PEG"
        message = (
            f"arm '{arm.name}' has the tool \"peg\", the peg of a `holding({arm.name}, PEG)` "
            "world fact mounted on its flange, but no world fact says it holds a peg: its "
            "flange is bare"
        )
        if grasps:
            message += (
                f", and step {grasps[0].index} {grasps[0].text()} cannot grasp with it; to pick "
                f'a peg up, give the arm `tool "gripper"`; for a peg on the flange, state '
                f"`holding({arm.name}, {peg})`"
            )
        else:
            message += (
                f"; state `holding({arm.name}, {peg})` for a peg on the flange, or write "
                '`tool "none"` for a bare one'
            )
        span = named
        if span is None:
            src = arm.source
            span = Span(
                line=src.line,
                column=src.column,
                end_line=src.line,
                end_column=src.column + len(arm.name),
            )
        bag.warning("W109", message, arm.source.file, span)


def _tool_span(root: Module | None, arm: str) -> Span | None:
    """Where the task file gives `arm` its tool (`tool "peg"`), or None when it names none."""
    if root is None:
        return None
    for world in root.worlds:
        for obj in world.objects:
            if obj.name.text == arm:
                for prop in obj.properties:
                    if prop.name.text == "tool":
                        return prop.span
    return None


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
