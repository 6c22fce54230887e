"""Actuator torque limits: -tau_max <= M ddq + h <= tau_max (Nm)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from skilang.runtime.control import kernels
from skilang.runtime.control.context import ControlContext
from skilang.runtime.control.limits.limit import Limit
from skilang.runtime.control.problem import RowSpace


class TorqueLimit(Limit):
    """Rows -tau_max - h <= M ddq <= tau_max - h, h = bias + damping compensation (Nm).

    Never relaxed (priority 0): the actuators saturate there anyway.
    """

    name = "torque"
    space = RowSpace.TORQUE
    priority = 0

    def __init__(self, limits: npt.ArrayLike) -> None:
        """`limits` (Nm): one per joint (the robot's: `Arm.torque_limits`)."""
        self.limits = np.array(limits, dtype=float).reshape(-1)
        super().__init__(len(self.limits))
        if np.any(self.limits <= 0.0):
            raise ValueError("torque limits must be > 0")

    def compute_bounds(self, ctx: ControlContext) -> None:
        kernels.torque_bounds(self.limits, ctx.h, self.lower, self.upper)
