"""The QP every step solves: data container shared by tasks (cost) and limits (rows).

Decision variable: x = ddq, the n joint accelerations (rad/s^2; the iiwa: 7). The QP is

    minimise    1/2 x^T P x + q^T x
    subject to  torque_lower <= M x <= torque_upper     (Nm; rows in "torque space")
                accel_lower  <=   x <= accel_upper      (rad/s^2; rows in "acceleration space")

so A = [M; I] (2n x n) with a fixed sparsity pattern, l = [torque_lower; accel_lower] and
u = [torque_upper; accel_upper] (`lower`, `upper`: the 14 rows; the four block names are views
into them). Every limit bounds one of these two linear maps of x, and limits on the same map
are intersected row by row instead of stacking duplicate rows: duplicate rows that are active
together make the KKT system OSQP's polishing solves singular. Tasks add to P and q; limits
intersect their bounds into the row blocks.
"""

from __future__ import annotations

import enum

import numpy as np

from skilang.runtime.control import kernels


class RowSpace(enum.Enum):
    """Which linear map of ddq a limit bounds."""

    #: rows M ddq (Nm): the joint torque left once the bias h = Coriolis + gravity (+ joint
    #: damping compensation) is paid, tau = M ddq + h.
    TORQUE = "torque"
    #: rows ddq (rad/s^2).
    ACCELERATION = "acceleration"


class QPProblem:
    """Preallocated QP data (see module docstring). `mass` is the current M (the torque rows)."""

    def __init__(self, n: int) -> None:
        """The QP of `n` joint accelerations."""
        self.n = n
        self.P = np.zeros((n, n))
        self.q = np.zeros(n)
        self.mass = np.eye(n)
        self.lower = np.full(2 * n, -np.inf)
        self.upper = np.full(2 * n, np.inf)
        self.torque_lower = self.lower[:n]
        self.torque_upper = self.upper[:n]
        self.accel_lower = self.lower[n:]
        self.accel_upper = self.upper[n:]
        self._blocks = {
            RowSpace.TORQUE: (self.torque_lower, self.torque_upper),
            RowSpace.ACCELERATION: (self.accel_lower, self.accel_upper),
        }
        self.rows = np.zeros(2 * n)  # A x of the last `satisfies` call
        self.work = np.zeros((n, n))

    def reset(self, mass: np.ndarray) -> None:
        """Zero the cost and open every row; `mass` (7x7) defines the torque rows."""
        self.P.fill(0.0)
        self.q.fill(0.0)
        self.mass = mass
        self.reset_bounds()

    def reset_bounds(self) -> None:
        self.lower.fill(-np.inf)
        self.upper.fill(np.inf)

    def bounds(self, space: RowSpace) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) views of the rows of `space`."""
        return self._blocks[space]

    def intersect(self, space: RowSpace, lower: np.ndarray, upper: np.ndarray) -> None:
        """Tighten the rows of `space` to [max(l, lower), min(u, upper)]."""
        lo, hi = self._blocks[space]
        kernels.intersect(lo, hi, lower, upper)

    def consistent(self) -> bool:
        """False when some row has lower > upper (the intersection is empty: infeasible)."""
        return bool((self.lower <= self.upper).all())

    def satisfies(self, x: np.ndarray) -> bool:
        """Whether x meets every row exactly (no tolerance). Implies `consistent()`."""
        return kernels.satisfies(self.mass, x, self.lower, self.upper, self.rows)

    def unconstrained_solution(self) -> np.ndarray:
        """argmin 1/2 x^T P x + q^T x = -P^-1 q (P must be positive definite)."""
        x = np.empty(self.n)
        if not kernels.unconstrained_solution(self.P, self.q, x, self.work):
            raise np.linalg.LinAlgError("QP Hessian not positive definite")
        return x
