"""Joint velocity limits as acceleration bounds (a velocity damper with horizon T).

With v_lim = scale * v_max (rad/s) and the horizon T = max(horizon, dt) (s), the rows are

    min((-v_lim - v) / T, a_brake)  <=  ddq  <=  max((v_lim - v) / T, -a_brake).

Safety: if |v| <= v_lim and the executed acceleration a over the period dt satisfies the
bounds, then v + dt a <= v + (dt / T)(v_lim - v) <= v_lim (since dt / T <= 1), and the same
for -v_lim: |v| <= v_lim is invariant, and v approaches the limit at most exponentially with
time constant T, so the acceleration (and torque) needed near the limit changes smoothly rather
than in one step (which the torque-rate limit could not follow). The clamp at -a_brake only
matters for a state already beyond v_lim (after a disturbance): it then brakes at a_brake
instead of demanding an arbitrary deceleration. scale < 1 leaves room for the model error
within a period.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from runtime.control.context import ControlContext
from runtime.control.limits.limit import Limit
from runtime.control.problem import RowSpace
from runtime.robot import NQ, VELOCITY_LIMITS


class JointVelocityLimit(Limit):
    """Acceleration rows keeping |dq| <= scale * v_max (rad/s); `horizon` T in s,
    `braking_acceleration` a_brake in rad/s^2 (scalar or per joint)."""

    name = "joint_velocity"
    space = RowSpace.ACCELERATION
    priority = 1

    def __init__(
        self,
        limits: npt.ArrayLike = VELOCITY_LIMITS,
        *,
        scale: float = 0.95,
        horizon: float = 0.02,
        braking_acceleration: npt.ArrayLike = 10.0,
    ) -> None:
        super().__init__()
        if not 0.0 < scale <= 1.0:
            raise ValueError("scale must lie in (0, 1]")
        if horizon <= 0.0:
            raise ValueError("horizon must be > 0")
        self.limits = np.broadcast_to(np.asarray(limits, dtype=float), (NQ,)).copy()
        self.scale = float(scale)
        self.horizon = float(horizon)
        self.braking = np.broadcast_to(np.asarray(braking_acceleration, float), (NQ,)).copy()
        if np.any(self.limits <= 0.0) or np.any(self.braking <= 0.0):
            raise ValueError("velocity limits and braking accelerations must be > 0")
        self._vlim = self.scale * self.limits
        self._neg_braking = -self.braking

    def compute_bounds(self, ctx: ControlContext) -> None:
        if ctx.state is None:
            raise RuntimeError("no state")
        inv_t = 1.0 / max(self.horizon, ctx.dt)
        v = ctx.state.dq
        np.subtract(self._vlim, v, out=self.upper)
        self.upper *= inv_t
        np.maximum(self.upper, self._neg_braking, out=self.upper)
        np.add(self._vlim, v, out=self.lower)
        self.lower *= -inv_t
        np.minimum(self.lower, self.braking, out=self.lower)
