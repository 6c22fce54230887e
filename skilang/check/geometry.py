"""What the checker knows of the cell and of plausible values: data only, read-only.

The compiler imports no runtime. What it checks physically comes from here and from the
plug-ins' declared data:

- here, the stated plausible bounds: the floor, the workspace's extent, the masses of things,
  the spread a randomisation may have without a clip, and the penetration below which touching
  solids (a peg standing on a plate) are not overlapping;
- the solids of the object types (the plug-in family `skilang.shapes`, by the names of their
  builders in `skilang.objects`) and the parts of each robot model fixed in every joint
  configuration (`skilang.robot_volumes`, by the names of `skilang.robots`): declared once, as
  data, in skilang/shapes.py for the standard library and in any installed package for its
  own; the runtime's builders take their defaults from the same declarations.
  tests/test_physical_checks.py checks skilang's own against its builders' geometry and the
  robot's MJCF file.

Units SI (m, kg, rad); frames: the world frame is the robot base frame, z up, the floor at
z = 0 (runtime/scene.py); an object's frame is its pose.
"""

from __future__ import annotations

import math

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
