"""Joint position limits as acceleration bounds, from a braking-distance (viability) argument.

Over one control period dt the acceleration a is held, so the next state is
q1 = q + dt v + dt^2 a / 2, v1 = v + dt a. For the upper limit q_hi' = q_hi - margin, require

  (1) q1 <= q_hi'                                  a <= 2 (q_hi' - q - dt v) / dt^2
  (2) the arm can still stop from (q1, v1) by braking at a_brake:
      q1 + max(v1, 0)^2 / (2 a_brake) <= q_hi'.

For v1 > 0, (2) is the quadratic  a^2 + b a + c <= 0  with  b = a_brake + 2 v / dt,
c = (2 a_brake / dt^2)(dt v - (q_hi' - q)) + v^2 / dt^2, whose upper root
a2 = (-b + sqrt(b^2 - 4c)) / 2 is the bound; for v1 <= 0, (2) reduces to (1), and the point
a = -v/dt (v1 = 0) lies inside the quadratic's interval whenever it satisfies (1), so the bound
is min((1), a2). If the current state is viable (q + max(v, 0)^2 / (2 a_brake) <= q_hi') then
a = -a_brake satisfies both (braking now or one step later gives the same parabola), so the
bound is >= -a_brake and the set of viable states is invariant: the joint never passes
q_hi'. For a state that is not viable (discriminant < 0, after a disturbance), the bound is
-a_brake (brake as hard as assumed possible). The lower limit is the mirror image
(q -> -q, v -> -v). a_brake must be a deceleration the torque limits can always provide; the
margin absorbs the model error within a period and the torque-rate ramp.

Shortcut (exact for the QP when joint velocity rows are present, as in the controller): if
`velocity_limits` v_max is given, a row is provably looser than the velocity row on the same
joint (whose bound is <= max((v_max - v) / dt, -a_brake)) whenever a = (v_max - v) / dt meets
(1) and (2), i.e. when  q_hi' - q >= dt (v + v_max) / 2 + v_max^2 / (2 a_brake); if that holds
for every row, all rows are left open (+-inf) and the quadratic is not evaluated. This is the
common case (every joint further than ~0.1-0.3 rad from its limit).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from skilang.runtime.control import kernels
from skilang.runtime.control.context import ControlContext
from skilang.runtime.control.limits.limit import Limit
from skilang.runtime.control.problem import RowSpace


class JointPositionLimit(Limit):
    """Acceleration rows keeping lower + margin <= q <= upper - margin (rad).

    `braking_acceleration` a_brake (rad/s^2, scalar or per joint) is the deceleration assumed
    available for stopping; `margin` in rad; `velocity_limits` (rad/s): enables the shortcut of
    the module docstring (only valid together with a `JointVelocityLimit` of at most these
    limits).
    """

    name = "joint_position"
    space = RowSpace.ACCELERATION
    priority = 1

    def __init__(
        self,
        lower: npt.ArrayLike,
        upper: npt.ArrayLike,
        *,
        margin: float = 0.05,
        braking_acceleration: npt.ArrayLike = 10.0,
        velocity_limits: npt.ArrayLike | None = None,
    ) -> None:
        lo = np.array(lower, dtype=float).reshape(-1) + margin
        n = len(lo)
        super().__init__(n)
        hi = np.broadcast_to(np.asarray(upper, dtype=float), (n,)) - margin
        if np.any(lo >= hi):
            raise ValueError("position range (after margins) is empty")
        self.margin = float(margin)
        self.braking = np.broadcast_to(np.asarray(braking_acceleration, float), (n,)).copy()
        if np.any(self.braking <= 0.0):
            raise ValueError("braking_acceleration must be > 0")
        #: q bounds after the margins (rad); `skip_vmax`: the shortcut's velocity limits
        #: (rad/s), empty when the shortcut is off.
        self.upper_limit = hi.copy()
        self.lower_limit = lo.copy()
        if velocity_limits is None:
            self.skip_vmax = np.zeros(0)  # no shortcut
        else:
            self.skip_vmax = np.broadcast_to(np.asarray(velocity_limits, float), (n,)).copy()

    def compute_bounds(self, ctx: ControlContext) -> None:
        if ctx.state is None:
            raise RuntimeError("no state")
        kernels.position_bounds(
            ctx.state.q,
            ctx.state.dq,
            self.upper_limit,
            self.lower_limit,
            self.braking,
            ctx.dt,
            self.skip_vmax,
            self.lower,
            self.upper,
        )
