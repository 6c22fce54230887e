"""Both planners on real tasks, every plan checked with VAL's Validate (no mocks)."""

from __future__ import annotations

import importlib.util
import logging
import math
import os
import random
import re
import subprocess
import sys
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

import pytest
from helpers import skilang

from skilang.cli import _parser
from skilang.compiler import compile_file
from skilang.frontend import check_file
from skilang.model import TaskModel
from skilang.pddl import PddlTask, emit_pddl, parse_plan_text, plan_to_text
from skilang.plan import Plan
from skilang.planners import PLANNERS, SEARCH_MODES, PlanningError, SearchCut, get_planner
from skilang.planners.fast_downward import FastDownward
from skilang.planners.pyperplan_adapter import compile_for_pyperplan
from skilang.val import parse_pddl, validate_plan

ROOT = Path(__file__).resolve().parent.parent


def _generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "blocksworld_gen", ROOT / "benchmarks" / "blocksworld_gen.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


blocksworld_gen = _generator()
#: The optimum of `blocksworld_gen.instance(7, 3)`, proved by both planners' optimal searches.
OPT_7_3 = 16

# A classic typed STRIPS domain (no negative preconditions): the Sussman anomaly, 6 steps.
BLOCKS = (
    blocksworld_gen.DOMAIN
    + """
world {
    a: Block
    b: Block
    c: Block
    ontable(a)
    ontable(b)
    on(c, a)
    clear(b)
    clear(c)
    handempty()
}

goal on(a, b), on(b, c)
"""
)

# Every goal predicate is reachable in the relaxed sense (E801 does not fire), but `finish`
# needs `a` and `b` together and the only way to get `b` deletes `a` (and needs `not b`).
UNSOLVABLE = """
type Thing
predicate a(x: Thing)
predicate b(x: Thing)
predicate done(x: Thing)
skill make_b(x: Thing) {
    pre  a(x), not b(x)
    post b(x), not a(x)
}
skill finish(x: Thing) {
    pre  a(x), b(x)
    post done(x)
}
world {
    t: Thing
    a(t)
}
goal done(t)
"""

# `stay(p, p)` adds and deletes `at(p)`: the add wins, so `at(a)` never becomes false and
# `mark(a)` (which needs `not at(a)`) can never run. A naive STRIPS compilation would make
# `not_at(a)` true there too and find a bogus plan.
ADD_WINS = """
type Place
predicate at(p: Place)
predicate visited(p: Place)
skill stay(from: Place, to: Place) {
    pre  at(from)
    post at(to), not at(from)
}
skill mark(p: Place) {
    pre  not at(p)
    post visited(p)
}
world {
    a: Place
    at(a)
}
goal visited(a)
"""


def task_of(text: str) -> TaskModel:
    result = check_file("t.sk", text=text)
    assert result.ok, [d.message for d in result.diagnostics]
    assert result.task is not None
    return result.task


@pytest.fixture(scope="module")
def tasks() -> dict[str, tuple[TaskModel, PddlTask]]:
    out = {}
    for name in ("peg_in_hole", "peg_sorting"):
        task = check_file(str(ROOT / "tasks" / f"{name}.sk")).task
        assert task is not None
        out[name] = (task, emit_pddl(task))
    blocks = task_of(BLOCKS)
    out["blocks"] = (blocks, emit_pddl(blocks))
    return out


def assert_valid(plan: Plan, pddl: PddlTask) -> None:
    result = validate_plan(pddl.domain, pddl.problem, plan_to_text(plan, pddl))
    assert result.ok, result.failure


@pytest.mark.parametrize("planner", PLANNERS)
def test_peg_in_hole(tasks: dict, planner: str) -> None:
    task, pddl = tasks["peg_in_hole"]
    plan = get_planner(planner).solve(task, pddl)
    assert plan.planner == planner
    assert [(s.index, s.skill, s.args) for s in plan.steps] == [
        (1, "go_to_linear", {"arm": "arm", "from": "home", "to": "above_box"}),
        (2, "peg_insertion", {"arm": "arm", "peg": "peg", "box": "box", "approach": "above_box"}),
    ]
    assert_valid(plan, pddl)


@pytest.mark.parametrize("planner", PLANNERS)
def test_peg_sorting(tasks: dict, planner: str) -> None:
    task, pddl = tasks["peg_sorting"]
    plan = get_planner(planner).solve(task, pddl)
    assert len(plan.steps) == 12
    assert [s.index for s in plan.steps] == list(range(1, 13))
    assert {s.args["peg"]: s.args["box"] for s in plan.steps if s.skill == "peg_insertion"} == {
        "peg1": "box1",
        "peg2": "box2",
        "peg3": "box3",
    }
    assert_valid(plan, pddl)


@pytest.mark.parametrize("planner", PLANNERS)
def test_classic_blocks_world(tasks: dict, planner: str) -> None:
    task, pddl = tasks["blocks"]
    assert ":negative-preconditions" not in pddl.domain
    plan = get_planner(planner).solve(task, pddl)
    assert len(plan.steps) == 6  # the Sussman anomaly's optimal plan
    assert plan.steps[-1].skill == "stack" and plan.steps[-1].args == {"x": "a", "y": "b"}
    assert_valid(plan, pddl)


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("search", SEARCH_MODES)
def test_each_search_mode_gives_a_valid_plan(tasks: dict, planner: str, search: str) -> None:
    task, pddl = tasks["peg_sorting"]
    plan = get_planner(planner, search=search).solve(task, pddl)
    assert len(plan.steps) >= 12
    if search != "first":
        assert len(plan.steps) == 12  # the optimum; the default search finds it too
    assert_valid(plan, pddl)


@pytest.mark.parametrize("planner", PLANNERS)
def test_optimal_gives_the_known_optimum(planner: str) -> None:
    # The default search never beats the optimum (here its A* phase proves it with Fast Downward).
    task = task_of(blocksworld_gen.instance(7, 3))
    pddl = emit_pddl(task)
    optimal = get_planner(planner, search="optimal").solve(task, pddl)
    assert len(optimal.steps) == OPT_7_3
    assert_valid(optimal, pddl)
    default = get_planner(planner).solve(task, pddl)
    assert len(default.steps) >= OPT_7_3
    assert_valid(default, pddl)


def test_fast_downward_default_improves_on_the_first_plan() -> None:
    task = check_file(str(ROOT / "tasks" / "blocksworld.sk")).task
    assert task is not None
    pddl = emit_pddl(task)
    first = FastDownward(search="first").solve(task, pddl)
    default = FastDownward().solve(task, pddl)
    optimal = FastDownward(search="optimal").solve(task, pddl)
    assert len(first.steps) > len(default.steps) == len(optimal.steps) == 22
    for plan in (first, default, optimal):
        assert_valid(plan, pddl)


def test_fast_downward_a_star_phase_proves_small_optima() -> None:
    # 8 blocks, seed 2: the weighted A* phases' best plan has 16 steps, the optimum 14. The A*
    # phase proves it within its memory budget; without that phase the plan is 16 steps.
    task = task_of(blocksworld_gen.instance(8, 2))
    pddl = emit_pddl(task)
    default = FastDownward().solve(task, pddl)
    without = FastDownward(optimal_memory_mb=0).solve(task, pddl)
    optimal = FastDownward(search="optimal").solve(task, pddl)
    assert len(default.steps) == len(optimal.steps) == 14 < len(without.steps) == 16
    for plan in (default, without):
        assert_valid(plan, pddl)


def test_fast_downward_memory_budget_ends_the_improvement() -> None:
    # 18 blocks: the phases with w = 2 and 1 need far more than 1 MiB; the plan found before
    # the budget ran out is kept (the same however fast the machine is: the CPU-hog test).
    task = task_of(blocksworld_gen.instance(18, 0))
    pddl = emit_pddl(task)
    first = FastDownward(search="first").solve(task, pddl)
    capped = FastDownward(improve_memory_mb=1).solve(task, pddl)
    assert len(capped.steps) < len(first.steps)
    assert_valid(capped, pddl)


@pytest.mark.slow
def test_a_timeout_that_cuts_the_improvement_is_reported() -> None:
    task = task_of(blocksworld_gen.instance(18, 0))
    pddl = emit_pddl(task)
    notes: list[SearchCut] = []
    plan = FastDownward().solve(task, pddl, timeout_s=1.5, notes=notes)
    assert_valid(plan, pddl)
    (cut,) = notes
    assert cut.cost == len(plan.steps) and cut.timeout_s == 1.5
    # Normally a weighted phase; on a very loaded machine the limit may fall in the A* phase.
    assert re.fullmatch(r"(weighted A\* with w=\d|A\*) \(phase [2-6] of 6\)", cut.phase)
    assert "1.5 s" in cut.message() and f"{len(plan.steps)} steps" in cut.message()


@pytest.mark.slow
def test_a_timeout_that_cuts_the_a_star_phase_keeps_the_greedy_plan() -> None:
    # 1 GiB lets the A* phase run for many seconds on 18 blocks: the limit falls inside it.
    task = task_of(blocksworld_gen.instance(18, 0))
    pddl = emit_pddl(task)
    notes: list[SearchCut] = []
    plan = FastDownward(optimal_memory_mb=1024).solve(task, pddl, timeout_s=1.5, notes=notes)
    first = FastDownward(search="first").solve(task, pddl)
    assert plan_to_text(plan, pddl) == plan_to_text(first, pddl)
    (cut,) = notes
    assert cut.phase == "A* (phase 2 of 6)" and cut.cost == len(first.steps)


@pytest.mark.slow
def test_compile_reports_a_cut_search_as_warning_w105(tmp_path: Path) -> None:
    text = blocksworld_gen.instance(18, 0)
    result = compile_file(str(tmp_path / "bw.sk"), text=text, timeout_s=1.5)
    assert result.ok
    (warning,) = [d for d in result.diagnostics if d.code == "W105"]
    assert warning.severity == "warning" and "cut Fast Downward's search" in warning.message
    goal_line = next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith("goal"))
    assert warning.line == goal_line


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("value", [math.nan, math.inf, -1.0, 0.0])
def test_bad_time_limits_are_refused(tasks: dict, planner: str, value: float) -> None:
    task, pddl = tasks["peg_in_hole"]
    with pytest.raises(ValueError, match="finite number of seconds"):
        get_planner(planner).solve(task, pddl, timeout_s=value)
    with pytest.raises(ValueError, match="finite number of seconds"):
        compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"), planner=planner, timeout_s=value)


def test_unknown_search() -> None:
    with pytest.raises(ValueError, match="iterated"):
        get_planner("pyperplan", search="auto")


def test_planner_names_have_one_source() -> None:
    """The CLI's choices and docs/planning.md's tables come from PLANNERS and SEARCH_MODES."""
    sub = next(a for a in _parser(plugins=False)._actions if a.dest == "command")
    compile_parser = sub.choices["compile"]  # type: ignore[index]
    (action,) = [a for a in compile_parser._actions if a.dest == "planner"]
    assert tuple(action.choices) == PLANNERS and action.default == PLANNERS[0]
    doc = (ROOT / "docs" / "planning.md").read_text()
    planners = doc.split("## Planners", 1)[1].split("\n## ", 1)[0]
    assert tuple(re.findall(r"^\| `([a-z-]+)` \|", planners, flags=re.M)) == PLANNERS
    searches = doc.split("## Searches", 1)[1].split("\n## ", 1)[0]
    assert tuple(re.findall(r"^\| `([a-z]+)` \|", searches, flags=re.M)) == SEARCH_MODES


def test_compile_file_starts_no_warm_translator(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only the CLI starts the translator ahead of time (library callers such as the learner
    and the language server compile without it)."""
    from skilang.planners import fd_install

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("compile_file started a warm translator")

    monkeypatch.setattr(fd_install.WarmTranslator, "__init__", refuse)
    result = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert result.ok and result.plan is not None


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("text", [UNSOLVABLE, ADD_WINS], ids=["delete-interplay", "add-wins"])
def test_unsolvable_is_e802(planner: str, text: str) -> None:
    task = task_of(text)
    with pytest.raises(PlanningError) as info:
        get_planner(planner).solve(task)
    assert info.value.code == "E802"
    assert "goal unreachable from the world facts" in info.value.message


@pytest.mark.parametrize("planner", PLANNERS)
def test_timeout_is_e803(tasks: dict, planner: str) -> None:
    task, pddl = tasks["peg_sorting"]
    with pytest.raises(PlanningError) as info:
        get_planner(planner).solve(task, pddl, timeout_s=0.001)
    assert info.value.code == "E803"
    assert "time limit" in info.value.message


def test_unknown_planner() -> None:
    with pytest.raises(ValueError, match="fast-downward"):
        get_planner("graphplan")


def test_pyperplan_gets_strips_without_negations(tasks: dict) -> None:
    task, _ = tasks["peg_sorting"]
    strips = compile_for_pyperplan(task)
    compiled, pddl = strips.task, strips.pddl
    assert ("at", "not_at") in strips.complements
    assert ":negative-preconditions" not in pddl.domain
    assert "(not_at ?arm - arm ?where - location)" in pddl.domain
    assert "(not_at arm slot1)" in pddl.problem and "(not_at arm home)" not in pddl.problem
    assert not any(c.negated for s in compiled.skills if s.is_action for c in s.pre)
    assert parse_pddl(pddl.domain, pddl.problem).ok


def test_pyperplan_is_quiet(tasks: dict, capsys: pytest.CaptureFixture[str]) -> None:
    task, pddl = tasks["peg_in_hole"]
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    get_planner("pyperplan").solve(task, pddl)
    assert root.handlers == handlers and root.level == level
    assert logging.root.manager.disable == logging.NOTSET
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


def test_fast_downward_does_not_import_its_package(tasks: dict) -> None:
    task, pddl = tasks["peg_in_hole"]
    get_planner("fast-downward").solve(task, pddl)
    assert "up_fast_downward" not in sys.modules


_SOLVE_SCRIPT = """
import sys
from skilang.frontend import check_file
from skilang.pddl import emit_pddl, plan_to_text
from skilang.planners import get_planner
task = check_file(sys.argv[1]).task
pddl = emit_pddl(task)
for name in ("fast-downward", "pyperplan"):
    print(plan_to_text(get_planner(name).solve(task, pddl), pddl))
"""


def test_plans_do_not_depend_on_the_hash_seed() -> None:
    outputs = set()
    for seed in ("1", "2"):
        proc = subprocess.run(
            [sys.executable, "-c", _SOLVE_SCRIPT, str(ROOT / "tasks" / "peg_sorting.sk")],
            env={**os.environ, "PYTHONHASHSEED": seed},
            capture_output=True,
            text=True,
            check=True,
            timeout=60,
        )
        outputs.add(proc.stdout)
    assert len(outputs) == 1


def test_generator_is_seeded_and_valid() -> None:
    a = blocksworld_gen.instance(9, 4)
    assert a == blocksworld_gen.instance(9, 4) and a != blocksworld_gen.instance(9, 5)
    task = task_of(a)
    assert sorted(o.name for o in task.objects) == sorted(f"b{i}" for i in range(1, 10))
    with pytest.raises(ValueError):
        blocksworld_gen.instance(1, 0)


def test_generator_draws_states_uniformly() -> None:
    """3 blocks have 13 states (Lah numbers: 6 + 6 + 1); each is drawn about equally often."""
    rng = random.Random(0)
    counts = Counter(
        frozenset(tuple(t) for t in blocksworld_gen.random_towers(["a", "b", "c"], rng))
        for _ in range(6500)
    )
    assert len(counts) == 13
    assert all(400 < c < 600 for c in counts.values())


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0", "1e999", "soon"])
def test_compile_timeout_values_are_usage_errors(tmp_path: Path, value: str) -> None:
    r = skilang("compile", "tasks/push.sk", "-o", str(tmp_path / "o"), f"--timeout={value}")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--timeout: expected a finite number of seconds > 0" in r.stderr


def test_compile_out_must_be_a_writable_folder(tmp_path: Path) -> None:
    existing = tmp_path / "file"
    existing.write_text("keep me")
    for out, why in [
        (str(existing), "it exists and is not a folder"),
        (str(existing / "sub"), "is not a folder"),
        ("", "not a folder name"),
    ]:
        r = skilang("compile", "tasks/push.sk", "-o", out)
        assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
        (line,) = r.stderr.strip().splitlines()
        assert line.startswith("error: cannot write the outputs to") and why in line
    assert existing.read_text() == "keep me"


def test_compile_optimal_flag(tmp_path: Path) -> None:
    for planner in PLANNERS:
        out = str(tmp_path / planner)
        r = skilang("compile", "tasks/peg_sorting.sk", "-o", out, "--optimal", "--planner", planner)
        assert r.returncode == 0, r.stderr
        assert "12-step plan" in r.stdout


@contextmanager
def cpu_hog() -> Iterator[None]:
    """Every core busy with a spinning process while the block runs."""
    hogs = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"])
        for _ in range(os.cpu_count() or 2)
    ]
    try:
        yield
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


_CAPPED_SCRIPT = """
import sys
from skilang.frontend import check_file
from skilang.pddl import emit_pddl, plan_to_text
from skilang.planners.fast_downward import FastDownward
task = check_file("bw.sk", sys.stdin.read()).task
pddl = emit_pddl(task)
print(plan_to_text(FastDownward(improve_memory_mb=8).solve(task, pddl), pddl))
"""


def _plans_of_hard_instances(tmp_path: Path, tag: str) -> tuple[str, str]:
    """The CLI's plan for a 12-block instance (every phase runs to its end) and the API's plan
    for an 18-block one whose improvement phases the memory budget ends."""
    task = tmp_path / "bw12.sk"
    task.write_text(blocksworld_gen.instance(12, 1))
    r = skilang("compile", str(task), "-o", str(tmp_path / tag))
    assert r.returncode == 0, r.stderr
    capped = subprocess.run(
        [sys.executable, "-c", _CAPPED_SCRIPT],
        input=blocksworld_gen.instance(18, 0),
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    return (tmp_path / tag / "plan.txt").read_text(), capped.stdout


@pytest.mark.slow
def test_same_plan_under_a_cpu_hog(tmp_path: Path) -> None:
    calm = _plans_of_hard_instances(tmp_path, "calm")
    with cpu_hog():
        busy = _plans_of_hard_instances(tmp_path, "busy")
    assert busy == calm
    assert len(parse_plan_text(calm[0])) == 42
