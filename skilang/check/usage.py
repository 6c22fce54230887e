"""Warnings for declarations in the task file that nothing uses."""

from __future__ import annotations

from skilang import ast
from skilang.check.scope import Scope
from skilang.model import RefValue, TaskModel


def relevant_skills(task: TaskModel) -> set[str]:
    """Skills that can contribute to the goal: backward relevance over predicates (a skill is
    relevant when it adds or deletes a relevant predicate; its preconditions then are too)."""
    relevant_preds = {c.predicate for c in task.goal}
    relevant: set[str] = set()
    changed = True
    while changed:
        changed = False
        for s in task.skills:
            if s.name in relevant or not s.is_action:
                continue
            if any(c.predicate in relevant_preds for c in s.post):
                relevant.add(s.name)
                relevant_preds.update(c.predicate for c in s.pre)
                changed = True
    return relevant


def report_unused(scope: Scope, root: ast.Module, task: TaskModel) -> None:
    if not root.worlds and not root.goals:
        return  # a library module: its skills are meant for other files
    used: set[str] = set()
    for f in task.facts:
        used.update(f.args)
    for c in task.goal:
        used.update(c.args)
    for o in task.objects:
        used.update(v.object for v in o.properties.values() if isinstance(v, RefValue))
    for p in task.randomization.perturbations:
        used.add(p.object)
    for s in task.randomization.starts:
        used.update([s.object, *s.known, *s.unknown])
    if task.learning:
        for obj in task.learning.objectives:
            for t in obj.terms:
                used.update(str(v) for v in t.args.values())
    for w in root.worlds:
        for o in w.objects:
            if o.name.text not in used:
                scope.bag.warning(
                    "W102", f"object '{o.name.text}' is never used", root.path, o.name.span
                )
    relevant = relevant_skills(task)
    for s in root.skills:
        if s.name.text not in relevant:
            scope.bag.warning(
                "W101",
                f"skill '{s.name.text}' can never contribute to the goal",
                root.path,
                s.name.span,
            )
