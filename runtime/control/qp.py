"""Solving the per-step QP: closed-form fast path, OSQP (in the loop), cvxpy (reference).

`solve_qp` is the one entry point. With x* = -P^-1 q the unconstrained optimum:

1. Fast path: if x* satisfies every row, it is the QP's solution (P is positive definite, so
   the QP is strictly convex with a unique minimiser; x* minimises the cost over all of R^n,
   hence over the feasible set that contains it). No solver is called.
2. Otherwise the backend solves the QP with every limit.
3. If that fails (an empty row intersection, or the solver reports infeasibility or stops at
   max_iter), limits are dropped by decreasing `priority` (torque rate first, then joint
   position / velocity) and the QP solved again; the torque limit alone is always feasible
   (M is invertible). A backend's "solved inaccurate" counts as solved.

Backends share one interface, `solve(qp, warm_x) -> BackendResult`:
`OsqpBackend` (osqp.OSQP set up once with a fixed sparsity pattern: P's full upper triangle,
A = [M; I] with all 49 entries of M stored; each step only `update(Px, Ax, q, l, u)`, warm
start, polishing on) and `CvxpyBackend` (a DPP-parametrised cvxpy problem, Clarabel by default).
"""

from __future__ import annotations

import ctypes
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import osqp
import osqp.ext_builtin
from scipy import sparse
from scipy.linalg import lapack

from skilang.runtime.control.limits.limit import Limit
from skilang.runtime.control.problem import QPProblem, RowSpace

#: OSQP settings used in the loop (polishing on: unpolished solutions were off by up to
#: 5e-2 rad/s^2 when constraints were active, REFERENCE section 4).
DEFAULT_OSQP_SETTINGS: dict[str, Any] = {
    "verbose": False,
    "polishing": True,
    "warm_starting": True,
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 4000,
    "polish_refine_iter": 5,
}

_OSQP_OK = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_OSQP_INTERRUPTED = osqp.SolverStatus.OSQP_SIGINT


def _sigint_flag() -> Callable[[], int]:
    """OSQP's record of a SIGINT taken by its handler during the last solve (its C function
    `osqp_is_interrupted`, which the extension exports; reset when a solve starts). The status
    "interrupted" tells only of one taken before an iteration's check: in a loop of short solves
    10 of 40 SIGINTs were lost with the status alone, 0 of 40 with the flag too."""
    try:
        function = ctypes.CDLL(osqp.ext_builtin.__file__).osqp_is_interrupted
    except (OSError, AttributeError):  # a build without it: the status alone
        return lambda: 0
    function.restype, function.argtypes = ctypes.c_int, []
    return function


_osqp_took_sigint = _sigint_flag()


@dataclass
class BackendResult:
    """One solver call: `x` (7,) rad/s^2 (None unless `ok`), solver status text, iterations,
    and for OSQP the polish status (1 = polished, 2 = not needed: no active row, -1 = failed,
    0 = not run)."""

    ok: bool
    x: np.ndarray | None
    status: str
    iterations: int = 0
    polished: int = 0


class QPBackend(Protocol):
    def solve(self, qp: QPProblem, warm_x: np.ndarray | None) -> BackendResult: ...


class OsqpBackend:
    """OSQP called directly: set up once, then `update()` + warm-started `solve()` per step."""

    def __init__(self, n: int, settings: dict[str, Any] | None = None) -> None:
        """The QP of `n` joint accelerations; `settings` override DEFAULT_OSQP_SETTINGS."""
        self.settings = {**DEFAULT_OSQP_SETTINGS, **(settings or {})}
        # P: upper triangle, column by column (CSC), every entry stored.
        p_rows = [i for j in range(n) for i in range(j + 1)]
        p_ptr = np.cumsum([0] + [j + 1 for j in range(n)])
        self._p_flat = np.array([i * n + j for j in range(n) for i in range(j + 1)])
        # Placeholder values with no zeros (scipy/OSQP would drop explicit zeros from the
        # pattern): the identity plus 1e-3 off the diagonal, positive definite.
        p_init = np.full((n, n), 1e-3) + np.eye(n)
        p0 = sparse.csc_matrix((p_init.ravel()[self._p_flat], np.array(p_rows), p_ptr), (n, n))
        # A = [M; I]: column j holds M[:, j] (rows 0..n-1) then 1 at row n + j.
        a_rows = [r for j in range(n) for r in [*range(n), n + j]]
        a_ptr = np.arange(0, (n + 1) * (n + 1), n + 1)
        a0 = sparse.csc_matrix(
            (np.tile(np.r_[np.ones(n), 1.0], n), np.array(a_rows), a_ptr), shape=(2 * n, n)
        )
        self._px = np.zeros(len(self._p_flat))
        self._ax = np.ones(n * (n + 1))
        self._ax_m = self._ax.reshape(n, n + 1)[:, :n]  # column-major view of M's entries
        self._y0 = np.zeros(2 * n)
        self.solver = osqp.OSQP()
        self.solver.setup(p0, np.zeros(n), a0, -np.ones(2 * n), np.ones(2 * n), **self.settings)

    def solve(self, qp: QPProblem, warm_x: np.ndarray | None) -> BackendResult:
        np.take(qp.P, self._p_flat, out=self._px)
        # CSC column j of the M block is M[:, j] = row j of M (M symmetric) -> M.T = M.
        np.copyto(self._ax_m, qp.mass.T)
        s = self.solver
        s.update(Px=self._px, Ax=self._ax, q=qp.q, l=qp.lower, u=qp.upper)
        if warm_x is not None:
            s.warm_start(x=warm_x, y=self._y0)
        res = s.solve(raise_error=False)
        info = res.info
        if info.status_val == _OSQP_INTERRUPTED or _osqp_took_sigint():
            # OSQP's solve holds SIGINT with a handler of its own: hand a Ctrl-C that landed
            # there to the process's handler (KeyboardInterrupt in Python)
            signal.raise_signal(signal.SIGINT)
        ok = info.status_val in _OSQP_OK
        return BackendResult(
            ok=ok,
            x=np.array(res.x) if ok else None,
            status=str(info.status),
            iterations=int(info.iter),
            polished=int(info.status_polish),
        )


class CvxpyBackend:
    """The same QP as a parametrised (DPP) cvxpy problem: the reference implementation.

    Cost 1/2 ||F x||^2 + q^T x with F = chol(P)^T a parameter (quad_form with a parameter
    matrix is not DPP); infinite bounds are replaced by +-`big` (1e6, far beyond any reachable
    acceleration or torque). Default solver Clarabel (interior point), tolerances 1e-10.
    """

    def __init__(
        self, n: int, solver: str = "CLARABEL", big: float = 1e6, **solver_opts: Any
    ) -> None:
        import cvxpy as cp

        self._cp = cp
        self.big = float(big)
        self.solver = solver
        self.solver_opts = solver_opts or (
            {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
            if solver == "CLARABEL"
            else {}
        )
        self.x = cp.Variable(n)
        self.factor = cp.Parameter((n, n))
        self.lin = cp.Parameter(n)
        self.mass = cp.Parameter((n, n))
        self.tl, self.tu = cp.Parameter(n), cp.Parameter(n)
        self.al, self.au = cp.Parameter(n), cp.Parameter(n)
        tau = self.mass @ self.x
        objective = cp.Minimize(0.5 * cp.sum_squares(self.factor @ self.x) + self.lin @ self.x)
        constraints = [tau >= self.tl, tau <= self.tu, self.x >= self.al, self.x <= self.au]
        self.problem = cp.Problem(objective, constraints)
        if not self.problem.is_dpp():
            raise RuntimeError("cvxpy QP is not DPP")

    def solve(self, qp: QPProblem, warm_x: np.ndarray | None) -> BackendResult:
        c, info = lapack.dpotrf(qp.P, lower=0, clean=1)
        if info != 0:
            return BackendResult(False, None, f"P not positive definite ({info})")
        big = self.big
        self.factor.value = c  # P = c^T c, c upper triangular
        self.lin.value = qp.q
        self.mass.value = qp.mass
        self.tl.value = np.clip(qp.torque_lower, -big, big)
        self.tu.value = np.clip(qp.torque_upper, -big, big)
        self.al.value = np.clip(qp.accel_lower, -big, big)
        self.au.value = np.clip(qp.accel_upper, -big, big)
        try:
            self.problem.solve(solver=self.solver, warm_start=True, **self.solver_opts)
        except self._cp.error.SolverError as exc:
            return BackendResult(False, None, f"solver error: {exc}")
        status = str(self.problem.status)
        ok = status in ("optimal", "optimal_inaccurate") and self.x.value is not None
        iters = self.problem.solver_stats.num_iters if self.problem.solver_stats else 0
        return BackendResult(
            ok=ok,
            x=np.array(self.x.value) if ok else None,
            status=status,
            iterations=int(iters or 0),
        )


@dataclass
class QPResult:
    """Outcome of `solve_qp`.

    `x`: ddq (n,) rad/s^2. `path`: "fast" (closed form), "qp" (backend, all limits), "relaxed"
    (backend, after dropping limits), or "fallback" (every backend call failed: x* clipped into
    the acceleration rows; the torque rows are then enforced only by the caller clipping the
    torque). `dropped`: names of the limits dropped.
    `active`: names of limits with a row at its bound (tolerance 1e-6 (1 + |bound|)).
    `solve_time_s`: wall time of the backend calls (0 on the fast path). `attempts`: the
    backend status of each relaxation level tried, in order.
    """

    x: np.ndarray
    path: str
    dropped: tuple[str, ...] = ()
    active: tuple[str, ...] = ()
    status: str = ""
    iterations: int = 0
    polished: int = 0
    solve_time_s: float = 0.0
    backend_calls: int = 0
    unconstrained: np.ndarray = field(default_factory=lambda: np.zeros(0))
    attempts: tuple[str, ...] = ()


def active_limits(
    qp: QPProblem, limits: Sequence[Limit], x: np.ndarray, rtol: float = 1e-6
) -> tuple[str, ...]:
    """Names of the limits owning a QP row that is at (or beyond) its bound at x.

    A row is active when it lies within rtol (1 + |bound|) of its bound; the limit owning it is
    the one whose own bound equals the QP's (intersected) bound on that row.
    """
    n = len(x)
    rows = np.empty(2 * n)
    np.matmul(qp.mass, x, out=rows[:n])
    rows[n:] = x
    # With an infinite bound the tolerance is inf - inf = nan and the comparison is False.
    with np.errstate(invalid="ignore"):
        at_upper = rows >= qp.upper - rtol * (1.0 + np.abs(qp.upper))
        at_lower = rows <= qp.lower + rtol * (1.0 + np.abs(qp.lower))
    idx = np.flatnonzero(at_upper | at_lower)
    if idx.size == 0:
        return ()
    names: list[str] = []
    for i in idx.tolist():
        space = RowSpace.TORQUE if i < n else RowSpace.ACCELERATION
        j = i % n
        for lim in limits:
            if lim.space is not space or lim.name in names:
                continue
            if (at_upper[i] and lim.upper[j] == qp.upper[i]) or (
                at_lower[i] and lim.lower[j] == qp.lower[i]
            ):
                names.append(lim.name)
    return tuple(names)


def solve_qp(
    qp: QPProblem,
    limits: Sequence[Limit],
    backend: QPBackend,
    *,
    fast_path: bool = True,
    warm_start: bool = False,
) -> QPResult:
    """Solve the assembled QP (rows already intersected from `limits`); see module docstring.

    `warm_start`: start the backend from x* (and zero duals) instead of its previous solution;
    use it when the previous solution is stale (the last steps took the fast path).
    """
    x_star = qp.unconstrained_solution()
    if fast_path and qp.satisfies(x_star):
        return QPResult(x=x_star, path="fast", unconstrained=x_star)
    priorities = sorted({lim.priority for lim in limits}, reverse=True)
    dropped: list[str] = []
    solve_time = 0.0
    calls = 0
    status = "infeasible rows"
    attempts: list[str] = []
    first = True
    for level, cutoff in enumerate(priorities):
        kept = [lim for lim in limits if lim.priority <= cutoff]
        if level > 0:
            dropped = [lim.name for lim in limits if lim.priority > cutoff]
            qp.reset_bounds()
            for lim in kept:
                qp.intersect(lim.space, lim.lower, lim.upper)
        if not qp.consistent():
            attempts.append("infeasible rows")
            continue
        t0 = time.perf_counter()
        res = backend.solve(qp, x_star if (warm_start or not first) else None)
        solve_time += time.perf_counter() - t0
        calls += 1
        first = False
        status = res.status
        attempts.append(status)
        if res.ok and res.x is not None:
            return QPResult(
                x=res.x,
                path="relaxed" if dropped else "qp",
                dropped=tuple(dropped),
                active=active_limits(qp, kept, res.x),
                status=res.status,
                iterations=res.iterations,
                polished=res.polished,
                solve_time_s=solve_time,
                backend_calls=calls,
                unconstrained=x_star,
                attempts=tuple(attempts),
            )
    # Every backend call failed (e.g. max_iter on the torque-only QP): keep the safety rows in
    # acceleration space at least, by clipping x* into their intersection.
    lo, hi = np.full(len(x_star), -np.inf), np.full(len(x_star), np.inf)
    for lim in limits:
        if lim.space is RowSpace.ACCELERATION:
            np.maximum(lo, lim.lower, out=lo)
            np.minimum(hi, lim.upper, out=hi)
    x = np.clip(x_star, lo, hi) if bool((lo <= hi).all()) else x_star.copy()
    return QPResult(
        x=x,
        path="fallback",
        dropped=tuple(lim.name for lim in limits if lim.space is RowSpace.TORQUE),
        status=status,
        solve_time_s=solve_time,
        backend_calls=calls,
        unconstrained=x_star,
        attempts=tuple(attempts),
    )
