"""The registry of installed skill implementations.

A task file never names Python code: a skill's implementation is found by the skill's name
among the entry points of the group `skilang.skills` of the installed distributions
(`go_to_linear = "my_robot.skills:GoToLinear"` in a `pyproject.toml`). A program that embeds
skilang may also `register` classes directly; those take precedence over entry points.

Looking an implementation up imports it (lazily, on first use); `has_implementation` and
`registered` never import implementation code. This module imports nothing heavy either (no
py_trees): the classes are checked when a tree is built (`skilang.bt.pytrees_builder`).
"""

from __future__ import annotations

from functools import cache
from importlib.metadata import EntryPoint, entry_points

GROUP = "skilang.skills"

_programmatic: dict[str, type] = {}


class MissingImplementation(LookupError):
    """No implementation is registered for a skill."""

    def __init__(self, skill: str) -> None:
        self.skill = skill
        super().__init__(
            f"no implementation is installed for skill '{skill}': register one as an entry "
            f"point '{skill} = \"module:Class\"' in the group '{GROUP}' (or call "
            f"skilang.registry.register('{skill}', cls) when embedding skilang), or run the tree "
            "in symbolic mode"
        )


class ConflictingImplementations(LookupError):
    """Several installed distributions register different implementations for one skill."""

    def __init__(self, skill: str, values: list[str]) -> None:
        self.skill = skill
        self.values = values
        super().__init__(
            f"skill '{skill}' has several implementations in the entry-point group '{GROUP}': "
            f"{', '.join(values)}; uninstall all but one, or register one explicitly"
        )


@cache
def _entry_points() -> dict[str, tuple[EntryPoint, ...]]:
    """Installed entry points of the group by name (read once; see `refresh`)."""
    found: dict[str, list[EntryPoint]] = {}
    for ep in entry_points(group=GROUP):
        group = found.setdefault(ep.name, [])
        if all(other.value != ep.value for other in group):
            group.append(ep)
    return {name: tuple(sorted(eps, key=lambda e: e.value)) for name, eps in found.items()}


@cache
def _loaded(name: str, value: str) -> type:
    ep = next(e for e in _entry_points()[name] if e.value == value)
    obj = ep.load()
    if not isinstance(obj, type):
        raise TypeError(f"the entry point '{name} = {value}' in the group '{GROUP}' is not a class")
    return obj


def refresh() -> None:
    """Forgets the cached entry points (after installing or removing distributions)."""
    _entry_points.cache_clear()
    _loaded.cache_clear()


def register(name: str, cls: type) -> None:
    """Registers `cls` as the implementation of skill `name` in this process.

    It takes precedence over any installed entry point of that name; registering again
    replaces the previous class.
    """
    if not isinstance(cls, type):
        raise TypeError(f"the implementation of skill '{name}' must be a class, got {cls!r}")
    _programmatic[name] = cls


def unregister(name: str) -> None:
    """Removes a class registered with `register` (entry points are not affected)."""
    _programmatic.pop(name, None)


def has_implementation(name: str) -> bool:
    """Whether skill `name` has an implementation (imports no implementation code)."""
    return name in _programmatic or name in _entry_points()


def registered() -> dict[str, str]:
    """Skill name -> `module:Class` of every known implementation, sorted by skill name.

    A skill with conflicting entry points lists them joined by ` | `.
    """
    out = {name: " | ".join(ep.value for ep in eps) for name, eps in _entry_points().items()}
    for name, cls in _programmatic.items():
        out[name] = f"{cls.__module__}:{cls.__qualname__}"
    return dict(sorted(out.items()))


def implementation(name: str) -> type:
    """The class implementing skill `name`, imported on first use.

    Raises:
        MissingImplementation: nothing is registered under `name`.
        ConflictingImplementations: several distributions register different classes.
        TypeError: the entry point does not name a class.
    """
    if name in _programmatic:
        return _programmatic[name]
    eps = _entry_points().get(name)
    if not eps:
        raise MissingImplementation(name)
    if len(eps) > 1:
        raise ConflictingImplementations(name, [ep.value for ep in eps])
    return _loaded(name, eps[0].value)
