"""Base class of QP inequality rows (mink-style: one small class per limit)."""

from __future__ import annotations

import abc

import numpy as np

from skilang.runtime.control.context import ControlContext
from skilang.runtime.control.problem import QPProblem, RowSpace


class Limit(abc.ABC):
    """Two-sided rows lower <= A x <= upper on x = ddq, A = M (`RowSpace.TORQUE`) or I
    (`RowSpace.ACCELERATION`).

    `priority` orders relaxation when the QP is infeasible: the solver drops the limits with
    the largest priority first (0 = never dropped). After `add_rows`, `lower` and `upper` hold
    this limit's own bounds of the step (the QP holds their intersection with the others).
    """

    name: str = "limit"
    space: RowSpace = RowSpace.ACCELERATION
    priority: int = 1

    def __init__(self, n: int) -> None:
        """Rows for `n` joints (the arm's)."""
        self.n = n
        self.lower = np.full(n, -np.inf)
        self.upper = np.full(n, np.inf)

    def add_rows(self, ctx: ControlContext, qp: QPProblem) -> None:
        """Compute this step's bounds and intersect them into the QP's rows."""
        self.compute_bounds(ctx)
        qp.intersect(self.space, self.lower, self.upper)

    @abc.abstractmethod
    def compute_bounds(self, ctx: ControlContext) -> None:
        """Fill `self.lower` and `self.upper` (units of the row space) for this step."""
