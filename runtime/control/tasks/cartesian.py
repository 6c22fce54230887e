"""The Cartesian impedance task: realise the impedance wrench F through the task inertia.

Cost (x = ddq):

    1/2 || J x + dJ dq - a_des ||^2_Lambda,   a_des = Lambda^-1 F + dJ dq,
    Lambda = (J M^-1 J^T)^-1 (operational-space inertia, world frame, at the tool point),

i.e. the task acceleration the arm would have under tau = J^T F + bias. Expanding, with
Lambda^-1 F = J M^-1 J^T F, the dJ dq terms cancel and the cost is (up to a constant)

    1/2 x^T (J^T Lambda J) x - (J^T F)^T x = 1/2 x^T G G^T x - (J^T F)^T x,

where G G^T = J^T Lambda J is computed from a QR factorisation (see `context.py`), so Lambda
is never formed. Its minimisers are exactly the x with J x = Lambda^-1 F; the posture task picks
one of them.
"""

from __future__ import annotations

import numpy as np

from skilang.runtime.control import kernels
from skilang.runtime.control.context import ControlContext
from skilang.runtime.control.impedance import ImpedanceTarget, impedance_wrench
from skilang.runtime.control.problem import QPProblem
from skilang.runtime.control.tasks.task import Task


class CartesianImpedanceTask(Task):
    """Weighted task-acceleration cost realising F = K e - D xdot + F_ff (world, N and Nm).

    `weight` (dimensionless) scales the whole term. After `add_cost`, `wrench` (6,) holds the
    commanded wrench F of this step and `error` (6,) the pose error e (m, rad).
    """

    name = "cartesian"

    def __init__(self, weight: float = 1.0) -> None:
        if weight <= 0.0:
            raise ValueError("weight must be > 0")
        self.weight = float(weight)
        self.target: ImpedanceTarget | None = None
        self.wrench = np.zeros(6)
        self.error = np.zeros(6)

    def add_cost(self, ctx: ControlContext, qp: QPProblem) -> None:
        if self.target is None or ctx.state is None:
            raise RuntimeError("CartesianImpedanceTask needs a target and a state")
        impedance_wrench(ctx.state, self.target, out=self.wrench, error_out=self.error)
        kernels.add_cartesian_cost(
            ctx.task_inertia, ctx.state.jac, self.wrench, self.weight, qp.P, qp.q
        )
