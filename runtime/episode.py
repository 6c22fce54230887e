"""The episode loop: physics, control and behaviour-tree ticks, each at its own rate.

Rates (REFERENCE section 1, SkiREIL): physics every 1 ms, control every 2 ms, the tree every
0.1 s. An episode ends when the tree finishes (SUCCESS or FAILURE) or its time is up. Each
control step records what the reward terms need into preallocated arrays: the tool tip and
the controller's reference (m, world), the commanded wrench (N, Nm, world), the contact force
on the tool (N, world) and the positions of the simulated objects (m, world). A simulation that
becomes unstable (NaN state, MuJoCo warnings) ends the episode as a recorded failure.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np
import py_trees

from runtime.backend import Controller, SimulationBackend
from runtime.robot import NQ, RobotModel
from runtime.scene import Scene, build_scene
from runtime.world import WorldInstance
from skilang.bt.pytrees_builder import build_pytrees
from skilang.bt.spec import TreeSpec
from skilang.model import TaskModel

Status = py_trees.common.Status

_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADCTRL,  # NaN or infinite torques: MuJoCo zeroes them
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)


@dataclass(frozen=True)
class Rates:
    """Periods in seconds; control and tick periods are whole multiples of the physics one."""

    physics_dt: float = 0.001
    control_dt: float = 0.002
    tick_dt: float = 0.1

    @property
    def physics_per_control(self) -> int:
        return round(self.control_dt / self.physics_dt)

    @property
    def controls_per_tick(self) -> int:
        return round(self.tick_dt / self.control_dt)


@dataclass
class Trace:
    """Per control step records (rows = control steps actually run)."""

    t: np.ndarray
    tool: np.ndarray  # (n, 3) m
    reference: np.ndarray  # (n, 3) m
    wrench: np.ndarray  # (n, 6) N, Nm: the controller's commanded task-space wrench
    contact: np.ndarray  # (n, 3) N: contact force on the tool
    tau: np.ndarray  # (n, 7) Nm: the commanded joint torques
    q: np.ndarray  # (n, 7) rad
    dq: np.ndarray  # (n, 7) rad/s
    objects: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (n, 3) m
    #: name -> (n, 4) orientation quaternions (w, x, y, z), world frame
    orientations: dict[str, np.ndarray] = field(default_factory=dict)

    def trim(self, n: int) -> Trace:
        return Trace(
            self.t[:n],
            self.tool[:n],
            self.reference[:n],
            self.wrench[:n],
            self.contact[:n],
            self.tau[:n],
            self.q[:n],
            self.dq[:n],
            {k: v[:n] for k, v in self.objects.items()},
            {k: v[:n] for k, v in self.orientations.items()},
        )


@dataclass
class EpisodeResult:
    success: bool
    status: str  # "success", "failure", "timeout" or "unstable"
    duration_s: float  # simulated time until the tree finished (or the horizon)
    horizon_s: float
    wall_s: float
    failed_step: str | None
    message: str
    trace: Trace
    world: WorldInstance


ControllerFactory = Callable[[RobotModel, Scene], Controller]


def run_episode(
    task: TaskModel,
    tree: TreeSpec,
    world: WorldInstance,
    controller_factory: ControllerFactory,
    parameters: Mapping[str, float | int | str] | None = None,
    horizon_s: float = 10.0,
    rates: Rates = Rates(),
    arm: str = "arm",
    on_step: Callable[[mujoco.MjModel, mujoco.MjData, int], None] | None = None,
) -> EpisodeResult:
    """Runs the tree in `world` until it finishes or `horizon_s` (s) of simulated time pass.
    `on_step(model, data, n)` is called after every control step (rendering uses it)."""
    wall0 = time.perf_counter()
    scene = build_scene(task, world, arm)
    model, data = scene.model, scene.data
    model.opt.timestep = rates.physics_dt
    start = world.ref(arm, "start")
    if start is not None and "joints" in world.obj(start).props:
        data.qpos[:NQ] = world.joints(start)
    mujoco.mj_forward(model, data)
    robot = _robot_model(scene.tool_offset)
    controller = controller_factory(robot, scene)
    backend = SimulationBackend(task, world, scene, robot, controller, rates.control_dt)
    bt = build_pytrees(
        tree,
        task,
        "implementations",
        dict(parameters or {}),
        world=task.world_graph(),
        backend=backend,
    )
    n_control = round(horizon_s / rates.control_dt)
    trace = Trace(
        t=np.empty(n_control),
        tool=np.empty((n_control, 3)),
        reference=np.empty((n_control, 3)),
        wrench=np.empty((n_control, 6)),
        contact=np.empty((n_control, 3)),
        tau=np.empty((n_control, NQ)),
        q=np.empty((n_control, NQ)),
        dq=np.empty((n_control, NQ)),
        objects={name: np.empty((n_control, 3)) for name in scene.free_bodies},
        orientations={name: np.empty((n_control, 4)) for name in scene.free_bodies},
    )
    free = list(scene.free_bodies.items())
    k_phys, k_tick = rates.physics_per_control, rates.controls_per_tick
    status, message = "timeout", f"the tree did not finish within {horizon_s:g} s"
    duration = horizon_s
    n = 0
    failed: str | None = None
    for n in range(n_control):
        backend.time = n * rates.control_dt
        if n % k_tick == 0:
            bt.tick()
            root = bt.root.status
            if root in (Status.SUCCESS, Status.FAILURE):
                status = "success" if root == Status.SUCCESS else "failure"
                message = "done"
                if root == Status.FAILURE:
                    leaf = _failed_leaf(bt)
                    failed = None if leaf is None else str(leaf.name)
                    message = f"{failed}: {leaf.feedback_message}" if leaf else "the tree failed"
                duration = backend.time
                break
        backend.control_step()
        for _ in range(k_phys):
            mujoco.mj_step(model, data)
        trace.t[n] = backend.time
        trace.tool[n] = backend.state.position
        np.add(backend.command.reference, backend.command.offset, out=trace.reference[n])
        trace.wrench[n] = controller.last_wrench
        trace.contact[n] = backend.contact_force()
        trace.tau[n] = backend.tau
        trace.q[n] = data.qpos[:NQ]
        trace.dq[n] = data.qvel[:NQ]
        for name, body in free:
            trace.objects[name][n] = data.xpos[body]
            trace.orientations[name][n] = data.xquat[body]
        if on_step is not None:
            on_step(model, data, n)
        # MuJoCo's bad-state warnings are checked at tick rate; a NaN every step (it is cheap).
        warned = n % k_tick == 0 and any(data.warning[w].number for w in _WARNINGS)
        if warned or not np.isfinite(data.qacc[0]):
            status, message = (
                "unstable",
                "the simulation became unstable (NaN or bad state/control)",
            )
            duration = backend.time
            n += 1
            break
    else:
        n = n_control
    return EpisodeResult(
        success=status == "success",
        status=status,
        duration_s=duration,
        horizon_s=horizon_s,
        wall_s=time.perf_counter() - wall0,
        failed_step=failed,
        message=message,
        trace=trace.trim(n),
        world=world,
    )


_ROBOTS: dict[float, RobotModel] = {}


def _robot_model(tool_offset: float) -> RobotModel:
    """Pinocchio models by tool offset, built once per process (parsing the MJCF takes ms)."""
    if tool_offset not in _ROBOTS:
        _ROBOTS[tool_offset] = RobotModel(tool_offset=tool_offset)
    return _ROBOTS[tool_offset]


def _failed_leaf(bt: py_trees.trees.BehaviourTree) -> py_trees.behaviour.Behaviour | None:
    """The leaf whose FAILURE failed the tree."""
    for node in bt.root.iterate():
        if node.status == Status.FAILURE and not node.children:
            return node
    return None
