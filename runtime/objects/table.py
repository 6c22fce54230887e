"""`Table`: a fixture, a table top the other objects stand on.

Its `pose` is the centre of its top face; it is a slab of `size` below it (default 0.7 x 1.2 x
0.04 m: the declared shape `skilang.shapes.TABLE`, entry point `Table` of `skilang.shapes`). A
world with a table of its own gets no default table from the scene (its geometry says it
`supports` the rest).
"""

from __future__ import annotations

import mujoco

from skilang.runtime.objects.base import (
    SUPPORTS,
    ObjectGeometry,
    add_box,
    box_geometry,
    box_size,
    object_name,
)
from skilang.runtime.world import WorldInstance
from skilang.shapes import TABLE


class TableBuilder:
    def geometry(self, world: WorldInstance, name: str) -> ObjectGeometry:
        size = box_size(world, name, TABLE)
        g = box_geometry(size, -float(size[2]), free=False)
        return ObjectGeometry(g.anchors, g.region, g.bottom, extra={SUPPORTS: 1.0})

    def build(
        self, body: mujoco.MjsBody, world: WorldInstance, name: str, geometry: ObjectGeometry
    ) -> None:
        sx, sy, sz = box_size(world, name, TABLE)
        half, centre = (sx / 2, sy / 2, sz / 2), (0.0, 0.0, -sz / 2)
        add_box(body, object_name(name, "top"), half, centre, rgba=(0.75, 0.7, 0.6, 1.0))


BUILDER = TableBuilder()
