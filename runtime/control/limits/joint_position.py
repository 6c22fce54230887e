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
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from runtime.control.context import ControlContext
from runtime.control.limits.limit import Limit
from runtime.control.problem import RowSpace
from runtime.robot import NQ, POSITION_LIMITS


class JointPositionLimit(Limit):
    """Acceleration rows keeping lower + margin <= q <= upper - margin (rad).

    `braking_acceleration` a_brake (rad/s^2, scalar or per joint) is the deceleration assumed
    available for stopping; `margin` in rad.
    """

    name = "joint_position"
    space = RowSpace.ACCELERATION
    priority = 1

    def __init__(
        self,
        lower: npt.ArrayLike = -POSITION_LIMITS,
        upper: npt.ArrayLike = POSITION_LIMITS,
        *,
        margin: float = 0.05,
        braking_acceleration: npt.ArrayLike = 10.0,
    ) -> None:
        super().__init__()
        lo = np.broadcast_to(np.asarray(lower, dtype=float), (NQ,)) + margin
        hi = np.broadcast_to(np.asarray(upper, dtype=float), (NQ,)) - margin
        if np.any(lo >= hi):
            raise ValueError("position range (after margins) is empty")
        self.margin = float(margin)
        self.braking = np.broadcast_to(np.asarray(braking_acceleration, float), (NQ,)).copy()
        if np.any(self.braking <= 0.0):
            raise ValueError("braking_acceleration must be > 0")
        # Row 0: the upper limit in (q, v); row 1: the lower limit mirrored (-q, -v).
        self._limit = np.stack([hi, -lo])
        self._brake = np.stack([self.braking, self.braking])
        self._gap = np.zeros((2, NQ))
        self._vel = np.zeros((2, NQ))
        self._b = np.zeros((2, NQ))
        self._c = np.zeros((2, NQ))
        self._disc = np.zeros((2, NQ))
        self._root = np.zeros((2, NQ))
        self._step = np.zeros((2, NQ))

    def compute_bounds(self, ctx: ControlContext) -> None:
        if ctx.state is None:
            raise RuntimeError("no state")
        dt = ctx.dt
        q, v = ctx.state.q, ctx.state.dq
        gap, vel, b, c, disc, root, step = (
            self._gap,
            self._vel,
            self._b,
            self._c,
            self._disc,
            self._root,
            self._step,
        )
        np.subtract(self._limit[0], q, out=gap[0])
        np.add(self._limit[1], q, out=gap[1])
        vel[0] = v
        np.negative(v, out=vel[1])
        # (1): a <= 2 (gap - dt v) / dt^2
        np.multiply(vel, dt, out=step)
        np.subtract(gap, step, out=step)
        step *= 2.0 / (dt * dt)
        # (2): b = a_brake + 2 v / dt, c = -a_brake * step + v^2 / dt^2
        np.multiply(vel, 2.0 / dt, out=b)
        b += self._brake
        np.multiply(vel, vel, out=c)
        c *= 1.0 / (dt * dt)
        c -= self._brake * step
        np.multiply(b, b, out=disc)
        disc -= 4.0 * c
        viable = disc >= 0.0
        np.sqrt(np.maximum(disc, 0.0), out=disc)
        # Upper root without cancellation: (-b + s)/2 for b <= 0, -2c / (b + s) for b > 0.
        with np.errstate(divide="ignore", invalid="ignore"):
            np.where(b > 0.0, -2.0 * c / (b + disc), 0.5 * (disc - b), out=root)
        np.minimum(root, step, out=root)
        np.copyto(root, -self._brake, where=~viable)
        np.maximum(root, -self._brake, out=root)
        np.copyto(self.upper, root[0])
        np.negative(root[1], out=self.lower)
