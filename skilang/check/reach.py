"""Whether the arm can reach every pose a plan step may send it to, before anything is
simulated (E626, W110).

`skilang check` does not plan, so the poses checked are every one a plan step can take as
an argument: a location the checker places (a `position`, a `pose`, or an `offset` relative to
a placed object) that is no simulated solid, that a skill parameter's type admits, and that a
world fact or the goal names. A plan's steps take their arguments from what the facts and the
goal relate (the standard skills tie every pose they move to to an `approach_of` fact or to
the goal), so this is the set of the poses any plan can target, save a move no later step
needs; checking it here reports the problem at `check`, `compile` and in the editor alike.

For each arm (an object with a `tool` property), from the data its plug-ins declare and
without the runtime (skilang/kinematics.py):

- its robot model (`Arm { robot R }`, `R: Robot { model "NAME" }`, else the robots family's
  default) answers, through `skilang.robot_reach`, how far each pose's position is out of the
  reach of its tool point, the tool pointing down (the standard skills' orientation), within
  the joint limits, from the arm's start configurations (its `start` and every one a
  randomize block draws `start` from; the robot's own seed when none has joints);
- its tool (`Arm { tool "NAME" }`, else the tools family's default) says, through
  `skilang.tool_points`, how far the tool point is from the flange (a held peg's length for
  the `peg` tool).

A pose farther out than REACH_TOLERANCE in the nominal world is an error (E626); one the
randomisation can move that far out (its own translations and those of the objects it is
placed relative to, at the corners of the box they span: a normal without a clip at its mean
+- 3 standard deviations) is a warning (W110). Both are at the pose's declaration. A world the
other physical checks refuse is not checked for reach (its poses may not exist), nor are
randomised worlds they warn about (W106), nor a robot or a tool without declared data.
Units SI (m, rad); world frame = robot base frame, z up.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, TypeVar

from skilang import ast
from skilang.check.geometry import UNCLIPPED_SIGMAS, WORKSPACE_RADIUS
from skilang.model import Randomization, RefValue, ScalarValue, StringValue, VectorValue
from skilang.plugins import (
    ROBOT_PLUGINS,
    ROBOT_REACH_PLUGINS,
    TOOL_PLUGINS,
    TOOL_POINT_PLUGINS,
    PluginError,
    PluginFamily,
)

if TYPE_CHECKING:
    from skilang.check.scope import Scope
    from skilang.kinematics import Reach, ToolPoint
    from skilang.model import PropertyValue, WorldObject

Vec = tuple[float, float, float]
T = TypeVar("T")


# What this check reads of the physical checks' world (skilang/check/physical.py `_Context`,
# `Placed`, `Range`), stated here so that the two modules do not import each other.


class Range(Protocol):
    exact: bool
    span: ast.Span
    line: int


class Placed(Protocol):
    position: Vec
    low: Vec
    high: Vec
    parent: str | None
    moved_by: tuple[str, ...]


class World(Protocol):
    scope: Scope
    objects: dict[str, WorldObject]
    simulated: set[str]

    @property
    def ranges(self) -> Mapping[tuple[str, str, int | None], Range]: ...

    def value(self, o: WorldObject, prop: str) -> PropertyValue | None: ...

    def has_tool(self, type_name: str) -> bool: ...


#: How far out of reach (m) a pose may be before it is reported: the distance within which the
#: standard skills' moves arrive at their target (stdlib_skills/common.py, POSITION_TOLERANCE).
#: A pose less far out is reached as closely as a move needs.
REACH_TOLERANCE = 0.003


@dataclass
class _Arm:
    """What the reach of one arm depends on: its robot model and where the task names it, its
    reach, its tool point's distance from the flange (m), and its start configurations."""

    name: str
    model: str
    reach: Reach
    tool: str
    tool_offset: float
    starts: list[tuple[str, tuple[float, ...]]]


@dataclass
class _Target:
    """A pose to reach: its position in the nominal world and at the corners of the box its
    randomisation can move it over (m, world), and where it is declared."""

    name: str
    nominal: Vec
    corners: list[Vec]
    file: str
    span: ast.Span
    at: Placed


def check_reach(
    ctx: World,
    root: ast.Module,
    randomization: Randomization,
    placed: Mapping[str, Placed],
    randomised: bool = True,
) -> None:
    """E626 for a pose a plan step may target that the arm cannot reach in the nominal world,
    W110 for one the randomisation can put out of its reach (see the module docstring); not
    W110 when `randomised` is False (the randomised worlds were warned about already, W106:
    their poses may not exist)."""
    targets = list(_targets(ctx, root, placed))
    if not targets:
        return
    facts = [atom for w in root.worlds for atom in w.facts]
    if not randomised:
        targets = [_Target(t.name, t.nominal, [], t.file, t.span, t.at) for t in targets]
    for arm in _arms(ctx, facts, randomization):
        _check_arm(ctx, arm, targets)


def _check_arm(ctx: World, arm: _Arm, targets: list[_Target]) -> None:
    points: list[Vec] = []
    for t in targets:
        points.append(t.nominal)
        points.extend(t.corners)
    try:
        distances = list(arm.reach(points, [q for _, q in arm.starts], arm.tool_offset))
    except Exception as exc:  # a plug-in's solver that fails is its fault, said where it is used
        _plugin_error(ctx, arm, f"its reach failed: {type(exc).__name__}: {exc}")
        return
    if len(distances) != len(points) or not all(_number(d) for d in distances):
        _plugin_error(ctx, arm, f"its reach answered {distances!r} for {len(points)} positions")
        return
    i = 0
    for t in targets:
        nominal, corners = distances[i], distances[i + 1 : i + 1 + len(t.corners)]
        i += 1 + len(t.corners)
        if nominal > REACH_TOLERANCE:
            ctx.scope.bag.error(
                "E626",
                f"pose '{t.name}' is {_length(nominal)} beyond the reach of {arm.model} (tool "
                "down, within its joint limits)",
                t.file,
                t.span,
                *_notes(ctx, arm, t, t.nominal),
            )
            continue
        worst = max(range(len(corners)), key=lambda k: corners[k], default=None)
        if worst is None or not corners[worst] > REACH_TOLERANCE:
            continue
        ranges = _moved_by(ctx, t.at)
        lines = ", ".join(f"{target} (line {r.line})" for target, r in ranges)
        notes = [f"with the randomisation of {lines}"] if lines else []
        if any(not r.exact for _, r in ranges):
            notes.append(
                f"a normal without a clip counts its mean +- {UNCLIPPED_SIGMAS:g} standard "
                "deviations"
            )
        ctx.scope.bag.warning(
            "W110",
            f"the randomisation can put pose '{t.name}' {_length(corners[worst])} beyond the "
            f"reach of {arm.model} (tool down, within its joint limits)",
            t.file,
            t.span,
            *notes,
            *_notes(ctx, arm, t, t.corners[worst]),
        )


def _notes(ctx: World, arm: _Arm, t: _Target, where: Vec) -> list[str]:
    at = ", ".join(f"{v:.4g}" for v in where)
    tool = (
        f"the tool '{arm.tool}' puts it {_length(arm.tool_offset)} beyond the flange"
        if arm.tool_offset
        else f"the tool '{arm.tool}' is the flange"
    )
    starts = [n for n, _ in arm.starts]
    start = (
        f"from the start configuration{'s' if len(starts) != 1 else ''} of '{arm.name}' "
        f"({_names(starts)})"
        if starts
        else f"from the {arm.model}'s own start (no start configuration has joints)"
    )
    notes = [f"the tool point would be at ({at}) m (world frame); {tool}; solved {start}"]
    if t.at.parent is not None:
        parent = ctx.scope.objects.get(t.at.parent)
        line = f" (line {parent.node.span.line})" if parent is not None else ""
        notes.append(f"'{t.name}' is placed relative to '{t.at.parent}'{line}: move either closer")
    return notes


def _names(names: list[str], most: int = 6) -> str:
    shown = ", ".join(names[:most])
    return shown + (f" and {len(names) - most} more" if len(names) > most else "")


def _plugin_error(ctx: World, arm: _Arm, why: str) -> None:
    decl = ctx.scope.objects.get(arm.name)
    if decl is None:
        return
    ctx.scope.bag.error(
        "E313",
        f"the reach of the robot '{arm.model}' cannot be used: {why}",
        decl.file,
        decl.node.name.span,
        f"the poses are not checked for reach until it is fixed; reaches are the entry points "
        f"of the group '{ROBOT_REACH_PLUGINS.group}'",
    )


def _number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and not math.isnan(v)


def _length(v: float) -> str:
    """A length for a message: mm below a metre, m above."""
    return f"{v * 1000:.3g} mm" if abs(v) < 1 else f"{v:.4g} m"


# ---- what is checked --------------------------------------------------------------------------


def _targets(ctx: World, root: ast.Module, placed: Mapping[str, Placed]) -> Iterator[_Target]:
    """The poses a plan step may take as an argument, in declaration order."""
    scope = ctx.scope
    named: set[str] = {a.text for w in root.worlds for atom in w.facts for a in atom.args}
    named.update(a.text for g in root.goals for lit in g.literals for a in lit.atom.args)
    parameter_types = {p.type.text for d in scope.skills.items.values() for p in d.node.params}
    admitted: dict[str, bool] = {}
    for name, at in placed.items():
        o = ctx.objects.get(name)
        if o is None or name not in named or name in ctx.simulated:
            continue
        if name in scope.broken_objects or not math.hypot(*at.position) <= WORKSPACE_RADIUS:
            continue
        if o.type not in admitted:
            admitted[o.type] = any(scope.is_subtype(o.type, t) for t in parameter_types)
        decl = scope.objects.get(name)
        if not admitted[o.type] or decl is None:
            continue
        yield _Target(name, at.position, _corners(at), decl.file, decl.node.name.span, at)


def _corners(at: Placed) -> list[Vec]:
    """The corners of the box the randomisation can move a position over (none when it does
    not move it)."""
    axes = [(at.low[i], at.high[i]) if at.low[i] != at.high[i] else (at.low[i],) for i in range(3)]
    if all(len(a) == 1 for a in axes):
        return []
    p = at.position
    return [(p[0] + x, p[1] + y, p[2] + z) for x in axes[0] for y in axes[1] for z in axes[2]]


def _moved_by(ctx: World, at: Placed) -> list[tuple[str, Range]]:
    out: list[tuple[str, Range]] = []
    for target in at.moved_by:
        obj, prop, comp = target.split(".")
        r = ctx.ranges.get((obj, prop, "xyz".index(comp)))
        if r is not None:
            out.append((target, r))
    return sorted(out, key=lambda x: (x[1].line, x[1].span.column))


# ---- the arms -------------------------------------------------------------------------------


def _arms(ctx: World, facts: list[ast.Atom], randomization: Randomization) -> Iterator[_Arm]:
    """The arms whose robot declares a reach and whose tool declares its point."""
    for o in ctx.objects.values():
        if not ctx.has_tool(o.type) or o.name in ctx.scope.broken_objects:
            continue
        model = _robot_model(ctx, o.name) or ROBOT_PLUGINS.default
        tool = _value_of_kind(ctx, o.name, "tool") or TOOL_PLUGINS.default
        if model is None or tool is None:
            continue
        if model not in ROBOT_REACH_PLUGINS or tool not in TOOL_POINT_PLUGINS:
            continue  # nothing declared: not checked
        reach = _load(ctx, o.name, ROBOT_REACH_PLUGINS, model)
        point = _load(ctx, o.name, TOOL_POINT_PLUGINS, tool)
        if reach is None or point is None:
            continue
        offset = _tool_offset(ctx, facts, o.name, point)
        yield _Arm(o.name, model, reach, tool, offset, _starts(ctx, o.name, randomization))


def _load(ctx: World, arm: str, family: PluginFamily[T], name: str) -> T | None:
    """The plug-in `name` of `family`, or None after E313 at the arm (broken, not what the
    family needs, claimed by two distributions)."""
    try:
        return family.load(name)
    except PluginError as exc:
        decl = ctx.scope.objects.get(arm)
        if decl is not None:
            ctx.scope.bag.error(
                "E313",
                f"the {family.what} '{name}' cannot be loaded: {exc.message}",
                decl.file,
                decl.node.name.span,
                "the poses are not checked for reach until it is fixed; it is an entry point "
                f"of the group '{exc.group}'",
            )
        return None


def _value_of_kind(ctx: World, name: str, kind: str) -> str | None:
    """The string value of the object's property of `kind` (`tool`, `robot`), if any."""
    o = ctx.objects.get(name)
    if o is None:
        return None
    for prop in ctx.scope.property_names(o.type):
        spec = ctx.scope.property_spec(o.type, prop)
        if spec is not None and spec.kind == kind:
            v = ctx.value(o, prop)
            if isinstance(v, StringValue):
                return v.value
    return None


def _robot_model(ctx: World, arm: str) -> str | None:
    """The model of the robot the arm refers to (`Arm { robot R }`, `R: Robot { model ... }`)."""
    o = ctx.objects[arm]
    for v in o.properties.values():
        if isinstance(v, RefValue) and v.object in ctx.objects:
            model = _value_of_kind(ctx, v.object, "robot")
            if model is not None:
                return model
    return None


def _tool_offset(ctx: World, facts: list[ast.Atom], arm: str, point: ToolPoint) -> float:
    """The tool point's distance from the flange (m): the tool's length, and for a tool that is
    a held object (a peg on the flange), the length of the first object of its type the world
    facts relate to the arm, as the runtime mounts it."""
    if point.held_type is None or point.held_length is None:
        return point.length
    for w in facts:
        if len(w.args) != 2 or w.args[0].text != arm:
            continue
        held = ctx.objects.get(w.args[1].text)
        if held is None or not ctx.scope.is_subtype(held.type, point.held_type):
            continue
        v = ctx.value(held, point.held_length)
        return point.length + (v.value if isinstance(v, ScalarValue) else point.held_default)
    return point.length


def _starts(
    ctx: World, arm: str, randomization: Randomization
) -> list[tuple[str, tuple[float, ...]]]:
    """The arm's start configurations with joints (rad): its `start`, then those its
    randomisation draws `start` from (known, then unknown), each once."""
    names: list[str] = []
    start = ctx.objects[arm].properties.get("start")
    if isinstance(start, RefValue):
        names.append(start.object)
    for s in randomization.starts:
        if s.object == arm:
            names.extend([*s.known, *s.unknown])
    out: list[tuple[str, tuple[float, ...]]] = []
    for name in dict.fromkeys(names):
        o = ctx.objects.get(name)
        joints = o.properties.get("joints") if o is not None else None
        if isinstance(joints, VectorValue) and all(math.isfinite(v) for v in joints.values):
            out.append((name, tuple(joints.values)))
    return out
