"""Joint velocity limits as acceleration bounds over the control period (jerk-aware).

With v_lim = scale * v_max (rad/s), g = v_lim - v the velocity headroom of a joint, dt the
control period (s) and j a jerk (rad/s^3) the joint can be assumed to achieve, the upper row is

    ddq <= max( 2 g / (dt + sqrt(dt^2 + 2 max(g, 0) / j)),  -a_brake ),

and the lower row the mirror image (v -> -v). For g >= 0 the bound equals
j (sqrt(dt^2 + 2 g / j) - dt): the largest a such that, after holding a for dt, the
acceleration can still be ramped down to 0 at jerk j before v reaches v_lim:
v + dt a + a^2 / (2 j) <= v_lim.

Safety (the horizon argument): with u = 2 g / j, dt * bound <= g  <=>  dt sqrt(dt^2 + u) <=
dt^2 + u / 2  <=>  0 <= u^2 / 4, true for every j > 0. So if |v| <= v_lim and the executed
acceleration over the period meets the rows, |v + dt a| <= v_lim: the set |dq| <= v_lim is
invariant. Far from the limit the bound is ~ sqrt(2 g j) (it does not restrict ordinary motion
much), and it shrinks to 0 as v -> v_lim at a rate the torque-rate limit can follow: j is
derived each step from that limit: j_i = f alpha r_i / M_ii with r the torque rate (Nm/s),
M_ii the inertia's diagonal, and alpha = 1 / max_i (sum_k |M_ik| r_k / M_kk) / r_i <= 1, so
that all joints ramping at their j at once change no joint torque faster than f r
(sum_k |M_ik| j_k <= f r_i); f = `jerk_fraction` leaves room for the change of the bias
torques. This keeps the velocity rows and the torque-rate rows from contradicting each other
in most cases. As j -> inf the bound tends to g / dt (stop within one period). For a state
already beyond v_lim (g < 0, after a disturbance) the bound is g / dt, clamped at -a_brake: it
brakes at a_brake rather than demanding an arbitrary deceleration. scale < 1 leaves room for
the model error within a period.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from skilang.runtime.control import kernels
from skilang.runtime.control.context import ControlContext
from skilang.runtime.control.limits.limit import Limit
from skilang.runtime.control.limits.torque_rate import DEFAULT_TORQUE_RATE
from skilang.runtime.control.problem import RowSpace


class JointVelocityLimit(Limit):
    """Acceleration rows keeping |dq| <= scale * v_max (rad/s).

    `torque_rate` (Nm/s) and `jerk_fraction` set the assumed jerk (see the module docstring);
    `braking_acceleration` a_brake (rad/s^2) caps the deceleration asked of a joint that is
    already too fast. Scalars or per-joint arrays.
    """

    name = "joint_velocity"
    space = RowSpace.ACCELERATION
    priority = 1

    def __init__(
        self,
        limits: npt.ArrayLike,
        *,
        scale: float = 0.95,
        torque_rate: npt.ArrayLike = DEFAULT_TORQUE_RATE,
        jerk_fraction: float = 0.8,
        braking_acceleration: npt.ArrayLike = 10.0,
    ) -> None:
        limits = np.array(limits, dtype=float).reshape(-1)
        n = len(limits)
        super().__init__(n)
        if not 0.0 < scale <= 1.0:
            raise ValueError("scale must lie in (0, 1]")
        if jerk_fraction <= 0.0:
            raise ValueError("jerk_fraction must be > 0")
        rate = np.broadcast_to(np.asarray(torque_rate, dtype=float), (n,))
        braking = np.broadcast_to(np.asarray(braking_acceleration, dtype=float), (n,))
        if np.any(limits <= 0.0) or np.any(rate <= 0.0) or np.any(braking <= 0.0):
            raise ValueError("limits, torque rates and braking accelerations must be > 0")
        self.limits = limits.copy()
        self.scale = float(scale)
        self.jerk_fraction = float(jerk_fraction)
        #: scale * v_max (rad/s), the torque rate (Nm/s), f / 2, a_brake (rad/s^2).
        self.v_lim = scale * limits
        self.rate = rate.copy()
        self.half_fraction = self.jerk_fraction / 2.0
        self.braking = braking.copy()

    def compute_bounds(self, ctx: ControlContext) -> None:
        if ctx.state is None:
            raise RuntimeError("no state")
        kernels.velocity_bounds(
            ctx.state.mass,
            ctx.state.dq,
            self.v_lim,
            self.rate,
            self.half_fraction,
            self.braking,
            ctx.dt,
            self.lower,
            self.upper,
        )
