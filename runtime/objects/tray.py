"""`Tray`: a fixture, a plate with a slot at each location placed on it.

Its solid and its defaults are the declared shape `skilang.shapes.TRAY` (entry point `Tray` of
`skilang.shapes`). Its `pose` is the centre of its top face. Every location `relative_to` the
tray whose `offset` lies on that face (|z| < 1 mm) is a slot: a collar of `slot_depth` around a
circle of `slot_radius` standing on the plate, which keeps an object standing in it upright (a
peg placed at the slot by its location fact stands on the plate inside the collar).
"""

from __future__ import annotations

import mujoco
import numpy as np

from skilang.runtime.objects.base import (
    ObjectGeometry,
    add_box,
    add_ring,
    box_geometry,
    box_size,
    object_name,
)
from skilang.runtime.world import WorldInstance
from skilang.shapes import TRAY, TRAY_SLOTS

COLLAR = 0.004  # m: radial thickness of a slot's collar


class TrayBuilder:
    def geometry(self, world: WorldInstance, name: str) -> ObjectGeometry:
        size = box_size(world, name, TRAY)
        return box_geometry(size, -float(size[2]), free=False)

    def build(
        self, body: mujoco.MjsBody, world: WorldInstance, name: str, geometry: ObjectGeometry
    ) -> None:
        sx, sy, sz = box_size(world, name, TRAY)
        add_box(
            body,
            object_name(name, "plate"),
            (sx / 2, sy / 2, sz / 2),
            (0, 0, -sz / 2),
            rgba=(0.45, 0.5, 0.55, 1.0),
        )
        radius = world.scalar(name, TRAY_SLOTS.radius, TRAY_SLOTS.radius_default)
        depth = world.scalar(name, TRAY_SLOTS.depth, TRAY_SLOTS.depth_default)
        for slot in slots(world, name):
            offset = world.vector(slot, "offset", np.zeros(3))
            add_ring(
                body,
                object_name(name, f"{slot}/collar"),
                (float(offset[0]), float(offset[1])),
                radius,
                COLLAR,
                float(offset[2]),
                float(offset[2]) + depth,
                segments=12,
                rgba=(0.35, 0.4, 0.45, 1.0),
            )


def slots(world: WorldInstance, name: str) -> list[str]:
    """The locations on tray `name`: the objects `relative_to` it on its top face."""
    return [
        o.name
        for o in world.objects.values()
        if o.props.get("relative_to") == name
        and abs(float(world.vector(o.name, "offset", np.zeros(3))[2])) < TRAY_SLOTS.on_face
    ]


BUILDER = TrayBuilder()
