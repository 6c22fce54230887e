"""Where a robot's tool can go: serial kinematic chains, tool points and inverse kinematics,
declared data and a solver for the checker (which imports no runtime).

Two plug-in families of skilang/plugins.py hold them, by name:

- `skilang.robot_reach`: robot model name (as in `skilang.robots`) -> a `Reach`, a callable
  answering how far (m) each of a list of tool-point positions is out of the robot's reach,
  the tool pointing down (`TOOL_DOWN`), within its joint limits, from given start joint
  configurations. The standard library's is a `SerialChain` (the iiwa 14's joints, solved
  here by damped least squares); another package may register any callable of that
  signature (its own solver, a table).
- `skilang.tool_points`: tool name (as in `skilang.tools`) -> a `ToolPoint`, where the tool
  point (what a skill moves to its target) sits on the flange's z axis: a fixed length, plus
  the length of the object the arm holds for a tool that is that object (a flange-mounted
  peg).

The checker's reach check (skilang/check/reach.py) reads both. This module imports the
standard library only at import time (the families' interface checks and declarations);
`SerialChain.__call__` imports numpy when it solves. tests/test_reach.py checks the
declarations against the robot's MJCF file (forward kinematics through MuJoCo), the runtime's
tool builders and the standard skills' tool orientation, so that the data cannot drift.

Units SI (m, rad); frames: the world frame is the robot base frame (z up). A chain's joints are
revolute, each about the z axis of its link's frame; a link's frame sits at `origin` in its
parent's frame, turned by the quaternion `rotation` (w, x, y, z), before its joint's turn (as an
MJCF body with a hinge at its origin). The flange is a point of the last link's frame; tools
hang from it along that frame's z axis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from skilang.shapes import PEG

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

Vec = tuple[float, float, float]
Mat = tuple[Vec, Vec, Vec]  # rows

#: The tool pointing straight down, as the standard skills command it (stdlib_skills/common.py
#: TOOL_DOWN): the tool frame's z axis along world -z, its x axis along world -x.
TOOL_DOWN: Mat = ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0))


class Reach(Protocol):
    """How far each target is out of reach (m; 0 or a solver's residual, well below a
    micrometre, when it is reached), in the order given.

    `targets`: tool-point positions (m, world frame); `starts`: joint configurations (rad) the
    arm starts from (none: the robot's own); `tool_offset`: the tool point's distance from the
    flange along the flange's z axis (m); `rotation`: the tool's orientation (rows, world
    frame). The answer for a target is the remaining position error of the best solution
    over the starts, the orientation held."""

    def __call__(
        self,
        targets: Sequence[Vec],
        starts: Sequence[Sequence[float]],
        tool_offset: float,
        rotation: Mat = TOOL_DOWN,
    ) -> Sequence[float]: ...


@dataclass(frozen=True)
class Joint:
    """A revolute joint and its link: the link's frame at `origin` (m) in the parent link's
    frame, turned by `rotation` (a unit quaternion w, x, y, z), then by the joint's angle about
    its z axis, within [`lower`, `upper`] (rad)."""

    name: str
    origin: Vec
    rotation: tuple[float, float, float, float]
    lower: float
    upper: float


#: Damped least squares: the most iterations, the weight of an orientation error against a
#: position error (m per rad: a 1 mrad tilt costs as much as 10 mm, so that a target out of
#: reach is measured with the tool down, not tilted towards it), the first damping and its
#: bounds (m^2), and the squared residual (m^2) at which a solution is final.
MAX_ITERATIONS = 150
ROTATION_WEIGHT = 10.0
DAMPING = 1e-3
DAMPING_BOUNDS = (1e-9, 1e6)
CONVERGED = 1e-16
#: A target whose remaining error (m) is below this is reached: no other start is tried.
REACHED = 1e-6
#: The squared gradient of the cost (m^2/rad, squared) below which a row has stopped moving.
STATIONARY = 1e-20


@dataclass(frozen=True)
class SerialChain:
    """A robot arm as a chain of revolute joints from its base (the world frame) to its flange
    (`flange`, m, in the last link's frame; turned by `flange_rotation`, a unit quaternion w,
    x, y, z, from it: the flange frame tools are built in). `margin` (rad): how far inside
    each joint's range the arm's controller keeps it, the range the solver allows. `seeds`:
    joint configurations (rad) to start from when a task gives none.

    Called, it is a `Reach`: damped least squares (Levenberg-Marquardt) on the tool point's
    position error and its orientation error (the rotation vector from the tool's rotation to
    `rotation`, weighted by ROTATION_WEIGHT), from each start at once (numpy, vectorised over
    targets x starts), each step projected onto the joint ranges: a joint at its limit that the
    step would push beyond is held there and the step solved without it."""

    name: str
    joints: tuple[Joint, ...]
    flange: Vec
    margin: float
    seeds: tuple[tuple[float, ...], ...]
    flange_rotation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    def __call__(
        self,
        targets: Sequence[Vec],
        starts: Sequence[Sequence[float]],
        tool_offset: float,
        rotation: Mat = TOOL_DOWN,
    ) -> list[float]:
        import numpy as np

        goal = np.asarray(targets, dtype=float).reshape(-1, 3)
        n = len(self.joints)
        seeds = [s for s in starts if len(s) == n] or list(self.seeds)
        if not len(goal) or not seeds:
            return [math.inf] * len(goal)
        low, high = self.limits()
        q0 = np.clip(np.asarray(seeds, dtype=float), low, high)
        frame = np.asarray(rotation, dtype=float)
        # each distinct target from the first start, then only those it did not reach from the
        # others: a task's poses are mostly reached from its first start, so the work grows
        # with the poses, not with poses x starts
        unique, index = np.unique(goal, axis=0, return_inverse=True)
        best = _solve(self, q0[:1].repeat(len(unique), 0), unique, frame, tool_offset)
        left = np.flatnonzero(best > REACHED)
        if len(left) and len(q0) > 1:
            s = len(q0) - 1
            q = np.tile(q0[1:], (len(left), 1))  # row k: target left[k // s] from start k % s
            errors = _solve(self, q, np.repeat(unique[left], s, axis=0), frame, tool_offset)
            best[left] = np.minimum(best[left], errors.reshape(len(left), s).min(axis=1))
        return [float(v) for v in best[index.reshape(-1)]]

    def limits(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """The joint ranges the solver keeps to (rad): each joint's, `margin` inside."""
        import numpy as np

        low = np.array([j.lower for j in self.joints]) + self.margin
        high = np.array([j.upper for j in self.joints]) - self.margin
        return low, high

    def tool_pose(
        self, q: npt.ArrayLike, tool_offset: float = 0.0
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Forward kinematics: the tool point (m, world) and the tool's rotation (3 x 3, world)
        at joint configurations `q` (rad; one, or a batch of them)."""
        import numpy as np

        qs = np.atleast_2d(np.asarray(q, dtype=float))
        p, r, _, _ = _forward(self, qs, tool_offset)
        if np.ndim(q) == 1:
            return p[0], r[0]
        return p, r


@dataclass(frozen=True)
class ToolPoint:
    """Where a tool's point is: `length` (m) from the flange along its z axis, plus, for a
    tool that is an object the arm holds (`held_type`: the type, or a supertype, of an object
    the world facts say the arm holds), that object's `held_length` property (m; its
    `held_default` when the object gives none). Without such an object held, that part is 0
    (the runtime's flange-mounted peg: a bare flange without a held peg)."""

    length: float
    held_type: str | None = None
    held_length: str | None = None
    held_default: float = 0.0


# ---- the solver ---------------------------------------------------------------------------------


def _quat_matrix(w: float, x: float, y: float, z: float) -> list[list[float]]:
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


@dataclass(frozen=True)
class _Frames:
    """A chain's constant link frames as arrays, made once per solve: origins (n, 3), rotations
    (n, 3, 3), the tool point in the last link's frame (3,)."""

    origins: npt.NDArray[np.float64]
    rotations: npt.NDArray[np.float64]
    tip: npt.NDArray[np.float64]
    flange: npt.NDArray[np.float64]  # the flange frame's rotation in the last link's (3, 3)

    @classmethod
    def of(cls, chain: SerialChain, tool_offset: float) -> _Frames:
        import numpy as np

        flange = np.array(_quat_matrix(*chain.flange_rotation), dtype=float)
        return cls(
            np.array([j.origin for j in chain.joints], dtype=float),
            np.array([_quat_matrix(*j.rotation) for j in chain.joints], dtype=float),
            np.asarray(chain.flange, dtype=float) + flange @ np.array([0.0, 0.0, tool_offset]),
            flange,
        )


def _forward(
    chain: SerialChain, q: npt.NDArray[np.float64], tool_offset: float
) -> tuple[
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
]:
    return _kinematics(_Frames.of(chain, tool_offset), q)


def _kinematics(
    frames: _Frames, q: npt.NDArray[np.float64]
) -> tuple[
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
]:
    """Tool points (B, 3), tool rotations (B, 3, 3), and the joints' axes and origins
    (B, n, 3), world frame, of the configurations `q` (B, n)."""
    import numpy as np

    b, n = q.shape
    r = np.broadcast_to(np.eye(3), (b, 3, 3)).copy()
    p = np.zeros((b, 3))
    axes = np.empty((b, n, 3))
    origins = np.empty((b, n, 3))
    cos, sin = np.cos(q), np.sin(q)
    for i in range(n):
        p = p + r @ frames.origins[i]
        r = r @ frames.rotations[i]
        axes[:, i] = r[:, :, 2]
        origins[:, i] = p
        x, y = r[:, :, 0].copy(), r[:, :, 1].copy()
        c, s = cos[:, i, None], sin[:, i, None]
        r[:, :, 0] = c * x + s * y  # r @ Rz(q_i)
        r[:, :, 1] = c * y - s * x
    return p + r @ frames.tip, r @ frames.flange, axes, origins


def _rotation_error(
    want: npt.NDArray[np.float64], have: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """The rotation vectors (B, 3; rad, world frame) turning `have` (B, 3, 3) into `want`
    (3, 3): log(want @ have^T), exact at every angle up to pi (the axis of a half turn from
    the rotation's symmetric part)."""
    import numpy as np

    m = want @ np.swapaxes(have, 1, 2)
    cos = np.clip((np.trace(m, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    skew = np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], 1)
    sin = np.sin(angle)
    small = sin > 1e-6
    scale = np.where(small, angle / np.where(small, 2 * sin, 1.0), 0.5)
    out = skew * scale[:, None]
    # near a half turn the skew part vanishes: the axis is the column of (m + I) / 2 with the
    # largest diagonal, its sign from the skew part
    half = (~small) & (cos < 0)
    if half.any():
        sym = (m[half] + np.eye(3)) / 2
        k = np.argmax(np.diagonal(sym, axis1=1, axis2=2), axis=1)
        axis = sym[np.arange(len(k)), :, k]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        sign = np.where(np.sum(axis * skew[half], axis=1) < 0, -1.0, 1.0)
        out[half] = axis * (angle[half] * sign)[:, None]
    return out


def _residual(
    frames: _Frames,
    q: npt.NDArray[np.float64],
    p_goal: npt.NDArray[np.float64],
    rotation: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The weighted residuals (B, 6: position m, then orientation rad x ROTATION_WEIGHT) and
    their Jacobians (B, 6, n) in the same units."""
    import numpy as np

    tip, r, axes, origins = _kinematics(frames, q)
    e = np.concatenate([p_goal - tip, ROTATION_WEIGHT * _rotation_error(rotation, r)], axis=1)
    linear = np.cross(axes, tip[:, None, :] - origins)  # (B, n, 3)
    jac = np.concatenate([linear, ROTATION_WEIGHT * axes], axis=2).transpose(0, 2, 1)
    return e, jac


def _solve(
    chain: SerialChain,
    q: npt.NDArray[np.float64],
    p_goal: npt.NDArray[np.float64],
    rotation: npt.NDArray[np.float64],
    tool_offset: float,
) -> npt.NDArray[np.float64]:
    """The remaining tool-point position error (m) after damped least squares from each row
    of `q` towards the row of `p_goal` with the orientation `rotation`. A row stops when its
    residual is CONVERGED, or at a stationary point (a target out of reach, a joint limit):
    the gradient of its cost along the joints free to move is below STATIONARY."""
    import numpy as np

    frames = _Frames.of(chain, tool_offset)
    low, high = chain.limits()
    eye = np.eye(q.shape[1])
    damping = np.full(len(q), DAMPING)
    e, jac = _residual(frames, q, p_goal, rotation)
    cost = np.einsum("bi,bi->b", e, e)
    active = np.ones(len(q), dtype=bool)
    for _ in range(MAX_ITERATIONS):
        active &= (cost > CONVERGED) & (damping < DAMPING_BOUNDS[1])
        rows = np.flatnonzero(active)
        if not len(rows):
            break
        qa, ja, ea, da = q[rows], jac[rows], e[rows], damping[rows]
        gradient = np.einsum("bji,bj->bi", ja, ea)  # -1/2 d cost / dq
        # a joint at a limit that the descent pushes beyond stays there: solved without it
        blocked = ((qa <= low + 1e-12) & (gradient < 0)) | ((qa >= high - 1e-12) & (gradient > 0))
        gradient[blocked] = 0.0
        still = np.einsum("bi,bi->b", gradient, gradient) < STATIONARY
        if still.any():
            active[rows[still]] = False
            rows, qa, ja, ea, da = rows[~still], qa[~still], ja[~still], ea[~still], da[~still]
            blocked = blocked[~still]
            if not len(rows):
                break
        step = _step(ja * ~blocked[:, None, :], ea, da, eye)
        step[blocked] = 0.0
        trial = np.clip(qa + step, low, high)
        te, tj = _residual(frames, trial, p_goal[rows], rotation)
        tcost = np.einsum("bi,bi->b", te, te)
        better = tcost < cost[rows]
        keep = rows[better]
        q[keep], e[keep], jac[keep], cost[keep] = (
            trial[better],
            te[better],
            tj[better],
            tcost[better],
        )
        damping[rows] = np.clip(
            np.where(better, da / 3, da * 4), DAMPING_BOUNDS[0], DAMPING_BOUNDS[1]
        )
    return np.linalg.norm(e[:, :3], axis=1)


def _step(
    jac: npt.NDArray[np.float64],
    e: npt.NDArray[np.float64],
    damping: npt.NDArray[np.float64],
    eye: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """(J^T J + damping I)^-1 J^T e, per row."""
    import numpy as np

    jt = jac.transpose(0, 2, 1)
    lhs = jt @ jac + damping[:, None, None] * eye
    rhs = np.einsum("bij,bj->bi", jt, e)
    return np.linalg.solve(lhs, rhs[:, :, None])[:, :, 0]


# ---- the families' interface checks -----------------------------------------------------------


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def reach_problem(name: str, obj: object) -> str | None:
    """Why `obj` is not a robot's reach (None when it is): a callable; a `SerialChain` with
    finite numbers, each joint's range not empty after the margin, and seeds of one value per
    joint."""
    if not callable(obj):
        return f"got {obj!r}, which is not callable"
    if not isinstance(obj, SerialChain):
        return None  # another package's solver: its signature is its own affair
    if not obj.joints:
        return "it has no joints"
    for j in obj.joints:
        numbers = (*j.origin, *j.rotation, j.lower, j.upper)
        if not all(_finite(v) for v in numbers) or len(j.origin) != 3 or len(j.rotation) != 4:
            return f"joint '{j.name}' has a value that is not a finite number"
        if not any(j.rotation):
            return f"joint '{j.name}' has a zero rotation quaternion"
        if not j.lower + obj.margin < j.upper - obj.margin:
            return f"joint '{j.name}' has no range left inside its margin"
    if len(obj.flange) != 3 or not all(_finite(v) for v in (*obj.flange, obj.margin)):
        return "its flange or margin is not finite"
    turn = obj.flange_rotation
    if len(turn) != 4 or not all(_finite(v) for v in turn) or not any(turn):
        return "its flange rotation is not a quaternion of finite numbers"
    if not obj.seeds or any(len(s) != len(obj.joints) for s in obj.seeds):
        return f"its seeds are not configurations of {len(obj.joints)} joints"
    return None


def tool_point_problem(name: str, obj: object) -> str | None:
    """Why `obj` is not a tool point (None when it is): a `ToolPoint` of finite, non-negative
    lengths (m), naming both a held type and its length property or neither."""
    if not isinstance(obj, ToolPoint):
        return f"got {obj!r}, not a skilang.kinematics.ToolPoint"
    if not (_finite(obj.length) and _finite(obj.held_default)):
        return "its lengths are not finite numbers"
    if obj.length < 0 or obj.held_default < 0:
        return "its lengths are negative"
    if (obj.held_type is None) != (obj.held_length is None):
        return "it names a held type without its length property, or the reverse"
    return None


# ---- the standard library's declarations ------------------------------------------------------
# Entry points in skilang's pyproject.toml, under the names of the robot (runtime/robot.py) and
# of the tools (runtime/tools.py) they describe.

_Z_QUARTER = (0.0, 0.0, 1.0, 1.0)  # MJCF quat="0 0 1 1": a half turn about (y + z) / sqrt(2)
_X_QUARTER = (1.0, 1.0, 0.0, 0.0)  # quat="1 1 0 0": a quarter turn about x
_IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)

#: The KUKA LBR iiwa 14 R820 (runtime/assets/iiwa14.xml, the robot
#: `skilang.runtime.robot.IIWA14`): its bodies link1-link7 with their joints, the flange site
#: 45 mm along link 7's z axis; the margin is the controller's (runtime/control/controller.py,
#: `position_margin`); the seed is the runtime's HOME (runtime/robot.py), the flange pointing
#: down in front of the robot.
IIWA14_REACH = SerialChain(
    name="iiwa14",
    joints=(
        Joint("joint1", (0.0, 0.0, 0.1575), _IDENTITY_Q, -2.96706, 2.96706),
        Joint("joint2", (0.0, 0.0, 0.2025), _Z_QUARTER, -2.0944, 2.0944),
        Joint("joint3", (0.0, 0.2045, 0.0), _Z_QUARTER, -2.96706, 2.96706),
        Joint("joint4", (0.0, 0.0, 0.2155), _X_QUARTER, -2.0944, 2.0944),
        Joint("joint5", (0.0, 0.1845, 0.0), _Z_QUARTER, -2.96706, 2.96706),
        Joint("joint6", (0.0, 0.0, 0.2155), _X_QUARTER, -2.0944, 2.0944),
        Joint("joint7", (0.0, 0.081, 0.0), _Z_QUARTER, -3.05433, 3.05433),
    ),
    flange=(0.0, 0.0, 0.045),
    margin=0.05,
    seeds=((0.0, 0.785398, 0.0, -1.5708, 0.0, 0.785398, 0.0),),
)

#: `fr3` (runtime/assets/fr3/fr3.xml, the robot `skilang.runtime.robot.FR3`): the Franka
#: Research 3, its flange (link 8) 107 mm along link 7's z axis and turned half a turn about it
#: (skilang's flange convention, joint 7 mid-range when the tool points down).
FR3_REACH = SerialChain(
    name="fr3",
    joints=(
        Joint("joint1", (0.0, 0.0, 0.333), _IDENTITY_Q, -2.7437, 2.7437),
        Joint("joint2", (0.0, 0.0, 0.0), (1.0, -1.0, 0.0, 0.0), -1.7837, 1.7837),
        Joint("joint3", (0.0, -0.316, 0.0), _X_QUARTER, -2.9007, 2.9007),
        Joint("joint4", (0.0825, 0.0, 0.0), _X_QUARTER, -3.0421, -0.1518),
        Joint("joint5", (-0.0825, 0.384, 0.0), (1.0, -1.0, 0.0, 0.0), -2.8065, 2.8065),
        Joint("joint6", (0.0, 0.0, 0.0), _X_QUARTER, 0.5445, 4.5169),
        Joint("joint7", (0.088, 0.0, 0.0), _X_QUARTER, -3.0159, 3.0159),
    ),
    flange=(0.0, 0.0, 0.107),
    margin=0.05,
    seeds=((0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.0),),
    flange_rotation=(0.0, 0.0, 0.0, 1.0),
)

#: `peg` (runtime/tools.py): the held peg on the flange, its tip the tool point (a bare flange
#: without a held peg).
PEG_TOOL = ToolPoint(0.0, held_type="Peg", held_length=PEG.length, held_default=PEG.length_default)
#: `pusher`: the plate's far edge, 80 mm from the flange.
PUSHER_TOOL = ToolPoint(0.08)
#: `gripper` (runtime/assets/gripper.xml): the grasp centre between the finger pads.
GRIPPER_TOOL = ToolPoint(0.1)
#: `none`: the bare flange.
NO_TOOL = ToolPoint(0.0)
