"""`HoleBox`: a fixture, a box with a vertical round hole.

Its solid and its defaults are the declared shape `skilang.shapes.HOLE_BOX` (entry point
`HoleBox` of `skilang.shapes`). Its `pose` is the centre of its top face, where the hole opens
(anchor `mouth`); the hole runs down its z axis, `hole_depth` deep (the whole height when not
given). The wall around the hole is a ring of boxes inside a frame of four boxes (MuJoCo
collides convex shapes only); the region a tool should reach is the hole's axis, mouth to
bottom.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from skilang.runtime.objects.base import (
    MOUTH,
    ObjectGeometry,
    add_box,
    add_ring,
    box_geometry,
    box_size,
    object_name,
)
from skilang.runtime.world import WorldInstance
from skilang.shapes import HOLE_BOX, HOLE_BOX_HOLE

HOLE_SEGMENTS = 20


class HoleBoxBuilder:
    def geometry(self, world: WorldInstance, name: str) -> ObjectGeometry:
        size = box_size(world, name, HOLE_BOX)
        depth = min(world.scalar(name, HOLE_BOX_HOLE.depth, float(size[2])), float(size[2]))
        g = box_geometry(size, -float(size[2]), free=False, **{MOUTH: np.zeros(3)})
        axis = (np.array([0.0, 0.0, -depth]), np.zeros(3))
        radius = world.scalar(name, HOLE_BOX_HOLE.radius)
        return ObjectGeometry(
            g.anchors, axis, g.bottom, extra={"hole_radius": radius, "hole_depth": depth}
        )

    def build(
        self, body: mujoco.MjsBody, world: WorldInstance, name: str, geometry: ObjectGeometry
    ) -> None:
        size = box_size(world, name, HOLE_BOX)
        radius, depth = geometry.extra["hole_radius"], geometry.extra["hole_depth"]
        sx, sy = size[0] / 2, size[1] / 2
        ring = max(0.010, radius)  # radial thickness of the ring of wall segments
        # The frame's opening must lie between the hole and the ring's outer edge, and its
        # corners inside the ring's outer circle: radius < a <= (radius + ring) / sqrt(2).
        a = 0.5 * (radius + (radius + ring) / math.sqrt(2))
        zc, hd = -depth / 2, depth / 2
        part = lambda p: object_name(name, p)  # noqa: E731
        add_box(body, part("frame_xp"), ((sx - a) / 2, sy, hd), ((sx + a) / 2, 0, zc))
        add_box(body, part("frame_xn"), ((sx - a) / 2, sy, hd), (-(sx + a) / 2, 0, zc))
        add_box(body, part("frame_yp"), (a, (sy - a) / 2, hd), (0, (sy + a) / 2, zc))
        add_box(body, part("frame_yn"), (a, (sy - a) / 2, hd), (0, -(sy + a) / 2, zc))
        add_ring(body, part("ring"), (0.0, 0.0), radius, ring, -depth, 0.0, HOLE_SEGMENTS)
        if depth < size[2] - 1e-9:
            rest = (size[2] - depth) / 2
            add_box(body, part("bottom"), (sx, sy, rest), (0, 0, -depth - rest))


BUILDER = HoleBoxBuilder()
