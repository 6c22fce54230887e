"""place: set the held object down on a location, let go, and retreat.

Phases: `align` (move so that the held object's bottom is above the believed location),
`lower` (down until it stands there, slowly and compliant), `release` (open the fingers),
`retreat` (up to the approach pose). Fails, as a recorded outcome, when the arm's tool cannot
let go (no gripper) or when the object does not end within PLACE_TOLERANCE of the location.
"""

from __future__ import annotations

import numpy as np

from skilang.model import Condition
from skilang.runtime.objects.base import BOTTOM
from skilang.stdlib.common import MotionSkill, Status

ALIGN_HEIGHT = 0.02  # m above the location
ALIGN_SPEED = 0.1  # m/s
LOWER_SPEED = 0.02  # m/s
LOWER_STIFFNESS = 300.0  # N/m
PRESS = 0.002  # m below the location: the object is set down firmly
RELEASE_S = 0.4  # s
RETREAT_SPEED = 0.1  # m/s
PLACE_TOLERANCE = 0.01  # m


class Place(MotionSkill):
    ARGUMENTS = ("arm", "obj", "where", "approach")
    PARAMETERS = ()

    def initialise(self) -> None:
        super().initialise()
        backend = self.backend
        if backend is None:
            return
        self.obj, self.where = self.args["obj"], self.args["where"]
        self.placed = False
        if backend.gripper is None:
            return  # update() fails, saying why
        offset = self.held_point(self.obj, BOTTOM) - backend.tool_position()
        self.spot = backend.believed_position(self.where) - offset
        self.move("align", self.spot + np.array([0.0, 0.0, ALIGN_HEIGHT]), ALIGN_SPEED)

    def update(self) -> Status:
        backend = self.backend
        if backend is None:
            return self.no_backend()
        if backend.gripper is None:
            return self.no_gripper()
        phase = self.phase.name
        if phase in ("align", "lower", "retreat"):
            arrived = self.arrival()
            if arrived != Status.SUCCESS:
                return arrived
            if phase == "align":
                target = self.spot - np.array([0.0, 0.0, PRESS])
                self.move("lower", target, LOWER_SPEED, LOWER_STIFFNESS)
            elif phase == "lower":
                backend.gripper.open()
                backend.grasped(self.obj, False)
                self.enter("release")
            else:
                where = backend.object_position(self.where)
                if self.obj in backend.scene.objects:
                    error = float(np.linalg.norm(backend.anchor(self.obj, BOTTOM) - where))
                    self.placed = error <= PLACE_TOLERANCE
                    if not self.placed:
                        self.feedback_message = (
                            f"'{self.obj}' ended {error * 1000:.1f} mm from '{self.where}'"
                        )
                        return Status.FAILURE
                else:
                    self.placed = True
                self.feedback_message = f"placed '{self.obj}'"
                return Status.SUCCESS
        elif phase == "release" and self.in_phase() >= RELEASE_S:
            self.move("retreat", backend.believed_position(self.args["approach"]), RETREAT_SPEED)
        self.feedback_message = self.phase.name
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.backend is not None and new_status != Status.SUCCESS:
            self.backend.hold()

    def observe(self, condition: Condition) -> bool | None:
        if condition.predicate == "object_at" and not condition.negated:
            return self.placed
        return None
