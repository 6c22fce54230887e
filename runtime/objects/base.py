"""What an object builder is: the geometry it states about an object, and the bodies it adds.

An object's frame is its pose: the origin at the pose's position, the axes its rotation (world
frame, m). Builders state the object's *anchors* in that frame, named points that skills and
reward terms read instead of branching on type names:

- `origin`: the pose itself; every object has it;
- `top`, `bottom`, `center`: the centres of its top face, its bottom face and its volume;
- `mouth`: where a hole or cavity opens (a hole box's top-face centre);
- `grasp`: where a two-finger gripper closes on it (the centre of the finger pads).

A builder also states the `region` a tool should reach in it (`ee_distance_to_box`: a hole's
axis, a box's volume) and its lowest point (the table sits under the lowest fixture or free
object). `geometry()` reads world values only (no MuJoCo): the reward terms and the robot's
belief use it without a scene. `build()` adds the object's geoms (and, for a free object, its
inertia) to the body the scene placed at the object's pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np

from skilang.runtime import contact
from skilang.runtime.world import WorldInstance
from skilang.shapes import Box

ORIGIN, TOP, BOTTOM, CENTER, MOUTH, GRASP = "origin", "top", "bottom", "center", "mouth", "grasp"
#: `ObjectGeometry.extra` key of a surface the other objects stand on: the scene adds no table.
SUPPORTS = "supports"
#: Task objects live in their own MuJoCo namespace, so that any skilang name (`table`, `base`,
#: `link1`, `tool`, ...) is legal: object `box` is body `obj:box`, its parts `obj:box/ring00`.
OBJECT_PREFIX = "obj:"


def object_name(name: str, part: str = "") -> str:
    """The MuJoCo name of task object `name` (or of one of its parts)."""
    return f"{OBJECT_PREFIX}{name}/{part}" if part else f"{OBJECT_PREFIX}{name}"


def task_object(mujoco_name: str) -> str | None:
    """The task object a MuJoCo body/geom/site name belongs to (None: the robot or scene)."""
    if not mujoco_name.startswith(OBJECT_PREFIX):
        return None
    return mujoco_name[len(OBJECT_PREFIX) :].split("/", 1)[0]


@dataclass(frozen=True)
class ObjectGeometry:
    """An object's geometry in its own frame (m). `free`: a body on a free joint (it moves when
    pushed or grasped); else a fixture welded to the world."""

    anchors: dict[str, np.ndarray]
    region: tuple[np.ndarray, np.ndarray]  # lower and upper corner, object frame
    bottom: float  # z of the lowest point, object frame
    free: bool = False
    extra: dict[str, float] = field(default_factory=dict)

    def anchor(self, name: str, owner: str = "") -> np.ndarray:
        """The anchor `name` (object frame, m). Raises KeyError naming the ones it has."""
        point = self.anchors.get(name)
        if point is None:
            have = ", ".join(sorted(self.anchors))
            raise KeyError(f"object '{owner}' has no anchor '{name}' (it has {have})")
        return point


def box_size(world: WorldInstance, name: str, shape: Box) -> np.ndarray:
    """The `size` (x, y, z; m) of object `name`: its value, else the default of the type's
    declared shape (skilang/shapes.py), the one source the checker reads too."""
    return world.vector(name, shape.size, np.array(shape.default, dtype=float))


def box_geometry(size: np.ndarray, z0: float, free: bool, **anchors: np.ndarray) -> ObjectGeometry:
    """The geometry of a box of `size` (m) whose bottom face is at z = `z0` in its frame, with
    its faces' anchors and any extra ones."""
    sx, sy, sz = (float(v) for v in size)
    lo, hi = np.array([-sx / 2, -sy / 2, z0]), np.array([sx / 2, sy / 2, z0 + sz])
    points = {
        ORIGIN: np.zeros(3),
        BOTTOM: np.array([0.0, 0.0, z0]),
        CENTER: np.array([0.0, 0.0, z0 + sz / 2]),
        TOP: np.array([0.0, 0.0, z0 + sz]),
        **anchors,
    }
    return ObjectGeometry(points, (lo, hi), z0, free)


class ObjectBuilder(Protocol):
    """Builds the objects of one type (and its subtypes without a builder of their own)."""

    def geometry(self, world: WorldInstance, name: str) -> ObjectGeometry: ...

    def build(
        self, body: mujoco.MjsBody, world: WorldInstance, name: str, geometry: ObjectGeometry
    ) -> None: ...


def add_box(
    body: mujoco.MjsBody,
    name: str,
    half: tuple[float, float, float],
    pos: tuple[float, float, float],
    quat: np.ndarray | None = None,
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 1.0),
) -> mujoco.MjsGeom:
    """A colliding box geom of half sizes `half` at `pos` in `body` (m)."""
    g = body.add_geom()
    g.name = name
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = list(half)
    g.pos = list(pos)
    if quat is not None:
        g.quat = list(quat)
    g.rgba = list(rgba)
    contact.apply(g)
    return g


def add_ring(
    body: mujoco.MjsBody,
    prefix: str,
    center: tuple[float, float],
    radius: float,
    thickness: float,
    z_bottom: float,
    z_top: float,
    segments: int = 20,
    rgba: tuple[float, float, float, float] = (0.55, 0.55, 0.6, 1.0),
) -> None:
    """A round hole's wall: `segments` boxes on a ring around `center` (x, y), from `z_bottom`
    to `z_top` (m, body frame). MuJoCo collides convex shapes only, so the free space is a
    polygon circumscribing a circle of `radius` (1.2 % wider with 20 segments)."""
    half_width = (radius + thickness) * math.tan(math.pi / segments)
    hd = (z_top - z_bottom) / 2
    r = radius + thickness / 2
    for i in range(segments):
        phi = 2 * math.pi * i / segments
        quat = np.array([math.cos(phi / 2), 0, 0, math.sin(phi / 2)])
        add_box(
            body,
            f"{prefix}{i:02d}",
            (thickness / 2, half_width, hd),
            (center[0] + r * math.cos(phi), center[1] + r * math.sin(phi), z_bottom + hd),
            quat,
            rgba,
        )


def set_inertia(
    body: mujoco.MjsBody,
    mass: float,
    com: np.ndarray,
    inertia: tuple[float, float, float],
) -> None:
    """A free object's explicit inertial: `mass` (kg), centre of mass `com` (m, object frame),
    principal moments (kg m^2) along its axes. Its geoms then carry no mass of their own."""
    body.mass = mass
    body.ipos = list(com)
    body.inertia = list(inertia)
    body.explicitinertial = True
