"""The paper's six reward terms, computed from an episode's trace (REFERENCE section 1).

Every term yields a per-control-step reward r_t (numpy, one value per recorded step) and the
value it keeps once the episode has ended: after the tree finishes the arm holds still, so the
state (and every state-based term) is frozen, and `task_completion` pays its value for every
remaining step after a success. `objectives.py` credits that value for the rest of the horizon,
so ending an episode early never changes an objective.

Units: positions in m (world frame, the simulated, randomised world), wrenches in N. Targets are
world objects: by default the goal's location (`inserted(peg, box)` -> box,
`object_at(crate, goal)` -> goal).

Reward terms are plug-ins (the entry-point group `skilang.rewards`, skilang/plugins.py): each
entry point names a `TermFunction` that carries its arguments' schema as `spec` (a
skilang.schema.TermSpec; the six here take theirs from skilang.schema.BUILTIN_REWARD_TERMS).
Another installed package adds a term the same way (docs/plugins.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from skilang.model import RewardTerm, TaskModel
from skilang.plugins import REWARD_PLUGINS, PluginError, PluginFamily, UnknownPlugin
from skilang.runtime import objects
from skilang.runtime.episode import EpisodeResult
from skilang.runtime.world import WorldError, WorldInstance
from skilang.schema import BUILTIN_REWARD_TERMS, specified


class RewardError(Exception):
    """A reward term that cannot be computed for this task (e.g. no goal object)."""


@dataclass(frozen=True)
class EpisodeView:
    """What a term reads: the task and the episode (trace, status, its true world)."""

    task: TaskModel
    result: EpisodeResult

    @property
    def world(self) -> WorldInstance:
        return self.result.world


@dataclass(frozen=True)
class TermValues:
    """`steps`: r_t per recorded control step; `tail`: r per step for the rest of the horizon."""

    steps: np.ndarray
    tail: float


TermFunction = Callable[[EpisodeView, dict[str, float | str]], TermValues]

#: The reward terms, by name.
TERMS: PluginFamily[TermFunction] = REWARD_PLUGINS


def term(name: str) -> Callable[[TermFunction], TermFunction]:
    """Gives a built-in term its schema (`spec`, from skilang.schema); the entry points in
    pyproject.toml register it."""
    return specified(BUILTIN_REWARD_TERMS[name])


def compute(view: EpisodeView, spec: RewardTerm) -> TermValues:
    """The term `spec.name` with its declared arguments (defaults filled by the compiler)."""
    try:
        fn = TERMS.load(spec.name)
    except UnknownPlugin:
        raise RewardError(f"unknown reward term '{spec.name}'") from None
    except PluginError as exc:
        raise RewardError(str(exc)) from exc
    return fn(view, spec.args)


def _frozen(values: np.ndarray) -> TermValues:
    """A state-based term: after the episode ends its last value continues."""
    return TermValues(values, float(values[-1]) if len(values) else 0.0)


def _num(args: dict[str, float | str], key: str, default: float = 0.0) -> float:
    value = args.get(key, default)
    return float(value)


# ---- targets --------------------------------------------------------------------------------


def goal_target(view: EpisodeView, about: str | None = None) -> str:
    """The goal's location: the last argument of a goal atom (one about object `about`, if
    given) that is a world object with a position."""
    for condition in view.task.goal:
        if condition.negated or (about is not None and about not in condition.args):
            continue
        for arg in reversed(condition.args):
            if (
                arg != about
                and arg in view.world.objects
                and view.world.obj(arg).position is not None
            ):
                return arg
    what = f" for '{about}'" if about else ""
    raise RewardError(f"the goal names no object with a position{what}; give the term a target")


def _position(view: EpisodeView, name: str) -> np.ndarray:
    o = view.world.obj(name)
    if o.position is None:
        raise RewardError(f"object '{name}' has no position")
    return o.position


def _target(view: EpisodeView, args: dict[str, float | str]) -> str:
    target = args.get("target")
    return str(target) if target else goal_target(view)


def _kernel(sq_distance: np.ndarray, width: float, min_dist: float) -> np.ndarray:
    """exp(-0.5 / width^2 (d + min_dist)), the paper's bell-shaped reward."""
    return np.exp(-0.5 / (width * width) * (sq_distance + min_dist))


# ---- the six terms -----------------------------------------------------------------------------


@term("task_completion")
def task_completion(view: EpisodeView, args: dict[str, float | str]) -> TermValues:
    """`value` per step once the tree has succeeded (it ends the episode, so the value is
    credited for the rest of the horizon)."""
    n = len(view.result.trace.t)
    return TermValues(np.zeros(n), _num(args, "value", 1.0) if view.result.success else 0.0)


@term("ee_distance_to_goal")
def ee_distance_to_goal(view: EpisodeView, args: dict[str, float | str]) -> TermValues:
    """exp(-0.5 / w^2 (|p - g|^2 + min_dist)), p the tool point, g the target's position."""
    goal = _position(view, _target(view, args))
    d2 = ((view.result.trace.tool - goal) ** 2).sum(axis=1)
    return _frozen(_kernel(d2, _num(args, "width", 0.4), _num(args, "min_dist")))


def _box_region(view: EpisodeView, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned corners (m) of the region a tool should reach in object `name`, as its
    builder states it (runtime/objects: a hole's axis, a box's volume; a point without one)."""
    try:
        return objects.region(view.task, view.world, name)
    except WorldError as exc:
        raise RewardError(str(exc)) from exc


@term("ee_distance_to_box")
def ee_distance_to_box(view: EpisodeView, args: dict[str, float | str]) -> TermValues:
    """1 / (w (d + min_dist)), d the tool point's distance to the target's region (0 inside)."""
    lo, hi = _box_region(view, _target(view, args))
    tool = view.result.trace.tool
    gap = np.maximum(np.maximum(lo - tool, tool - hi), 0.0)
    d = np.sqrt((gap**2).sum(axis=1))
    return _frozen(1.0 / (_num(args, "width", 1.0) * (d + _num(args, "min_dist"))))


@term("applied_wrench")
def applied_wrench(view: EpisodeView, args: dict[str, float | str]) -> TermValues:
    """|Fx| + |Fy| + |Fz| of the controller's commanded wrench (N)."""
    return _frozen(np.abs(view.result.trace.wrench[:, :3]).sum(axis=1))


@term("ee_distance_to_reference")
def ee_distance_to_reference(view: EpisodeView, args: dict[str, float | str]) -> TermValues:
    """exp(-0.5 / w^2 (|p - r|^2 + min_dist)), r the controller's reference position."""
    tr = view.result.trace
    d2 = ((tr.tool - tr.reference) ** 2).sum(axis=1)
    return _frozen(_kernel(d2, _num(args, "width", 0.1), _num(args, "min_dist")))


def quaternion_angle(q: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Rotation angle (rad, [0, pi]) between unit quaternions `q` (n, 4) and `goal` (4,)."""
    dots = np.clip(np.abs(q @ goal), 0.0, 1.0)
    return 2.0 * np.arccos(dots)


def _matrix_quaternion(r: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a rotation matrix (Shepperd's method)."""
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    out = np.array(q)
    return out / np.linalg.norm(out)


@term("object_pose_divergence")
def object_pose_divergence(view: EpisodeView, args: dict[str, float | str]) -> TermValues:
    """exp(-0.5 / w^2 (d + min_dist)): d = |position - goal| (m) of the object's pose, or the
    angle (rad) between its orientation and the goal's (the goal pose's, else its start's)."""
    name = str(args["object"])
    trace = view.result.trace
    if name not in trace.objects:
        raise RewardError(f"object '{name}' is not simulated (only free objects are)")
    goal = goal_target(view, about=name)
    width, min_dist = _num(args, "width", 0.1), _num(args, "min_dist")
    if str(args.get("component", "position")) == "orientation":
        g = view.world.obj(goal)
        target = g.rotation if "orientation" in g.props else view.world.obj(name).rotation
        d = quaternion_angle(trace.orientations[name], _matrix_quaternion(target))
    else:
        position = trace.objects[name]  # a free body's origin is its pose
        d = np.sqrt(((position - _position(view, goal)) ** 2).sum(axis=1))
    return _frozen(_kernel(d, width, min_dist))
