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

from skilang.runtime.control import kernels
from skilang.runtime.control.context import ControlContext
from skilang.runtime.control.impedance import ImpedanceTarget
from skilang.runtime.control.limits import (
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
    TorqueLimit,
    TorqueRateLimit,
)
from skilang.runtime.control.limits.torque_rate import DEFAULT_TORQUE_RATE
from skilang.runtime.control.problem import QPProblem
from skilang.runtime.control.qp import CvxpyBackend, OsqpBackend, QPBackend, QPResult, solve_qp
from skilang.runtime.control.tasks import (
    CartesianImpedanceTask,
    PostureTask,
    RegularizationTask,
    Task,
)
from skilang.runtime.robot import Arm, RobotState


def _arr(value: npt.ArrayLike, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()


@dataclass(frozen=True)
class ControllerConfig:
    """Controller parameters (SI units; per-joint values may be scalars).

    - `torque_limits` (Nm), `velocity_limits` (rad/s), `position_lower/upper` (rad): None for
      the robot's own (its `Arm`, read from its model file); tighter ones may be given.
    - `torque_rate` (Nm/s): |tau_k - tau_{k-1}| <= torque_rate * dt.
    - `joint_damping` (Nm s/rad): viscous joint damping the controller compensates; None for
      the robot's own (`Arm.damping`, its model's: 0.1 on every iiwa joint); 0 to leave it
      uncompensated.
    - `posture_weight`: w of the nullspace posture term; `regularization`: eps of eps ||ddq||^2.
    - `velocity_scale`: |dq| <= scale * v_max; `jerk_fraction`: share of the torque rate the
      velocity rows assume for ramping a joint's acceleration down (see
      limits/joint_velocity.py). `position_margin` (rad): distance kept from the joint limits.
      `braking_acceleration` (rad/s^2): deceleration assumed available for stopping.
    - `fast_path`: use the closed-form optimum when it satisfies every row.
    - `fused`: run the standard terms through one compiled kernel (`kernels.fused_step`)
      instead of one call per task and limit; same arithmetic, a fifth of the time.
    - `backend`: "osqp" (the loop) or "cvxpy" (reference, ~1-2 ms per solve).
    - `osqp_settings`: overrides of `qp.DEFAULT_OSQP_SETTINGS`.
    """

    torque_limits: npt.ArrayLike | None = None
    velocity_limits: npt.ArrayLike | None = None
    position_lower: npt.ArrayLike | None = None
    position_upper: npt.ArrayLike | None = None
    torque_rate: npt.ArrayLike = DEFAULT_TORQUE_RATE
    joint_damping: npt.ArrayLike | None = None
    posture_weight: float = 1e-2
    regularization: float = 1e-8
    velocity_scale: float = 0.95
    jerk_fraction: float = 0.8
    position_margin: float = 0.05
    braking_acceleration: npt.ArrayLike = 10.0
    fast_path: bool = True
    fused: bool = True
    backend: str = "osqp"
    osqp_settings: dict[str, Any] | None = None


@dataclass
class ControllerDiagnostics:
    """What the last `compute` did.

    - `path`: "fast" | "qp" | "relaxed" | "fallback" (see `qp.QPResult`).
    - `wrench` (6,): commanded impedance wrench F = K e - D xdot + F_ff at the tool point,
      world frame (N, Nm): the reward terms' "applied wrench".
    - `pose_error` (6,): p_ref - p (m) and the axis-angle error (rad), world frame.
      Both are the Cartesian task's own arrays, overwritten every step: copy what you keep.
    - `limit_active`: some row at its bound (or a limit dropped); `active_limits`, `dropped`:
      limit names. `ddq` (n,) rad/s^2 and `tau` (n,) Nm: the solution and the command;
      `unconstrained` (n,) rad/s^2: the QP's unconstrained optimum x* = -P^-1 q (after a
      fused fast step, `ddq` and `unconstrained` are the controller's buffer, overwritten by
      the next step: copy what you keep);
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
    ddq: np.ndarray = field(default_factory=lambda: np.zeros(0))
    unconstrained: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tau_clip: float = 0.0
    solve_time_us: float = 0.0
    compute_time_us: float = 0.0
    status: str = ""
    iterations: int = 0
    polished: int = 0


class CartesianImpedanceController:
    """Cartesian impedance control of a robot's `arm` (its joints and limits: `Arm`) through a
    QP over ddq (rad/s^2).

    Usage: `tau = controller.compute(model.state(q, dq), target, dt)` every control period dt
    (s); `controller.diagnostics` describes the step. `reset(tau_prev)` at the start of an
    episode (without a previous torque the first step has no torque-rate limit).
    """

    def __init__(self, arm: Arm, config: ControllerConfig | None = None) -> None:
        self.config = cfg = config or ControllerConfig()
        self.arm = arm
        n = self.n = arm.n

        def mine(given: npt.ArrayLike | None, own: np.ndarray) -> np.ndarray:
            return _arr(own if given is None else given, n)

        self.torque_limits = mine(cfg.torque_limits, arm.torque_limits)
        velocity_limits = mine(cfg.velocity_limits, arm.velocity_limits)
        self.context = ControlContext(mine(cfg.joint_damping, arm.damping))
        self.qp = QPProblem(n)
        self.cartesian = CartesianImpedanceTask()
        self.posture = PostureTask(n, cfg.posture_weight)
        self._regularization = RegularizationTask(cfg.regularization)
        self.tasks: list[Task] = [self.cartesian, self.posture, self._regularization]
        self._standard_limits = (
            TorqueLimit(self.torque_limits),
            TorqueRateLimit(n, cfg.torque_rate),
            JointPositionLimit(
                mine(cfg.position_lower, arm.position_lower),
                mine(cfg.position_upper, arm.position_upper),
                margin=cfg.position_margin,
                braking_acceleration=cfg.braking_acceleration,
                velocity_limits=velocity_limits,
            ),
            JointVelocityLimit(
                velocity_limits,
                scale=cfg.velocity_scale,
                torque_rate=cfg.torque_rate,
                jerk_fraction=cfg.jerk_fraction,
                braking_acceleration=cfg.braking_acceleration,
            ),
        )
        #: The QP's terms, in order; a custom controller may add its own (they then run through
        #: the generic path, one call per term, instead of the fused kernel).
        self.limits: list[Limit] = list(self._standard_limits)
        self._standard_tasks = list(self.tasks)
        self._limit_list = list(self._standard_limits)
        self._fused = cfg.fused and cfg.fast_path
        self._x = np.zeros(n)
        self._tau = np.zeros(n)
        self._zeros = np.zeros(n)
        self._fixed = self._fused_buffers()
        self._fused_streak = False
        self.backend: QPBackend
        if cfg.backend == "osqp":
            self.backend = OsqpBackend(n, cfg.osqp_settings)
        elif cfg.backend == "cvxpy":
            self.backend = CvxpyBackend(n)
        else:
            raise ValueError(f"unknown backend {cfg.backend!r}")
        self.diagnostics = ControllerDiagnostics(
            wrench=self.cartesian.wrench, pose_error=self.cartesian.error
        )
        #: The last `solve_qp` outcome; None after a step the fused kernel finished alone.
        self.last_result: QPResult | None = None
        self._tau_prev: np.ndarray | None = None
        self._neg_limits = -self.torque_limits
        self._backend_current = False  # did the backend solve the previous step?

    def reset(self, tau_prev: npt.ArrayLike | None = None) -> None:
        """Forget the previous command (or set it, Nm) before a new episode."""
        self._tau_prev = None if tau_prev is None else _arr(tau_prev, self.n)
        self._backend_current = False

    @property
    def tau_prev(self) -> np.ndarray | None:
        """The previous command (Nm), the reference of the torque-rate limit."""
        return self._tau_prev

    def compute(self, state: RobotState, target: ImpedanceTarget, dt: float) -> np.ndarray:
        """Joint torques (n,) Nm for this control period of length `dt` (s)."""
        t0 = time.perf_counter()
        if not dt > 0.0:
            raise ValueError("dt must be > 0")
        ctx, qp = self.context, self.qp
        self.cartesian.target = target
        self.posture.target = target
        if self._fused and self.tasks == self._standard_tasks and self.limits == self._limit_list:
            ctx.state, ctx.dt, ctx.tau_prev = state, dt, self._tau_prev
            qp.mass = state.mass
            prev = self._tau_prev
            code = kernels.fused_step(
                state.q,
                state.dq,
                state.position,
                state.rotation,
                state.jac,
                state.mass,
                state.bias,
                target.position,
                target.rotation,
                target.translational_stiffness,
                target.rotational_stiffness,
                target.damping_factor,
                target.translational_damping_floor,
                target.rotational_damping_floor,
                target.wrench,
                target.rest_posture,
                target.nullspace_stiffness,
                target.nullspace_damping,
                prev is not None,
                self._zeros if prev is None else prev,
                dt,
                *self._fixed,
            )
            if code == kernels.FAST:
                return self._finish_fast(t0)
            if code == kernels.MASS_NOT_PD:
                raise np.linalg.LinAlgError("mass matrix not positive definite")
            # The kernel left the assembled QP and the context in place; solve it below.
        else:
            ctx.update(state, dt, self._tau_prev)
            qp.reset(state.mass)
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
        self._fused_streak = False
        d.active_limits = result.active
        d.dropped = result.dropped
        d.limit_active = bool(result.active or result.dropped)
        d.ddq = result.x
        d.unconstrained = result.unconstrained
        d.tau = tau
        d.solve_time_us = result.solve_time_s * 1e6
        d.status = result.status
        d.iterations = result.iterations
        d.polished = result.polished
        self.last_result = result
        d.compute_time_us = (time.perf_counter() - t0) * 1e6
        return tau.copy()

    def _fused_buffers(self) -> tuple[Any, ...]:
        """`kernels.fused_step`'s arguments after the per-step ones: the terms' parameters and
        the buffers the kernel fills, fixed for the controller's life (built once: marshalling
        ~40 attribute reads per step cost as much as the kernel's arithmetic)."""
        ctx, qp = self.context, self.qp
        torque, rate, position, velocity = self._standard_limits
        return (
            self.cartesian.weight,
            self.posture.weight,
            self._regularization.epsilon,
            ctx.joint_damping,
            ctx.h,
            ctx.chol,
            ctx.chol_inv,
            ctx.b_mat,
            ctx.q_mat,
            ctx.g_mat,
            ctx.task_inertia,
            ctx.work,
            torque.limits,
            torque.lower,
            torque.upper,
            rate.rate,
            rate.lower,
            rate.upper,
            position.upper_limit,
            position.lower_limit,
            position.braking,
            position.skip_vmax,
            position.lower,
            position.upper,
            velocity.v_lim,
            velocity.rate,
            velocity.half_fraction,
            velocity.braking,
            velocity.lower,
            velocity.upper,
            qp.P,
            qp.q,
            qp.lower,
            qp.upper,
            qp.rows,
            qp.work,
            self.cartesian.wrench,
            self.cartesian.error,
            self.posture.torque,
            self._x,
            self._tau,
        )

    def _finish_fast(self, t0: float) -> np.ndarray:
        """Bookkeeping of a step that took the fused fast path."""
        tau = self._tau.copy()
        self._tau_prev = tau
        d = self.diagnostics
        if not self._fused_streak:  # after a fused fast step these fields are already set
            self._fused_streak = True
            self._backend_current = False
            d.path = "fast"
            d.tau_clip = 0.0
            d.active_limits = ()
            d.dropped = ()
            d.limit_active = False
            d.solve_time_us = 0.0
            d.status = ""
            d.iterations = 0
            d.polished = 0
            self.last_result = None
            d.ddq = d.unconstrained = self._x  # overwritten in place by every fused step
        d.tau = tau
        d.compute_time_us = (time.perf_counter() - t0) * 1e6
        return tau.copy()
