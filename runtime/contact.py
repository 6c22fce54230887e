"""The contact settings and collision classes every colliding geom of a scene uses.

Settings follow REFERENCE section 6 (elliptic cones, impratio 10, condim 4, soft contacts),
which kept a 2.5 mm-clearance insertion stable. Collision classes: the world (fixtures, free
objects, the table) collides with itself and with the robot; the robot's links and tools
collide with the world only.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco

CONDIM = 4
FRICTION = (0.5, 0.005, 0.0001)  # sliding, torsional, rolling
SOLREF = (0.004, 1.0)
SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)

WORLD = (1, 3)  # contype, conaffinity: collides with the robot (contype 2) and itself
ROBOT = (2, 1)


def apply(
    geom: mujoco.MjsGeom,
    classes: tuple[int, int] = WORLD,
    friction: Sequence[float] | None = None,
    condim: int = CONDIM,
) -> mujoco.MjsGeom:
    """Gives `geom` the scene's contact settings, its collision classes and, if given, its own
    friction (sliding, torsional, rolling)."""
    geom.contype, geom.conaffinity = classes
    geom.condim = condim
    geom.friction = list(FRICTION if friction is None else friction)
    geom.solref = list(SOLREF)
    geom.solimp = list(SOLIMP)
    return geom
