"""Planner adapters: Fast Downward (the default) and pyperplan, and those of other installed
packages: the plug-in family `skilang.planners` (skilang/plugins.py).

    planner = get_planner("fast-downward", search="optimal")
    plan = planner.solve(task, emit_pddl(task), timeout_s=30)   # raises PlanningError

Each entry point names an adapter class (a callable taking the adapter's options, `search`
among them, and making a `Planner`). `PLANNERS` is the one list of planner names, the default
first: `skilang compile --planner` takes its choices from it and tests/test_planners.py checks
that docs/planning.md lists skilang's own. Names come from package metadata; an adapter's module
is imported only when its planner is asked for.
"""

from __future__ import annotations

from typing import Any

from skilang.planners.base import (
    SEARCH_MODES,
    Planner,
    PlanningError,
    SearchCut,
    SearchMode,
    check_timeout,
)
from skilang.plugins import PLANNER_PLUGINS, NameList, PluginError, PluginFamily, UnknownPlugin

#: The planner adapters, by name.
FAMILY: PluginFamily[Any] = PLANNER_PLUGINS

assert FAMILY.default is not None
#: The planner `skilang compile` uses unless told otherwise (declared with its family).
DEFAULT_PLANNER: str = FAMILY.default


def _names() -> tuple[str, ...]:
    installed = FAMILY.names()
    first = (DEFAULT_PLANNER,) if DEFAULT_PLANNER in installed else ()
    return (*first, *(n for n in installed if n != DEFAULT_PLANNER))


#: The planner names `get_planner` knows, the default first, then the others sorted (computed
#: on use, so that installed plug-ins show).
PLANNERS = NameList(_names)

__all__ = [
    "DEFAULT_PLANNER",
    "FAMILY",
    "PLANNERS",
    "SEARCH_MODES",
    "Planner",
    "PlanningError",
    "SearchCut",
    "SearchMode",
    "check_timeout",
    "describe",
    "get_planner",
]


def _adapter(name: str) -> Any:
    """The adapter class of planner `name`. ValueError when it is unknown or cannot be loaded."""
    try:
        return FAMILY.load(name)
    except UnknownPlugin:
        raise ValueError(f"unknown planner {name!r}: choose one of {', '.join(PLANNERS)}") from None
    except PluginError as exc:
        raise ValueError(str(exc)) from exc


def describe(name: str) -> str:
    """What planner `name` is, in words (for help texts): its adapter's `description`, else the
    first line of its docstring. Imports the adapter."""
    adapter = _adapter(name)
    text = getattr(adapter, "description", None) or (adapter.__doc__ or "").strip()
    return str(text).splitlines()[0] if text else name


def get_planner(name: str = DEFAULT_PLANNER, **options: Any) -> Planner:
    """The adapter for planner `name` (one of PLANNERS); `options` go to its constructor
    (`search`: one of SEARCH_MODES). ValueError for an unknown name or search, or a planner
    plug-in that cannot be loaded."""
    search = options.get("search")
    adapter_class = _adapter(name)
    if search is not None and search not in SEARCH_MODES:
        raise ValueError(f"unknown search {search!r}: choose one of {', '.join(SEARCH_MODES)}")
    adapter: Planner = adapter_class(**options)
    return adapter
