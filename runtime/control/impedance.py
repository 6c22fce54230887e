"""The Cartesian impedance law: reference pose, stiffness, damping, feed-forward wrench.

Frames and units. Everything is expressed in the world frame (= the robot base frame, z up):
positions in m, rotations as 3x3 matrices mapping tool axes to world axes, forces in N, moments
in Nm, velocities in m/s and rad/s. The wrench acts at the tool point (the point whose position
`RobotState.position` reports), moments about that point. Stiffness and damping are diagonal in
the world axes.

Pose error (6,): e = [p_ref - p, log(R_ref R^T)], the second half the axis-angle (rotation
vector) error in world axes: the rotation that takes the current orientation onto the
reference, R_ref = exp([e_rot]x) R, with |e_rot| = angle in [0, pi] rad.

Desired task-space behaviour (the wrench the controller asks the arm to exert, at the tool point):

    F = K e - D xdot + F_ff,    xdot = J dq = (v, omega),

with K = diag(K_t, K_r), D = diag(D_t, D_r), D_i = max(zeta * 2 sqrt(K_i), floor). The floor
keeps an axis with K_i = 0 (force control, e.g. z in peg insertion) damped: without it the peg
falls freely onto the hole (REFERENCE section 6); the default translational floor is
2 sqrt(500) ~ 44.7 N s/m. It is a floor on every translational axis: an axis with
zeta * 2 sqrt(K) below it gets the floor. Set `translational_damping_floor=0` for the pure law.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from skilang.runtime.control import kernels
from skilang.runtime.robot import RobotState

#: Default translational damping floor (N s/m): critical damping of 500 N/m on a unit mass.
DEFAULT_TRANSLATIONAL_DAMPING_FLOOR = 2.0 * math.sqrt(500.0)
#: Default nullspace stiffness toward the rest posture (Nm/rad, every joint).
DEFAULT_NULLSPACE_STIFFNESS = 10.0

_ZETA_RANGE = (0.01, 2.0)


def _vector(value: npt.ArrayLike, n: int, name: str, *, nonnegative: bool = False) -> np.ndarray:
    """`value` (scalar or length-n) as a fresh float array of shape (n,), checked finite."""
    arr = np.array(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    if nonnegative and np.any(arr < 0.0):
        raise ValueError(f"{name} must be >= 0")
    return arr


class ImpedanceTarget:
    """What the impedance controller should do this step (all arrays world frame).

    Attributes (arrays are owned by the target; skills may overwrite them in place, e.g.
    `target.position[:] = p`, between control steps):

    - `position` (3,), m: reference tool-point position.
    - `rotation` (3, 3): reference tool orientation (tool axes in world coordinates).
    - `translational_stiffness` (3,), N/m, per world axis x, y, z (0 = force-controlled axis).
    - `rotational_stiffness` (3,), Nm/rad, per world axis.
    - `damping_factor`: zeta in [0.01, 2]; D_i = max(zeta * 2 sqrt(K_i), floor) (1 = critical
      damping of a unit mass / inertia per axis).
    - `translational_damping_floor` (N s/m, default 2 sqrt(500)) and
      `rotational_damping_floor` (Nm s/rad, default 0): lower bounds on D.
    - `wrench` (6,): feed-forward force (N) and moment (Nm) at the tool point, world frame
      (e.g. a skill's pressing force along -z).
    - `rest_posture` (n,), rad: nullspace posture q_rest, one per arm joint (`hold`: the
      state's; a robot's home is its `Arm.home`).
    - `nullspace_stiffness` (n,), Nm/rad, and `nullspace_damping` (n,), Nm s/rad (default
      2 sqrt(K_ns)): joint torque K_ns (q_rest - q) - D_ns dq, applied only in the task's
      dynamically consistent nullspace.
    """

    def __init__(
        self,
        position: npt.ArrayLike,
        rotation: npt.ArrayLike,
        *,
        translational_stiffness: npt.ArrayLike = 400.0,
        rotational_stiffness: npt.ArrayLike = 50.0,
        damping_factor: float = 1.0,
        translational_damping_floor: float = DEFAULT_TRANSLATIONAL_DAMPING_FLOOR,
        rotational_damping_floor: float = 0.0,
        wrench: npt.ArrayLike | None = None,
        rest_posture: npt.ArrayLike,
        nullspace_stiffness: npt.ArrayLike = DEFAULT_NULLSPACE_STIFFNESS,
        nullspace_damping: npt.ArrayLike | None = None,
    ) -> None:
        self.position = _vector(position, 3, "position")
        rot = np.array(rotation, dtype=float)
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
            raise ValueError("rotation must be a finite 3x3 matrix")
        if np.abs(rot.T @ rot - np.eye(3)).max() > 1e-6 or np.linalg.det(rot) < 0.0:
            raise ValueError("rotation must be a proper rotation matrix (R^T R = I, det = +1)")
        self.rotation = rot
        self.translational_stiffness = _vector(
            translational_stiffness, 3, "translational_stiffness", nonnegative=True
        )
        self.rotational_stiffness = _vector(
            rotational_stiffness, 3, "rotational_stiffness", nonnegative=True
        )
        if not _ZETA_RANGE[0] <= damping_factor <= _ZETA_RANGE[1]:
            raise ValueError(
                f"damping_factor must lie in {list(_ZETA_RANGE)}, got {damping_factor}"
            )
        self.damping_factor = float(damping_factor)
        if translational_damping_floor < 0.0 or rotational_damping_floor < 0.0:
            raise ValueError("damping floors must be >= 0")
        self.translational_damping_floor = float(translational_damping_floor)
        self.rotational_damping_floor = float(rotational_damping_floor)
        self.wrench = np.zeros(6) if wrench is None else _vector(wrench, 6, "wrench")
        n = np.size(rest_posture)
        self.rest_posture = _vector(rest_posture, n, "q_rest")
        self.nullspace_stiffness = _vector(
            nullspace_stiffness, n, "nullspace_stiffness", nonnegative=True
        )
        if nullspace_damping is None:
            self.nullspace_damping = 2.0 * np.sqrt(self.nullspace_stiffness)
        else:
            self.nullspace_damping = _vector(
                nullspace_damping, n, "nullspace_damping", nonnegative=True
            )

    @classmethod
    def hold(cls, state: RobotState, **kwargs: object) -> ImpedanceTarget:
        """A target at the state's current tool pose (and, unless given, its posture)."""
        kwargs.setdefault("rest_posture", state.q)
        return cls(state.position, state.rotation, **kwargs)  # type: ignore[arg-type]

    def damping(self, out: np.ndarray | None = None) -> np.ndarray:
        """D as a 6-vector: (N s/m) x 3 then (Nm s/rad) x 3, D_i = max(zeta 2 sqrt(K_i), floor)."""
        out = np.empty(6) if out is None else out
        kernels.impedance_damping(
            self.translational_stiffness,
            self.rotational_stiffness,
            self.damping_factor,
            self.translational_damping_floor,
            self.rotational_damping_floor,
            out,
        )
        return out


def pose_error(
    position: np.ndarray,
    rotation: np.ndarray,
    target: ImpedanceTarget,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """6-D pose error e = [p_ref - p (m), log(R_ref R^T) (rad, axis-angle, world axes)]."""
    out = np.empty(6) if out is None else out
    kernels.pose_error(position, rotation, target.position, target.rotation, out)
    return out


def impedance_wrench(
    state: RobotState,
    target: ImpedanceTarget,
    out: np.ndarray | None = None,
    error_out: np.ndarray | None = None,
) -> np.ndarray:
    """Commanded wrench at the tool point, world frame: F = K e - D J dq + F_ff (N, Nm).

    `error_out` (6,), if given, receives the pose error e.
    """
    out = np.empty(6) if out is None else out
    error_out = np.empty(6) if error_out is None else error_out
    kernels.impedance_wrench(
        state.position,
        state.rotation,
        state.jac,
        state.dq,
        target.position,
        target.rotation,
        target.translational_stiffness,
        target.rotational_stiffness,
        target.damping_factor,
        target.translational_damping_floor,
        target.rotational_damping_floor,
        target.wrench,
        out,
        error_out,
    )
    return out


def nullspace_torque(
    state: RobotState, target: ImpedanceTarget, out: np.ndarray | None = None
) -> np.ndarray:
    """Posture torque tau_ns = K_ns (q_rest - q) - D_ns dq (Nm), before nullspace projection."""
    out = np.empty(len(state.q)) if out is None else out
    kernels.nullspace_torque(
        state.q,
        state.dq,
        target.rest_posture,
        target.nullspace_stiffness,
        target.nullspace_damping,
        out,
    )
    return out
