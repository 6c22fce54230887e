"""The solids of object types and the fixed parts of robots: declared data, one source for the
checker and the runtime.

Two plug-in families of skilang/plugins.py hold them, by name:

- `skilang.shapes`: object type name -> a `Shape` (a `Box` or a `Cylinder`), the solid of the
  objects of that type: which declared properties give its extent, their defaults, where its
  `pose` sits on it, and the hole or slots it offers. The physical checks
  (skilang/check/physical.py) read it; the object builder of the same name in
  `skilang.objects` takes its defaults from it (runtime/objects/*.py).
- `skilang.robot_volumes`: robot model name (as in `skilang.robots`) -> a tuple of
  `FixedVolume`, the parts of the robot that occupy the same space in every joint
  configuration (the physical checks' E622).

This module imports nothing but the standard library: the compiler loads these entry points
while checking a task and never imports the runtime or MuJoCo (tests/test_packaging.py), and
a third-party package's module that declares a shape must be as light. `shape_problem` and
`volumes_problem` are the families' interface checks. The standard library's declarations are
at the end (registered in skilang's pyproject.toml); tests/test_physical_checks.py checks each
against its builder's geometry and the robot's MJCF file.

Units SI (m); frames: an object's frame is its pose (z up through the solid as stated below);
a robot's volumes are in the world frame, which is the robot base frame (z up, the floor at
z = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class Hole:
    """A vertical round hole from the centre of the top face down the solid's z axis."""

    radius: str  #: the property of its radius (m; no default: the hole needs one)
    depth: str  #: the property of its depth from the top face (m; default: the solid's height)


@dataclass(frozen=True)
class Slots:
    """Round slots at the locations placed `relative_to` the solid on its top face (an
    `offset` with |z| < `on_face`, m): an object put there stands in a collar of `radius` (m)
    and of height `depth` (m) on that face."""

    radius: str
    radius_default: float
    depth: str
    depth_default: float
    on_face: float = 1e-3


@dataclass(frozen=True)
class Box:
    """A box of `size` (x, y, z; m, the object's frame) centred on the pose's z axis, its
    `origin` (the pose) at the centre of its top or bottom face."""

    size: str
    default: tuple[float, float, float]
    origin: Literal["top", "bottom"]
    hole: Hole | None = None
    slots: Slots | None = None


@dataclass(frozen=True)
class Cylinder:
    """A cylinder of `radius` and `length` (m) along the pose's z axis, its origin (the pose)
    at the centre of its bottom face."""

    radius: str
    radius_default: float
    length: str
    length_default: float


Shape = Box | Cylinder


@dataclass(frozen=True)
class FixedVolume:
    """A part of the robot that occupies the same space in every joint configuration: a
    vertical cylinder of `radius` about the base's z axis from `z_low` to `z_high` (world
    frame, m). It lies inside the part's collision geometry, so a solid that overlaps it
    certainly collides with the robot. `part` names it in messages (and its collision geom,
    `<part>_col`, in the robot's MJCF file)."""

    part: str
    radius: float
    z_low: float
    z_high: float


# ---- the families' interface checks -------------------------------------------------------------


def _length_problem(what: str, value: object) -> str | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"{what} is {value!r}, not a length (m)"
    if not math.isfinite(value) or value <= 0:
        return f"{what} is {value!r}, not a positive finite length (m)"
    return None


def _property_problem(what: str, value: object) -> str | None:
    if not isinstance(value, str) or not value.isidentifier():
        return f"{what} is {value!r}, not a property name"
    return None


def shape_problem(name: str, obj: object) -> str | None:
    """Why `obj` is not a usable `Shape` (None when it is): its property names are names and
    its defaults positive finite lengths (m), so that no check divides by or compares with
    something else. `name` is its entry point's name (unused: a shape may be shared)."""
    if isinstance(obj, Cylinder):
        return (
            _property_problem("its `radius`", obj.radius)
            or _length_problem("its `radius_default`", obj.radius_default)
            or _property_problem("its `length`", obj.length)
            or _length_problem("its `length_default`", obj.length_default)
        )
    if not isinstance(obj, Box):
        return f"got {obj!r}"
    if obj.origin not in ("top", "bottom"):
        return f"its `origin` is {obj.origin!r}, not 'top' or 'bottom'"
    if not isinstance(obj.default, tuple) or len(obj.default) != 3:
        return f"its `default` is {obj.default!r}, not a size (x, y, z)"
    problem = _property_problem("its `size`", obj.size) or next(
        (p for i, v in enumerate(obj.default) if (p := _length_problem(f"default[{i}]", v))),
        None,
    )
    if problem is not None:
        return problem
    if obj.hole is not None:
        if not isinstance(obj.hole, Hole):
            return f"its `hole` is {obj.hole!r}, not a skilang.shapes.Hole"
        problem = _property_problem("its hole's `radius`", obj.hole.radius) or (
            _property_problem("its hole's `depth`", obj.hole.depth)
        )
        if problem is not None:
            return problem
    if obj.slots is not None:
        s = obj.slots
        if not isinstance(s, Slots):
            return f"its `slots` is {s!r}, not a skilang.shapes.Slots"
        return (
            _property_problem("its slots' `radius`", s.radius)
            or _length_problem("its slots' `radius_default`", s.radius_default)
            or _property_problem("its slots' `depth`", s.depth)
            or _length_problem("its slots' `depth_default`", s.depth_default)
            or _length_problem("its slots' `on_face`", s.on_face)
        )
    return None


def volumes_problem(name: str, obj: object) -> str | None:
    """Why `obj` is not a robot's fixed volumes (None when it is): a tuple of `FixedVolume`,
    each of a positive finite radius (m) and a finite z range from low to high (m)."""
    if not isinstance(obj, tuple) or not all(isinstance(v, FixedVolume) for v in obj):
        return f"got {obj!r}, not a tuple of skilang.shapes.FixedVolume"
    for v in obj:
        problem = _length_problem(f"the radius of '{v.part}'", v.radius)
        if problem is not None:
            return problem
        finite = all(isinstance(z, int | float) and math.isfinite(z) for z in (v.z_low, v.z_high))
        if not finite or not v.z_low < v.z_high:
            return f"the z range of '{v.part}' is [{v.z_low!r}, {v.z_high!r}], not low < high"
    return None


# ---- the standard library's declarations ------------------------------------------------------
# Entry points in skilang's pyproject.toml, under the names of the builders (runtime/objects/*.py)
# that take their defaults from them.

#: `HoleBox` (runtime/objects/hole_box.py): a fixture whose pose is the centre of its top face,
#: where its hole opens (the hole's radius has no default: a task gives it).
HOLE_BOX_HOLE = Hole("hole_radius", "hole_depth")
HOLE_BOX = Box("size", (0.12, 0.12, 0.10), "top", hole=HOLE_BOX_HOLE)
#: `PushObject` (runtime/objects/push_object.py): a free box standing on its pose.
PUSH_OBJECT = Box("size", (0.1, 0.1, 0.05), "bottom")
#: `Peg` (runtime/objects/peg.py): a free cylinder standing on its tip, its pose.
PEG = Cylinder("radius", 0.005, "length", 0.06)
#: `Tray` (runtime/objects/tray.py): a plate whose pose is the centre of its top face, a slot
#: at each location placed on that face.
TRAY_SLOTS = Slots("slot_radius", 0.007, "slot_depth", 0.015)
TRAY = Box("size", (0.30, 0.12, 0.03), "top", slots=TRAY_SLOTS)
#: `Table` (runtime/objects/table.py): a slab below its pose, the centre of its top face.
TABLE = Box("size", (0.70, 1.20, 0.04), "top")

#: `iiwa14` (runtime/assets/iiwa14.xml, the robot `skilang.runtime.robot.IIWA14`): the base's
#: cylinder (welded to the world), and link 1's capsule, which turns about its own axis with
#: joint 1 (its cylindrical part only).
IIWA14_VOLUMES = (
    FixedVolume("base", 0.09, 0.0, 0.15),
    FixedVolume("link1", 0.07, 0.1875, 0.3475),
)
