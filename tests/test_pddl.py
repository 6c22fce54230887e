"""The PDDL back end: emitted text, names and plan mapping, checked with VAL's real Parser."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from skilang.frontend import check_file
from skilang.model import TaskModel
from skilang.pddl import (
    RESERVED,
    assign_names,
    emit_pddl,
    needs_negative_preconditions,
    parse_plan_text,
    plan_from_actions,
    plan_to_text,
    steps_from_actions,
)
from skilang.plan import Plan, PlanStep
from skilang.val import parse_pddl, validate_plan

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ["peg_in_hole", "peg_sorting"]

# Names that collide with PDDL keywords (`object`, `domain`, `and`, `forall`, `when`, `either`,
# `number`) or with each other once lower-cased.
MANGLED = """
type Object
type object : Object
type Domain : object

predicate and(x: Object)
predicate AND(x: Object)
predicate forall(x: object, d: Domain)

skill When(x: object, number: Domain) {
    pre  and(x), forall(x, number)
    post AND(x), not and(x)
}

skill when(x: Object) {
    pre  AND(x)
    post and(x), not AND(x)
}

world {
    either: Domain
    Either: Domain
    thing: object
    and(thing)
    forall(thing, either)
}

goal AND(thing)
"""

# Negation only in an effect: no :negative-preconditions needed.
DELETE_ONLY = """
type Thing
predicate ready(x: Thing)
predicate done(x: Thing)
skill finish(x: Thing) {
    pre  ready(x)
    post done(x), not ready(x)
}
world {
    t: Thing
    ready(t)
}
goal done(t)
"""

# Negation only in the goal: :negative-preconditions needed.
NEGATIVE_GOAL = DELETE_ONLY.replace("goal done(t)", "goal done(t), not ready(t)")


def task_of(text: str, name: str = "t.sk") -> TaskModel:
    result = check_file(name, text=text)
    assert result.ok, [d.message for d in result.diagnostics]
    assert result.task is not None
    return result.task


@pytest.fixture(scope="module")
def examples() -> dict[str, TaskModel]:
    tasks = {}
    for name in EXAMPLES:
        result = check_file(str(ROOT / "tasks" / f"{name}.sk"))
        assert result.ok and result.task is not None
        tasks[name] = result.task
    return tasks


@pytest.mark.parametrize("name", EXAMPLES)
def test_examples_parse_cleanly_with_val(examples: dict[str, TaskModel], name: str) -> None:
    pddl = emit_pddl(examples[name])
    result = parse_pddl(pddl.domain, pddl.problem)
    assert result.ok, result.errors
    assert result.errors == []
    assert result.warnings == []


@pytest.mark.parametrize("name", EXAMPLES)
def test_emission_is_deterministic(examples: dict[str, TaskModel], name: str) -> None:
    first = emit_pddl(examples[name])
    again = emit_pddl(check_file(str(ROOT / "tasks" / f"{name}.sk")).task)  # type: ignore[arg-type]
    assert (first.domain, first.problem) == (again.domain, again.problem)
    assert first.names == again.names


def test_domain_layout(examples: dict[str, TaskModel]) -> None:
    domain = emit_pddl(examples["peg_in_hole"]).domain
    assert domain.startswith("(define (domain peg_in_hole)\n")
    assert "  (:requirements :strips :typing :negative-preconditions)\n" in domain
    assert "    entity - object\n" in domain  # a root type
    assert "    peg - object_1\n" in domain  # the stdlib's `Object`, not PDDL's `object`
    assert "(approach_of ?p - pose ?of - entity)" in domain
    # every skill with pre and post is an action, in sorted order
    actions = re.findall(r"\(:action (\S+)", domain)
    assert actions == sorted(actions)
    assert set(actions) == {s.name for s in examples["peg_in_hole"].skills if s.is_action}
    assert "      (not (at ?arm ?from))" in domain  # a delete effect
    assert domain == domain.lower()
    assert domain.count("(") == domain.count(")")


def test_problem_layout(examples: dict[str, TaskModel]) -> None:
    problem = emit_pddl(examples["peg_sorting"]).problem
    assert "    box1 box2 box3 - holebox\n" in problem
    assert "    tray - tray)\n" in problem  # the last object line closes :objects
    init = re.search(r"\(:init\n(.*?)\)\n  \(:goal", problem, re.S)
    assert init is not None
    facts = [line.strip().removesuffix(")") + ")" for line in init.group(1).splitlines()]
    assert facts == sorted(facts) and len(facts) == len(examples["peg_sorting"].facts)
    assert problem.rstrip().endswith("(hand_empty arm))))")
    assert problem.count("(") == problem.count(")")


def test_object_type_is_not_pddl_object(examples: dict[str, TaskModel]) -> None:
    names = emit_pddl(examples["peg_sorting"]).names
    assert names.types.pddl("Object") == "object_1"
    assert names.types.task("object_1") == "Object"
    assert "object" not in names.types.to_task


def test_negative_preconditions_only_when_needed() -> None:
    assert ":negative-preconditions" not in emit_pddl(task_of(DELETE_ONLY)).domain
    assert not needs_negative_preconditions(task_of(DELETE_ONLY))
    negative_goal = emit_pddl(task_of(NEGATIVE_GOAL))
    assert ":negative-preconditions" in negative_goal.domain
    assert "(not (ready t))" in negative_goal.problem
    for pddl in (emit_pddl(task_of(DELETE_ONLY)), negative_goal):
        assert parse_pddl(pddl.domain, pddl.problem).ok


def test_reserved_and_colliding_names_are_mangled() -> None:
    task = task_of(MANGLED)
    pddl = emit_pddl(task)
    names = pddl.names
    assert names.types.to_pddl == {"Domain": "domain_1", "Object": "object_1", "object": "object_2"}
    assert names.predicates.to_pddl == {"AND": "and_1", "and": "and_2", "forall": "forall_1"}
    assert names.actions.to_pddl == {"When": "when_1", "when": "when_2"}
    assert names.objects.to_pddl == {"Either": "either_1", "either": "either_2", "thing": "thing"}
    assert "?number_1 - domain_1" in pddl.domain
    for table in (names.types, names.predicates, names.actions, names.objects):
        assert len(set(table.to_pddl.values())) == len(table.to_pddl)
        for task_name, pddl_name in table.to_pddl.items():
            assert pddl_name not in RESERVED and pddl_name == pddl_name.lower()
            assert table.task(pddl_name) == task_name
            assert table.task(pddl_name.upper()) == task_name
    result = parse_pddl(pddl.domain, pddl.problem)
    assert result.ok, result.errors


def test_mangled_plan_round_trips_and_validates() -> None:
    task = task_of(MANGLED)
    pddl = emit_pddl(task)
    plan = Plan(
        planner="hand",
        steps=[PlanStep(index=1, skill="When", args={"x": "thing", "number": "either"})],
    )
    text = plan_to_text(plan, pddl)
    assert text == "(when_1 thing either_2)\n"
    assert validate_plan(pddl.domain, pddl.problem, text).ok
    assert plan_from_actions(parse_plan_text(text), task, pddl, "hand") == plan


def test_assign_names() -> None:
    table = assign_names(["Foo", "foo", "foo_1", "_bar", "x_bar", "or"])
    assert table.to_pddl == {
        "Foo": "foo_2",  # foo and foo_1 are taken by names that are theirs
        "_bar": "x_bar_1",  # PDDL names start with a letter
        "foo": "foo",
        "foo_1": "foo_1",
        "or": "or_1",
        "x_bar": "x_bar",
    }
    assert assign_names(["b", "A", "a"]) == assign_names(["a", "b", "A"])


def test_steps_from_actions_maps_names_back(examples: dict[str, TaskModel]) -> None:
    task = examples["peg_in_hole"]
    pddl = emit_pddl(task)
    steps = steps_from_actions(
        [
            ("go_to_linear", ["arm", "home", "above_box"]),
            ("PEG_INSERTION", ["arm", "peg", "box", "above_box"]),
        ],
        task,
        pddl,
    )
    assert [s.skill for s in steps] == ["go_to_linear", "peg_insertion"]
    assert steps[0].args == {"arm": "arm", "from": "home", "to": "above_box"}
    assert steps[1].index == 2
    with pytest.raises(ValueError, match="unknown name"):
        steps_from_actions([("fly", ["arm"])], task, pddl)
    with pytest.raises(ValueError, match="parameters"):
        steps_from_actions([("go_to_linear", ["arm", "home"])], task, pddl)


def test_parse_plan_text_skips_comments() -> None:
    text = "(go_to_linear ARM home above_box)\n\n; cost = 1 (unit cost)\n"
    assert parse_plan_text(text) == [("go_to_linear", ["arm", "home", "above_box"])]
    with pytest.raises(ValueError):
        parse_plan_text("go_to_linear arm\n")


def test_val_reports_a_broken_plan_and_broken_pddl(examples: dict[str, TaskModel]) -> None:
    pddl = emit_pddl(examples["peg_in_hole"])
    bad = validate_plan(pddl.domain, pddl.problem, "(peg_insertion arm peg box above_box)\n")
    assert not bad.ok
    assert bad.failure is not None and "unsatisfied precondition" in bad.failure
    assert "(at arm above_box)" in bad.failure
    crash = validate_plan(pddl.domain, pddl.problem, "(go_to_linear arm home)\n")
    assert not crash.ok and crash.failure is not None  # VAL segfaults on a wrong arity
    broken = parse_pddl(pddl.domain.replace("(:predicates", "(:predicates (", 1), pddl.problem)
    assert not broken.ok and broken.errors
