"""Torque-rate limit: |tau - tau_prev| <= rate * dt per control step (rate in Nm/s)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from skilang.runtime.control import kernels
from skilang.runtime.control.context import ControlContext
from skilang.runtime.control.limits.limit import Limit
from skilang.runtime.control.problem import RowSpace

#: REFERENCE section 2: the paper's controller limited the torque rate to 1000 Nm/s.
DEFAULT_TORQUE_RATE = 1000.0


class TorqueRateLimit(Limit):
    """Rows tau_prev - r dt - h <= M ddq <= tau_prev + r dt - h (Nm).

    Inactive (open rows) while there is no previous command (`ctx.tau_prev is None`, i.e. the
    first step after `reset`). Relaxed first when the QP is infeasible (priority 2): it is a
    smoothness limit, not a safety limit.
    """

    name = "torque_rate"
    space = RowSpace.TORQUE
    priority = 2

    def __init__(self, n: int, rate: npt.ArrayLike = DEFAULT_TORQUE_RATE) -> None:
        """Rows for `n` joints; `rate` (Nm/s) a scalar or one per joint."""
        super().__init__(n)
        self.rate = np.broadcast_to(np.asarray(rate, dtype=float), (n,)).copy()
        if np.any(self.rate <= 0.0):
            raise ValueError("torque rate must be > 0")

    def compute_bounds(self, ctx: ControlContext) -> None:
        if ctx.tau_prev is None:
            self.lower.fill(-np.inf)
            self.upper.fill(np.inf)
            return
        kernels.torque_rate_bounds(self.rate, ctx.dt, ctx.tau_prev, ctx.h, self.lower, self.upper)
