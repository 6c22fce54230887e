"""Builds the MuJoCo model of one world with `mujoco.MjSpec` (no templated XML).

Conventions (SI, world frame = robot base frame, z up):
- the robot (its `RobotDescription`'s MJCF, the iiwa 14 by default) stands at the origin;
- every task object whose type has a builder (runtime/objects: one file per type, registered in
  the entry-point group `skilang.objects`) is a body at the object's pose (its `pose`, its
  `relative_to` offset, or where its location fact puts it): a fixture welded to the world, or a
  free body; the builder adds its geoms and states its anchors;
- the table's top is at the lowest bottom of those objects (0.20 m without any), unless the
  world has a table of its own (a builder whose geometry `supports` the rest);
- the arm's tool (`Arm { tool "NAME" }`, runtime/tools.py) hangs from the flange along its z
  axis, and the `tool_tip` site marks the tool point.
Contact settings: runtime/contact.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from skilang.model import TaskModel
from skilang.runtime import contact, objects, plugins
from skilang.runtime.objects.base import (
    OBJECT_PREFIX,
    SUPPORTS,
    ObjectGeometry,
    object_name,
    task_object,
)
from skilang.runtime.robot import RobotDescription
from skilang.runtime.tools import DEFAULT_TOOL, GripperDrive, MountedTool
from skilang.runtime.world import WorldError, WorldInstance, task_arm

__all__ = ["OBJECT_PREFIX", "Scene", "SceneObject", "build_scene", "object_name", "task_object"]

DEFAULT_TABLE_Z = 0.20


@dataclass
class SceneObject:
    """A task object in the scene: its geometry (runtime/objects/base.py) and the MuJoCo body
    its frame is fixed to, at `pos` (m) and `rot` in that body's frame (identity for its own
    body; a flange-mounted object sits on the robot's mount body). `geoms`: its geom ids."""

    name: str
    geometry: ObjectGeometry
    body: int
    pos: np.ndarray
    rot: np.ndarray
    geoms: np.ndarray
    free: bool


@dataclass
class Scene:
    """A compiled world and the ids the runtime needs."""

    model: mujoco.MjModel
    data: mujoco.MjData
    tool_offset: float  # m from the flange to the tool tip, along the flange z axis
    #: the tool's entry-point name as the task names it ("peg", "pusher", "none", ...; the
    #: default one when it names none), also when the builder mounted nothing (a `peg` tool
    #: without a held peg): messages name the tool the task chose
    tool: str
    flange_site: int
    tool_site: int
    objects: dict[str, SceneObject] = field(default_factory=dict)
    free_bodies: dict[str, int] = field(default_factory=dict)  # object -> body id
    #: 1 for each geom of the robot (links, tool, gripper), else 0; indexed by geom id
    robot_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint8))
    gripper: GripperDrive | None = None
    spec_xml: str = ""
    arm: str = "arm"  # the task's Arm object
    robot: RobotDescription | None = None


def _quat(rotation: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(rotation, dtype=float).reshape(9))
    return q


def _mount_tool(
    spec: mujoco.MjSpec,
    task: TaskModel,
    world: WorldInstance,
    arm: str,
    robot: RobotDescription,
) -> tuple[str, MountedTool]:
    """Mounts the arm's tool (`Arm { tool "NAME" }`, built by the entry point of that name)
    and the `tool_tip` site; returns the tool's name (the task's) and what the builder
    mounted."""
    kind = str(world.obj(arm).props.get("tool", "")) or DEFAULT_TOOL
    flange = flange_frame(spec, robot)
    mounted = plugins.tool(kind)(flange, task, world, arm)
    if not isinstance(mounted, MountedTool):
        raise WorldError(f"the tool builder '{kind}' did not return a MountedTool")
    tip = flange.add_site()
    tip.name = "tool_tip"
    tip.pos = [0, 0, mounted.length]
    tip.size = [0.004, 0, 0]
    return kind, mounted


def flange_frame(spec: mujoco.MjSpec, robot: RobotDescription) -> mujoco.MjsFrame:
    """A frame at the robot's flange site on its mount body (from its model: `Arm`), where
    tools are built."""
    arm = robot.arm
    frame = spec.body(robot.mount_body).add_frame()
    frame.pos, frame.quat = arm.flange_pos, arm.flange_quat
    return frame


def in_mount_body(
    robot: RobotDescription, pos: np.ndarray, rot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A pose (m, rotation matrix) in the flange frame, in the mount body's frame."""
    arm = robot.arm
    flange = np.zeros(9)
    mujoco.mju_quat2Mat(flange, arm.flange_quat)
    r = flange.reshape(3, 3)
    return arm.flange_pos + r @ pos, r @ rot


def arm_robot(world: WorldInstance, arm: str) -> RobotDescription:
    """The robot the arm belongs to (`Arm { robot R }`, `R: Robot { model "NAME" }`; without
    either, the default iiwa 14)."""
    robot = world.ref(arm, "robot")
    model = world.objects[robot].props.get("model") if robot in world.objects else None
    return plugins.robot(str(model) if model else plugins.DEFAULT_ROBOT)


def _build_objects(
    spec: mujoco.MjSpec, task: TaskModel, world: WorldInstance, skip: str | None
) -> tuple[dict[str, ObjectGeometry], list[float]]:
    """A body per object with geometry (except `skip`, mounted on the flange); returns their
    geometries and the world z of their lowest points."""
    built: dict[str, ObjectGeometry] = {}
    bottoms: list[float] = []
    arm = task_arm(task)
    in_hand = {f.args[1] for f in task.facts if len(f.args) == 2 and f.args[0] == arm}
    for name, o in world.objects.items():
        builder = objects.builder(task, o.type)
        if builder is None or name == skip:
            continue
        if o.position is None and name in in_hand:
            continue  # the arm holds it in the facts and its tool does not carry it: not simulated
        if o.position is None:
            raise WorldError(
                f"{o.type} '{name}' has no pose: give it `pose (x, y, z) m`, a `relative_to` "
                "offset, or an initial location fact placing it at a location with a pose"
            )
        geometry = builder.geometry(world, name)
        body = spec.worldbody.add_body()
        body.name = object_name(name)
        body.pos = list(o.position)
        body.quat = list(_quat(o.rotation))
        if geometry.free:
            body.add_freejoint()
        builder.build(body, world, name, geometry)
        built[name] = geometry
        bottoms.append(float((o.position + o.rotation @ np.array([0, 0, geometry.bottom]))[2]))
    return built, bottoms


def _add_surroundings(
    spec: mujoco.MjSpec,
    world: WorldInstance,
    built: dict[str, ObjectGeometry],
    table_z: float,
    table: bool,
) -> None:
    """The default table (top at `table_z`, m; not where the world has its own), the floor, a
    light, and a marker at each placed object without geometry (a location)."""
    if table:
        body = spec.worldbody.add_body()
        body.name = "table"
        top = body.add_geom()
        top.name = "table_top"
        top.type = mujoco.mjtGeom.mjGEOM_BOX
        top.size = [0.35, 0.6, 0.02]
        top.pos = [0.6, 0.0, table_z - 0.02]
        top.rgba = [0.75, 0.7, 0.6, 1.0]
        contact.apply(top)
    floor = spec.worldbody.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [2, 2, 0.05]
    floor.rgba = [0.9, 0.9, 0.9, 1]
    light = spec.worldbody.add_light()
    light.pos = [0.5, -0.5, 2.0]
    light.dir = [0, 0.3, -1]
    for name, o in world.objects.items():
        if o.position is not None and name not in built:  # a location: a marker to see it by
            site = spec.worldbody.add_site()
            site.name = object_name(name, "marker")
            site.pos = list(o.position)
            site.size = [0.006, 0, 0]
            site.rgba = [0.1, 0.8, 0.1, 0.5]
            site.group = 2


def build_scene(task: TaskModel, world: WorldInstance, arm: str | None = None) -> Scene:
    """The MuJoCo scene of `world`, with the tool of `arm` (default: the task's one Arm).

    Raises:
        WorldError: no single arm, an unknown tool or robot, an object without its pose.
    """
    arm = arm if arm is not None else task_arm(task)
    robot = arm_robot(world, arm)
    spec = mujoco.MjSpec.from_file(str(robot.mjcf))
    spec.option.timestep = 0.001
    tool, mounted = _mount_tool(spec, task, world, arm, robot)
    built, bottoms = _build_objects(spec, task, world, mounted.carries)
    table = not any(g.extra.get(SUPPORTS) for g in built.values())
    _add_surroundings(spec, world, built, min(bottoms) if bottoms else DEFAULT_TABLE_Z, table)
    model = spec.compile()
    data = mujoco.MjData(model)
    mount = model.body(robot.mount_body).id
    scene_objects: dict[str, SceneObject] = {}
    for name, geometry in built.items():
        body = model.body(object_name(name)).id
        geoms = np.flatnonzero(model.geom_bodyid == body)
        scene_objects[name] = SceneObject(
            name, geometry, body, np.zeros(3), np.eye(3), geoms, geometry.free
        )
    if mounted.carries is not None:
        carried = objects.geometry(task, world, mounted.carries)
        if carried is not None:
            geoms = np.array([model.geom(g).id for g in mounted.geoms], dtype=np.int64)
            pos, rot = in_mount_body(robot, mounted.carry_pos, mounted.carry_rot)
            scene_objects[mounted.carries] = SceneObject(
                mounted.carries, carried, mount, pos, rot, geoms, False
            )
    root = model.body_rootid[mount]
    robot_geoms = (model.body_rootid[model.geom_bodyid] == root).astype(np.uint8)
    return Scene(
        model=model,
        data=data,
        tool_offset=mounted.length,
        tool=tool,
        flange_site=model.site(robot.flange_site).id,
        tool_site=model.site("tool_tip").id,
        objects=scene_objects,
        free_bodies={n: so.body for n, so in scene_objects.items() if so.free},
        robot_geoms=robot_geoms,
        gripper=mounted.gripper,
        arm=arm,
        robot=robot,
    )


class StartError(WorldError):
    """A start configuration the robot cannot take: the wrong number of joint values, a value
    beyond a joint's limit, or a pose in collision with the world."""


#: Penetration (m) beyond which a contact at the start is a collision: resting contacts
#: (MuJoCo's soft contacts sit a fraction of a millimetre deep) are not.
START_PENETRATION = 1e-3


def place_start(scene: Scene, world: WorldInstance, start: str | None = None) -> None:
    """Puts the robot in its start configuration (`start`, default: the arm's `start`) and
    runs `mj_forward`; refuses a start the robot cannot take before anything is simulated.

    The joint count and limits are the robot's own (its MJCF's joint ranges, rad); a collision
    is a contact between the robot (its moving links and tool) and anything else that
    penetrates deeper than START_PENETRATION.

    Raises:
        StartError: naming the start object and the joint, limit or contact at fault.
    """
    model, data = scene.model, scene.data
    start = start if start is not None else world.ref(scene.arm, "start")
    if start is not None and "joints" in world.obj(start).props:
        q = _start_joints(scene, world, start)
        data.qpos[: len(q)] = q
    mujoco.mj_forward(model, data)
    if start is not None:
        _check_contacts(scene, start)


def _start_joints(scene: Scene, world: WorldInstance, start: str) -> np.ndarray:
    assert scene.robot is not None
    model, robot = scene.model, scene.robot
    q = np.asarray(world.joints(start), dtype=float).reshape(-1)
    if q.size != robot.arm.n:
        raise StartError(
            f"start '{start}' has {q.size} joint value{'s' if q.size != 1 else ''}; the "
            f"{robot.name} has {robot.arm.n} joints"
        )
    for i, value in enumerate(q):
        name = model.joint(i).name or f"joint {i + 1}"
        low, high = model.jnt_range[i]
        if not np.isfinite(value):
            raise StartError(f"start '{start}': {name} is {value}")
        if model.jnt_limited[i] and not low <= value <= high:
            raise StartError(
                f"start '{start}': {name} = {value:.4g} rad is beyond its limit "
                f"[{low:.4g}, {high:.4g}] rad ({robot.name})"
            )
    return q


def _check_contacts(scene: Scene, start: str) -> None:
    model, data = scene.model, scene.data
    assert scene.robot is not None
    root = model.body(scene.robot.mount_body).rootid[0]
    base = model.body_weldid  # bodies welded to the world do not move with the joints

    def moving_robot(geom: int) -> bool:
        body = model.geom_bodyid[geom]
        return bool(model.body_rootid[body] == root and base[body] != 0)

    contacts = data.contact
    for a, b, dist in zip(contacts.geom1, contacts.geom2, contacts.dist, strict=True):
        robot_a, robot_b = moving_robot(int(a)), moving_robot(int(b))
        if robot_a == robot_b or dist >= -START_PENETRATION:
            continue
        link, other = (int(a), int(b)) if robot_a else (int(b), int(a))
        raise StartError(
            f"start '{start}' puts the robot in collision: {_describe(model, link)} is "
            f"{-dist * 1000:.1f} mm inside {_describe(model, other)}"
        )


def _describe(model: mujoco.MjModel, geom: int) -> str:
    name = model.geom(geom).name
    owner = task_object(name)
    if owner is not None:
        return f"object '{owner}'"
    if name in ("table_top", "floor"):
        return f"the {name.replace('_top', '')}"
    if name == "tool":
        return "the tool"
    return f"the robot's {model.body(model.geom_bodyid[geom]).name}"
