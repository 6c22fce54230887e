"""Plug-in families: one model for everything another installed package may add.

A *family* is a kind of plug-in (skill implementations, object builders, object shapes, tools
and their tool points, robot models with their fixed volumes and their reach, optimiser back
ends, planners, reward terms, command-line commands). Each is a `PluginFamily`
declared once, in the catalogue at the end of this module, with

- its entry-point group (`skilang.tools`, ...): a distribution adds a plug-in with an entry
  point `NAME = "module:attribute"` in that group (`[project.entry-points."skilang.tools"]` in
  its `pyproject.toml`);
- the interface a plug-in satisfies, in words and as a check run when the plug-in is loaded (or
  registered in code): a plug-in that fails it is an `InvalidPlugin` error naming the
  distribution and the entry point;
- its default, where it has one (`peg`, `iiwa14`, `gp`, `fast-downward`): declared here only.

The names of a family are read from package metadata alone (`names`, `in`): listing them
imports no plug-in, so `skilang check` stays fast and the compiler never imports the runtime.
A plug-in is imported when it is first loaded (`load`) and cached.

The conflict rule, the same for every family:

1. A plug-in registered in code (`register`, `registered_as`: tests, programs that embed
   skilang) takes precedence over the entry points of its name, in this process only.
2. Entry points of one name with the same value (`module:attribute`) are one plug-in, whoever
   declares them.
3. Entry points of one name with different values (two distributions claim the name) are an
   error when the name is loaded (`ConflictingPlugins`, naming every distribution and value,
   sorted): nothing is chosen by install order. Listing shows the name once; using it fails
   until all but one are uninstalled or one is registered in code.

A distribution installed twice on the path (a stale egg-info next to the installed copy) is one
distribution: `importlib.metadata` reads the first on `sys.path`.

Families whose interface is a type of the runtime are declared here with a structural check or
none (the compiler cannot name runtime types); the runtime narrows them to the full check
(`narrowed`), sharing their registrations. docs/plugins.md shows how a package adds each family.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cache
from typing import TYPE_CHECKING, Any, Generic, TypeVar, overload

if TYPE_CHECKING:
    from importlib.metadata import EntryPoint

    from skilang.kinematics import Reach, ToolPoint
    from skilang.shapes import FixedVolume, Shape

T = TypeVar("T")

#: Why an object does not satisfy a family's interface, or None when it does; it gets the
#: name the object is registered under (a plug-in's declared name must match it).
Check = Callable[[str, object], str | None]


@dataclass(frozen=True)
class Registration:
    """One entry point of a family: its name, its value (`module:attribute`) and the
    distribution that declares it."""

    name: str
    value: str
    distribution: str
    entry_point: EntryPoint = field(compare=False, repr=False)

    def text(self) -> str:
        return f"{self.distribution} ({self.value})"


class PluginError(Exception):
    """A plug-in that cannot be used; `group` and `name` say which. The subclasses are also
    LookupError (unknown, conflicting) or TypeError (not what the family needs)."""

    def __init__(self, group: str, name: str, message: str) -> None:
        super().__init__(message)
        self.group = group
        self.name = name
        self.message = message


class UnknownPlugin(PluginError, LookupError):
    """Nothing is registered under the name."""


class ConflictingPlugins(PluginError, LookupError):
    """Several distributions register different values under the name (rule 3)."""

    def __init__(
        self, group: str, name: str, message: str, registrations: tuple[Registration, ...]
    ) -> None:
        super().__init__(group, name, message)
        self.registrations = registrations

    @property
    def values(self) -> list[str]:
        return [r.value for r in self.registrations]


class InvalidPlugin(PluginError, TypeError):
    """The plug-in cannot be imported or does not satisfy its family's interface.
    `registration` is its entry point (None for one registered in code)."""

    def __init__(
        self, group: str, name: str, message: str, registration: Registration | None
    ) -> None:
        super().__init__(group, name, message)
        self.registration = registration


# ---- the metadata, read once per process (one pass over the distributions) -------------------


@cache
def _installed() -> Any:
    """Every installed entry point (one pass over the distributions, deduplicated by
    distribution name), selected per group by `_scan`."""
    from importlib.metadata import entry_points

    return entry_points()


@cache
def _scan(group: str) -> dict[str, tuple[Registration, ...]]:
    """name -> its entry points in `group` (one per distinct value, sorted by distribution then
    value: the order of messages does not depend on the install order)."""
    found: dict[str, list[Registration]] = {}
    for ep in _installed().select(group=group):
        dist = ep.dist.name if ep.dist is not None else "?"
        regs = found.setdefault(ep.name, [])
        if all(r.value != ep.value for r in regs):  # rule 2: one value is one plug-in
            regs.append(Registration(ep.name, ep.value, dist, ep))
    return {
        name: tuple(sorted(regs, key=lambda r: (r.distribution, r.value)))
        for name, regs in found.items()
    }


#: Plug-ins registered in code, by group then name (shared by a family and its narrowed views).
_IN_CODE: dict[str, dict[str, object]] = {}
#: Imported entry points, by (group, value): a plug-in is imported once per process.
_LOADED: dict[tuple[str, str], object] = {}


def refresh() -> None:
    """Forgets what was read and imported from entry points (after installing or removing
    distributions, or changing `sys.path`); registrations in code are kept."""
    _installed.cache_clear()
    _scan.cache_clear()
    _LOADED.clear()


def names(group: str) -> tuple[str, ...]:
    """The names of `group`: its entry points' and those registered in code, sorted. Imports
    no plug-in."""
    return tuple(sorted({*_scan(group), *_IN_CODE.get(group, {})}))


def _describe(obj: object) -> str:
    """`module:qualname` of something registered in code (for listings)."""
    module = getattr(obj, "__module__", None) or type(obj).__module__
    qualname = getattr(obj, "__qualname__", None) or f"<{type(obj).__qualname__} object>"
    return f"{module}:{qualname}"


class NameList(Sequence[str]):
    """A family's names as a sequence computed on each use (so that installing, `refresh` and
    registering in code show), comparable with tuples and lists."""

    def __init__(self, compute: Callable[[], tuple[str, ...]]) -> None:
        self._compute = compute

    @overload
    def __getitem__(self, index: int) -> str: ...
    @overload
    def __getitem__(self, index: slice) -> tuple[str, ...]: ...
    def __getitem__(self, index: int | slice) -> str | tuple[str, ...]:
        return self._compute()[index]

    def __len__(self) -> int:
        return len(self._compute())

    def __iter__(self) -> Iterator[str]:
        return iter(self._compute())

    def __contains__(self, name: object) -> bool:
        return name in self._compute()

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Sequence) and not isinstance(other, str):
            return self._compute() == tuple(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]  # its value changes

    def __repr__(self) -> str:
        return repr(self._compute())


class PluginFamily(Generic[T]):
    """A kind of plug-in found by name in the entry-point group `group`.

    `what` names one plug-in in messages ("tool", "robot"); `interface` says, in words,
    what a plug-in is ("a callable ToolBuilder"); `check` verifies it when it is loaded or
    registered (None: anything goes); `default` is the family's default name, if it has one.
    """

    def __init__(
        self,
        group: str,
        what: str,
        interface: str,
        *,
        check: Check | None = None,
        default: str | None = None,
    ) -> None:
        self.group = group
        self.what = what
        self.interface = interface
        self.check = check
        self.default = default

    def __repr__(self) -> str:
        return f"PluginFamily({self.group!r})"

    def narrowed(self, interface: str, check: Check) -> PluginFamily[Any]:
        """This family with a stricter interface (a runtime type the compiler cannot name):
        the same group, default and registrations; `check` runs after this family's own."""
        own = self.check

        def both(name: str, obj: object) -> str | None:
            return (own(name, obj) if own is not None else None) or check(name, obj)

        return PluginFamily(self.group, self.what, interface, check=both, default=self.default)

    # ---- names (metadata only) ---------------------------------------------------------------

    def names(self) -> tuple[str, ...]:
        """Every name, sorted: entry points and registrations in code. Imports nothing."""
        return names(self.group)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and (
            name in _IN_CODE.get(self.group, {}) or name in _scan(self.group)
        )

    def registrations(self, name: str) -> tuple[Registration, ...]:
        """The entry points of `name` (several: a conflict), from metadata."""
        return _scan(self.group).get(name, ())

    def registered(self) -> dict[str, str]:
        """Name -> what it names (`module:attribute`; a conflict's values joined by ` | `; one
        registered in code, its object's `module:qualname`), sorted by name. Imports nothing."""
        out = {name: " | ".join(r.value for r in regs) for name, regs in _scan(self.group).items()}
        for name, obj in _IN_CODE.get(self.group, {}).items():
            out[name] = _describe(obj)
        return dict(sorted(out.items()))

    # ---- loading ------------------------------------------------------------------------------

    def load(self, name: str) -> T:
        """The plug-in registered as `name`, imported on first use.

        Raises:
            UnknownPlugin: nothing is registered under `name`.
            ConflictingPlugins: several distributions register different values (rule 3).
            InvalidPlugin: it cannot be imported, or is not what the family needs.
        """
        in_code = _IN_CODE.get(self.group, {})
        if name in in_code:
            # checked again: it may have been registered through a family that checks less
            self._verify(name, in_code[name], None)
            return in_code[name]  # type: ignore[return-value]  # verified by the check
        regs = self.registrations(name)
        if not regs:
            known = ", ".join(self.names()) or "none"
            raise UnknownPlugin(
                self.group,
                name,
                f"no {self.what} named '{name}' is installed (entry-point group "
                f"'{self.group}': {known})",
            )
        if len(regs) > 1:
            raise ConflictingPlugins(
                self.group,
                name,
                f"{self.what} '{name}' is registered by several distributions in the "
                f"entry-point group '{self.group}': {', '.join(r.text() for r in regs)}; "
                "uninstall all but one, or register one in code",
                regs,
            )
        (reg,) = regs
        key = (self.group, reg.value)
        if key not in _LOADED:
            try:
                _LOADED[key] = reg.entry_point.load()
            except Exception as exc:  # whatever the plug-in's import raises: it is broken
                raise InvalidPlugin(
                    self.group,
                    name,
                    f"{self._where(name, reg)} cannot be imported: {type(exc).__name__}: {exc}",
                    reg,
                ) from exc
        obj = _LOADED[key]
        self._verify(name, obj, reg)
        return obj  # type: ignore[return-value]  # verified by the family's check

    def _where(self, name: str, reg: Registration | None) -> str:
        if reg is None:
            return f"the {self.what} registered in code as '{name}' (group '{self.group}')"
        return (
            f"the entry point '{name} = {reg.value}' of the distribution '{reg.distribution}' "
            f"in the group '{self.group}'"
        )

    def _verify(self, name: str, obj: object, reg: Registration | None) -> None:
        reason = self.check(name, obj) if self.check is not None else None
        if reason is not None:
            raise InvalidPlugin(
                self.group,
                name,
                f"{self._where(name, reg)} is not {self.interface}: {reason}",
                reg,
            )

    # ---- registration in code --------------------------------------------------------------

    def register(self, name: str, obj: T) -> None:
        """Registers `obj` as `name` in this process (checked now): it takes precedence over
        the entry points of that name (rule 1); registering again replaces it."""
        self._verify(name, obj, None)
        _IN_CODE.setdefault(self.group, {})[name] = obj

    def unregister(self, name: str) -> None:
        """Removes what `register` registered as `name` (entry points are not affected)."""
        _IN_CODE.get(self.group, {}).pop(name, None)

    @contextmanager
    def registered_as(self, name: str, obj: T) -> Iterator[T]:
        """`obj` registered as `name` for the block, then whatever was registered in code
        before (or nothing)."""
        in_code = _IN_CODE.setdefault(self.group, {})
        missing = object()
        previous = in_code.get(name, missing)
        self.register(name, obj)
        try:
            yield obj
        finally:
            if previous is missing:
                in_code.pop(name, None)
            else:
                in_code[name] = previous


# ---- the interfaces the compiler can state -----------------------------------------------------


def _is_class(name: str, obj: object) -> str | None:
    return None if isinstance(obj, type) else f"got {obj!r}"


def _is_callable(name: str, obj: object) -> str | None:
    return None if callable(obj) else f"got {obj!r}, which is not callable"


def _has(*attributes: str) -> Check:
    def check(name: str, obj: object) -> str | None:
        missing = [a for a in attributes if not callable(getattr(obj, a, None))]
        return f"it has no {', '.join(f'`{a}`' for a in missing)}" if missing else None

    return check


def _with_spec(name: str, obj: object) -> str | None:
    """A plug-in whose arguments the checker validates carries its schema, `spec`."""
    from skilang.schema import TermSpec

    spec = getattr(obj, "spec", None)
    if not isinstance(spec, TermSpec):
        return f"its `spec` is {spec!r}, not a skilang.schema.TermSpec"
    if spec.name != name:
        return f"its `spec` is named '{spec.name}', not '{name}'"
    return None


def _is_shape(name: str, obj: object) -> str | None:
    from skilang.shapes import shape_problem  # light: data classes only

    return shape_problem(name, obj)


def _are_volumes(name: str, obj: object) -> str | None:
    from skilang.shapes import volumes_problem

    return volumes_problem(name, obj)


def _is_reach(name: str, obj: object) -> str | None:
    from skilang.kinematics import reach_problem  # light: data classes, numpy only when solving

    return reach_problem(name, obj)


def _is_tool_point(name: str, obj: object) -> str | None:
    from skilang.kinematics import tool_point_problem

    return tool_point_problem(name, obj)


def _all(*checks: Check) -> Check:
    def check(name: str, obj: object) -> str | None:
        return next((r for c in checks if (r := c(name, obj)) is not None), None)

    return check


# ---- the catalogue: every family, declared once ------------------------------------------------

#: Skill implementations (skilang/registry.py): a class, a py_trees behaviour built per plan
#: step (`skilang.bt.skill_behaviour.SkillBehaviour`; checked when a tree is built).
SKILL_PLUGINS: PluginFamily[type] = PluginFamily(
    "skilang.skills", "skill implementation", "a class", check=_is_class
)
#: Object builders (runtime/objects): type name -> an `ObjectBuilder`.
OBJECT_PLUGINS: PluginFamily[Any] = PluginFamily(
    "skilang.objects",
    "object builder",
    "an object builder (with `geometry` and `build`)",
    check=_has("geometry", "build"),
)
#: The solids of object types (skilang/shapes.py): type name -> a `skilang.shapes.Shape`, data
#: the physical checks read and the builder of the same name takes its defaults from. An
#: object's shape is that of the nearest type up its hierarchy with a builder or a shape (as
#: the runtime picks builders); a builder without a shape is a point to the checker.
SHAPE_PLUGINS: PluginFamily[Shape] = PluginFamily(
    "skilang.shapes",
    "shape",
    "a skilang.shapes.Shape (a Box or a Cylinder)",
    check=_is_shape,
)
#: The tools an arm carries (runtime/tools.py): a `ToolBuilder`, `Arm { tool "NAME" }`.
TOOL_PLUGINS: PluginFamily[Any] = PluginFamily(
    "skilang.tools", "tool", "a tool builder (a callable)", check=_is_callable, default="peg"
)
#: Robot models (runtime/robot.py): a `RobotDescription`, `Robot { model "NAME" }`; the
#: runtime narrows the check to the type (runtime/plugins.py).
ROBOT_PLUGINS: PluginFamily[Any] = PluginFamily(
    "skilang.robots", "robot", "a robot description", default="iiwa14"
)
#: The parts of each robot model fixed in every joint configuration (skilang/shapes.py): robot
#: model name (as in `skilang.robots`) -> a tuple of `skilang.shapes.FixedVolume`; a robot
#: without an entry has none the checker knows.
ROBOT_VOLUME_PLUGINS: PluginFamily[tuple[FixedVolume, ...]] = PluginFamily(
    "skilang.robot_volumes",
    "robot volumes",
    "a robot's fixed volumes (a tuple of skilang.shapes.FixedVolume)",
    check=_are_volumes,
)
#: How far each robot model reaches (skilang/kinematics.py): robot model name (as in
#: `skilang.robots`) -> a `skilang.kinematics.Reach`, a callable answering how far tool-point
#: positions are out of reach, the tool down, within the joint limits, from start
#: configurations (E626, W110); a robot without an entry is not checked for reach.
ROBOT_REACH_PLUGINS: PluginFamily[Reach] = PluginFamily(
    "skilang.robot_reach",
    "robot reach",
    "a robot's reach (a callable; skilang.kinematics.SerialChain for a chain of joints)",
    check=_is_reach,
)
#: Where each tool's point is (skilang/kinematics.py): tool name (as in `skilang.tools`) -> a
#: `skilang.kinematics.ToolPoint`; an arm whose tool has no entry is not checked for reach.
TOOL_POINT_PLUGINS: PluginFamily[ToolPoint] = PluginFamily(
    "skilang.tool_points",
    "tool point",
    "a tool's point (a skilang.kinematics.ToolPoint)",
    check=_is_tool_point,
)
#: Optimiser back ends (runtime/learning/optimizers): `spec` (its options, a TermSpec) and
#: `create(...)`. The default is the back end benchmarks/optimizer_bench.py chose
#: (docs/learning.md); `default` in a task means it.
OPTIMIZER_PLUGINS: PluginFamily[Any] = PluginFamily(
    "skilang.optimizers",
    "optimiser",
    "an optimiser back end (`spec`: its TermSpec, `create`: makes the Optimizer)",
    check=_all(_with_spec, _has("create")),
    default="gp",
)
#: Planners (skilang/planners): an adapter class, made with `search=...`, with `prepare` and
#: `solve`.
PLANNER_PLUGINS: PluginFamily[Any] = PluginFamily(
    "skilang.planners",
    "planner",
    "a planner adapter (a callable making a Planner, with `prepare` and `solve`)",
    check=_all(_is_callable, _has("prepare", "solve")),
    default="fast-downward",
)
#: Reward terms (runtime/learning/rewards.py): `term(view, args) -> TermValues` with `spec`
#: (its arguments, a TermSpec).
REWARD_PLUGINS: PluginFamily[Any] = PluginFamily(
    "skilang.rewards",
    "reward term",
    "a reward term (a callable with `spec`, its TermSpec)",
    check=_all(_is_callable, _with_spec),
)
#: Sub-commands of `skilang` (skilang/cli.py): a function that adds its sub-parser.
COMMAND_PLUGINS: PluginFamily[Any] = PluginFamily(
    "skilang.commands",
    "command",
    "a command (a callable adding its sub-parser)",
    check=_is_callable,
)

#: Every family by its entry-point group.
FAMILIES: dict[str, PluginFamily[Any]] = {
    f.group: f
    for f in (
        SKILL_PLUGINS,
        OBJECT_PLUGINS,
        SHAPE_PLUGINS,
        TOOL_PLUGINS,
        ROBOT_PLUGINS,
        ROBOT_VOLUME_PLUGINS,
        ROBOT_REACH_PLUGINS,
        TOOL_POINT_PLUGINS,
        OPTIMIZER_PLUGINS,
        PLANNER_PLUGINS,
        REWARD_PLUGINS,
        COMMAND_PLUGINS,
    )
}
