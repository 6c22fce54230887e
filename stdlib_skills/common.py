"""What the standard skills share: the tool orientation, the motion-skill base class and its
phases (a position-controlled straight move, what the arm holds), what the robot senses (the
contact force its joint-torque sensing estimates) and what its world model says is below the
tool (`clearance_below`), and the reference generators of slow, contact-making approaches.

Units SI (m, s, N); positions and forces in the world frame (the robot's base frame, z up).
Every decision here is taken from what a real arm knows: its joint state (the tool point), its
external-force estimate, and the world model (the believed poses and geometry of the objects),
never from where the simulated objects really are.
"""

from __future__ import annotations

import itertools
import math
import weakref
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np
import py_trees

from skilang.bt.skill_behaviour import SkillBehaviour
from skilang.runtime.backend import SimulationBackend
from skilang.runtime.motion import LinearMotion
from skilang.runtime.objects.base import BOTTOM, GRASP
from skilang.runtime.scene import Scene, build_scene
from skilang.runtime.tools import TOOL_GEOM
from skilang.runtime.trace import robot_contact_force

#: The tool pointing straight down (flange z = -world z; flange x = -world x).
TOOL_DOWN = np.diag([-1.0, 1.0, -1.0])
STIFFNESS = 500.0  # N/m: position-controlled moves, every axis
ROT_STIFFNESS = 50.0  # Nm/rad
POSITION_TOLERANCE = 0.003  # m: a move has arrived within this of its target ...
VELOCITY_TOLERANCE = 0.02  # m/s: ... nearly still
SETTLE_MARGIN = 3.0  # s a move may take beyond its reference's duration
#: m: the tool's footprint is widened by this on every side (a moving tool lags its reference
#: by up to ~12 mm sideways at 0.15 m/s)
FOOTPRINT_MARGIN = 0.01
#: m: the height the world model's surfaces are probed from (above anything in the cell)
PROBE_TOP = 3.0
_DOWN = np.array([0.0, 0.0, -1.0])
#: N: the sensed upward contact force that is a surface (the trace's touchdown threshold)
TOUCH_FORCE = 1.0

Status = py_trees.common.Status


@dataclass
class Phase:
    """One phase of a skill: its name and when it started (s, simulated)."""

    name: str
    started: float


class MotionSkill(SkillBehaviour):
    """A skill that drives `runtime.backend.SimulationBackend`; fails cleanly without one."""

    def initialise(self) -> None:
        super().initialise()
        self.started = None if self.backend is None else float(self.backend.time)
        self.phase = Phase("start", 0.0 if self.started is None else self.started)

    def elapsed(self) -> float:
        assert self.backend is not None and self.started is not None
        return float(self.backend.time) - self.started

    def no_backend(self) -> Status:
        self.feedback_message = "no simulation backend on the blackboard"
        return Status.FAILURE

    def number(self, name: str) -> float:
        value = self.parameters[name]
        assert isinstance(value, int | float), f"{self.skill.name}.{name} is not a number"
        return float(value)

    # ---- phases ------------------------------------------------------------------------------
    def enter(self, name: str) -> None:
        assert self.backend is not None
        self.phase = Phase(name, float(self.backend.time))

    def in_phase(self) -> float:
        """Seconds (simulated) since the current phase began."""
        assert self.backend is not None
        return float(self.backend.time) - self.phase.started

    def move(
        self,
        name: str,
        target: np.ndarray,
        speed: float,
        stiffness: float = STIFFNESS,
        final: tuple[float, float] | None = None,
        via: Sequence[np.ndarray] = (),
    ) -> None:
        """Enters phase `name`: a straight, position-controlled move of the tool point to
        `target` (m, world) at `speed` (m/s), `stiffness` (N/m) on every axis, the tool
        pointing down; through the points `via` (m, world) first, when given. `final` =
        (distance m, speed m/s): the last `distance` of the path at the lower of the two speeds
        (a slow final approach; the impedance-controlled arm overshoots a move's end by ~5 mm
        at 0.15 m/s, ~1 mm at 0.03 m/s)."""
        backend = self.backend
        assert backend is not None
        backend.command.rotation = TOOL_DOWN.copy()
        backend.set_compliance(
            stiffness=np.full(3, stiffness),
            rot_stiffness=np.full(3, ROT_STIFFNESS),
            wrench=np.zeros(6),
        )
        self.target = np.asarray(target, dtype=float).copy()
        start = backend.command.effective_reference()
        self.motion = approach_motion([start, *via, self.target], speed, final)
        backend.set_motion(self.motion)
        self.enter(name)

    def arrival(self, tolerance: float = POSITION_TOLERANCE) -> Status:
        """RUNNING while the move of the current phase goes on; SUCCESS once the tool point is
        within `tolerance` (m) of its target and nearly still; FAILURE (with the message) when
        it has not got there SETTLE_MARGIN s after its reference has."""
        backend = self.backend
        assert backend is not None
        error = float(np.linalg.norm(backend.tool_position() - self.target))
        speed = float(np.linalg.norm(backend.tool_velocity()))
        if self.motion.done and error < tolerance and speed < VELOCITY_TOLERANCE:
            return Status.SUCCESS
        if self.in_phase() > self.motion.duration + SETTLE_MARGIN:
            self.feedback_message = f"{self.phase.name}: stopped {error * 1000:.1f} mm short"
            return Status.FAILURE
        self.feedback_message = f"{self.phase.name}: {error * 1000:.1f} mm to go"
        return Status.RUNNING

    def no_gripper(self) -> Status:
        """FAILURE, saying why: the arm's tool cannot grasp."""
        assert self.backend is not None
        self.feedback_message = (
            f"the arm's tool '{self.backend.scene.tool}' cannot grasp (give the arm "
            '`tool "gripper"`)'
        )
        return Status.FAILURE

    def held_point(self, obj: str, which: str) -> np.ndarray:
        """Where anchor `which` of the object the arm holds is now (m, world): on its simulated
        body (in a gripper: wherever it sits in the fingers), the tool point for an object
        that is not simulated."""
        assert self.backend is not None
        if obj in self.backend.scene.objects:
            return self.backend.anchor(obj, which)
        return self.backend.tool_position()


# ---- what the robot senses -----------------------------------------------------------------
def sensed_force(backend: SimulationBackend) -> np.ndarray:
    """The contact force (N, world frame) the world exerts on the robot side (its links, its
    tool, what it holds): the external force a torque-sensing arm such as the iiwa estimates
    from its joint torques, with its payload (a held object's weight) compensated. It is the
    force the arm's protective stop reads (runtime/limits.py); here as an ideal sensor (no
    noise, no lag). `[0, 0, f]` with f > 0: something pushes the tool up (a surface below)."""
    return robot_contact_force(backend.data, backend.scene.robot_geoms)


def supported(backend: SimulationBackend, threshold: float) -> bool:
    """Whether the sensed contact force (`sensed_force`) pushes the robot up by at least
    `threshold` (N), more than sideways: what the tool or the object it holds touches is a
    surface below it, not the friction of a side it slides down along."""
    force = sensed_force(backend)
    return bool(force[2] >= threshold and force[2] >= hypot(force))


def believed_in_hand(backend: SimulationBackend, obj: str, which: str) -> np.ndarray:
    """Where anchor `which` of the object the gripper holds is relative to the tool point (m,
    world), as the world model has it: the object sits in the fingers at its believed `grasp`
    anchor, where `pick` closes them, in the orientation it was believed to have (the tool
    points down throughout). An object without those anchors (no geometry) is at the tool
    point. Not where the simulated object sits in the fingers: a real arm does not know that."""
    try:
        return backend.believed_anchor(obj, which) - backend.believed_anchor(obj, GRASP)
    except KeyError:
        return np.zeros(3)


# ---- what the world model says is below the tool ------------------------------------------
@dataclass(frozen=True)
class _Belief:
    """The world model's scene, and the tool's footprint in it: half its extent (m) along
    world x and y with the tool pointing down (its `tool` geom's box, or its radius)."""

    scene: Scene
    footprint: tuple[tuple[float, float], ...]


#: The world model's scene of each backend (built once per episode, ~5 ms).
_BELIEVED: weakref.WeakKeyDictionary[SimulationBackend, _Belief] = weakref.WeakKeyDictionary()


def _believed(backend: SimulationBackend) -> _Belief:
    belief = _BELIEVED.get(backend)
    if belief is None:
        scene = build_scene(backend.task, backend.belief, backend.scene.arm)
        mujoco.mj_kinematics(scene.model, scene.data)
        hx = hy = 0.0
        tool = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_GEOM, TOOL_GEOM)
        if tool >= 0:
            size = scene.model.geom_size[tool]
            box = scene.model.geom_type[tool] == mujoco.mjtGeom.mjGEOM_BOX
            hx, hy = (float(size[0]), float(size[1])) if box else (float(size[0]),) * 2
        # flange x is world -x, flange y world y (TOOL_DOWN): the box's x and y half sizes,
        # widened by what the tool strays from its reference in a move
        hx, hy = hx + FOOTPRINT_MARGIN, hy + FOOTPRINT_MARGIN
        grid = tuple((dx, dy) for dx in (-hx, 0.0, hx) for dy in (-hy, 0.0, hy))
        belief = _BELIEVED[backend] = _Belief(scene, tuple(dict.fromkeys(grid)))
    return belief


def surface_height(backend: SimulationBackend, x: float, y: float) -> float:
    """The height (m, world z) of the highest surface of the robot's world model at (x, y):
    the top of a believed object there (at its believed pose, built by the same object
    builders as the simulation; down a hole, the hole's bottom) or the table under them; the
    floor (0) where there is nothing. The robot's own links and tool and the objects it holds
    are not surfaces. The believed poses of free objects are where the world model first put
    them (a moved object is not followed): an estimate for choosing how to move, not a
    collision check."""
    scene = _believed(backend).scene
    skip = scene.robot_geoms.astype(bool)
    for name in backend.held:
        held = scene.objects.get(name)
        if held is not None:
            skip[held.geoms] = True
    origin = np.array([x, y, PROBE_TOP])
    hit = np.zeros(1, dtype=np.int32)
    while True:  # down past the skipped geoms to the first surface
        d = mujoco.mj_ray(scene.model, scene.data, origin, _DOWN, None, 1, -1, hit)
        if d < 0 or hit[0] < 0:
            return 0.0
        if not skip[hit[0]]:
            return float(origin[2] - d)
        origin = origin + (d + 1e-4) * _DOWN


def surface_under(backend: SimulationBackend, point: np.ndarray) -> float:
    """The highest surface (m, world z; `surface_height`) under the tool's footprint (its
    corners, edge middles and centre, widened by FOOTPRINT_MARGIN) around `point` (m)."""
    px, py = float(point[0]), float(point[1])
    footprint = _believed(backend).footprint
    return max(surface_height(backend, px + dx, py + dy) for dx, dy in footprint)


def clearance_below(backend: SimulationBackend, points: Iterable[np.ndarray]) -> float:
    """The least height (m) of any of `points` (m, world) above the world model's surfaces
    under the tool's footprint around it (`surface_under`); negative for a point below the top
    of a believed object there."""
    return min(float(p[2]) - surface_under(backend, p) for p in points)


def lowest_points(skill: MotionSkill, target: np.ndarray) -> list[np.ndarray]:
    """Where the tool point and the bottoms of the held objects will be when the tool point
    is at `target` (m, world): the points whose clearance decides how a move ends. A held
    object's offset from the tool point is where it sits in the hand now."""
    backend = skill.backend
    assert backend is not None
    tool = backend.tool_position()
    points = [np.asarray(target, dtype=float)]
    for name in sorted(backend.held):
        points.append(target + skill.held_point(name, BOTTOM) - tool)
    return points


# ---- reference generators ------------------------------------------------------------------
@dataclass
class ChainedMotion:
    """Straight segments run one after the other (each a `LinearMotion`, ramped at both ends):
    a move whose last stretch is slower than the rest. `step(dt)` returns the reference (m)."""

    segments: list[LinearMotion]
    _index: int = 0

    @property
    def duration(self) -> float:
        return sum(m.duration for m in self.segments)

    @property
    def done(self) -> bool:
        return self._index == len(self.segments) - 1 and self.segments[-1].done

    def step(self, dt: float) -> np.ndarray:
        segment = self.segments[self._index]
        if segment.done and self._index < len(self.segments) - 1:
            self._index += 1
            segment = self.segments[self._index]
        return segment.step(dt)


def approach_motion(
    points: Sequence[np.ndarray], speed: float, final: tuple[float, float] | None
) -> LinearMotion | ChainedMotion:
    """Straight moves through `points` (m; the first is where the reference is) at `speed`
    (m/s), each ramped at both ends; with `final` = (distance m, speed m/s), the last
    `distance` of the last one at the lower speed."""
    path = [np.asarray(p, dtype=float) for p in points]
    segments = [LinearMotion(a, b, speed) for a, b in itertools.pairwise(path[:-1])]
    start, goal = path[-2], path[-1]
    length = float(np.linalg.norm(goal - start))
    if final is None or final[1] >= speed:
        segments.append(LinearMotion(start, goal, speed))
    elif length <= final[0]:
        segments.append(LinearMotion(start, goal, final[1]))
    else:
        distance, slow = final
        turn = goal + (start - goal) * (distance / length)
        segments += [LinearMotion(start, turn, speed), LinearMotion(turn, goal, slow)]
    return segments[0] if len(segments) == 1 else ChainedMotion(segments)


@dataclass
class Descent:
    """An overlay that lowers the reference until it is `depth` (m) below where it started, or
    until `stop()` (the skill sensed the contact): the first `fast_depth` (m) at `fast_speed`
    (m/s), the rest at `speed` (m/s): the slow final part of a touchdown. `step(dt)` returns the
    offset (0, 0, -lowered) (m), to add to a still reference."""

    depth: float
    speed: float
    fast_depth: float = 0.0
    fast_speed: float = 0.0
    lowered: float = 0.0
    stopped: bool = False
    _out: np.ndarray = field(default_factory=lambda: np.zeros(3), init=False)

    @property
    def done(self) -> bool:
        return self.stopped or self.lowered >= self.depth

    def stop(self) -> None:
        """Stays where it is from now on."""
        self.stopped = True

    def step(self, dt: float) -> np.ndarray:
        if not self.stopped:
            fast = self.lowered < self.fast_depth
            speed = self.fast_speed if fast else self.speed
            self.lowered = min(self.depth, self.lowered + speed * dt)
        self._out[2] = -self.lowered
        return self._out


def hypot(v: np.ndarray) -> float:
    """The horizontal length (m) of a vector."""
    return math.hypot(float(v[0]), float(v[1]))
