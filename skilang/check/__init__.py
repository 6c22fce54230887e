"""Semantic analysis: from the parsed modules of a program to the resolved `TaskModel`.

Every check reports into one `DiagnosticBag` and carries on, so that one run lists every error
of a file. The checks only fail softly (a broken declaration is skipped by later checks) and
never raise for bad input.
"""

from __future__ import annotations

from pathlib import Path

from skilang.check.declarations import check_predicates, check_skills, check_types, collect
from skilang.check.learn import check_learn
from skilang.check.physical import check_physical
from skilang.check.randomize import check_randomize
from skilang.check.scope import Scope
from skilang.check.usage import report_unused
from skilang.check.world import check_facts, check_goal, check_objects
from skilang.diagnostics import DiagnosticBag
from skilang.loader import LoadedProgram
from skilang.model import PredicateDef, TaskModel, TypedVar
from skilang.reachability import unreachable_goals


def is_task(program: LoadedProgram) -> bool:
    """A file with a world or goal block is a task; one without is a library module."""
    root = program.root
    return root is not None and bool(root.worlds or root.goals or root.randomize or root.learn)


def check_program(program: LoadedProgram, bag: DiagnosticBag) -> TaskModel | None:
    """The task model of a loaded program, or None when it has errors (all in `bag`)."""
    root = program.root
    if root is None:
        return None
    scope = Scope(bag)
    collect(scope, program.modules)
    types = check_types(scope)
    check_predicates(scope)
    skills = check_skills(scope)
    objects = check_objects(scope)
    facts = check_facts(scope, [(w, root.path) for w in root.worlds])
    goal = check_goal(scope, [(g, root.path) for g in root.goals])
    randomization = check_randomize(scope, [(r, root.path) for r in root.randomize], objects)
    learning, skills = check_learn(scope, [(b, root.path) for b in root.learn], skills)
    fluents = {c.predicate for s in skills for c in s.post}
    check_physical(scope, root, objects, randomization, fluents)
    if is_task(program):
        if not root.goals:
            bag.error(
                "E601",
                "the task has no goal: add `goal predicate(args)`",
                root.path,
                (root.worlds[0] if root.worlds else root).span,
            )
        if not root.worlds:
            bag.error(
                "E606",
                "the task has no world block",
                root.path,
                root.goals[0].span if root.goals else root.span,
            )
    predicates = [
        PredicateDef(
            name=name,
            params=[TypedVar(name=p.name.text, type=p.type.text) for p in d.node.params],
            fluent=name in fluents,
            source=d.source(),
        )
        for name, d in sorted(scope.predicates.items.items())
    ]
    task = TaskModel(
        name=Path(root.path).stem,
        file=root.path,
        modules=[m.path for m in program.modules if m is not root],
        types=types,
        predicates=predicates,
        skills=skills,
        objects=objects,
        facts=facts,
        goal=goal,
        randomization=randomization,
        learning=learning,
    )
    if bag.has_errors:
        return None
    report_unused(scope, root, task)
    for cond, why in unreachable_goals(task):
        span = next(
            (
                lit.span
                for g in root.goals
                for lit in g.literals
                if lit.atom.predicate.text == cond.predicate
                and [a.text for a in lit.atom.args] == cond.args
                and lit.negated == cond.negated
            ),
            None,
        )
        bag.error("E801", f"goal '{cond.text()}' is unreachable: {why}", root.path, span)
    return None if bag.has_errors else task
