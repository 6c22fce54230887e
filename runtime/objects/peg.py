"""`Peg`: a free cylinder of `radius` and `length`, standing on its tip.

Its solid and its defaults are the declared shape `skilang.shapes.PEG` (entry point `Peg` of
`skilang.shapes`). Its `pose` is the centre of its bottom face (the tip that goes into a hole
first), its z axis runs along the peg to the top face. A gripper closes on it
`GRASP_BELOW_TOP` below its top (anchor `grasp`), so that most of the peg sticks out below the
fingers. A peg the arm holds in the world facts with `tool "peg"` is mounted on the flange
instead (runtime/tools.py).
"""

from __future__ import annotations

import mujoco
import numpy as np

from skilang.runtime import contact
from skilang.runtime.objects.base import (
    BOTTOM,
    CENTER,
    GRASP,
    ORIGIN,
    TOP,
    ObjectGeometry,
    object_name,
    set_inertia,
)
from skilang.runtime.world import WorldInstance
from skilang.shapes import PEG

DEFAULT_MASS = 0.05  # kg
GRASP_BELOW_TOP = 0.015  # m: the centre of the finger pads below the peg's top face


class PegBuilder:
    def geometry(self, world: WorldInstance, name: str) -> ObjectGeometry:
        r = world.scalar(name, PEG.radius, PEG.radius_default)
        length = world.scalar(name, PEG.length, PEG.length_default)
        grasp = max(length - GRASP_BELOW_TOP, length / 2)
        anchors = {
            ORIGIN: np.zeros(3),
            BOTTOM: np.zeros(3),
            CENTER: np.array([0.0, 0.0, length / 2]),
            TOP: np.array([0.0, 0.0, length]),
            GRASP: np.array([0.0, 0.0, grasp]),
        }
        region = (np.array([-r, -r, 0.0]), np.array([r, r, length]))
        return ObjectGeometry(
            anchors, region, 0.0, free=True, extra={"radius": r, "length": length}
        )

    def build(
        self, body: mujoco.MjsBody, world: WorldInstance, name: str, geometry: ObjectGeometry
    ) -> None:
        r, length = geometry.extra["radius"], geometry.extra["length"]
        mass = world.scalar(name, "mass", DEFAULT_MASS)
        axial = mass * r * r / 2
        lateral = mass * (3 * r * r + length * length) / 12
        set_inertia(body, mass, geometry.anchor(CENTER), (lateral, lateral, axial))
        g = body.add_geom()
        g.name = object_name(name, "geom")
        g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        g.size = [r, length / 2, 0]
        g.pos = [0, 0, length / 2]
        g.rgba = [0.8, 0.2, 0.2, 1]
        contact.apply(g)


BUILDER = PegBuilder()
