"""The execution backend the skills drive: the simulated robot behind the behaviour tree.

Skills (py_trees behaviours, stdlib_skills) read the simulated state and set the controller's
command: a reference pose (m, world frame; the tool points down), translational and
rotational stiffness (N/m, Nm/rad, per world axis), a feed-forward wrench (N, Nm, world frame),
and optionally a motion generator that moves the reference every control step and an overlay
(the spiral search) added to it. The episode loop calls `control_step` every control period,
after `mj_step1` (see runtime/mujoco_state.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from skilang.model import TaskModel
from skilang.runtime import objects
from skilang.runtime.gripper import Gripper
from skilang.runtime.mujoco_state import MujocoStateReader
from skilang.runtime.objects.base import ORIGIN
from skilang.runtime.robot import RobotModel, RobotState
from skilang.runtime.scene import Scene
from skilang.runtime.world import WorldInstance, nominal_world

DEFAULT_STIFFNESS = np.array([500.0, 500.0, 500.0])  # N/m
DEFAULT_ROT_STIFFNESS = np.array([50.0, 50.0, 50.0])  # Nm/rad


class Motion(Protocol):
    def step(self, dt: float) -> np.ndarray: ...


@dataclass
class Command:
    """What the controller tracks. `reference` and `rotation`: the tool's set point; `motion`,
    when set, moves `reference` each control step; `overlay` adds an offset to it."""

    reference: np.ndarray
    rotation: np.ndarray
    stiffness: np.ndarray = field(default_factory=lambda: DEFAULT_STIFFNESS.copy())
    rot_stiffness: np.ndarray = field(default_factory=lambda: DEFAULT_ROT_STIFFNESS.copy())
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))
    motion: Motion | None = None
    overlay: Motion | None = None
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def effective_reference(self) -> np.ndarray:
        return self.reference + self.offset


class Controller(Protocol):
    """The control law: joint torques (Nm) for a state and a command."""

    def torques(self, state: RobotState, command: Command, dt: float) -> np.ndarray: ...

    @property
    def last_wrench(self) -> np.ndarray: ...


class SimulationBackend:
    """The simulated robot and world of one episode."""

    def __init__(
        self,
        task: TaskModel,
        world: WorldInstance,
        scene: Scene,
        robot: RobotModel,
        controller: Controller,
        control_dt: float = 0.002,
        dynamics: str = "mujoco",
    ) -> None:
        """`dynamics`: where the controller's `RobotState` comes from: "mujoco" (MuJoCo's own
        forward pass; the loop calls `control_step` between `mj_step1` and `mj_step2`) or
        "pinocchio" (`robot.state`, as on a real arm). Both are the same model."""
        self.task = task
        self.world = world
        self.scene = scene
        self.model = scene.model
        self.data = scene.data
        self.robot = robot
        self.controller = controller
        self.control_dt = control_dt
        self.time = 0.0
        self._qpos, self._qvel, self._ctrl = self.data.qpos, self.data.qvel, self.data.ctrl
        self.n = robot.arm.n  # the arm's joints: the scene's first dofs and actuators
        if dynamics == "mujoco":
            self._read_state = MujocoStateReader(
                self.model, self.data, scene.tool_site, robot.arm.n
            ).read
        elif dynamics == "pinocchio":
            self._read_state = self._pinocchio_state
        else:
            raise ValueError(f"unknown dynamics source {dynamics!r}")
        self.state = self._read_state()
        self.command = Command(
            reference=self.state.position.copy(), rotation=self.state.rotation.copy()
        )
        self.tau = np.zeros(self.n)
        #: What the robot believes: the world model without the randomisation's noise.
        self.belief = nominal_world(task, world)
        #: The objects the robot holds (set by the skills that grasp and release).
        self.held: set[str] = set()
        #: The arm's gripper, when its tool has one (runtime/gripper.py).
        self.gripper = (
            None if scene.gripper is None else Gripper(self.model, self.data, scene.gripper)
        )

    # ---- what skills read --------------------------------------------------------------
    def tool_position(self) -> np.ndarray:
        """The tool tip (m, world), as of the last control step."""
        return self.state.position.copy()

    def tool_velocity(self) -> np.ndarray:
        """The tool tip's linear velocity (m/s, world)."""
        return self.state.jac[:3] @ self.state.dq

    def anchor(self, name: str, which: str = ORIGIN) -> np.ndarray:
        """Where anchor `which` (runtime/objects/base.py) of object `name` is now (m, world):
        on its simulated body (a free object where the physics moved it, a mounted one with
        the flange), else where the simulated world puts it.

        Raises:
            KeyError: the object has no such anchor; WorldError: it has no position."""
        so = self.scene.objects.get(name)
        if so is None:
            return objects.anchor(self.task, self.world, name, which)
        body = so.body
        rotation = self.data.xmat[body].reshape(3, 3)
        return self.data.xpos[body] + rotation @ (so.pos + so.rot @ so.geometry.anchor(which, name))

    def believed_anchor(self, name: str, which: str = ORIGIN) -> np.ndarray:
        """Where the world model says anchor `which` of object `name` is (m, world): the
        skills aim here; the simulated world differs by the randomisation's noise."""
        return objects.anchor(self.task, self.belief, name, which)

    def object_position(self, name: str) -> np.ndarray:
        """World position (m) of an object's pose: its simulated body's, else its world pose."""
        return self.anchor(name, ORIGIN)

    def believed_position(self, name: str) -> np.ndarray:
        """Where the world model says an object is (m, world): the skills aim here; the
        simulated world differs by the randomisation's noise."""
        o = self.belief.obj(name)
        if o.position is None:
            raise KeyError(f"object '{name}' has no position in the world model")
        return o.position.copy()

    def object_yaw(self, name: str) -> float:
        """Rotation of an object about the world z axis (rad): its simulated body's, else its
        world pose's."""
        so = self.scene.objects.get(name)
        m = self.data.xmat[so.body].reshape(3, 3) @ so.rot if so else self.world.obj(name).rotation
        return float(np.arctan2(m[1, 0], m[0, 0]))

    def grasped(self, name: str, held: bool = True) -> None:
        """Marks object `name` as held by the robot (or, `held=False`, let go): its contacts
        with the world then count as the robot's (the recorded contact force)."""
        so = self.scene.objects.get(name)
        if so is not None and so.free:
            self.scene.robot_geoms[so.geoms] = 1 if held else 0
        if held:
            self.held.add(name)
        else:
            self.held.discard(name)

    # ---- what skills command -------------------------------------------------------------
    def hold(self, here: bool = False) -> None:
        """Stay where the reference is now, or, `here`, where the tool point is (after force
        control, whose reference along the pressed axis is not where the tool is)."""
        self.command.motion = None
        position = self.tool_position() if here else self.command.effective_reference()
        self.command.reference = position
        self.command.offset = np.zeros(3)
        self.command.overlay = None

    def set_motion(self, motion: Motion | None, overlay: Motion | None = None) -> None:
        self.command.motion = motion
        self.command.overlay = overlay
        if overlay is None:
            self.command.offset = np.zeros(3)

    def set_compliance(
        self,
        stiffness: np.ndarray | None = None,
        rot_stiffness: np.ndarray | None = None,
        wrench: np.ndarray | None = None,
    ) -> None:
        if stiffness is not None:
            self.command.stiffness = np.asarray(stiffness, dtype=float)
        if rot_stiffness is not None:
            self.command.rot_stiffness = np.asarray(rot_stiffness, dtype=float)
        if wrench is not None:
            self.command.wrench = np.asarray(wrench, dtype=float)

    # ---- the loop's side ---------------------------------------------------------------
    def control_step(self) -> None:
        """One control period: advance the motion, read the state, compute the torques."""
        dt = self.control_dt
        cmd = self.command
        if cmd.motion is not None:
            cmd.reference = cmd.motion.step(dt)
        if cmd.overlay is not None:
            cmd.offset = cmd.overlay.step(dt)
        self.state = self._read_state()
        self.tau = self.controller.torques(self.state, cmd, dt)
        self._ctrl[: self.n] = self.tau

    def _pinocchio_state(self) -> RobotState:
        return self.robot.state(self._qpos[: self.n], self._qvel[: self.n])
