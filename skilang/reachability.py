"""Relaxed reachability: which ground atoms can ever hold, ignoring delete effects and
negative preconditions. A goal atom outside that set can never be reached, whatever the plan;
the check is cheap and explains *why* a goal is hopeless before the planner is asked.

The fixpoint is computed with a work list (semi-naive evaluation): every atom is taken from
the list once, and only the bindings of the skills' preconditions that use it are joined, each
join step a hash lookup on the arguments already bound. The cost is linear in the facts plus
the ground atoms and bindings found, not in (rounds x atoms) or (atoms x atoms) as a naive
re-join of every round would be. It stops as soon as every goal atom is reached.

Each skill is prepared once: its arguments become numbered *slots* (its parameters, then the
constants its conditions name), and for each positive precondition the join that a new atom
of it starts (which arguments each step binds, which it looks up, in which table) is known
before the search. That join is then compiled into one small Python function (`_compile`),
its slots local variables: no binding is copied, no pattern is interpreted per atom. The
generated source holds only generated names and numbers; every value it uses (names,
candidate sets, tables) is passed in its namespace.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from operator import itemgetter
from typing import Any

from skilang.model import Condition, SkillDef, TaskModel

GroundAtom = tuple[str, ...]
Binding = dict[str, str]
#: the values of an action's slots: parameters (None while unbound), then its constants
Slots = list[Any]
#: how a precondition meets an atom: (position in the atom, slot, the slot's allowed values,
#: or None when the slot is bound before: the value must equal it)
Pattern = tuple[tuple[int, int, "set[str] | None"], ...]


@dataclass
class _Step:
    """One precondition of a join plan: its predicate, the argument positions already bound
    when it is reached (by an earlier step or because they hold constants) with the slots
    that hold their values, and the pattern of the others."""

    predicate: str
    positions: tuple[int, ...]  # none: nothing bound, every atom of the predicate matches
    key: tuple[int, ...]  # the slots whose values are looked up at `positions`
    pattern: Pattern


@dataclass
class _Action:
    """A skill prepared for the fixpoint: its parameters' candidate objects, its positive
    preconditions, and for each of them the pattern that meets a new atom and the join plan
    of the others."""

    skill: SkillDef
    candidates: dict[str, set[str]]
    ordered: dict[str, list[str]]  # the candidates in declaration order, for enumeration
    positives: list[Condition]
    comparisons: list[Condition]
    adds: list[Condition]
    slot: dict[str, int]  # argument name -> slot
    template: Slots  # the slots before any binding: parameters None, constants filled
    triggers: list[Pattern] = field(default_factory=list)
    plans: list[list[_Step]] = field(default_factory=list)
    #: no comparisons and every parameter in a positive precondition: a full join binds them
    #: all, so `_complete` would yield the join's binding unchanged
    direct: bool = False

    def is_param(self, name: str) -> bool:
        return name in self.candidates

    def binding(self, slots: Slots) -> Binding:
        """The parameters a join bound, by name (for `_complete`)."""
        return {
            p.name: slots[self.slot[p.name]]
            for p in self.skill.params
            if slots[self.slot[p.name]] is not None
        }


def _pattern(action: _Action, cond: Condition, bound: set[str]) -> Pattern:
    """How `cond` meets an atom once the arguments in `bound` (and the constants) are bound:
    the first occurrence of every other parameter binds it, later ones compare."""
    out: list[tuple[int, int, set[str] | None]] = []
    fresh: set[str] = set()
    for pos, a in enumerate(cond.args, 1):
        if not action.is_param(a) or a in bound or a in fresh:
            out.append((pos, action.slot[a], None))
        else:
            fresh.add(a)
            out.append((pos, action.slot[a], action.candidates[a]))
    return tuple(out)


def _plan(action: _Action, first: int | None) -> list[_Step]:
    """A join order for the positive preconditions once `first` (if any) is bound: greedily
    the one with the most arguments already bound, so each step is a selective lookup."""
    bound_vars: set[str] = set()
    if first is not None:
        bound_vars.update(a for a in action.positives[first].args if action.is_param(a))
    rest = [c for i, c in enumerate(action.positives) if i != first]
    steps: list[_Step] = []
    while rest:

        def score(c: Condition) -> tuple[int, int]:
            known = sum(1 for a in c.args if a in bound_vars or not action.is_param(a))
            return (known, -len(c.args))

        best = max(rest, key=score)
        rest.remove(best)
        positions = tuple(
            i for i, a in enumerate(best.args) if a in bound_vars or not action.is_param(a)
        )
        # the bound positions are checked by the lookup: the pattern has only the others
        pattern = tuple(
            (pos, slot, allowed)
            for pos, slot, allowed in _pattern(action, best, bound_vars)
            if pos - 1 not in positions
        )
        key = tuple(action.slot[best.args[p]] for p in positions)
        steps.append(_Step(best.predicate, positions, key, pattern))
        bound_vars.update(a for a in best.args if action.is_param(a))
    return steps


class _Index:
    """The reachable atoms, by predicate and by the values at given argument positions (the
    tables every join plan looks in, declared before the first atom is added)."""

    def __init__(self) -> None:
        self.atoms: set[GroundAtom] = set()
        self.by_pred: dict[str, list[GroundAtom]] = {}
        # (predicate, positions) -> values at those positions -> atoms
        self.lookups: dict[tuple[str, tuple[int, ...]], dict[Any, list[GroundAtom]]] = {}
        #: predicate -> (the key of an atom: its value at one position, a tuple at several;
        #: its table)
        self.keys_by_pred: dict[
            str, list[tuple[Callable[[GroundAtom], Any], dict[Any, list[GroundAtom]]]]
        ] = {}

    def declare(self, predicate: str, positions: tuple[int, ...]) -> None:
        """Keeps the atoms of `predicate` (all of them: no `positions`) or a table of them by
        their values at `positions`; atoms no join looks for are not indexed."""
        if not positions:
            self.by_pred.setdefault(predicate, [])
        elif (predicate, positions) not in self.lookups:
            table: dict[Any, list[GroundAtom]] = {}
            self.lookups[(predicate, positions)] = table
            key = itemgetter(*[1 + p for p in positions])
            self.keys_by_pred.setdefault(predicate, []).append((key, table))

    def add(self, new: list[GroundAtom]) -> None:
        """Indexes atoms that were not reached before."""
        by_pred = self.by_pred
        keys_by_pred = self.keys_by_pred
        for atom in new:
            predicate = atom[0]
            atoms = by_pred.get(predicate)
            if atoms is not None:
                atoms.append(atom)
            for key, table in keys_by_pred.get(predicate, ()):
                k = key(atom)
                same = table.get(k)
                if same is None:
                    table[k] = [atom]
                else:
                    same.append(atom)


def _value(binding: Binding, arg: str) -> str:
    """A bound parameter's object, or the argument itself when it is a constant."""
    return binding.get(arg, arg)


def _holds(c: Condition, binding: Binding) -> bool:
    return (_value(binding, c.args[0]) == _value(binding, c.args[1])) != c.negated


def _complete(action: _Action, binding: Binding) -> Iterator[Binding]:
    """The bindings of the parameters no positive precondition bound, under which every
    comparison holds. Parameters an effect names are enumerated; for the others one
    satisfying value is enough (they change no atom the fixpoint adds)."""
    binding = dict(binding)
    changed = True
    while changed:  # `x == y` with one side known binds the other without enumerating
        changed = False
        for c in action.comparisons:
            if c.negated:
                continue
            left, right = c.args
            for a, b in ((left, right), (right, left)):
                if (
                    action.is_param(b)
                    and b not in binding
                    and (a in binding or not action.is_param(a))
                ):
                    value = _value(binding, a)
                    if value not in action.candidates[b]:
                        return
                    binding[b] = value
                    changed = True
    free = [p.name for p in action.skill.params if p.name not in binding]
    named = {a for c in action.adds for a in c.args}
    enumerated = [p for p in free if p in named]
    existential = [p for p in free if p not in named]

    def exists(b: Binding, rest: list[str]) -> bool:
        if not rest:
            return all(_holds(c, b) for c in action.comparisons)
        return any(exists({**b, rest[0]: v}, rest[1:]) for v in action.ordered[rest[0]])

    def enumerate_(b: Binding, rest: list[str]) -> Iterator[Binding]:
        if not rest:
            if exists(b, existential):
                yield b
            return
        for v in action.ordered[rest[0]]:
            yield from enumerate_({**b, rest[0]: v}, rest[1:])

    yield from enumerate_(binding, enumerated)


def _members(task: TaskModel) -> Callable[[str], tuple[set[str], list[str]]]:
    """`members(t)`: the objects of type `t` or a subtype (a set, and a list in declaration
    order), each type's computed once by a walk down the hierarchy: linear in types plus
    objects, however deep the hierarchy."""
    children: dict[str, list[str]] = {}
    for t in task.types:
        if t.parent is not None:
            children.setdefault(t.parent, []).append(t.name)
    memo: dict[str, tuple[set[str], list[str]]] = {}

    def members(t: str) -> tuple[set[str], list[str]]:
        if t not in memo:
            types, stack = {t}, [t]
            while stack:
                for c in children.get(stack.pop(), ()):
                    if c not in types:
                        types.add(c)
                        stack.append(c)
            ordered = [o.name for o in task.objects if o.type in types]
            memo[t] = (set(ordered), ordered)
        return memo[t]

    return members


def _actions(task: TaskModel) -> list[_Action]:
    members = _members(task)
    out = []
    for s in task.skills:
        if not s.is_action:
            continue
        slot = {p.name: i for i, p in enumerate(s.params)}
        template: Slots = [None] * len(slot)
        for c in (*s.pre, *s.post):
            for a in c.args:
                if a not in slot:  # a constant: its slot holds it from the start
                    slot[a] = len(template)
                    template.append(a)
        action = _Action(
            skill=s,
            candidates={p.name: members(p.type)[0] for p in s.params},
            ordered={p.name: members(p.type)[1] for p in s.params},
            positives=[c for c in s.pre if not c.negated and not c.is_equality],
            comparisons=[c for c in s.pre if c.is_equality],
            adds=[c for c in s.post if not c.negated and not c.is_equality],
            slot=slot,
            template=template,
        )
        action.triggers = [_pattern(action, c, set()) for c in action.positives]
        action.plans = [_plan(action, i) for i in range(len(action.positives))]
        in_positives = {a for c in action.positives for a in c.args}
        action.direct = not action.comparisons and all(p.name in in_positives for p in s.params)
        out.append(action)
    return out


def _compile(
    action: _Action,
    first: int | None,
    index: _Index,
    found: list[GroundAtom],
    complete: Callable[[Slots], None],
) -> Callable[[GroundAtom], None]:
    """The join that an atom of the action's positive precondition `first` starts (None: the
    join of all of them, for an action without positive preconditions: called with `()`), as
    one function of the atom. It binds the slots to local variables (`v<slot>`; constants are
    `k<slot>`), walks the plan's lookups (`t<step>`) in nested loops, and for each complete
    binding adds the action's effects that are new to `index.atoms` and to `found`
    (`complete` does it for an action whose join leaves parameters or comparisons open)."""
    params = len(action.skill.params)
    env: dict[str, Any] = {
        "atoms": index.atoms,
        "atoms_add": index.atoms.add,
        "found_append": found.append,
        "complete": complete,
    }
    for slot, value in enumerate(action.template):
        if slot >= params:
            env[f"k{slot}"] = value
    bound: set[int] = set()

    def ref(slot: int) -> str:
        return f"v{slot}" if slot < params else f"k{slot}"

    lines = ["def trigger(a0):"]
    indent = "    "

    def unify(pattern: Pattern, atom: str, fail: str) -> None:
        for pos, slot, allowed in pattern:
            if allowed is None:
                lines.append(f"{indent}if {atom}[{pos}] != {ref(slot)}: {fail}")
            else:
                env[f"c{slot}"] = allowed
                lines.append(f"{indent}v{slot} = {atom}[{pos}]")
                lines.append(f"{indent}if v{slot} not in c{slot}: {fail}")
                bound.add(slot)

    steps: list[_Step] = []  # without positive preconditions there is nothing to join
    if first is not None:
        unify(action.triggers[first], "a0", "return")
        steps = action.plans[first]
    for j, step in enumerate(steps, 1):
        if step.positions:
            env[f"t{j}"] = index.lookups[(step.predicate, step.positions)]
            keys = [ref(k) for k in step.key]
            key = keys[0] if len(keys) == 1 else f"({', '.join(keys)})"
            lines.append(f"{indent}for a{j} in t{j}.get({key}, ()):")
        else:
            env[f"t{j}"] = index.by_pred[step.predicate]
            lines.append(f"{indent}for a{j} in t{j}:")
        indent += "    "
        unify(step.pattern, f"a{j}", "continue")
    if action.direct:
        if not action.adds:
            lines.append(f"{indent}pass")  # deletes only: nothing to add
        for e, c in enumerate(action.adds):
            env[f"p{e}"] = c.predicate
            args = "".join(f", {ref(action.slot[a])}" for a in c.args)
            lines.append(
                f"{indent}atom = (p{e}{args},)" if not c.args else f"{indent}atom = (p{e}{args})"
            )
            lines.append(f"{indent}if atom not in atoms:")
            lines.append(f"{indent}    atoms_add(atom)")
            lines.append(f"{indent}    found_append(atom)")
    else:
        slots = [
            ref(s) if s >= params or s in bound else "None" for s in range(len(action.template))
        ]
        lines.append(f"{indent}complete([{', '.join(slots)}])")
    lines.append("    return")
    code = compile("\n".join(lines), f"<reachability of skill {action.skill.name}>", "exec")
    exec(code, env)
    trigger: Callable[[GroundAtom], None] = env["trigger"]
    return trigger


def reachable_atoms(task: TaskModel, stop_at: set[GroundAtom] | None = None) -> set[GroundAtom]:
    """Every ground atom that holds after some sequence of skills, deletes ignored; with
    `stop_at`, it may stop early once all of those atoms are reached (the set is then partial)."""
    index = _Index()
    atoms = index.atoms
    queue: deque[GroundAtom] = deque()
    #: predicate -> the joins that an atom of it starts
    triggers: dict[str, list[Callable[[GroundAtom], None]]] = {}
    missing = set(stop_at) if stop_at is not None else None

    def reach(new: list[GroundAtom]) -> bool:
        """Indexes new atoms and queues those that meet a precondition; True when every atom
        of `stop_at` is now reached."""
        index.add(new)
        queue.extend([atom for atom in new if atom[0] in triggers])
        if missing is None:
            return False
        if missing:
            missing.difference_update(new)
        return not missing

    def completer(action: _Action, found: list[GroundAtom]) -> Callable[[Slots], None]:
        """What a join of `action` that leaves parameters or comparisons open does with the
        slots it bound: adds the atoms of the effects under every completion."""
        adds = action.adds

        def complete(slots: Slots) -> None:
            for full in _complete(action, action.binding(slots)):
                get = full.get
                for c in adds:
                    atom = (c.predicate, *[get(a, a) for a in c.args])  # `_value` of each
                    if atom not in atoms:
                        atoms.add(atom)
                        found.append(atom)

        return complete

    initial = list(dict.fromkeys((f.predicate, *f.args) for f in task.facts))
    atoms.update(initial)
    if missing is not None and not missing.difference(atoms):
        return atoms
    actions = _actions(task)
    for action in actions:  # the tables the joins look in, filled as atoms are added
        for steps in action.plans:
            for step in steps:
                index.declare(step.predicate, step.positions)
    found: list[GroundAtom] = []
    for action in actions:
        complete = completer(action, found)
        for i, c in enumerate(action.positives):
            triggers.setdefault(c.predicate, []).append(_compile(action, i, index, found, complete))
        if not action.positives:  # always applicable: fires once, whatever holds
            _compile(action, None, index, found, complete)(())
    if reach(initial) or reach(found):
        return atoms
    while queue:
        atom = queue.popleft()
        found.clear()
        for trigger in triggers[atom[0]]:
            trigger(atom)
        # indexed only now, so that no lookup list grows while a join walks it
        if found and reach(found):
            break
    return atoms


def unreachable_goals(task: TaskModel) -> list[tuple[Condition, str]]:
    """Goal conditions that no sequence of skills can make true, with the reason: for a goal
    some skill adds, the precondition of that skill that can never hold, and why (followed
    down to a fact nothing states, `_Explainer`)."""
    wanted = {(c.predicate, *c.args) for c in task.goal if not c.negated}
    reachable = reachable_atoms(task, stop_at=wanted)
    negated = {(c.predicate, *c.args) for c in task.goal if c.negated}
    init = {a for f in task.facts if (a := (f.predicate, *f.args)) in negated} if negated else set()
    actions = [s for s in task.skills if s.is_action]
    out: list[tuple[Condition, str]] = []
    explainer: _Explainer | None = None
    for cond in task.goal:
        atom = (cond.predicate, *cond.args)
        if not cond.negated and atom not in reachable:
            # an unreached goal means the fixpoint ran to its end: `reachable` is complete
            explainer = explainer or _Explainer(task, reachable)
            out.append((cond, explainer.goal(cond)))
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


@dataclass(frozen=True)
class _Pattern:
    """An atom a skill needs, its arguments bound where the atom it would add fixes them:
    `values[i]` is the object, or None for a parameter left free (any object of
    `types[i]`), shown as `?name`."""

    predicate: str
    values: tuple[str | None, ...]
    names: tuple[str, ...]
    types: tuple[str | None, ...]

    def text(self) -> str:
        return f"{self.predicate}({', '.join(self.names)})"


#: How many skills deep an explanation follows a precondition that can never hold.
_EXPLAIN_DEPTH = 3


class _Explainer:
    """Why an unreachable atom can never hold, in words, from the complete set of reachable
    atoms: the skills that would add it, the first precondition of each that no reachable
    atom matches, and, while one skill is the only way, why that precondition never holds.
    Only an explanation: where no single precondition is to blame (they hold one by one,
    never together) it says so instead."""

    def __init__(self, task: TaskModel, reachable: set[GroundAtom]) -> None:
        self.members = _members(task)
        self.actions = [s for s in task.skills if s.is_action]
        self.by_predicate: dict[str, list[GroundAtom]] = {}
        for atom in reachable:
            self.by_predicate.setdefault(atom[0], []).append(atom)

    def goal(self, cond: Condition) -> str:
        """The reason goal `cond` (positive, unreachable) can never hold."""
        pattern = _Pattern(
            cond.predicate, tuple(cond.args), tuple(cond.args), (None,) * len(cond.args)
        )
        if not self._adds(cond.predicate):
            return f"no skill adds '{cond.predicate}' and the world facts do not hold it"
        return self._producers(pattern, _EXPLAIN_DEPTH, frozenset())

    def _adds(self, predicate: str) -> bool:
        return any(c.predicate == predicate and not c.negated for s in self.actions for c in s.post)

    def _never(self, pattern: _Pattern, depth: int, seen: frozenset[_Pattern]) -> str:
        """What follows "`pattern`, which ...": why no world fact and no skill makes it hold."""
        if not self._adds(pattern.predicate):
            return "no world fact states and no skill adds"
        if depth <= 0 or pattern in seen:
            return "can never hold"
        return "can never hold: no world fact states it, and " + self._producers(
            pattern, depth, seen
        )

    def _producers(self, pattern: _Pattern, depth: int, seen: frozenset[_Pattern]) -> str:
        """The skills that would add `pattern`, each with the precondition that blocks it."""
        producers = self._bindings(pattern)
        if not producers:
            return f"no skill adds '{pattern.predicate}' for these arguments"
        seen = seen | {pattern}
        single = len(producers) == 1
        clauses = []
        for skill, binding in producers:
            blocker = self._blocker(skill, binding)
            if blocker is None:
                clauses.append(
                    f"{skill.name} never has its preconditions met together for these arguments"
                )
            elif isinstance(blocker, str):
                clauses.append(f"{skill.name} needs '{blocker}', which is false here")
            else:
                # one skill: follow its blocker down; several: one level each, kept short
                why = self._never(blocker, depth - 1 if single else 0, seen)
                clauses.append(f"{skill.name} needs '{blocker.text()}', which {why}")
        if single:
            return f"{clauses[0].replace(' needs', ', the skill that adds it, needs', 1)}"
        return "none of the skills that add it can apply: " + "; ".join(clauses)

    def _bindings(self, pattern: _Pattern) -> list[tuple[SkillDef, Binding]]:
        """Per skill, the first of its effects that would add `pattern`, as the binding of
        the skill's parameters it fixes (a parameter whose object is not of its type, or is
        bound twice to different objects, rules the effect out)."""
        out: list[tuple[SkillDef, Binding]] = []
        for skill in self.actions:
            types = {p.name: p.type for p in skill.params}
            for c in skill.post:
                if c.negated or c.predicate != pattern.predicate:
                    continue
                if len(c.args) != len(pattern.values):
                    continue
                binding: Binding = {}
                ok = True
                for arg, value in zip(c.args, pattern.values, strict=True):
                    if arg not in types:  # a constant of the skill
                        ok = value is None or value == arg
                    elif value is not None:
                        ok = value in self.members(types[arg])[0] and (
                            binding.setdefault(arg, value) == value
                        )
                    if not ok:
                        break
                if ok:
                    out.append((skill, binding))
                    break
        return out

    def _blocker(self, skill: SkillDef, binding: Binding) -> _Pattern | str | None:
        """The first precondition of `skill` under `binding` that no reachable atom matches
        (a pattern), or a comparison of bound arguments that is false (its text); None when
        each holds on its own. Negative preconditions are ignored, as the fixpoint ignores
        them."""
        types = {p.name: p.type for p in skill.params}
        # a parameter whose type has one object is that object (the task's one arm)
        binding = dict(binding)
        for name, type_name in types.items():
            only = self.members(type_name)[1]
            if name not in binding and len(only) == 1:
                binding[name] = only[0]
        for c in skill.pre:
            if c.is_equality:
                left, right = (binding.get(a, a) if a in types else a for a in c.args)
                known = all(a not in types or a in binding for a in c.args)
                if known and (left == right) == c.negated:
                    return Condition(
                        predicate=c.predicate, args=[left, right], negated=c.negated
                    ).text()
                continue
            if c.negated:
                continue
            values = tuple(binding.get(a) if a in types else a for a in c.args)
            pattern = _Pattern(
                c.predicate,
                values,
                tuple(v if v is not None else f"?{a}" for a, v in zip(c.args, values, strict=True)),
                tuple(types[a] if v is None else None for a, v in zip(c.args, values, strict=True)),
            )
            if not self._holds(pattern):
                return pattern
        return None

    def _holds(self, pattern: _Pattern) -> bool:
        """Whether a reachable atom matches `pattern` (a free argument: any object of its
        type; a parameter free twice is not required to match the same object, so this may
        say yes where it is no, never the other way)."""
        for atom in self.by_predicate.get(pattern.predicate, ()):
            if len(atom) - 1 != len(pattern.values):
                continue
            if all(
                (obj == value) if value is not None else (t is None or obj in self.members(t)[0])
                for obj, value, t in zip(atom[1:], pattern.values, pattern.types, strict=True)
            ):
                return True
        return False
