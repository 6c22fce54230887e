"""The episode loop: physics, control and behaviour-tree ticks, each at its own rate.

Rates (REFERENCE section 1, SkiREIL): physics every 1 ms, control every 2 ms, the tree every
0.1 s. An episode ends when the tree finishes (SUCCESS or FAILURE) or its time is up. Each
control step records what the reward terms need into preallocated arrays: the tool tip and
the controller's reference (m, world), the commanded wrench (N, Nm, world), the contact force
of the world on the robot side (N, world: the robot, its tool and what it holds) and the poses
of the simulated objects (m, world). A simulation that becomes unstable (NaN state, MuJoCo
warnings) ends the episode as a recorded failure. A failed episode names the plan step that
failed, a timed-out one the step that was still running.

Safety (runtime/limits.py): the arm's protective stop (`Arm { contact_guard 150 N }`, 150 N by
default) ends the episode as `guard` the control step the contact force on the robot side
exceeds it, the running skill stopped and the arm held compliantly where it is; the task's
limits (`require touchdown <= 30 N`) turn an episode over one into a `limit` failure, naming
the measure, its value and the plan step it happened in.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np
import py_trees

from skilang.bt.pytrees_builder import build_pytrees
from skilang.bt.spec import TreeSpec
from skilang.model import TaskModel
from skilang.runtime.backend import Controller, SimulationBackend
from skilang.runtime.limits import contact_guard, judge_limits, protective_stop
from skilang.runtime.plan_steps import StepTimeline, failed_leaf, running_step, step_name
from skilang.runtime.robot import RobotModel
from skilang.runtime.scene import Scene, build_scene, place_start
from skilang.runtime.threads import single_threaded_blas
from skilang.runtime.tool_inertia import tool_inertia
from skilang.runtime.trace import ContactPeaks, Trace, TraceRecorder, contact_peaks
from skilang.runtime.world import WorldInstance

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
class EpisodeResult:
    success: bool
    #: "success", "failure", "timeout", "unstable", "guard" (the protective stop) or "limit"
    #: (finished, but over one of the task's limits)
    status: str
    duration_s: float  # simulated time until the tree finished (or the horizon)
    horizon_s: float
    wall_s: float
    #: the plan step that failed (`step 4 peg_insertion(arm, peg, box, above_box)`), or the one
    #: still running when the time ran out; None for a success
    failed_step: str | None
    message: str
    trace: Trace
    world: WorldInstance
    #: (s, step) when each plan step began to run
    steps: tuple[tuple[float, str], ...] = ()

    @cached_property
    def peaks(self) -> ContactPeaks:
        """The contact-force peaks of `trace` (runtime/trace.py `contact_peaks`)."""
        return contact_peaks(self.trace)


ControllerFactory = Callable[[RobotModel, Scene], Controller]


def run_episode(
    task: TaskModel,
    tree: TreeSpec,
    world: WorldInstance,
    controller_factory: ControllerFactory,
    parameters: Mapping[str, float | int | str] | None,
    horizon_s: float,
    rates: Rates = Rates(),
    arm: str | None = None,
    on_step: Callable[[mujoco.MjModel, mujoco.MjData, int], None] | None = None,
    dynamics: str = "mujoco",
    on_tick: Callable[[float, py_trees.trees.BehaviourTree], None] | None = None,
) -> EpisodeResult:
    """Runs the tree in `world` until it finishes or `horizon_s` (s) of simulated time pass.
    `on_step(model, data, n)` is called after every control step (rendering uses it),
    `on_tick(t, tree)` after every tick of the tree at simulated time t (s; the step series of
    `skilang run --series` uses it).
    `dynamics`: the controller's state source, "mujoco" or "pinocchio" (runtime/backend.py).
    `arm`: the arm object (default: the task's one Arm).

    Raises:
        WorldError: the world cannot be built or its start is one the robot cannot take
            (runtime.scene.StartError), before anything is simulated."""
    single_threaded_blas()
    wall0 = time.perf_counter()
    scene = build_scene(task, world, arm)
    model, data = scene.model, scene.data
    model.opt.timestep = rates.physics_dt
    place_start(scene, world)
    robot = controller_model(scene)
    controller = controller_factory(robot, scene)
    backend = SimulationBackend(
        task, world, scene, robot, controller, rates.control_dt, dynamics=dynamics
    )
    bt = build_pytrees(
        tree,
        task,
        "implementations",
        dict(parameters or {}),
        world=task.world_graph(),
        backend=backend,
    )
    if on_tick is not None:  # a post-tick handler: the loop stays as it is without one
        bt.add_post_tick_handler(lambda tree: on_tick(backend.time, tree))
    guard = contact_guard(task, world, scene.arm)
    guard_sq = guard * guard
    timeline = StepTimeline()
    n_control = round(horizon_s / rates.control_dt)
    recorder = TraceRecorder(data, n_control, scene.free_bodies, scene.robot_geoms, backend.n)
    k_phys, k_tick = rates.physics_per_control, rates.controls_per_tick
    control_dt = rates.control_dt
    step1, step2, step = mujoco.mj_step1, mujoco.mj_step2, mujoco.mj_step
    warning, qacc = data.warning, data.qacc
    command, record = backend.command, recorder.record
    status, message = "timeout", f"the tree did not finish within {horizon_s:g} s"
    duration = horizon_s
    n = 0
    failed: str | None = None
    for n in range(n_control):
        now = backend.time = n * control_dt
        if n % k_tick == 0:
            bt.tick()
            timeline.note(now, bt)
            root = bt.root.status
            if root in (Status.SUCCESS, Status.FAILURE):
                status = "success" if root == Status.SUCCESS else "failure"
                message = "done"
                if root == Status.FAILURE:
                    leaf = failed_leaf(bt)
                    failed = None if leaf is None else step_name(leaf)
                    message = f"{failed}: {leaf.feedback_message}" if leaf else "the tree failed"
                duration = now
                break
        # The control step sits inside the first physics step: mj_step1 computes the state
        # the controller reads, mj_step2 applies its torques (identical to mj_step with the
        # Euler integrator).
        step1(model, data)
        backend.control_step()
        step2(model, data)
        for _ in range(k_phys - 1):
            step(model, data)
        force_sq = record(
            n,
            now,
            backend.state.position,
            command.reference,
            command.offset,
            controller.last_wrench,
            backend.tau,
        )
        if on_step is not None:
            on_step(model, data, n)
        if force_sq > guard_sq:  # the arm's protective stop: the episode ends here
            failed = timeline.current
            message = protective_stop(bt, backend, math.sqrt(force_sq), guard, failed)
            status, duration = "guard", now
            n += 1
            break
        # MuJoCo's bad-state warnings are checked at tick rate; a NaN every step (it is cheap).
        warned = n % k_tick == 0 and any(warning[w].number for w in _WARNINGS)
        if warned or not math.isfinite(qacc[0]):
            status, message = (
                "unstable",
                "the simulation became unstable (NaN or bad state/control)",
            )
            duration = now
            n += 1
            break
    else:
        n = n_control
        running = running_step(bt)
        if running is not None:  # the step the time ran out in
            failed = step_name(running)
            message += f"; {failed} was running ({running.feedback_message})"
    trace = recorder.trace.trim(n)
    over = judge_limits(task, trace, duration, timeline)
    if over is not None:
        if status == "success":
            status, message, failed = "limit", over.message, over.step
        else:
            message += f"; {over.message}"
    return EpisodeResult(
        success=status == "success",
        status=status,
        duration_s=duration,
        horizon_s=horizon_s,
        wall_s=time.perf_counter() - wall0,
        failed_step=failed,
        message=message,
        trace=trace,
        world=world,
        steps=tuple(timeline.steps),
    )


_ROBOTS: dict[tuple[object, ...], RobotModel] = {}


def controller_model(scene: Scene) -> RobotModel:
    """The controller's pinocchio model of the scene's robot: its MJCF, the tool point, and
    the tool's bodies (a gripper) lumped onto the mount body at their start positions. Built
    once per process for each distinct robot, tool offset and tool inertia (parsing the MJCF
    takes ms)."""
    assert scene.robot is not None
    lumped = tool_inertia(scene.model, scene.data, scene.robot.mount_body)
    inertia = None if lumped.mass <= 0.0 else lumped
    params = () if inertia is None else tuple(np.round(inertia.toDynamicParameters(), 12))
    key = (scene.robot.name, scene.robot.mjcf, scene.tool_offset, params)
    if key not in _ROBOTS:
        _ROBOTS[key] = RobotModel(scene.robot, scene.tool_offset, inertia)
    return _ROBOTS[key]
