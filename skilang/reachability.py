"""Relaxed reachability: which ground atoms can ever hold, ignoring delete effects and
negative preconditions. A goal atom outside that set can never be reached, whatever the plan;
the check is cheap and explains *why* a goal is hopeless before the planner is asked."""

from __future__ import annotations

from collections.abc import Iterator

from skilang.model import Condition, SkillDef, TaskModel

GroundAtom = tuple[str, ...]


def _bindings(
    skill: SkillDef,
    reachable: set[GroundAtom],
    by_pred: dict[str, list[GroundAtom]],
    candidates: dict[str, list[str]],
) -> Iterator[dict[str, str]]:
    """All assignments of the skill's parameters under which every positive precondition is
    reachable (a join over the preconditions, then the remaining parameters by type)."""
    positives = [c for c in skill.pre if not c.negated]
    # Most selective condition first keeps the join small.
    positives.sort(key=lambda c: len(by_pred.get(c.predicate, [])))
    params = [p.name for p in skill.params]

    def join(i: int, binding: dict[str, str]) -> Iterator[dict[str, str]]:
        if i == len(positives):
            yield from complete(binding, [p for p in params if p not in binding])
            return
        cond = positives[i]
        for atom in by_pred.get(cond.predicate, []):
            new = dict(binding)
            ok = True
            for var, value in zip(cond.args, atom[1:], strict=True):
                if new.get(var, value) != value or value not in candidates[var]:
                    ok = False
                    break
                new[var] = value
            if ok:
                yield from join(i + 1, new)

    def complete(binding: dict[str, str], free: list[str]) -> Iterator[dict[str, str]]:
        if not free:
            yield binding
            return
        for value in candidates[free[0]]:
            yield from complete({**binding, free[0]: value}, free[1:])

    yield from join(0, {})


def reachable_atoms(task: TaskModel) -> set[GroundAtom]:
    reachable: set[GroundAtom] = {(f.predicate, *f.args) for f in task.facts}
    actions = [s for s in task.skills if s.is_action]
    candidate_cache: dict[str, list[str]] = {}

    def objects_of(t: str) -> list[str]:
        if t not in candidate_cache:
            candidate_cache[t] = [o.name for o in task.objects_of_type(t)]
        return candidate_cache[t]

    changed = True
    while changed:
        changed = False
        by_pred: dict[str, list[GroundAtom]] = {}
        for atom in sorted(reachable):
            by_pred.setdefault(atom[0], []).append(atom)
        for skill in actions:
            candidates = {p.name: objects_of(p.type) for p in skill.params}
            adds = [c for c in skill.post if not c.negated]
            for binding in _bindings(skill, reachable, by_pred, candidates):
                for c in adds:
                    atom = (c.predicate, *(binding[a] for a in c.args))
                    if atom not in reachable:
                        reachable.add(atom)
                        changed = True
    return reachable


def unreachable_goals(task: TaskModel) -> list[tuple[Condition, str]]:
    """Goal conditions that no sequence of skills can make true, with the reason."""
    reachable = reachable_atoms(task)
    init = {(f.predicate, *f.args) for f in task.facts}
    actions = [s for s in task.skills if s.is_action]
    out: list[tuple[Condition, str]] = []
    for cond in task.goal:
        atom = (cond.predicate, *cond.args)
        if not cond.negated and atom not in reachable:
            adders = sorted(
                {
                    s.name
                    for s in actions
                    for c in s.post
                    if c.predicate == cond.predicate and not c.negated
                }
            )
            if adders:
                why = (
                    f"the skills that add '{cond.predicate}' ({', '.join(adders)}) can never "
                    "have their preconditions met for these arguments"
                )
            else:
                why = f"no skill adds '{cond.predicate}' and the world facts do not hold it"
            out.append((cond, why))
        elif cond.negated and atom in init:
            deleters = [
                s.name
                for s in actions
                for c in s.post
                if c.predicate == cond.predicate and c.negated
            ]
            if not deleters:
                out.append((cond, f"'{cond.predicate}' holds in the world and no skill removes it"))
    return out
