"""Nullspace posture task: pull toward a rest posture without disturbing the Cartesian task.

With u = M^-1 tau_ns, tau_ns = K_ns (q_rest - q) - D_ns dq (Nm), the cost is

    w/2 (x - u)^T (M - J^T Lambda J) (x - u)

(the M-norm of the acceleration error restricted to the task's dynamically consistent
nullspace; M - J^T Lambda J = L (I - Q Q^T) L^T is positive semidefinite). Linear term:
-w (M - G G^T) u = -w (tau_ns - G Q^T L^-1 tau_ns) = -w N^T tau_ns with the dynamically
consistent projector N^T = I - J^T Lambda J M^-1. Together with the Cartesian term the
unconstrained optimum is exactly x = M^-1 (J^T F + N^T tau_ns) for any w > 0 (see README):
w only sets how the two trade off once a limit is active (small w: the task wins).
"""

from __future__ import annotations

import numpy as np

from skilang.runtime.control import kernels
from skilang.runtime.control.context import ControlContext
from skilang.runtime.control.impedance import ImpedanceTarget, nullspace_torque
from skilang.runtime.control.problem import QPProblem
from skilang.runtime.control.tasks.task import Task


class PostureTask(Task):
    """Nullspace posture cost with weight `weight` (dimensionless, > 0) relative to the task.

    After `add_cost`, `torque` (n,) holds tau_ns (Nm, before projection), n the arm's joints.
    """

    name = "posture"

    def __init__(self, n: int, weight: float = 1e-2) -> None:
        if weight <= 0.0:
            raise ValueError("weight must be > 0")
        self.weight = float(weight)
        self.target: ImpedanceTarget | None = None
        self.torque = np.zeros(n)

    def add_cost(self, ctx: ControlContext, qp: QPProblem) -> None:
        if self.target is None or ctx.state is None:
            raise RuntimeError("PostureTask needs a target and a state")
        nullspace_torque(ctx.state, self.target, out=self.torque)
        kernels.add_posture_cost(
            ctx.state.mass,
            ctx.task_inertia,
            ctx.chol_inv,
            ctx.q_mat,
            ctx.g_mat,
            self.torque,
            self.weight,
            qp.P,
            qp.q,
        )
