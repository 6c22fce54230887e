"""The registry of installed skill implementations: the plug-in family `skilang.skills`
(skilang/plugins.py, which states the conflict rule every family follows).

A task file never names Python code: a skill's implementation is found by the skill's name
among the entry points of the group `skilang.skills` of the installed distributions
(`go_to_linear = "my_robot.skills:GoToLinear"` in a `pyproject.toml`). A program that embeds
skilang may also `register` classes directly; those take precedence over entry points.

Looking an implementation up imports it (lazily, on first use); `has_implementation` and
`registered` never import implementation code. This module imports nothing heavy either (no
py_trees): the classes are checked when a tree is built (`skilang.bt.pytrees_builder`).
"""

from __future__ import annotations

from skilang.plugins import (
    SKILL_PLUGINS,
    ConflictingPlugins,
    Registration,
    UnknownPlugin,
)
from skilang.plugins import refresh as _refresh

GROUP = SKILL_PLUGINS.group


class MissingImplementation(UnknownPlugin):
    """No implementation is registered for a skill."""

    def __init__(self, skill: str) -> None:
        self.skill = skill
        super().__init__(
            GROUP,
            skill,
            f"no implementation is installed for skill '{skill}': register one as an entry "
            f"point '{skill} = \"module:Class\"' in the group '{GROUP}' (or call "
            f"skilang.registry.register('{skill}', cls) when embedding skilang), or run the tree "
            "in symbolic mode",
        )


class ConflictingImplementations(ConflictingPlugins):
    """Several installed distributions register different implementations for one skill."""

    def __init__(self, skill: str, registrations: tuple[Registration, ...]) -> None:
        self.skill = skill
        super().__init__(
            GROUP,
            skill,
            f"skill '{skill}' has several implementations in the entry-point group '{GROUP}': "
            f"{', '.join(r.text() for r in registrations)}; uninstall all but one, or register "
            "one explicitly",
            registrations,
        )


def refresh() -> None:
    """Forgets the cached entry points (after installing or removing distributions)."""
    _refresh()


def register(name: str, cls: type) -> None:
    """Registers `cls` as the implementation of skill `name` in this process.

    It takes precedence over any installed entry point of that name; registering again
    replaces the previous class. Raises InvalidPlugin (a TypeError) unless `cls` is a class.
    """
    SKILL_PLUGINS.register(name, cls)


def unregister(name: str) -> None:
    """Removes a class registered with `register` (entry points are not affected)."""
    SKILL_PLUGINS.unregister(name)


def has_implementation(name: str) -> bool:
    """Whether skill `name` has an implementation (imports no implementation code)."""
    return name in SKILL_PLUGINS


def registered() -> dict[str, str]:
    """Skill name -> `module:Class` of every known implementation, sorted by skill name.

    A skill with conflicting entry points lists them joined by ` | `.
    """
    return SKILL_PLUGINS.registered()


def implementation(name: str) -> type:
    """The class implementing skill `name`, imported on first use.

    Raises:
        MissingImplementation: nothing is registered under `name`.
        ConflictingImplementations: several distributions register different classes.
        InvalidPlugin (a TypeError): the entry point cannot be imported or is not a class.
    """
    try:
        return SKILL_PLUGINS.load(name)
    except UnknownPlugin:
        raise MissingImplementation(name) from None
    except ConflictingPlugins as exc:
        raise ConflictingImplementations(name, exc.registrations) from None
