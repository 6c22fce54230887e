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

from runtime.control.context import ControlContext
from runtime.control.limits.limit import Limit
from runtime.control.problem import RowSpace
from runtime.robot import NQ, POSITION_LIMITS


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
        lower: npt.ArrayLike = -POSITION_LIMITS,
        upper: npt.ArrayLike = POSITION_LIMITS,
        *,
        margin: float = 0.05,
        braking_acceleration: npt.ArrayLike = 10.0,
        velocity_limits: npt.ArrayLike | None = None,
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
        # Rows 0-6: the upper limit in (q, v); rows 7-13: the lower limit mirrored (-q, -v).
        self._limit = np.concatenate([hi, -lo])
        self._brake = np.concatenate([self.braking, self.braking])
        self._neg_brake = -self._brake
        self._tiny = np.finfo(float).tiny
        self._gap, self._vel, self._b, self._c, self._s, self._root, self._step, self._tmp = (
            np.zeros(2 * NQ) for _ in range(8)
        )
        if velocity_limits is None:
            self._skip_vmax: np.ndarray | None = None
        else:
            vmax = np.broadcast_to(np.asarray(velocity_limits, dtype=float), (NQ,))
            self._skip_vmax = np.concatenate([vmax, vmax])
            self._skip_const = self._skip_vmax**2 / (2.0 * self._brake)
        self._pos = np.zeros(2 * NQ, dtype=bool)
        self._bad = np.zeros(2 * NQ, dtype=bool)

    def compute_bounds(self, ctx: ControlContext) -> None:
        if ctx.state is None:
            raise RuntimeError("no state")
        dt = ctx.dt
        q, v = ctx.state.q, ctx.state.dq
        n = NQ
        gap, vel, b, c, s = self._gap, self._vel, self._b, self._c, self._s
        root, step, tmp = self._root, self._step, self._tmp
        np.subtract(self._limit[:n], q, out=gap[:n])  # distance to the limit, rad
        np.add(self._limit[n:], q, out=gap[n:])
        vel[:n] = v  # velocity toward the limit, rad/s
        np.negative(v, out=vel[n:])
        if self._skip_vmax is not None:
            np.add(vel, self._skip_vmax, out=tmp)
            tmp *= 0.5 * dt
            tmp += self._skip_const
            if bool((gap >= tmp).all()):
                self.upper.fill(np.inf)
                self.lower.fill(-np.inf)
                return
        # (1): a <= 2 (gap - dt v) / dt^2
        np.multiply(vel, dt, out=step)
        np.subtract(gap, step, out=step)
        step *= 2.0 / (dt * dt)
        # (2): a^2 + b a + c <= 0, b = a_brake + 2 v / dt, c = v^2 / dt^2 - a_brake * (1)
        np.multiply(vel, 2.0 / dt, out=b)
        b += self._brake
        np.multiply(vel, vel, out=c)
        c *= 1.0 / (dt * dt)
        np.multiply(self._brake, step, out=tmp)
        c -= tmp
        np.multiply(b, b, out=s)  # discriminant b^2 - 4c
        np.multiply(c, 4.0, out=tmp)
        s -= tmp
        np.less(s, 0.0, out=self._bad)  # not viable: cannot stop in time
        np.maximum(s, 0.0, out=s)
        np.sqrt(s, out=s)
        # Upper root (-b + s) / 2, written as -2c / (b + s) where b > 0 (no cancellation).
        np.subtract(s, b, out=root)
        root *= 0.5
        np.abs(b, out=tmp)
        tmp += s
        tmp += self._tiny
        np.divide(c, tmp, out=tmp)
        tmp *= -2.0
        np.greater(b, 0.0, out=self._pos)
        np.copyto(root, tmp, where=self._pos)
        np.minimum(root, step, out=root)
        np.copyto(root, self._neg_brake, where=self._bad)
        np.maximum(root, self._neg_brake, out=root)
        np.copyto(self.upper, root[:n])
        np.negative(root[n:], out=self.lower)
