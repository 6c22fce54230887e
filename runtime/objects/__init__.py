"""Scene objects as an extension point: one builder per object type with geometry.

Builders are registered by type name in the entry-point group `skilang.objects`, a plug-in
family (skilang/plugins.py; skilang's own in pyproject.toml: `HoleBox`, `PushObject`, `Peg`,
`Tray`, `Table`); an object's builder is the one of its type or, failing that, of its nearest
ancestor (`Peg: Object`, `MyPeg: Peg` uses `Peg`'s). An object whose type has no builder
anywhere up its hierarchy is not simulated (a location, a room, a robot). Anchors and regions
are computed from world values alone, so the reward terms and the robot's belief read them
without a scene. See runtime/objects/base.py.
"""

from __future__ import annotations

import numpy as np

from skilang.model import TaskModel
from skilang.plugins import OBJECT_PLUGINS, PluginError, PluginFamily
from skilang.runtime.objects.base import ORIGIN, ObjectBuilder, ObjectGeometry
from skilang.runtime.world import WorldError, WorldInstance

#: The object builders, by type name (the plug-in family of skilang/plugins.py).
BUILDERS: PluginFamily[ObjectBuilder] = OBJECT_PLUGINS
GROUP = BUILDERS.group


def names() -> list[str]:
    """The object types with a registered builder (metadata only: imports none)."""
    return list(BUILDERS.names())


def _load(type_name: str) -> ObjectBuilder:
    try:
        return BUILDERS.load(type_name)
    except PluginError as exc:
        raise WorldError(str(exc)) from exc


def builder(task: TaskModel, type_name: str) -> ObjectBuilder | None:
    """The builder of objects of `type_name`: its own or its nearest ancestor's (None: the type
    has no geometry)."""
    for ancestor in task.ancestors(type_name):
        if ancestor in BUILDERS:
            return _load(ancestor)
    return None


def geometry(task: TaskModel, world: WorldInstance, name: str) -> ObjectGeometry | None:
    """The geometry of object `name` in `world` (None: its type has no builder)."""
    b = builder(task, world.obj(name).type)
    return None if b is None else b.geometry(world, name)


def anchor(task: TaskModel, world: WorldInstance, name: str, which: str = ORIGIN) -> np.ndarray:
    """Anchor `which` of object `name` where the world model puts the object (m, world frame).
    An object without geometry has only its `origin`.

    Raises:
        WorldError: the object has no position.
        KeyError: it has no such anchor (the message names the ones it has).
    """
    o = world.obj(name)
    if o.position is None:
        raise WorldError(f"object '{name}' has no position")
    g = geometry(task, world, name)
    if g is None:
        if which != ORIGIN:
            raise KeyError(f"object '{name}' has no geometry, so no anchor '{which}'")
        return o.position.copy()
    return o.position + o.rotation @ g.anchor(which, name)


def region(task: TaskModel, world: WorldInstance, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned bounds (m, world frame) of the region a tool should reach in `name`
    (its geometry's region, rotated into the world); a point for an object without geometry."""
    o = world.obj(name)
    if o.position is None:
        raise WorldError(f"object '{name}' has no position")
    g = geometry(task, world, name)
    if g is None:
        return o.position.copy(), o.position.copy()
    lo, hi = g.region
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    world_corners = o.position + corners @ o.rotation.T
    return world_corners.min(axis=0), world_corners.max(axis=0)
