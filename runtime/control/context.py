"""Per-step quantities shared by every task and limit of the QP, computed once per step.

Notation (all world frame, units SI): M (7x7, kg m^2) joint-space inertia incl. armature,
M = L L^T its Cholesky factor; J (6x7) the tool Jacobian (LOCAL_WORLD_ALIGNED, linear rows
first); B = L^-1 J^T (7x6) so that Lambda^-1 = J M^-1 J^T = B^T B; B = Q R its thin QR
factorisation (Q 7x6 orthonormal, R 6x6 upper triangular); G = L Q (7x6). Then

    J^T Lambda J = L B (B^T B)^-1 B^T L^T = L Q Q^T L^T = G G^T,

the task part of the inertia (M - G G^T is its dynamically consistent nullspace part), computed
without ever inverting Lambda^-1: G G^T <= M stays bounded near singularities, where Lambda
itself blows up.

The factorisations are hand-written compiled kernels (`kernels.factorize`: Cholesky,
triangular inverse, Householder QR), one call per step: at 7x7 the call overhead of LAPACK
through scipy cost more than the arithmetic.
"""

from __future__ import annotations

import numpy as np

from skilang.runtime.control import kernels
from skilang.runtime.robot import RobotState


class ControlContext:
    """Shared, preallocated per-step data (see module docstring for the notation).

    Attributes after `update()`: `state`, `dt` (s, the control period), `tau_prev` (n,) Nm or
    None (the previous command), `h` (n,) Nm = bias + joint-damping compensation (so the
    commanded torque is tau = M ddq + h), `chol` (L), `chol_inv` (L^-1), `b_mat` (B), `q_mat`
    (Q), `g_mat` (G), `task_inertia` (G G^T = J^T Lambda J, 7x7); `r_mat` (R) on demand.
    """

    def __init__(self, joint_damping: np.ndarray) -> None:
        """`joint_damping` (Nm s/rad): one per joint of the arm, which sets the sizes."""
        self.joint_damping = np.array(joint_damping, dtype=float).reshape(-1)
        n = len(self.joint_damping)
        self.state: RobotState | None = None
        self.dt = 0.0
        self.tau_prev: np.ndarray | None = None
        self.h = np.zeros(n)
        self.chol = np.zeros((n, n))
        self.chol_inv = np.zeros((n, n))
        self.b_mat = np.zeros((n, 6))
        self.q_mat = np.zeros((n, 6))
        self.g_mat = np.zeros((n, 6))
        self.task_inertia = np.zeros((n, n))
        self.work = np.zeros((n, 6))

    def update(self, state: RobotState, dt: float, tau_prev: np.ndarray | None) -> None:
        """Factorise M and the task inertia for `state`; `dt` in s, `tau_prev` in Nm."""
        self.state = state
        self.dt = dt
        self.tau_prev = tau_prev
        ok = kernels.factorize(
            state.mass,
            state.jac,
            state.dq,
            state.bias,
            self.joint_damping,
            self.h,
            self.chol,
            self.chol_inv,
            self.b_mat,
            self.q_mat,
            self.g_mat,
            self.task_inertia,
            self.work,
        )
        if not ok:
            raise np.linalg.LinAlgError("mass matrix not positive definite")

    @property
    def r_mat(self) -> np.ndarray:
        """R (6x6) of B = Q R; R^T R = Lambda^-1."""
        return np.triu(self.q_mat.T @ self.b_mat)
