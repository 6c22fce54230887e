"""What the checker knows of the cell's geometry and of plausible values: data only, read-only.

The compiler imports no runtime and no plug-in. What it checks physically comes from here:

- the stated plausible bounds: the floor, the workspace's extent, the masses of things, the
  spread a randomisation may have without a clip, and the penetration below which touching
  solids (a peg standing on a plate) are not overlapping;
- the solids of the object types the runtime simulates (the entry-point group
  `skilang.objects` names them; runtime/objects builds them): which declared properties give
  their extent, their defaults, where their `pose` sits on them and the holes or slots they
  offer. A type without an entry here but with an installed builder is a point (its pose);
  tests/test_physical_checks.py checks every entry against its builder's geometry;
- the parts of each robot model (entry-point group `skilang.robots`) that occupy the same
  space in every joint configuration (the base welded to the world, and links whose collision
  geometry is symmetric about the first joint's axis), checked against the robot's MJCF file
  by the same test.

Units SI (m, kg, rad); frames: the world frame is the robot base frame, z up, the floor at
z = 0 (runtime/scene.py); an object's frame is its pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from skilang.model import Bounds

#: The floor's height (m, world frame): every simulated solid's lowest point is above it.
FLOOR_Z = 0.0
#: The farthest any object may be from the robot base (m): the cell the runtime simulates is a
#: table within an arm's reach (the iiwa 14 reaches 0.82 m); 10 m leaves room for any fixed
#: arm and its surroundings, and refuses the typo that puts a box 1e6 m away.
WORKSPACE_RADIUS = 10.0
#: How deep (m) two solids (or a solid and the floor) may interpenetrate before it is an
#: overlap: touching (a peg standing on a plate, a box on the floor) is not, and the runtime's
#: start-collision check allows the same (runtime/scene.py, START_PENETRATION).
PENETRATION = 1e-3

#: Plausible bounds of every value of a dimension, whatever the property (world values, type
#: defaults and every value a randomisation can draw): a mass is positive and at most a tonne
#: (heavier than anything a cell's fixture or workpiece is; 1e30 kg breaks the simulation).
PLAUSIBLE: dict[str, Bounds] = {
    "mass": Bounds(low=0.0, low_open=True, high=1000.0),
}

#: The largest standard deviation (SI) of a `normal` randomisation without a clip, by
#: dimension: its draws are unbounded, and beyond these spreads a draw is another world, not a
#: perturbation of this one (10 cm of position; half a turn of angle covers every orientation).
MAX_UNCLIPPED_STD: dict[str, float] = {
    "length": 0.1,
    "angle": math.pi,
}
#: The normal draws the geometric warnings consider for a randomisation without a clip: its
#: mean +- this many standard deviations (99.7 % of them).
UNCLIPPED_SIGMAS = 3.0


@dataclass(frozen=True)
class Hole:
    """A vertical round hole from the centre of the top face down the solid's z axis."""

    radius: str  #: the property of its radius (no default: the hole needs one)
    depth: str  #: the property of its depth from the top face (default: the solid's height)


@dataclass(frozen=True)
class Slots:
    """Round slots at the locations placed `relative_to` the solid on its top face (an
    `offset` with |z| < `on_face`): an object put there stands in a collar of `radius`."""

    radius: str
    radius_default: float
    on_face: float = 1e-3


@dataclass(frozen=True)
class Box:
    """A box of `size` (x, y, z; m) centred on the pose's z axis, its `origin` (the pose) at
    the centre of its top or bottom face."""

    size: str
    default: tuple[float, float, float]
    origin: Literal["top", "bottom"]
    hole: Hole | None = None
    slots: Slots | None = None


@dataclass(frozen=True)
class Cylinder:
    """A cylinder along the pose's z axis, its origin (the pose) at the centre of its bottom
    face."""

    radius: str
    radius_default: float
    length: str
    length_default: float


Shape = Box | Cylinder

#: The solids of the object types with a builder, by the builder's entry-point name (an object
#: uses its type's entry or its nearest ancestor's, as the runtime picks builders). The
#: defaults are the builders' (runtime/objects/*.py).
SHAPES: dict[str, Shape] = {
    "HoleBox": Box("size", (0.12, 0.12, 0.10), "top", hole=Hole("hole_radius", "hole_depth")),
    "PushObject": Box("size", (0.1, 0.1, 0.05), "bottom"),
    "Peg": Cylinder("radius", 0.005, "length", 0.06),
    "Tray": Box("size", (0.30, 0.12, 0.03), "top", slots=Slots("slot_radius", 0.007)),
    "Table": Box("size", (0.70, 1.20, 0.04), "top"),
}


@dataclass(frozen=True)
class FixedVolume:
    """A part of the robot that occupies the same space in every joint configuration: a
    vertical cylinder about the base's z axis (world frame, m). It lies inside the part's
    collision geometry, so a solid that overlaps it certainly collides with the robot."""

    part: str
    radius: float
    z_low: float
    z_high: float


#: By robot model (the `skilang.robots` entry-point name, `Robot { model "NAME" }`).
ROBOT_VOLUMES: dict[str, tuple[FixedVolume, ...]] = {
    # runtime/assets/iiwa14.xml: the base's cylinder (welded to the world), and link 1's
    # capsule, which turns about its own axis with joint 1 (its cylindrical part only).
    "iiwa14": (
        FixedVolume("base", 0.09, 0.0, 0.15),
        FixedVolume("link1", 0.07, 0.1875, 0.3475),
    ),
}
#: The model of an arm that names no robot (the runtime's default, runtime/plugins.py).
DEFAULT_ROBOT = "iiwa14"
