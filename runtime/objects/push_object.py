"""`PushObject`: a free box pushed over the table.

Its solid and its size's default are the declared shape `skilang.shapes.PUSH_OBJECT` (entry
point `PushObject` of `skilang.shapes`). Its `pose` is the centre of its bottom face (the
body's origin, so the recorded object position is the pose); its centre of mass sits
`com_offset` from the box's geometric centre (an uneven weight distribution); `friction` is
its sliding friction on the table.
"""

from __future__ import annotations

import mujoco
import numpy as np

from skilang.runtime import contact
from skilang.runtime.objects.base import (
    CENTER,
    ObjectGeometry,
    add_box,
    box_geometry,
    box_size,
    object_name,
    set_inertia,
)
from skilang.runtime.world import WorldInstance
from skilang.shapes import PUSH_OBJECT

DEFAULT_MASS = 0.5  # kg
DEFAULT_FRICTION = 0.5


class PushObjectBuilder:
    def geometry(self, world: WorldInstance, name: str) -> ObjectGeometry:
        return box_geometry(box_size(world, name, PUSH_OBJECT), 0.0, free=True)

    def build(
        self, body: mujoco.MjsBody, world: WorldInstance, name: str, geometry: ObjectGeometry
    ) -> None:
        sx, sy, sz = box_size(world, name, PUSH_OBJECT)
        mass = world.scalar(name, "mass", DEFAULT_MASS)
        com = geometry.anchor(CENTER) + world.vector(name, "com_offset", np.zeros(3))
        moments = (
            mass * (sy**2 + sz**2) / 12,
            mass * (sx**2 + sz**2) / 12,
            mass * (sx**2 + sy**2) / 12,
        )
        set_inertia(body, mass, com, moments)
        g = add_box(
            body,
            object_name(name, "geom"),
            (sx / 2, sy / 2, sz / 2),
            (0, 0, sz / 2),
            rgba=(0.2, 0.5, 0.8, 1.0),
        )
        mu = world.scalar(name, "friction", DEFAULT_FRICTION)
        contact.apply(g, friction=(mu, contact.FRICTION[1], contact.FRICTION[2]))


BUILDER = PushObjectBuilder()
