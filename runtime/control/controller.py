"""`CartesianImpedanceController`: impedance law + QP over joint accelerations -> torques.

Per step (`compute`): factorise M and the task inertia once (`ControlContext`), let each task
add its cost and each limit its rows (`QPProblem`), solve (`solve_qp`: closed-form fast path,
else OSQP, relaxing limits if infeasible), and command tau = M ddq + bias + D_joint dq (Nm),
clipped to the torque limits. See runtime/control/README.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from runtime.control.context import ControlContext
from runtime.control.impedance import ImpedanceTarget
from runtime.control.limits import (
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
    TorqueLimit,
    TorqueRateLimit,
)
from runtime.control.limits.torque_rate import DEFAULT_TORQUE_RATE
from runtime.control.problem import QPProblem
from runtime.control.qp import CvxpyBackend, OsqpBackend, QPBackend, QPResult, solve_qp
from runtime.control.tasks import CartesianImpedanceTask, PostureTask, RegularizationTask, Task
from runtime.robot import NQ, POSITION_LIMITS, TORQUE_LIMITS, VELOCITY_LIMITS, RobotState


def _arr(value: npt.ArrayLike) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (NQ,)).copy()


@dataclass(frozen=True)
class ControllerConfig:
    """Controller parameters (SI units; per-joint values may be scalars).

    - `torque_limits` (Nm), `velocity_limits` (rad/s), `position_lower/upper` (rad): the iiwa 14
      limits from runtime.robot (REFERENCE section 3).
    - `torque_rate` (Nm/s): |tau_k - tau_{k-1}| <= torque_rate * dt.
    - `joint_damping` (Nm s/rad): viscous joint damping the controller compensates (MuJoCo's
      qfrc_passive = -0.1 dq for iiwa14.xml); 0 to leave it uncompensated.
    - `posture_weight`: w of the nullspace posture term; `regularization`: eps of eps ||ddq||^2.
    - `velocity_scale`: |dq| <= scale * v_max; `jerk_fraction`: share of the torque rate the
      velocity rows assume for ramping a joint's acceleration down (see
      limits/joint_velocity.py). `position_margin` (rad): distance kept from the joint limits.
      `braking_acceleration` (rad/s^2): deceleration assumed available for stopping.
    - `fast_path`: use the closed-form optimum when it satisfies every row.
    - `backend`: "osqp" (the loop) or "cvxpy" (reference, ~1-2 ms per solve).
    - `osqp_settings`: overrides of `qp.DEFAULT_OSQP_SETTINGS`.
    """

    torque_limits: npt.ArrayLike = field(default_factory=lambda: TORQUE_LIMITS.copy())
    velocity_limits: npt.ArrayLike = field(default_factory=lambda: VELOCITY_LIMITS.copy())
    position_lower: npt.ArrayLike = field(default_factory=lambda: -POSITION_LIMITS)
    position_upper: npt.ArrayLike = field(default_factory=lambda: POSITION_LIMITS.copy())
    torque_rate: npt.ArrayLike = DEFAULT_TORQUE_RATE
    joint_damping: npt.ArrayLike = 0.1
    posture_weight: float = 1e-2
    regularization: float = 1e-8
    velocity_scale: float = 0.95
    jerk_fraction: float = 0.8
    position_margin: float = 0.05
    braking_acceleration: npt.ArrayLike = 10.0
    fast_path: bool = True
    backend: str = "osqp"
    osqp_settings: dict[str, Any] | None = None


@dataclass
class ControllerDiagnostics:
    """What the last `compute` did.

    - `path`: "fast" | "qp" | "relaxed" | "fallback" (see `qp.QPResult`).
    - `wrench` (6,): commanded impedance wrench F = K e - D xdot + F_ff at the tool point,
      world frame (N, Nm): the reward terms' "applied wrench".
    - `pose_error` (6,): p_ref - p (m) and the axis-angle error (rad), world frame.
    - `limit_active`: some row at its bound (or a limit dropped); `active_limits`, `dropped`:
      limit names. `ddq` (7,) rad/s^2 and `tau` (7,) Nm: the solution and the command;
      `tau_clip` (Nm): the largest amount by which the torque had to be clipped (0 unless the
      solver returned a slightly infeasible point or every backend call failed).
    - `solve_time_us`: backend time; `compute_time_us`: the whole `compute` call.
    - `status`, `iterations`, `polished`: from the backend (OSQP polish: 1 = success,
      2 = not needed, -1 = failed).
    """

    path: str = "none"
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))
    pose_error: np.ndarray = field(default_factory=lambda: np.zeros(6))
    limit_active: bool = False
    active_limits: tuple[str, ...] = ()
    dropped: tuple[str, ...] = ()
    ddq: np.ndarray = field(default_factory=lambda: np.zeros(NQ))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(NQ))
    tau_clip: float = 0.0
    solve_time_us: float = 0.0
    compute_time_us: float = 0.0
    status: str = ""
    iterations: int = 0
    polished: int = 0


class CartesianImpedanceController:
    """Cartesian impedance control of the iiwa 14 through a QP over ddq (rad/s^2).

    Usage: `tau = controller.compute(model.state(q, dq), target, dt)` every control period dt
    (s); `controller.diagnostics` describes the step. `reset(tau_prev)` at the start of an
    episode (without a previous torque the first step has no torque-rate limit).
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = cfg = config or ControllerConfig()
        self.torque_limits = _arr(cfg.torque_limits)
        self.context = ControlContext(_arr(cfg.joint_damping))
        self.qp = QPProblem()
        self.cartesian = CartesianImpedanceTask()
        self.posture = PostureTask(cfg.posture_weight)
        self.tasks: list[Task] = [
            self.cartesian,
            self.posture,
            RegularizationTask(cfg.regularization),
        ]
        self.limits: list[Limit] = [
            TorqueLimit(self.torque_limits),
            TorqueRateLimit(cfg.torque_rate),
            JointPositionLimit(
                cfg.position_lower,
                cfg.position_upper,
                margin=cfg.position_margin,
                braking_acceleration=cfg.braking_acceleration,
                velocity_limits=cfg.velocity_limits,
            ),
            JointVelocityLimit(
                cfg.velocity_limits,
                scale=cfg.velocity_scale,
                torque_rate=cfg.torque_rate,
                jerk_fraction=cfg.jerk_fraction,
                braking_acceleration=cfg.braking_acceleration,
            ),
        ]
        self.backend: QPBackend
        if cfg.backend == "osqp":
            self.backend = OsqpBackend(cfg.osqp_settings)
        elif cfg.backend == "cvxpy":
            self.backend = CvxpyBackend()
        else:
            raise ValueError(f"unknown backend {cfg.backend!r}")
        self.diagnostics = ControllerDiagnostics()
        self.last_result: QPResult | None = None
        self._tau_prev: np.ndarray | None = None
        self._neg_limits = -self.torque_limits
        self._backend_current = False  # did the backend solve the previous step?

    def reset(self, tau_prev: npt.ArrayLike | None = None) -> None:
        """Forget the previous command (or set it, Nm) before a new episode."""
        self._tau_prev = None if tau_prev is None else _arr(tau_prev)
        self._backend_current = False

    @property
    def tau_prev(self) -> np.ndarray | None:
        """The previous command (Nm), the reference of the torque-rate limit."""
        return self._tau_prev

    def compute(self, state: RobotState, target: ImpedanceTarget, dt: float) -> np.ndarray:
        """Joint torques (7,) Nm for this control period of length `dt` (s)."""
        t0 = time.perf_counter()
        if not dt > 0.0:
            raise ValueError("dt must be > 0")
        ctx, qp = self.context, self.qp
        ctx.update(state, dt, self._tau_prev)
        qp.reset(state.mass)
        self.cartesian.target = target
        self.posture.target = target
        for task in self.tasks:
            task.add_cost(ctx, qp)
        for limit in self.limits:
            limit.add_rows(ctx, qp)
        result = solve_qp(
            qp,
            self.limits,
            self.backend,
            fast_path=self.config.fast_path,
            warm_start=not self._backend_current,
        )
        self._backend_current = result.backend_calls > 0
        tau = np.matmul(state.mass, result.x)
        tau += ctx.h
        d = self.diagnostics
        if result.path == "fast":
            # x satisfies the torque rows exactly: |tau| <= limits up to rounding.
            d.tau_clip = 0.0
        else:
            d.tau_clip = max(float((np.abs(tau) - self.torque_limits).max()), 0.0)
        np.minimum(tau, self.torque_limits, out=tau)
        np.maximum(tau, self._neg_limits, out=tau)
        self._tau_prev = tau

        d.path = result.path
        d.wrench[:] = self.cartesian.wrench
        d.pose_error[:] = self.cartesian.error
        d.active_limits = result.active
        d.dropped = result.dropped
        d.limit_active = bool(result.active or result.dropped)
        d.ddq = result.x
        d.tau = tau
        d.solve_time_us = result.solve_time_s * 1e6
        d.status = result.status
        d.iterations = result.iterations
        d.polished = result.polished
        self.last_result = result
        d.compute_time_us = (time.perf_counter() - t0) * 1e6
        return tau.copy()
