"""pyperplan, run in-process through its Python API.

pyperplan reads STRIPS with typing only, so negative preconditions and goals are compiled away
first (`skilang.planners.negation`). The compiled PDDL is parsed from strings (pyperplan's
`Parser` can read text instead of files) and grounded; then the grounded task is made
deterministic (operators sorted by name, facts renumbered as integers in sorted order: pyperplan
iterates over sets of fact strings, whose order changes with Python's per-process hash seed) and
searched, with a deadline checked at every heuristic evaluation.

Search, in the default `auto` mode: A* with the FF heuristic (not admissible, but its plans are
optimal on the example tasks) within a budget, then greedy best-first search with FF for the rest
of the time limit. Both are complete (they prune only states FF proves to be dead ends), so
exhausting either one proves the task unsolvable.

pyperplan logs through the root logger (and `logging.info()` would install a stderr handler on
an unconfigured root logger): logging is switched off while it runs.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from skilang.model import TaskModel
from skilang.pddl import PddlTask, emit_pddl, plan_from_actions
from skilang.plan import Plan
from skilang.planners.base import (
    DEFAULT_TIMEOUT_S,
    PlanningError,
    SearchMode,
    timed_out,
    unsolvable,
)
from skilang.planners.negation import compile_negations, complement_names, negated_predicates

NAME = "pyperplan"


class _OutOfTime(Exception):
    pass


class _PhaseOver(Exception):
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
    """The task without negative preconditions or goals, and its PDDL (STRIPS + typing)."""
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


def _bounded(heuristic: Any, phase_end: float, deadline: float) -> Callable[[Any], float]:
    """`heuristic` that raises once the phase or the whole time limit is over."""

    def evaluate(node: Any) -> float:
        now = time.monotonic()
        if now > deadline:
            raise _OutOfTime
        if now > phase_end:
            raise _PhaseOver
        return heuristic(node)

    return evaluate


@dataclass(frozen=True)
class Pyperplan:
    """The pyperplan adapter. `search`: see `SearchMode`; `quality_budget_s`: the most the A*
    phase may take in `auto` mode (at most half the time limit)."""

    search: SearchMode = "auto"
    quality_budget_s: float = 5.0
    name: str = NAME

    def prepare(self) -> None:
        """pyperplan runs in-process: nothing to start ahead of time."""
        return None

    def solve(
        self,
        task: TaskModel,
        pddl: PddlTask | None = None,
        *,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        prepared: object = None,
    ) -> Plan:
        """A plan for `task`; PlanningError E802 when pyperplan proves there is none, E803 when
        it fails or runs out of `timeout_s` seconds. `pddl` is not used: pyperplan gets its own
        STRIPS compilation."""
        deadline = time.monotonic() + timeout_s
        strips = compile_for_pyperplan(task)
        with quiet_logging():
            try:
                solution = self._run(strips, deadline)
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

    def _run(self, strips: StripsTask, deadline: float) -> list[Any] | None:
        from pyperplan import search
        from pyperplan.heuristics.relaxation import hFFHeuristic

        grounded = _ground(strips)
        if time.monotonic() > deadline:
            raise _OutOfTime
        heuristic = hFFHeuristic(grounded)
        if self.search in ("auto", "quality"):
            phase_end = deadline
            if self.search == "auto":
                phase_end = time.monotonic() + min(
                    self.quality_budget_s, (deadline - time.monotonic()) / 2
                )
            try:
                return search.astar_search(grounded, _bounded(heuristic, phase_end, deadline))
            except _PhaseOver:
                if self.search == "quality":
                    raise _OutOfTime from None
        return search.greedy_best_first_search(grounded, _bounded(heuristic, deadline, deadline))
