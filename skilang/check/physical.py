"""Physical sense of the world at the start: where things are, whether they collide, whether
parts fit where the task puts them.

From the checked world objects, facts, goal and randomisation, the bounds of
`skilang.check.geometry` and the data the plug-ins declare (no runtime code): the shapes of the
object types (`skilang.shapes`, looked up along the type hierarchy as the runtime picks
builders) and the fixed volumes of the robot models (`skilang.robot_volumes`):

- every placed object lies within `WORKSPACE_RADIUS` of the robot base (E621);
- every simulated solid lies above the floor (E620), overlaps no part of the robot that is
  fixed in every configuration (E622) and no other solid (E623);
- a hole is no deeper than its solid is high (E625);
- a solid the facts or the goal put into a hole or a slot fits it: its cross-section's
  circumradius is below the hole's radius (E624);
- a randomisation that can draw a world where one of these fails is warned about (W106): the
  nominal world must be possible, a randomised one should be;
- a declared shape or fixed volumes that cannot be loaded (broken, not what the family needs,
  claimed by two distributions) is E313, at the first object that uses it; its objects are
  then checked as their poses, a robot without its volumes is not checked against them.

The world is placed as the runtime places it (runtime/world.py): an object's own `pose`, else
its `position` (and `orientation`), else its `offset` in the frame of the object it is
`relative_to`, else where an initial fact of a fluent predicate `p(obj, place)` puts it. An
object the world facts relate to an arm (an object whose type has a `tool`) may be carried by
the tool: it is not checked where its pose would put it. Units SI (m, rad); world frame = robot
base frame, z up.

Every check is linear in the world's size but the overlap test, a sweep over the solids'
bounding boxes that stops at an object's first overlap (one diagnostic per object).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from skilang import ast
from skilang.check.geometry import FLOOR_Z, PENETRATION, UNCLIPPED_SIGMAS, WORKSPACE_RADIUS
from skilang.check.randomize import nominal_component
from skilang.check.reach import check_reach
from skilang.check.scope import Scope
from skilang.check.world import POSITION_PROPERTIES, RELATIVE_TO
from skilang.model import (
    Perturbation,
    PoseValue,
    PropertyValue,
    Randomization,
    RefValue,
    ScalarValue,
    StringValue,
    VectorValue,
    WorldObject,
)
from skilang.plugins import (
    OBJECT_PLUGINS,
    ROBOT_PLUGINS,
    ROBOT_VOLUME_PLUGINS,
    SHAPE_PLUGINS,
    PluginError,
)
from skilang.shapes import Box, Cylinder, FixedVolume, Shape

Vec = tuple[float, float, float]
Mat = tuple[Vec, Vec, Vec]  # rows

IDENTITY: Mat = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
ZERO: Vec = (0.0, 0.0, 0.0)
#: Sides of the prisms inscribed in cylinders (inside them: an overlap found is certain).
PRISM_SIDES = 12


# ---- small vector algebra (no numpy: the checker stays light) -------------------------------


def _rpy(r: float, p: float, y: float) -> Mat:
    """Rotation of roll-pitch-yaw angles (rad; extrinsic x, then y, then z), as the runtime's
    `rpy_matrix`."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )


def _mv(m: Mat, v: Vec) -> Vec:
    return (
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    )


def _mm(a: Mat, b: Mat) -> Mat:
    c0, c1, c2 = _column(b, 0), _column(b, 1), _column(b, 2)
    r0, r1, r2 = a
    return (
        (_dot(r0, c0), _dot(r0, c1), _dot(r0, c2)),
        (_dot(r1, c0), _dot(r1, c1), _dot(r1, c2)),
        (_dot(r2, c0), _dot(r2, c1), _dot(r2, c2)),
    )


def _add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(a: Vec, s: float) -> Vec:
    return (a[0] * s, a[1] * s, a[2] * s)


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _column(m: Mat, i: int) -> Vec:
    return (m[0][i], m[1][i], m[2][i])


def _length(v: float) -> str:
    """A length for a message: mm below a metre, m above."""
    return f"{v * 1000:.4g} mm" if abs(v) < 1 else f"{v:.6g} m"


# ---- convex pieces and the separating-axis test ----------------------------------------------


@dataclass(frozen=True)
class Convex:
    """A convex polytope in the world frame: its vertices, face normals and edge directions
    (the candidate separating axes of two of them)."""

    vertices: tuple[Vec, ...]
    normals: tuple[Vec, ...]
    edges: tuple[Vec, ...]

    def bounds(self) -> tuple[Vec, Vec]:
        xs, ys, zs = zip(*self.vertices, strict=True)
        return (min(xs), min(ys), min(zs)), (max(xs), max(ys), max(zs))


def box_piece(center: Vec, rotation: Mat, half: Vec) -> Convex:
    """A box of half extents `half` (its own axes) at `center` (world), turned by `rotation`."""
    axes = [_column(rotation, i) for i in range(3)]
    vertices = tuple(
        _add(
            center,
            _add(
                _add(_scale(axes[0], sx * half[0]), _scale(axes[1], sy * half[1])),
                _scale(axes[2], sz * half[2]),
            ),
        )
        for sx in (-1, 1)
        for sy in (-1, 1)
        for sz in (-1, 1)
    )
    return Convex(vertices, tuple(axes), tuple(axes))


def prism_piece(
    base: Vec, rotation: Mat, radius: float, length: float, sides: int = PRISM_SIDES
) -> Convex:
    """The regular prism inscribed in a cylinder of `radius` and `length` whose bottom face's
    centre is `base` and whose axis is `rotation`'s z axis (world frame)."""
    u, v, a = (_column(rotation, i) for i in range(3))
    ring = []
    for k in range(sides):
        t = 2 * math.pi * k / sides
        ring.append(
            _add(base, _add(_scale(u, radius * math.cos(t)), _scale(v, radius * math.sin(t))))
        )
    top = [_add(p, _scale(a, length)) for p in ring]
    # opposite sides are parallel: half of the sides' directions suffice
    normals = [a]
    edges = [a]
    for k in range((sides + 1) // 2):
        t = 2 * math.pi * (k + 0.5) / sides
        normals.append(_add(_scale(u, math.cos(t)), _scale(v, math.sin(t))))
        edges.append(_add(_scale(u, -math.sin(t)), _scale(v, math.cos(t))))
    return Convex(tuple(ring + top), tuple(normals), tuple(edges))


def penetration(a: Convex, b: Convex) -> float:
    """How deep two convex pieces interpenetrate (m): the least overlap of their projections
    over the separating axes of two polytopes (face normals and edge cross products); 0 when
    one of them separates them."""
    axes: list[Vec] = [*a.normals, *b.normals]
    axes.extend(_cross(e, f) for e in a.edges for f in b.edges)
    depth = math.inf
    for axis in axes:
        n = math.sqrt(_dot(axis, axis))
        if n < 1e-9:
            continue  # parallel edges: their plane's normal is among the face normals
        pa = [_dot(axis, p) for p in a.vertices]
        pb = [_dot(axis, p) for p in b.vertices]
        overlap = (min(max(pa), max(pb)) - max(min(pa), min(pb))) / n
        if not overlap > 0:  # separated, or beyond what a double holds: no overlap claimed
            return 0.0
        depth = min(depth, overlap)
    return depth if math.isfinite(depth) else 0.0


def _boxes_overlap(a: tuple[Vec, Vec], b: tuple[Vec, Vec], margin: float) -> bool:
    return all(a[0][i] < b[1][i] - margin and b[0][i] < a[1][i] - margin for i in range(3))


# ---- the world as placed ------------------------------------------------------------------


@dataclass
class Placed:
    """Where an object is at the start (world frame), where that is written, and how far the
    randomisation of translations (its own and its references') can move it: the corners
    `low`/`high` of a box of displacements (m), and the randomisations that do."""

    position: Vec
    rotation: Mat
    file: str
    span: ast.Span
    z_span: ast.Span
    parent: str | None = None
    low: Vec = ZERO
    high: Vec = ZERO
    moved_by: tuple[str, ...] = ()


@dataclass
class Range:
    """The values a randomised target can take (SI): exact for a uniform or a clipped normal;
    for a normal without a clip, its mean +- UNCLIPPED_SIGMAS standard deviations."""

    low: float
    high: float
    exact: bool
    file: str
    span: ast.Span
    line: int


@dataclass
class Receptacle:
    """A hole or slot an object can be put into: its radius (m), the values its
    randomisation can give it, and what it is, for messages."""

    radius: float
    low: float
    what: str
    owner: str
    prop: str
    slot: str | None = None


@dataclass
class _Context:
    scope: Scope
    objects: dict[str, WorldObject]
    ranges: dict[tuple[str, str, int | None], Range]
    #: the types with an object builder and those with a declared shape (metadata only)
    builder_types: frozenset[str]
    shape_types: frozenset[str]
    shape_of_type: dict[str, tuple[str, Shape | None] | None] = field(default_factory=dict)
    tool_of_type: dict[str, bool] = field(default_factory=dict)
    defaults: dict[tuple[str, str], PropertyValue | None] = field(default_factory=dict)
    #: the objects whose type has a builder or a shape (the simulated ones)
    simulated: set[str] = field(default_factory=set)
    placeable_type: dict[str, bool] = field(default_factory=dict)
    #: the declared shapes that could not be loaded, by their entry point's name (E313)
    shape_errors: dict[str, PluginError] = field(default_factory=dict)

    # -- values ------------------------------------------------------------------------------

    def value(self, o: WorldObject, prop: str) -> PropertyValue | None:
        """The object's value of `prop`, else its type's default (memoised per type: a world
        of 100k objects asks this a few times per object)."""
        v = o.properties.get(prop)
        if v is not None:
            return v
        key = (o.type, prop)
        if key in self.defaults:
            return self.defaults[key]
        spec = self.scope.property_spec(o.type, prop)
        found = self.defaults[key] = spec.default if spec is not None else None
        return found

    def scalar(self, o: WorldObject, prop: str, default: float | None) -> float | None:
        v = self.value(o, prop)
        return v.value if isinstance(v, ScalarValue) else default

    def vector(self, o: WorldObject, prop: str, default: Vec | None) -> Vec | None:
        v = self.value(o, prop)
        if isinstance(v, VectorValue) and len(v.values) == 3:
            return (v.values[0], v.values[1], v.values[2])
        return default

    def scalar_max(self, o: WorldObject, prop: str, default: float) -> tuple[float, Range | None]:
        """The largest value `prop` can take in a randomised world, and the randomisation that
        gives it (None: not randomised)."""
        nominal = self.scalar(o, prop, default)
        r = self.ranges.get((o.name, prop, None))
        return (r.high, r) if r is not None else (nominal if nominal is not None else default, None)

    def scalar_min(self, o: WorldObject, prop: str, default: float) -> tuple[float, Range | None]:
        nominal = self.scalar(o, prop, default)
        r = self.ranges.get((o.name, prop, None))
        return (r.low, r) if r is not None else (nominal if nominal is not None else default, None)

    def vector_max(self, o: WorldObject, prop: str, default: Vec) -> tuple[Vec, list[Range]]:
        nominal = self.vector(o, prop, default) or default
        out = list(nominal)
        used = []
        for i in range(3):
            r = self.ranges.get((o.name, prop, i))
            if r is not None:
                out[i] = r.high
                used.append(r)
        return (out[0], out[1], out[2]), used

    def placeable(self, type_name: str) -> bool:
        """Whether the type declares a property that places its objects (memoised)."""
        known = self.placeable_type.get(type_name)
        if known is None:
            scope = self.scope
            known = self.placeable_type[type_name] = type_name in scope.types and any(
                scope.property_spec(type_name, p) is not None
                for p in (*POSITION_PROPERTIES, RELATIVE_TO)
            )
        return known

    def has_tool(self, type_name: str) -> bool:
        """Whether the type declares a `tool` property (an arm): memoised per type."""
        known = self.tool_of_type.get(type_name)
        if known is None:
            scope = self.scope
            known = self.tool_of_type[type_name] = type_name in scope.types and any(
                (spec := scope.property_spec(type_name, p)) is not None and spec.kind == "tool"
                for p in scope.property_names(type_name)
            )
        return known

    # -- shapes ------------------------------------------------------------------------------

    def shape(self, type_name: str) -> tuple[str, Shape | None] | None:
        """The nearest type up the hierarchy (the type itself first) with an installed builder
        or a declared shape, as the runtime picks builders, and that type's shape (None: a
        builder whose geometry is not declared, or a shape that cannot be loaded; the object
        is then its pose). None: neither anywhere up the hierarchy, not simulated."""
        if type_name in self.shape_of_type:
            return self.shape_of_type[type_name]
        found: tuple[str, Shape | None] | None = None
        if type_name in self.scope.types and not self.scope.has_broken_ancestor(type_name):
            for t in self.scope.ancestors(type_name):
                if t in self.shape_types:
                    found = (t, self._load_shape(t))
                    break
                if t in self.builder_types:
                    found = (t, None)  # the builder's own geometry, which the checker lacks
                    break
        self.shape_of_type[type_name] = found
        return found

    def _load_shape(self, name: str) -> Shape | None:
        """The shape declared as `name` (imports its module, data only), None when it cannot
        be loaded (the error is kept for E313)."""
        try:
            return SHAPE_PLUGINS.load(name)
        except PluginError as exc:
            self.shape_errors[name] = exc
            return None


def _ranges(
    scope: Scope,
    blocks: list[tuple[ast.RandomizeBlock, str]],
    randomization: Randomization,
    objects: dict[str, WorldObject],
) -> dict[tuple[str, str, int | None], Range]:
    """The values every checked randomisation can draw, by (object, property, component)."""
    nodes: dict[str, tuple[ast.Perturbation, str]] = {}
    for block, file in blocks:
        for node in block.perturbations:
            nodes.setdefault(".".join(n.text for n in node.path.parts), (node, file))
    out: dict[tuple[str, str, int | None], Range] = {}
    for p in randomization.perturbations:
        found = nodes.get(p.target)
        o = objects.get(p.object)
        if found is None or o is None:
            continue
        node, file = found
        low, high, exact = _draws(p)
        if p.mode == "add":
            spec = scope.property_spec(o.type, p.property)
            value = o.properties.get(p.property) or (spec.default if spec else None)
            nominal = nominal_component(value, p.component)
            if nominal is None:
                continue
            low, high = nominal + low, nominal + high
        span = node.distribution.span
        out[(p.object, p.property, p.component)] = Range(low, high, exact, file, span, span.line)
    return out


def _draws(p: Perturbation) -> tuple[float, float, bool]:
    """The noise (for `+=`) or the value (for `=`) a perturbation can draw, and whether that
    is exact (a normal without clip: its mean +- UNCLIPPED_SIGMAS standard deviations)."""
    d = p.distribution
    if d.kind == "uniform":
        low, high, exact = d.a, d.b, True
    else:
        low, high, exact = d.a - UNCLIPPED_SIGMAS * d.b, d.a + UNCLIPPED_SIGMAS * d.b, False
    if p.clip_low is not None and p.clip_high is not None:
        if d.kind == "normal":
            low, high, exact = p.clip_low, p.clip_high, True
        else:
            low = min(max(low, p.clip_low), p.clip_high)
            high = min(max(high, p.clip_low), p.clip_high)
    return low, high, exact


def _assign(scope: Scope, name: str, prop: str) -> tuple[str, ast.PropAssign] | None:
    decl = scope.objects.get(name)
    if decl is None:
        return None
    for a in decl.node.properties:
        if a.name.text == prop:
            return decl.file, a
    return None


def _z_span(value: ast.Value) -> ast.Span:
    """The z component of a written position or pose, else the whole value."""
    if isinstance(value, ast.PoseValue) and len(value.position.items) == 3:
        return value.position.items[2].span
    if isinstance(value, ast.Vector) and len(value.items) == 3:
        return value.items[2].span
    return value.span


def _placement_span(
    scope: Scope, name: str, props: Iterable[str]
) -> tuple[str, ast.Span, ast.Span] | None:
    for prop in props:
        found = _assign(scope, name, prop)
        if found is not None:
            file, a = found
            return file, a.value.span, _z_span(a.value)
    return None


def _place_all(
    ctx: _Context, located_at: dict[str, list[ast.Atom]], fact_file: str
) -> dict[str, Placed]:
    """Every object with a position, placed as the runtime places it (nominal values), with
    the displacement its translations' randomisations can add."""
    scope, objects = ctx.scope, ctx.objects
    placed: dict[str, Placed] = {}
    pending: dict[str, str] = {}  # relative_to references still to resolve
    for name, o in objects.items():
        if not ctx.placeable(o.type):
            continue
        pose = ctx.value(o, "pose")
        position = ctx.value(o, "position")
        if isinstance(pose, PoseValue):
            where = _placement_span(scope, name, ("pose",))
            placed[name] = _placed(ctx, o, pose.position, _rpy(*pose.rpy), where, None, "pose")
        elif isinstance(position, VectorValue) and len(position.values) == 3:
            orientation = ctx.vector(o, "orientation", None)
            rotation = _rpy(*orientation) if orientation is not None else IDENTITY
            where = _placement_span(scope, name, ("position",))
            p = (position.values[0], position.values[1], position.values[2])
            placed[name] = _placed(ctx, o, p, rotation, where, None, "position")
        else:
            ref = ctx.value(o, RELATIVE_TO)
            if isinstance(ref, RefValue) and ref.object in objects:
                pending[name] = ref.object
    # relative_to chains, each object walked once (a cycle or a dead end stays unplaced: E611
    # and E612 report them)
    for start in list(pending):
        chain: list[str] = []
        current = start
        while current in pending and current not in placed and current not in chain:
            chain.append(current)
            current = pending[current]
        if current not in placed:
            for name in chain:
                pending.pop(name, None)
            continue
        for name in reversed(chain):
            pending.pop(name)
            frame = placed[current]
            o = objects[name]
            offset = ctx.vector(o, "offset", ZERO) or ZERO
            turned = frame.rotation
            orientation = ctx.vector(o, "orientation", None)
            if orientation is not None:
                turned = _mm(frame.rotation, _rpy(*orientation))
            where = _placement_span(scope, name, ("offset", RELATIVE_TO))
            at = _add(frame.position, _mv(frame.rotation, offset))
            here = _placed(ctx, o, at, turned, where, frame, "offset")
            here.parent = current
            placed[name] = here
            current = name
    # location facts: an object without a pose of its own at the place its fluent facts name
    # (in turn, as the runtime resolves them: a peg on a block in a slot). Facts that put it at
    # two positions leave it unplaced: the runtime refuses that world, saying why.
    waiting = dict(located_at)
    while waiting:
        progress = False
        for name, atoms in list(waiting.items()):
            wheres = [a.args[1].text for a in atoms]
            if any(w in waiting for w in wheres):
                continue
            del waiting[name]
            progress = True
            located = [(a, placed[w]) for a, w in zip(atoms, wheres, strict=True) if w in placed]
            if not located:
                continue
            atom, target = located[0]
            if any(math.dist(other.position, target.position) > 1e-9 for _, other in located[1:]):
                continue
            placed[name] = Placed(
                target.position,
                target.rotation,
                fact_file,
                atom.span,
                atom.span,
                atom.args[1].text,
                target.low,
                target.high,
                target.moved_by,
            )
        if not progress:
            break
    return placed


def _placed(
    ctx: _Context,
    o: WorldObject,
    position: Vec,
    rotation: Mat,
    where: tuple[str, ast.Span, ast.Span] | None,
    ref: Placed | None,
    translation: str,
) -> Placed:
    if where is None:
        decl = ctx.scope.objects.get(o.name)
        file = decl.file if decl is not None else ""
        span = decl.node.name.span if decl is not None else ast.Span()
        where = (file, span, span)
    low, high = (ref.low, ref.high) if ref is not None else (ZERO, ZERO)
    moved_by = list(ref.moved_by) if ref is not None else []
    frame = ref.rotation if ref is not None else IDENTITY
    nominal = ctx.value(o, translation)
    for i in range(3):
        r = ctx.ranges.get((o.name, translation, i))
        if r is None:
            continue
        base = _translation_component(nominal, i)
        if base is None:
            continue
        axis = _column(frame, i)
        a, b = r.low - base, r.high - base
        low = _add(
            low,
            (
                min(axis[0] * a, axis[0] * b),
                min(axis[1] * a, axis[1] * b),
                min(axis[2] * a, axis[2] * b),
            ),
        )
        high = _add(
            high,
            (
                max(axis[0] * a, axis[0] * b),
                max(axis[1] * a, axis[1] * b),
                max(axis[2] * a, axis[2] * b),
            ),
        )
        moved_by.append(f"{o.name}.{translation}.{'xyz'[i]}")
    return Placed(
        position, rotation, where[0], where[1], where[2], None, low, high, tuple(moved_by)
    )


def _translation_component(value: PropertyValue | None, i: int) -> float | None:
    if isinstance(value, PoseValue):
        return value.position[i]
    if isinstance(value, VectorValue) and len(value.values) == 3:
        return value.values[i]
    return None


# ---- solids ----------------------------------------------------------------------------------


@dataclass
class Solid:
    """A simulated object's solid at the start: its convex pieces (world frame) and their
    bounding box."""

    name: str
    type: str
    pieces: list[Convex]
    low: Vec
    high: Vec
    at: Placed


def _solid_pieces(ctx: _Context, o: WorldObject, shape: Shape, at: Placed) -> list[Convex]:
    """The convex pieces of the object's solid (world frame). A hole is cut as the square
    around it (the material outside the square is the solid's for certain), so that a peg in
    the hole overlaps nothing."""
    p, rot = at.position, at.rotation
    if isinstance(shape, Cylinder):
        r = ctx.scalar(o, shape.radius, shape.radius_default) or shape.radius_default
        length = ctx.scalar(o, shape.length, shape.length_default) or shape.length_default
        return [prism_piece(p, rot, r, length)]
    sx, sy, sz = ctx.vector(o, shape.size, shape.default) or shape.default
    z0 = -sz if shape.origin == "top" else 0.0
    top = z0 + sz
    # boxes in the object's frame: (x range, y range, z range)
    parts: list[tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = []
    hole = shape.hole
    if hole is None:
        parts.append(((-sx / 2, sx / 2), (-sy / 2, sy / 2), (z0, top)))
    else:
        depth = min(ctx.scalar(o, hole.depth, sz) or sz, sz)
        radius = ctx.scalar(o, hole.radius, None)
        bottom = top - depth
        if bottom > z0:
            parts.append(((-sx / 2, sx / 2), (-sy / 2, sy / 2), (z0, bottom)))
        if radius is not None:
            a = min(radius, sx / 2)
            if radius < sx / 2:
                parts.append(((radius, sx / 2), (-sy / 2, sy / 2), (bottom, top)))
                parts.append(((-sx / 2, -radius), (-sy / 2, sy / 2), (bottom, top)))
            if radius < sy / 2:
                parts.append(((-a, a), (radius, sy / 2), (bottom, top)))
                parts.append(((-a, a), (-sy / 2, -radius), (bottom, top)))
    out = []
    for (x0, x1), (y0, y1), (za, zb) in parts:
        if x1 - x0 <= 0 or y1 - y0 <= 0 or zb - za <= 0:
            continue
        centre = _add(p, _mv(rot, ((x0 + x1) / 2, (y0 + y1) / 2, (za + zb) / 2)))
        out.append(box_piece(centre, rot, ((x1 - x0) / 2, (y1 - y0) / 2, (zb - za) / 2)))
    return out


def _lowest(shape: Shape, rot: Mat, position_z: float, dims: tuple[float, ...]) -> float:
    """The world z of the lowest point of a solid of `dims` (box: size x, y, z; cylinder:
    radius, length) whose pose is at height `position_z`, turned by `rot`."""
    r20, r21, r22 = rot[2]
    if isinstance(shape, Cylinder):
        radius, length = dims
        return position_z + min(0.0, r22 * length) - radius * math.sqrt(max(0.0, 1 - r22 * r22))
    sx, sy, sz = dims
    z0 = -sz if shape.origin == "top" else 0.0
    return position_z - abs(r20) * sx / 2 - abs(r21) * sy / 2 + min(r22 * z0, r22 * (z0 + sz))


def _dims(
    ctx: _Context, o: WorldObject, shape: Shape, largest: bool
) -> tuple[tuple[float, ...], list[Range]]:
    """The solid's dimensions: nominal, or (`largest`) the largest its randomisation can draw
    (every lowest point and cross-section grows with them), with the randomisations used."""
    if isinstance(shape, Cylinder):
        if not largest:
            r = ctx.scalar(o, shape.radius, shape.radius_default)
            length = ctx.scalar(o, shape.length, shape.length_default)
            return (r or shape.radius_default, length or shape.length_default), []
        r, rr = ctx.scalar_max(o, shape.radius, shape.radius_default)
        length, lr = ctx.scalar_max(o, shape.length, shape.length_default)
        return (r, length), [x for x in (rr, lr) if x is not None]
    if not largest:
        return ctx.vector(o, shape.size, shape.default) or shape.default, []
    size, used = ctx.vector_max(o, shape.size, shape.default)
    return size, used


def _footprint(shape: Shape, dims: tuple[float, ...]) -> float:
    """The radius of the smallest circle around the solid's cross-section across its z axis
    (the axis it goes into a hole along): a cylinder's radius, a box's half diagonal."""
    if isinstance(shape, Cylinder):
        return dims[0]
    return math.hypot(dims[0], dims[1]) / 2


# ---- the checks ------------------------------------------------------------------------------


def check_physical(
    scope: Scope,
    root: ast.Module,
    objects: list[WorldObject],
    randomization: Randomization,
    fluents: set[str],
) -> None:
    """Reports (E620-E625, W106) what the world at the start cannot be, or what its
    randomisation can draw that it cannot be, then, in a world that passes them, the poses the
    arm cannot reach (E626, W110; skilang/check/reach.py). See the module docstring."""
    if not root.worlds:
        return
    errors, warned = _errors(scope), _randomised(scope)
    ctx = _Context(
        scope, {}, {}, frozenset(OBJECT_PLUGINS.names()), frozenset(SHAPE_PLUGINS.names())
    )
    types = {o.type for o in objects}
    shaped = any(ctx.shape(t) is not None for t in types)
    if not shaped and not any(ctx.placeable(t) for t in types):
        return  # nothing has a place or a shape (a planning domain): nothing to check
    world = ctx.objects = {o.name: o for o in objects}
    ctx.simulated = {o.name for o in objects if ctx.shape(o.type) is not None}
    if ctx.shape_errors:  # every type's shape is looked up by now
        _report_shape_errors(ctx, objects)
    blocks = [(b, root.path) for b in root.randomize]
    ctx.ranges = _ranges(scope, blocks, randomization, world)
    fact_nodes = [a for w in root.worlds for a in w.facts]
    located_at = _location_facts(ctx, fact_nodes, fluents) if shaped else {}
    placed = _place_all(ctx, located_at, root.path)
    broken = scope.broken_objects  # a value in error: already reported, not checked further
    _check_workspace(ctx, {n: at for n, at in placed.items() if n not in broken})
    if not shaped:  # no solids, no holes
        if _errors(scope) == errors:
            check_reach(ctx, root, randomization, placed, _randomised(scope) == warned)
        return
    carried = _carried(ctx, fact_nodes)
    solids: list[Solid] = []
    for name, o in world.items():
        found = ctx.shape(o.type)
        at = placed.get(name)
        if found is None or at is None or name in carried or name in broken:
            continue
        if not math.hypot(*at.position) <= WORKSPACE_RADIUS:
            continue  # E621 said where it is: nothing about it holds in the cell
        shape = found[1]
        if shape is None:
            _check_point_floor(ctx, o, at)
            continue
        pieces = _solid_pieces(ctx, o, shape, at)
        _check_floor(ctx, o, shape, at)
        if pieces:
            bounds = [p.bounds() for p in pieces]
            low: Vec = (
                min(b[0][0] for b in bounds),
                min(b[0][1] for b in bounds),
                min(b[0][2] for b in bounds),
            )
            high: Vec = (
                max(b[1][0] for b in bounds),
                max(b[1][1] for b in bounds),
                max(b[1][2] for b in bounds),
            )
            solids.append(Solid(name, o.type, pieces, low, high, at))
    _check_robot(ctx, solids)
    _check_overlaps(ctx, solids)
    for o in world.values():
        found = ctx.shape(o.type)
        if found is not None and found[1] is not None and o.name not in broken:
            _check_hole_depth(ctx, o, found[1])
    _check_fits(ctx, root, fluents, placed)
    if _errors(scope) == errors:  # a world these checks refuse may not hold its poses
        check_reach(ctx, root, randomization, placed, _randomised(scope) == warned)


def _errors(scope: Scope) -> int:
    return sum(d.severity == "error" for d in scope.bag.items)


def _randomised(scope: Scope) -> int:
    """How many randomised worlds the checks have warned about (W106)."""
    return sum(d.code == "W106" for d in scope.bag.items)


def _report_shape_errors(ctx: _Context, objects: list[WorldObject]) -> None:
    """E313 for each declared shape that cannot be loaded, at the type of the first object
    (in declaration order) that uses it: once, not per object."""
    reported: set[str] = set()
    for o in objects:
        found = ctx.shape(o.type)
        if found is None or found[0] not in ctx.shape_errors or found[0] in reported:
            continue
        decl = ctx.scope.objects.get(o.name)
        if decl is None:
            continue
        reported.add(found[0])
        exc = ctx.shape_errors[found[0]]
        ctx.scope.bag.error(
            "E313",
            f"the shape of '{found[0]}' cannot be loaded: {exc.message}",
            decl.file,
            decl.node.type.span,
            f"the objects of '{o.type}' are checked as their poses (points) until it is fixed; "
            f"shapes are the entry points of the group '{exc.group}'",
        )


def _location_facts(
    ctx: _Context, facts: list[ast.Atom], fluents: set[str]
) -> dict[str, list[ast.Atom]]:
    """Simulated objects without a pose of their own and the facts that place them. Others
    need no place: a location is checked where it is, not where it is put."""
    out: dict[str, list[ast.Atom]] = {}
    simulated = ctx.simulated
    for atom in facts:
        if len(atom.args) != 2 or atom.args[0].text not in simulated:
            continue
        if atom.predicate.text not in fluents or atom.args[1].text not in ctx.objects:
            continue
        name = atom.args[0].text
        if name not in out:
            o = ctx.objects[name]
            if any(ctx.value(o, p) is not None for p in (*POSITION_PROPERTIES, RELATIVE_TO)):
                continue
            out[name] = []
        out[name].append(atom)
    return out


def _carried(ctx: _Context, facts: list[ast.Atom]) -> set[str]:
    """Objects the world facts relate to an arm (`holding(arm, peg)`): its tool may carry
    them, wherever their pose says (runtime/tools.py mounts a held peg on the flange)."""
    out: set[str] = set()
    for atom in facts:
        if len(atom.args) != 2 or atom.args[1].text not in ctx.simulated:
            continue
        first = ctx.objects.get(atom.args[0].text)
        if first is None:
            continue
        if ctx.has_tool(first.type):
            out.add(atom.args[1].text)
    return out


def _warn(ctx: _Context, message: str, ranges: list[Range], *notes: str) -> bool:
    """W106 at the first (in the source) of the randomisations that can draw the world at
    fault, noting the others; False (nothing said) when no randomisation is involved."""
    if not ranges:
        return False
    ordered = sorted({id(r): r for r in ranges}.values(), key=lambda r: (r.line, r.span.column))
    first = ordered[0]
    extra = [f"with the randomisation at line {r.line}" for r in ordered[1:]]
    if any(not r.exact for r in ordered):
        extra.append(
            f"a normal without a clip counts its mean +- {UNCLIPPED_SIGMAS:g} standard deviations"
        )
    ctx.scope.bag.warning("W106", message, first.file, first.span, *extra, *notes)
    return True


def _translation_ranges(ctx: _Context, at: Placed) -> list[Range]:
    """The randomisations of translations that move the object (its own and its references')."""
    out: list[Range] = []
    for target in at.moved_by:
        obj, prop, comp = target.split(".")
        r = ctx.ranges.get((obj, prop, "xyz".index(comp)))
        if r is not None:
            out.append(r)
    return out


def _check_workspace(ctx: _Context, placed: dict[str, Placed]) -> None:
    """E621 for an object placed farther than WORKSPACE_RADIUS from the robot base (only the
    first of a chain of references: those placed relative to it are as far); W106 for one a
    randomisation of translations can move that far."""
    far: set[str] = set()
    for name, at in placed.items():
        distance = math.hypot(*at.position)
        if distance > WORKSPACE_RADIUS:
            far.add(name)
            if at.parent is not None and at.parent in far:
                continue
            ctx.scope.bag.error(
                "E621",
                f"'{name}' is {distance:.6g} m from the robot base, beyond the workspace's "
                f"{WORKSPACE_RADIUS:g} m",
                at.file,
                at.span,
                "the world frame is the robot base frame (the robot stands at the origin); "
                "every object of the cell lies within "
                f"{WORKSPACE_RADIUS:g} m of it",
            )
            continue
        if at.low == ZERO and at.high == ZERO:
            continue
        corners = [
            (x, y, z)
            for x in (at.low[0], at.high[0])
            for y in (at.low[1], at.high[1])
            for z in (at.low[2], at.high[2])
        ]
        reach = max(math.hypot(*_add(at.position, c)) for c in corners)
        if reach > WORKSPACE_RADIUS:
            far.add(name)  # those placed relative to it move with it: said once, here
            if at.parent is not None and at.parent in far:
                continue
            _warn(
                ctx,
                f"the randomisation can put '{name}' {reach:.6g} m from the robot base, beyond "
                f"the workspace's {WORKSPACE_RADIUS:g} m",
                _translation_ranges(ctx, at),
            )


def _check_point_floor(ctx: _Context, o: WorldObject, at: Placed) -> None:
    """A simulated object whose geometry the checker does not know: its pose is on it."""
    if at.position[2] < FLOOR_Z - PENETRATION:
        ctx.scope.bag.error(
            "E620",
            f"'{o.name}' is below the floor: its pose is at z = {_length(at.position[2])}",
            at.file,
            at.z_span,
            "the floor is at z = 0 (the robot base's height)",
        )


def _check_floor(ctx: _Context, o: WorldObject, shape: Shape, at: Placed) -> None:
    """E620 for a solid whose lowest point is below the floor; W106 for one the randomisation
    (of its size or of translations) can lower below it."""
    dims, _ = _dims(ctx, o, shape, largest=False)
    lowest = _lowest(shape, at.rotation, at.position[2], dims)
    if lowest < FLOOR_Z - PENETRATION:
        below = at.position[2] - lowest
        ctx.scope.bag.error(
            "E620",
            f"'{o.name}' reaches {_length(FLOOR_Z - lowest)} below the floor: its lowest point "
            f"is at z = {_length(lowest)}",
            at.file,
            at.z_span,
            (f"its lowest point is {_length(below)} below its pose" if below > 0 else "its pose")
            + f" ({_describe(shape)}); the floor is at z = 0 (the robot base's height)",
        )
        return
    largest, used = _dims(ctx, o, shape, largest=True)
    worst = _lowest(shape, at.rotation, at.position[2] + at.low[2], largest)
    if worst < FLOOR_Z - PENETRATION:
        _warn(
            ctx,
            f"the randomisation can put '{o.name}' {_length(FLOOR_Z - worst)} below the floor "
            f"(its lowest point at z = {_length(worst)})",
            used + _translation_ranges(ctx, at),
        )


def _describe(shape: Shape) -> str:
    if isinstance(shape, Cylinder):
        return "a cylinder along its z axis, its pose the centre of its bottom face"
    return f"a box, its pose the centre of its {shape.origin} face"


def _robot_models(ctx: _Context) -> dict[str, tuple[str, ast.Span]]:
    """The robot models of the cell, each with where the task first names it: those the
    world's objects name (`Robot { model ... }`, at the value), else the robots family's
    default when an object has a tool (an arm without a robot, at the arm's name)."""
    named: dict[str, tuple[str, ast.Span]] = {}
    arm: str | None = None  # the first object with a tool
    kinds: dict[str, list[str]] = {}  # type -> its properties naming a robot model
    for o in ctx.objects.values():
        props = kinds.get(o.type)
        if props is None:
            props = kinds[o.type] = [
                p
                for p in ctx.scope.property_names(o.type)
                if (spec := ctx.scope.property_spec(o.type, p)) is not None and spec.kind == "robot"
            ]
        if arm is None and ctx.has_tool(o.type):
            arm = o.name
        for prop in props:
            v = o.properties.get(prop)
            if isinstance(v, StringValue) and v.value not in named:
                named[v.value] = _where(ctx, o.name, prop)
    default = ROBOT_PLUGINS.default
    if not named and arm is not None and default is not None:
        named[default] = _where(ctx, arm, None)
    return named


def _where(ctx: _Context, name: str, prop: str | None) -> tuple[str, ast.Span]:
    """Where the value of `prop` of object `name` is written, else the object's name."""
    found = _assign(ctx.scope, name, prop) if prop is not None else None
    if found is not None:
        return found[0], found[1].value.span
    decl = ctx.scope.objects.get(name)
    return (decl.file, decl.node.name.span) if decl is not None else ("", ast.Span())


def _robot_volumes(
    ctx: _Context, model: str, where: tuple[str, ast.Span]
) -> tuple[FixedVolume, ...]:
    """The fixed volumes the robot model declares (none: no entry), E313 for an entry that
    cannot be loaded (the robot is then not checked against them)."""
    if model not in ROBOT_VOLUME_PLUGINS:
        return ()
    try:
        return ROBOT_VOLUME_PLUGINS.load(model)
    except PluginError as exc:
        ctx.scope.bag.error(
            "E313",
            f"the fixed volumes of the robot '{model}' cannot be loaded: {exc.message}",
            where[0],
            where[1],
            "the objects are not checked against the robot's fixed parts until it is fixed; "
            f"fixed volumes are the entry points of the group '{exc.group}'",
        )
        return ()


def _volume_piece(v: FixedVolume) -> Convex:
    return prism_piece((0.0, 0.0, v.z_low), IDENTITY, v.radius, v.z_high - v.z_low, sides=16)


def _check_robot(ctx: _Context, solids: list[Solid]) -> None:
    """E622 for a solid that overlaps a part of the robot fixed in every configuration (the
    base, welded to the world; the runtime's start check sees only the moving links)."""
    if not solids:
        return
    for model, where in _robot_models(ctx).items():
        for volume in _robot_volumes(ctx, model, where):
            piece = _volume_piece(volume)
            box = piece.bounds()
            for s in solids:
                if not _boxes_overlap(box, (s.low, s.high), PENETRATION):
                    continue
                depth = max(penetration(piece, p) for p in s.pieces)
                if depth > PENETRATION:
                    ctx.scope.bag.error(
                        "E622",
                        f"'{s.name}' overlaps the {model}'s {volume.part} at the start (by "
                        f"{_length(depth)})",
                        s.at.file,
                        s.at.span,
                        f"the {model}'s {volume.part} fills a cylinder of radius "
                        f"{_length(volume.radius)} about the z axis from z = "
                        f"{_length(volume.z_low)} to {_length(volume.z_high)} in every "
                        "configuration (the world frame is the robot base frame)",
                    )


def _check_overlaps(ctx: _Context, solids: list[Solid]) -> None:
    """E623 for a solid that overlaps another at the start: a sweep along x over their
    bounding boxes, each solid reported once (at its first overlap)."""
    order = sorted(range(len(solids)), key=lambda i: solids[i].low[0])
    active: list[int] = []
    for i in order:
        s = solids[i]
        active = [j for j in active if solids[j].high[0] > s.low[0] + PENETRATION]
        for j in active:
            other = solids[j]
            if not _boxes_overlap((s.low, s.high), (other.low, other.high), PENETRATION):
                continue
            depth = max((penetration(a, b) for a in s.pieces for b in other.pieces), default=0.0)
            if depth > PENETRATION:
                first, second = sorted(
                    (s, other), key=lambda x: (x.at.file, x.at.span.line, x.at.span.column)
                )
                ctx.scope.bag.error(
                    "E623",
                    f"'{second.name}' overlaps '{first.name}' at the start (by {_length(depth)})",
                    second.at.file,
                    second.at.span,
                    f"'{first.name}' is placed at line {first.at.span.line}; two solids cannot "
                    "share space: move one of them",
                )
                break
        active.append(i)


def _check_hole_depth(ctx: _Context, o: WorldObject, shape: Shape) -> None:
    """E625 for a hole deeper than its solid is high; W106 for one its randomisation can
    make so."""
    if not isinstance(shape, Box) or shape.hole is None:
        return
    depth = ctx.scalar(o, shape.hole.depth, None)
    if depth is None:
        return  # the whole height
    size = ctx.vector(o, shape.size, shape.default) or shape.default
    found = _assign(ctx.scope, o.name, shape.hole.depth)
    decl = ctx.scope.objects.get(o.name)
    if found is not None:
        file, span = found[0], found[1].value.span
    elif decl is not None:
        file, span = decl.file, decl.node.name.span
    else:
        return
    if depth > size[2] + 1e-9:
        ctx.scope.bag.error(
            "E625",
            f"the hole of '{o.name}' is {_length(depth)} deep, but '{o.name}' is only "
            f"{_length(size[2])} high",
            file,
            span,
            f"a hole runs down from the top face: '{shape.hole.depth}' is at most the height "
            f"(`{shape.size}` z), or leave it out for a hole through the whole height",
        )
        return
    deepest, depth_range = ctx.scalar_max(o, shape.hole.depth, depth)
    height_range = ctx.ranges.get((o.name, shape.size, 2))
    lowest = height_range.low if height_range is not None else size[2]
    if deepest > lowest + 1e-9:
        _warn(
            ctx,
            f"the randomisation can make the hole of '{o.name}' {_length(deepest)} deep in a "
            f"box {_length(lowest)} high",
            [r for r in (depth_range, height_range) if r is not None],
        )


def _receptacle(ctx: _Context, name: str, placed: dict[str, Placed]) -> Receptacle | None:
    """The hole of an object with one, or the slot a location on an object with slots is."""
    o = ctx.objects.get(name)
    if o is None:
        return None
    found = ctx.shape(o.type)
    shape = found[1] if found is not None else None
    if isinstance(shape, Box) and shape.hole is not None:
        radius = ctx.scalar(o, shape.hole.radius, None)
        if radius is None:
            return None
        low, _ = ctx.scalar_min(o, shape.hole.radius, radius)
        return Receptacle(radius, low, f"the hole of '{name}'", name, shape.hole.radius)
    ref = ctx.value(o, RELATIVE_TO)
    if not isinstance(ref, RefValue) or any(
        ctx.value(o, p) is not None for p in POSITION_PROPERTIES
    ):
        return None
    owner = ctx.objects.get(ref.object)
    if owner is None:
        return None
    found = ctx.shape(owner.type)
    shape = found[1] if found is not None else None
    if not isinstance(shape, Box) or shape.slots is None:
        return None
    offset = ctx.vector(o, "offset", ZERO) or ZERO
    if abs(offset[2]) >= shape.slots.on_face:
        return None
    radius = ctx.scalar(owner, shape.slots.radius, shape.slots.radius_default)
    assert radius is not None
    low, _ = ctx.scalar_min(owner, shape.slots.radius, radius)
    what = f"the slot '{name}' of '{owner.name}'"
    return Receptacle(radius, low, what, owner.name, shape.slots.radius, name)


def _hole_typed(ctx: _Context, type_name: str) -> bool:
    found = ctx.shape(type_name)
    return found is not None and isinstance(found[1], Box) and found[1].hole is not None


def _fit_pairs(
    ctx: _Context, atom: ast.Atom, fluents: set[str], placed: dict[str, Placed]
) -> Iterator[tuple[str, str, Receptacle]]:
    """The (solid, receptacle) pairs an atom puts together: a fluent fact or goal `p(a, b)`
    puts `a` at `b` (runtime/world.py's location facts), and a predicate parameter whose type
    has a hole relates it to every argument that is a solid of a type without one
    (`inserted(peg: Peg, box: HoleBox)`)."""
    names = [a.text for a in atom.args]
    seen: set[tuple[str, str]] = set()
    if atom.predicate.text in fluents and len(names) == 2:
        r = _receptacle(ctx, names[1], placed)
        if r is not None:
            seen.add((names[0], names[1]))
            yield names[0], names[1], r
    pdecl = ctx.scope.predicates.get(atom.predicate.text)
    if pdecl is None or len(pdecl.node.params) != len(names):
        return
    params = [p.type.text for p in pdecl.node.params]
    holes = [j for j, t in enumerate(params) if _hole_typed(ctx, t)]
    for j in holes:
        r = _receptacle(ctx, names[j], placed)
        if r is None:
            continue
        for i, t in enumerate(params):
            if i == j or _hole_typed(ctx, t) or (names[i], names[j]) in seen:
                continue
            seen.add((names[i], names[j]))
            yield names[i], names[j], r


def _check_fits(
    ctx: _Context, root: ast.Module, fluents: set[str], placed: dict[str, Placed]
) -> None:
    """E624 for a solid that the world facts or the goal put into a hole or a slot too narrow
    for it; W106 for one the randomisation (of either) can make too narrow. Once per pair."""
    atoms: list[ast.Atom] = [a for w in root.worlds for a in w.facts]
    atoms.extend(lit.atom for g in root.goals for lit in g.literals if not lit.negated)
    done: set[tuple[str, str]] = set()
    simulated = ctx.simulated
    for atom in atoms:
        if not any(a.text in simulated for a in atom.args):
            continue  # no solid among them (most facts of a large world)
        for name, where, r in _fit_pairs(ctx, atom, fluents, placed):
            broken = ctx.scope.broken_objects
            if (name, where) in done or {name, r.owner, r.slot} & broken:
                continue
            o = ctx.objects.get(name)
            found = ctx.shape(o.type) if o is not None else None
            if o is None or found is None or found[1] is None:
                continue
            done.add((name, where))
            shape = found[1]
            dims, _ = _dims(ctx, o, shape, largest=False)
            width = _footprint(shape, dims)
            what = "radius" if isinstance(shape, Cylinder) else "half diagonal"
            kind = "hole" if r.slot is None else "slot"
            if width >= r.radius:
                ctx.scope.bag.error(
                    "E624",
                    f"'{name}' does not fit {r.what}: its {what} is {_length(width)}, the "
                    f"{kind}'s radius {_length(r.radius)}",
                    root.path,
                    atom.span,
                    f"`{atom.predicate.text}({', '.join(a.text for a in atom.args)})` puts "
                    f"'{name}' into it; it needs a clearance: '{r.prop}' of '{r.owner}' must be "
                    f"larger than {_length(width)}",
                )
                continue
            largest, used = _dims(ctx, o, shape, largest=True)
            widest = _footprint(shape, largest)
            hole_range = ctx.ranges.get((r.owner, r.prop, None))
            if widest >= r.low:
                _warn(
                    ctx,
                    f"the randomisation can make '{name}' too wide for {r.what}: its {what} up "
                    f"to {_length(widest)}, the {kind}'s radius down to {_length(r.low)}",
                    [*used, *([hole_range] if hole_range is not None else [])],
                    f"`{atom.predicate.text}({', '.join(a.text for a in atom.args)})` (line "
                    f"{atom.span.line}) puts '{name}' into it",
                )
