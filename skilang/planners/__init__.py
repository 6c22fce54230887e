"""Planner adapters: Fast Downward (the default) and pyperplan.

    planner = get_planner("fast-downward")
    plan = planner.solve(task, emit_pddl(task), timeout_s=30)   # raises PlanningError

Each adapter module is imported only when its planner is asked for.
"""

from __future__ import annotations

from typing import Any

from skilang.planners.base import (
    DEFAULT_TIMEOUT_S,
    Planner,
    PlanningError,
    SearchMode,
)

DEFAULT_PLANNER = "fast-downward"
#: The planner names `get_planner` knows, the default first.
PLANNERS: tuple[str, ...] = ("fast-downward", "pyperplan")

__all__ = [
    "DEFAULT_PLANNER",
    "DEFAULT_TIMEOUT_S",
    "PLANNERS",
    "Planner",
    "PlanningError",
    "SearchMode",
    "get_planner",
]


def get_planner(name: str = DEFAULT_PLANNER, **options: Any) -> Planner:
    """The adapter for planner `name` (one of PLANNERS); `options` go to its constructor
    (`search`, `quality_budget_s`). ValueError for an unknown name."""
    if name == "fast-downward":
        from skilang.planners.fast_downward import FastDownward

        return FastDownward(**options)
    if name == "pyperplan":
        from skilang.planners.pyperplan_adapter import Pyperplan

        return Pyperplan(**options)
    raise ValueError(f"unknown planner {name!r}: choose one of {', '.join(PLANNERS)}")
