"""The tools an arm can carry, registered by name in the entry-point group `skilang.tools`.

A task names its tool with `Arm { tool "NAME" }` (default `peg`); the compiler checks the name
against the entry points (metadata only) and the runtime builds it with the function the entry
point names. A builder adds the tool in a frame at the robot's flange on its mount body (link 7
of the iiwa 14; the pose is the robot's model file's, `scene.flange_frame`): geoms
(with the robot's collision classes and contact settings, `runtime.contact.apply(g,
contact.ROBOT)`, or their own friction), and, for a tool with moving parts, child bodies, joints
and actuators. It returns a `MountedTool`: the distance (m) from the flange to the tool point
along the flange's z axis, the task object it carries rigidly (a flange-mounted peg), and, for
a gripper, how to drive its fingers.

A tool's bodies are part of the robot: their mass and inertia are in MuJoCo's model, and the
controller's pinocchio model gets them too (runtime/robot.py, `tool_inertia`). Geoms on the
mount body itself add no inertia (a link's explicit `<inertial>`, as the iiwa's link 7 has,
wins over geom masses).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

from skilang.model import TaskModel
from skilang.plugins import TOOL_PLUGINS
from skilang.runtime import contact
from skilang.runtime.world import WorldInstance
from skilang.shapes import PEG

PUSHER_SIZE = (0.040, 0.010, 0.040)  # half sizes (m), flange frame: 80 x 20 x 80 mm
assert TOOL_PLUGINS.default is not None
#: The tool of an arm that names none (declared with its family, skilang/plugins.py).
DEFAULT_TOOL = TOOL_PLUGINS.default
#: The tool's collision geom on the mount body, or its base, is named so.
TOOL_GEOM = "tool"


@dataclass(frozen=True)
class GripperDrive:
    """How the runtime drives a gripper's fingers: one position actuator per finger (MuJoCo
    names), each commanding its finger's joint position (m, 0 = closed, `open_position` =
    fully open); closing on an object, an actuator's force saturates at the grasp force
    (`actuator_forcerange`, N), so the fingers squeeze with exactly that force."""

    actuators: tuple[str, ...]
    joints: tuple[str, ...]
    open_position: float  # m per finger
    max_force: float  # N per finger
    pads: tuple[str, ...] = ()  # the geoms that touch a grasped object


@dataclass(frozen=True)
class MountedTool:
    """What a tool builder mounted. `length` (m): flange to tool point along the flange z
    axis. `geoms`: the colliding geoms it added (names). `carries`: a task object mounted
    rigidly as the tool (its frame at `carry_pos`/`carry_rot` in the flange frame, m), else
    None. `gripper`: how to drive its fingers, None for a rigid tool."""

    length: float
    geoms: tuple[str, ...] = ()
    carries: str | None = None
    carry_pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    carry_rot: np.ndarray = field(default_factory=lambda: np.eye(3))
    gripper: GripperDrive | None = None


class ToolBuilder(Protocol):
    """Builds a tool in `flange`, a frame at the robot's flange on the body it is mounted on
    (z along the flange's axis, away from the wrist; m): whatever the robot, a tool's geometry
    is the same numbers in it."""

    def __call__(
        self, flange: mujoco.MjsFrame, task: TaskModel, world: WorldInstance, arm: str
    ) -> MountedTool: ...


#: The frame of an object hanging from the flange: its z axis up when the flange points down.
_FLIPPED = np.diag([1.0, -1.0, -1.0])


def peg(flange: mujoco.MjsFrame, task: TaskModel, world: WorldInstance, arm: str) -> MountedTool:
    """The peg the arm holds in the world facts (`holding(arm, peg)`): a cylinder of the peg's
    `radius` and `length`, rigidly on the flange. Without a held peg the flange is bare."""
    held = [f.args[1] for f in task.facts if f.predicate == "holding" and f.args[0] == arm]
    pegs = [h for h in held if (o := task.object(h)) is not None and task.is_subtype(o.type, "Peg")]
    if not pegs:
        return MountedTool(0.0)
    radius = world.scalar(pegs[0], PEG.radius, PEG.radius_default)
    length = world.scalar(pegs[0], PEG.length, PEG.length_default)
    g = flange.add_geom()
    g.name = TOOL_GEOM
    g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
    g.size = [radius, length / 2, 0]
    g.pos = [0, 0, length / 2]
    g.rgba = [0.8, 0.2, 0.2, 1]
    contact.apply(g, contact.ROBOT)
    # the peg's frame: origin at its tip (the bottom-face centre), z along its axis upwards
    return MountedTool(
        length,
        (TOOL_GEOM,),
        carries=pegs[0],
        carry_pos=np.array([0.0, 0.0, length]),
        carry_rot=_FLIPPED.copy(),
    )


def pusher(flange: mujoco.MjsFrame, task: TaskModel, world: WorldInstance, arm: str) -> MountedTool:
    """A flat plate 80 x 20 x 80 mm (tall enough that the wrist clears a 50 mm object)."""
    hx, hy, hz = PUSHER_SIZE
    g = flange.add_geom()
    g.name = TOOL_GEOM
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = [hx, hy, hz]
    g.pos = [0, 0, hz]
    g.rgba = [0.3, 0.3, 0.3, 1]
    contact.apply(g, contact.ROBOT)
    return MountedTool(2 * hz, (TOOL_GEOM,))


def none(flange: mujoco.MjsFrame, task: TaskModel, world: WorldInstance, arm: str) -> MountedTool:
    """The bare flange: the tool point is the flange itself."""
    return MountedTool(0.0)


#: The parallel two-finger gripper (`tool "gripper"`): its MJCF, the prefix of its MuJoCo names
#: in a scene, and each finger's largest grasp force (N; a Franka Hand's continuous force).
GRIPPER_XML = Path(__file__).resolve().parent / "assets" / "gripper.xml"
GRIPPER_PREFIX = "gripper/"
GRIPPER_MAX_FORCE = 70.0
_FINGERS = ("left", "right")  # joint = actuator name, per finger, in gripper.xml


def gripper(
    flange: mujoco.MjsFrame, task: TaskModel, world: WorldInstance, arm: str
) -> MountedTool:
    """The parallel two-finger gripper of runtime/assets/gripper.xml, its base on the flange
    (fingers closing along the flange's y axis); the tool point is the grasp centre, between the
    finger pads. Its palm geom is named `tool`, the rest `gripper/...`. Every geom gets the
    robot's collision classes here; the finger pads keep the file's contact material (rubber:
    friction, a stiff solimp that stops a held peg creeping), the others get the scene's
    (runtime/contact.py). Reads nothing of the task: `task`, `world`, `arm` may be None."""
    child = mujoco.MjSpec.from_file(str(GRIPPER_XML))
    pads = [
        (finger, g)
        for finger in (child.body(f"{f}_finger") for f in _FINGERS)
        for g in finger.geoms
        if g.name.startswith(finger.name.replace("_finger", "_pad"))
    ]
    # the grasp centre lies on the axis, halfway along the pads (the file is the one source)
    grasp = float(np.mean([finger.pos[2] + g.pos[2] for finger, g in pads]))
    pad_names = tuple(GRIPPER_PREFIX + g.name for _, g in pads)
    opening = float(child.joint(_FINGERS[0]).range[1])
    base = flange.attach_body(child.body("base"), GRIPPER_PREFIX, "")
    geoms = []
    for g in base.find_all(mujoco.mjtObj.mjOBJ_GEOM):
        if g.name in pad_names:
            g.contype, g.conaffinity = contact.ROBOT  # the rubber keeps the file's material
        else:
            contact.apply(g, contact.ROBOT)
        if g.name == GRIPPER_PREFIX + "palm":
            g.name = TOOL_GEOM
        geoms.append(g.name)
    drive = GripperDrive(
        actuators=tuple(GRIPPER_PREFIX + f for f in _FINGERS),
        joints=tuple(GRIPPER_PREFIX + f for f in _FINGERS),
        open_position=opening,
        max_force=GRIPPER_MAX_FORCE,
        pads=pad_names,
    )
    return MountedTool(grasp, tuple(geoms), gripper=drive)
