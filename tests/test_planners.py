"""Both planners on real tasks, every plan checked with VAL's Validate (no mocks)."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

from skilang.frontend import check_file
from skilang.model import TaskModel
from skilang.pddl import PddlTask, emit_pddl, plan_to_text
from skilang.plan import Plan
from skilang.planners import PLANNERS, PlanningError, get_planner
from skilang.planners.fast_downward import FastDownward
from skilang.planners.pyperplan_adapter import compile_for_pyperplan
from skilang.val import parse_pddl, validate_plan

ROOT = Path(__file__).resolve().parent.parent

# A classic typed STRIPS domain (no negative preconditions): the Sussman anomaly, 6 steps.
BLOCKS = """
type Block

predicate on(x: Block, y: Block)
predicate ontable(x: Block)
predicate clear(x: Block)
predicate holding(x: Block)
predicate handempty()

skill pick_up(x: Block) {
    pre  clear(x), ontable(x), handempty()
    post holding(x), not ontable(x), not clear(x), not handempty()
}
skill put_down(x: Block) {
    pre  holding(x)
    post ontable(x), clear(x), handempty(), not holding(x)
}
skill stack(x: Block, y: Block) {
    pre  holding(x), clear(y)
    post on(x, y), clear(x), handempty(), not holding(x), not clear(y)
}
skill unstack(x: Block, y: Block) {
    pre  on(x, y), clear(x), handempty()
    post holding(x), clear(y), not on(x, y), not clear(x), not handempty()
}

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
@pytest.mark.parametrize("search", ["satisficing", "quality"])
def test_each_search_mode_gives_a_valid_plan(tasks: dict, planner: str, search: str) -> None:
    task, pddl = tasks["peg_sorting"]
    plan = get_planner(planner, search=search).solve(task, pddl)
    assert len(plan.steps) >= 12
    assert_valid(plan, pddl)


def test_fast_downward_hands_over_when_the_quality_budget_is_spent(tasks: dict) -> None:
    task, pddl = tasks["peg_sorting"]
    plan = FastDownward(quality_budget_s=0.0).solve(task, pddl)
    assert_valid(plan, pddl)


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
    print(plan_to_text(get_planner(name, search="satisficing").solve(task, pddl), pddl))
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
