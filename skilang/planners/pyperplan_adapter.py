"""pyperplan, run in-process through its Python API.

pyperplan reads STRIPS with typing only, so negative preconditions and goals are compiled away
first (`skilang.planners.negation`). The compiled PDDL is parsed from strings (pyperplan's
`Parser` can read text instead of files) and grounded; then the grounded task is made
deterministic (operators sorted by name, facts renumbered as integers in sorted order: pyperplan
iterates over sets of fact strings, whose order changes with Python's per-process hash seed) and
searched, with a deadline checked at every heuristic evaluation.

Searches (`SearchMode`), the same three as Fast Downward's adapter:

- `iterated` (the default): greedy best-first search with the FF heuristic (a plan, or a proof
  that none exists), then A* with FF (not admissible, but its plans are optimal on the example
  tasks) within a budget of `improve_evaluations` heuristic evaluations; its plan replaces the
  greedy one where it is shorter. The budget counts work, not time: the same task gives the
  same plan on every machine whatever its speed or load.
- `optimal`: A* with the admissible LM-cut heuristic (a shortest plan).
- `first`: only the greedy search.

Every search is complete (they prune only states the heuristic proves to be dead ends), so
exhausting one proves the task unsolvable. A time limit (`timeout_s`) that cuts the A* phase of
`iterated` returns the greedy plan with a `SearchCut` note; one that cuts any other search is
E803.

pyperplan logs through the root logger (and `logging.info()` would install a stderr handler on
an unconfigured root logger): logging is switched off while it runs.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, ClassVar

from skilang.model import TaskModel
from skilang.pddl import PddlTask, emit_pddl, plan_from_actions
from skilang.plan import Plan
from skilang.planners.base import (
    PlanningError,
    SearchCut,
    SearchMode,
    check_timeout,
    timed_out,
    unsolvable,
)
from skilang.planners.equality import compile_equalities
from skilang.planners.negation import compile_negations, complement_names, negated_predicates

NAME = "pyperplan"

#: The A* phase's budget in `iterated` mode, in heuristic evaluations (about 1-3 s here on the
#: example tasks' size of problem; every example task needs far fewer).
IMPROVE_EVALUATIONS = 20_000


class _OutOfTime(Exception):
    pass


class _BudgetSpent(Exception):
    pass


@contextmanager
def quiet_logging() -> Iterator[None]:
    """Silences all logging (process-wide) while the block runs, without letting the
    module-level `logging.info()` install a handler on an unconfigured root logger."""
    root = logging.getLogger()
    guard = logging.NullHandler()
    root.addHandler(guard)
    previous = logging.root.manager.disable
    logging.disable(logging.CRITICAL)
    try:
        yield
    finally:
        logging.disable(previous)
        root.removeHandler(guard)


@dataclass(frozen=True)
class StripsTask:
    """A task compiled for pyperplan: the task, its PDDL, and (p, not_p) in PDDL names for
    each predicate whose negation was compiled away."""

    task: TaskModel
    pddl: PddlTask
    complements: tuple[tuple[str, str], ...]


def compile_for_pyperplan(task: TaskModel) -> StripsTask:
    """The task without comparisons, negative preconditions or goals, and its PDDL (STRIPS +
    typing)."""
    task = compile_equalities(task)
    compiled = compile_negations(task)
    pddl = emit_pddl(compiled)
    names = pddl.names.predicates
    pairs = complement_names(task, negated_predicates(task))
    return StripsTask(
        task=compiled,
        pddl=pddl,
        complements=tuple((names.pddl(p), names.pddl(np)) for p, np in pairs.items()),
    )


def _twin(fact: str, complement: dict[str, str]) -> str | None:
    """`(not_p x y)` for a ground fact `(p x y)` whose predicate was compiled away."""
    predicate, _, args = fact[1:-1].partition(" ")
    if predicate not in complement:
        return None
    return f"({complement[predicate]}{' ' if args else ''}{args})"


def _consistent_effects(
    op: Any, complement: dict[str, str], facts: set[str]
) -> tuple[set[str], set[str]]:
    """The operator's (add, delete) with every `not_p` fact set opposite to its `p`.

    Needed where a schema adds p(x) and deletes p(y) and the grounding makes x = y: p ends up
    true (adds win), but the compiled effects add and delete not_p too, so it would end up
    true as well. pyperplan has also dropped facts that are both added and required (p stays
    true then)."""
    add, delete = set(op.add_effects), set(op.del_effects)
    for fact in op.preconditions | op.add_effects | op.del_effects:
        twin = _twin(fact, complement)
        if twin is None:
            continue
        if fact in op.add_effects or (fact in op.preconditions and fact not in op.del_effects):
            add.discard(twin)  # p is true afterwards: not_p is false
            if twin in facts:
                delete.add(twin)
        elif fact in op.del_effects:
            delete.discard(twin)  # p is false afterwards: not_p is true
            if twin in facts:
                add.add(twin)
    return add, delete


class _Named(str):
    """A grounded fact's number as a string with the number's hash: pyperplan's LM-cut needs
    fact names that `str` accepts (a debug line it builds even with logging off), and its sets
    must iterate in the same order whatever the process's hash seed."""

    number: int

    def __new__(cls, number: int) -> _Named:
        named = super().__new__(cls, f"f{number}")
        named.number = number
        return named

    def __hash__(self) -> int:
        return self.number


def _named(task: Any) -> Any:
    """`task` (int facts, from `_ground`) with `_Named` facts, for LM-cut."""
    from pyperplan.task import Operator, Task

    names = {f: _Named(f) for f in task.facts}

    def rename(facts: frozenset[int] | set[int]) -> frozenset[_Named]:
        return frozenset(names[f] for f in facts)

    operators = [
        Operator(op.name, rename(op.preconditions), rename(op.add_effects), rename(op.del_effects))
        for op in task.operators
    ]
    return Task(
        task.name, set(names.values()), rename(task.initial_state), rename(task.goals), operators
    )


def _ground(strips: StripsTask) -> Any:
    """Parses and grounds the compiled PDDL, keeps complementary facts consistent, prunes
    irrelevant operators; a deterministic pyperplan Task (sorted operators, int facts)."""
    from pyperplan import grounding
    from pyperplan.pddl.parser import Parser
    from pyperplan.task import Operator, Task

    parser = Parser(None)
    parser.domInput = strips.pddl.domain
    parser.probInput = strips.pddl.problem
    domain = parser.parse_domain(read_from_file=False)
    problem = parser.parse_problem(domain, read_from_file=False)
    task = grounding.ground(problem, remove_irrelevant_operators=False)

    complement = dict(strips.complements)
    operators = []
    for op in task.operators:
        add, delete = _consistent_effects(op, complement, task.facts)
        operators.append(Operator(op.name, op.preconditions, add, delete - add))
    relevance = getattr(grounding, "_relevance_analysis", None)
    if relevance is not None:
        operators = relevance(operators, task.goals)

    index = {fact: i for i, fact in enumerate(sorted(task.facts))}

    def ids(facts: set[str] | frozenset[str]) -> frozenset[int]:
        return frozenset(index[f] for f in facts)

    operators = [
        Operator(op.name, ids(op.preconditions), ids(op.add_effects), ids(op.del_effects))
        for op in sorted(operators, key=lambda o: o.name)
    ]
    return Task(task.name, set(index.values()), ids(task.initial_state), ids(task.goals), operators)


def _bounded(
    heuristic: Any, deadline: float | None, evaluations: int | None = None
) -> Callable[[Any], float]:
    """`heuristic` that raises _OutOfTime once `deadline` (monotonic s) has passed and
    _BudgetSpent after `evaluations` calls."""
    count = 0

    def evaluate(node: Any) -> float:
        nonlocal count
        count += 1
        if evaluations is not None and count > evaluations:
            raise _BudgetSpent
        if deadline is not None and time.monotonic() > deadline:
            raise _OutOfTime
        return heuristic(node)

    return evaluate


@dataclass(frozen=True)
class Pyperplan:
    """The pyperplan adapter. `search`: see `SearchMode` and the module's docstring;
    `improve_evaluations`: the A* phase's budget in `iterated` mode. The entry point
    `pyperplan` of the group `skilang.planners`."""

    description: ClassVar[str] = (
        "pyperplan, in-process (STRIPS: negations and comparisons compiled away)"
    )
    search: SearchMode = "iterated"
    improve_evaluations: int = IMPROVE_EVALUATIONS
    name: str = NAME

    def prepare(self) -> None:
        """pyperplan runs in-process: nothing to start ahead of time."""
        return None

    def solve(
        self,
        task: TaskModel,
        pddl: PddlTask | None = None,
        *,
        timeout_s: float | None = None,
        prepared: object = None,
        notes: list[SearchCut] | None = None,
    ) -> Plan:
        """A plan for `task`; PlanningError E802 when pyperplan proves there is none, E803 when
        it fails or `timeout_s` seconds (None: no limit) pass before it has a plan. `pddl` is
        not used: pyperplan gets its own STRIPS compilation."""
        check_timeout(timeout_s)
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        strips = compile_for_pyperplan(task)
        with quiet_logging():
            try:
                solution = self._run(strips, deadline, timeout_s, notes)
            except _OutOfTime:
                raise timed_out("pyperplan", timeout_s) from None
            except PlanningError:
                raise
            except Exception as err:  # pyperplan's parser and grounding raise plain exceptions
                raise PlanningError(
                    "E803", f"pyperplan failed: {type(err).__name__}: {err}"
                ) from err
        if solution is None:
            raise unsolvable(task, "pyperplan")
        actions = [(name, args) for name, *args in (op.name.strip("()").split() for op in solution)]
        return plan_from_actions(actions, task, strips.pddl, self.name)

    def _run(
        self,
        strips: StripsTask,
        deadline: float | None,
        timeout_s: float | None,
        notes: list[SearchCut] | None,
    ) -> list[Any] | None:
        from pyperplan import search

        grounded = _ground(strips)
        if deadline is not None and time.monotonic() > deadline:
            raise _OutOfTime
        if self.search == "optimal":
            from pyperplan.heuristics.lm_cut import LmCutHeuristic

            named = _named(grounded)
            return search.astar_search(named, _bounded(LmCutHeuristic(named), deadline))
        from pyperplan.heuristics.relaxation import hFFHeuristic

        heuristic = hFFHeuristic(grounded)
        first = search.greedy_best_first_search(grounded, _bounded(heuristic, deadline))
        if first is None or self.search == "first" or len(first) <= 1:
            return first
        try:
            better = search.astar_search(
                grounded, _bounded(heuristic, deadline, self.improve_evaluations)
            )
        except _BudgetSpent:
            return first
        except _OutOfTime:
            if notes is not None:
                notes.append(
                    SearchCut(NAME, timeout_s or 0.0, "A* with FF (phase 2 of 2)", len(first))
                )
            return first
        return better if better is not None and len(better) < len(first) else first
