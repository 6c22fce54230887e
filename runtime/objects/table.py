"""`Table`: a fixture, a table top the other objects stand on.

Its `pose` is the centre of its top face; it is a slab of `size` (default 0.7 x 1.2 x 0.04 m)
below it. A world with a table of its own gets no default table from the scene (its geometry
says it `supports` the rest).
"""

from __future__ import annotations

import mujoco
import numpy as np
from skilang.runtime.objects.base import (
    SUPPORTS,
    ObjectGeometry,
    add_box,
    box_geometry,
    object_name,
)
from skilang.runtime.world import WorldInstance

DEFAULT_SIZE = np.array([0.70, 1.20, 0.04])  # m


class TableBuilder:
    def geometry(self, world: WorldInstance, name: str) -> ObjectGeometry:
        size = world.vector(name, "size", DEFAULT_SIZE)
        g = box_geometry(size, -float(size[2]), free=False)
        return ObjectGeometry(g.anchors, g.region, g.bottom, extra={SUPPORTS: 1.0})

    def build(
        self, body: mujoco.MjsBody, world: WorldInstance, name: str, geometry: ObjectGeometry
    ) -> None:
        sx, sy, sz = world.vector(name, "size", DEFAULT_SIZE)
        half, centre = (sx / 2, sy / 2, sz / 2), (0.0, 0.0, -sz / 2)
        add_box(body, object_name(name, "top"), half, centre, rgba=(0.75, 0.7, 0.6, 1.0))


BUILDER = TableBuilder()
