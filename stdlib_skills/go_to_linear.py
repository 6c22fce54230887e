"""go_to_linear: move the tool in a straight line to a pose, the tool pointing down.

Two things the robot's world model (the believed objects and the table under them, see
`common.surface_height`) changes about a move, both from belief and joint state alone:

- a target close above a surface (less than FINAL_CLEARANCE under the tool point, its
  footprint or what the arm holds) is approached slowly: the last FINAL_DISTANCE at
  FINAL_SPEED. The impedance-controlled arm overshoots the end of a fast move by ~5 mm (0.15
  m/s at 500 N/m), which, at a pose 5 mm above the table (the push's start), hit the table at
  90-335 N;
- a straight line that would pass closer than PATH_CLEARANCE over (or through) a believed
  object that stands higher than what is under the target goes over it instead: to a point
  above the target high enough for the line to clear it, then straight down (the push's
  unknown start `u1` clipped the crate's top edge on the way to the push's start, at
  200-230 N). The line is probed every PATH_STEP under the tool's footprint.

A move in free space, far from what the world model holds, is one straight line as before.
"""

from __future__ import annotations

import math

import numpy as np

from skilang.stdlib.common import (
    MotionSkill,
    Status,
    clearance_below,
    lowest_points,
    surface_under,
)

#: m: a target less than this above the world model's surfaces gets the slow final approach
FINAL_CLEARANCE = 0.03
FINAL_DISTANCE = 0.015  # m: the slow last stretch of the path
FINAL_SPEED = 0.03  # m/s: overshoots ~1 mm
PATH_CLEARANCE = 0.02  # m: the least height of the path's lowest points over believed objects
PATH_STEP = 0.01  # m between the points of the path that are probed
#: m: a surface this much higher than the one under the target is an obstacle on the way
OBSTACLE_ABOVE = 0.002
VIA_TRIES = 3  # raisings of the point above the target before the move goes as it is


class GoToLinear(MotionSkill):
    """Parameters: `speed` (m/s), `stiffness` (N/m, all axes). Succeeds when the tool tip is
    within 3 mm of the target and nearly still; fails when it has not got there 3 s after the
    reference has."""

    ARGUMENTS = ("arm", "from", "to")
    PARAMETERS = ("speed", "stiffness")

    def initialise(self) -> None:
        super().initialise()
        backend = self.backend
        if backend is None:
            return
        target = backend.believed_position(self.args["to"])
        start = backend.command.effective_reference()
        # the tool point and the bottoms of what the arm holds, relative to the tool point
        lows = [p - target for p in lowest_points(self, target)]
        ending = clearance_below(backend, [target + o for o in lows])
        final = (FINAL_DISTANCE, FINAL_SPEED) if ending < FINAL_CLEARANCE else None
        via = self._over(start, target, lows)
        self.move("move", target, self.number("speed"), self.number("stiffness"), final, via)

    def _over(
        self, start: np.ndarray, target: np.ndarray, lows: list[np.ndarray]
    ) -> list[np.ndarray]:
        """[a point above the target] when the straight line from `start` to `target` (m)
        passes closer than PATH_CLEARANCE over (or through) a believed object that stands
        higher than what is under the target (the surface a target near the table or a box
        top approaches is no obstacle), else []. `lows`: the points whose height counts,
        relative to the tool point (m)."""
        backend = self.backend
        assert backend is not None
        floor = max(surface_under(backend, target + o) for o in lows) + OBSTACLE_ABOVE

        def lacking(a: np.ndarray, b: np.ndarray) -> float:
            """How much (m) the line from a to b lacks of PATH_CLEARANCE over an obstacle."""
            n = max(2, math.ceil(float(np.linalg.norm(b - a)) / PATH_STEP))
            worst = -math.inf
            for k in range(1, n):
                point = a + (b - a) * (k / n)
                for o in lows:
                    surface = surface_under(backend, point + o)
                    if surface > floor:
                        worst = max(worst, PATH_CLEARANCE - (float(point[2] + o[2]) - surface))
            return worst

        short = lacking(start, target)
        if short <= 0.0:
            return []
        top = target.copy()
        for _ in range(VIA_TRIES):  # the way down from `top` is the target's own column
            top[2] += short
            short = lacking(start, top)
            if short <= 0.0:
                break
        return [top]

    def update(self) -> Status:
        if self.backend is None:
            return self.no_backend()
        return self.arrival()

    def terminate(self, new_status: Status) -> None:
        if self.backend is not None and new_status != Status.SUCCESS:
            self.backend.hold()
