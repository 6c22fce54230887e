"""pick: grasp an object from above with the gripper and lift it to the approach pose.

Phases: `pregrasp` (open the fingers; move above the object's believed `grasp` anchor plus the
approach offsets), `descend` (down to it, slowly), `close` (close the fingers with the grasp
force and let them settle), `lift` (up to the approach pose). Fails, as a recorded outcome,
when the arm's tool cannot grasp, when the fingers close on nothing, or when the object is not
in the hand after the lift (it slipped out or was never held).
"""

from __future__ import annotations

import numpy as np

from skilang.model import Condition
from skilang.runtime.objects.base import GRASP
from skilang.stdlib.common import MotionSkill, Status

PREGRASP_HEIGHT = 0.06  # m above the grasp point
APPROACH_SPEED = 0.1  # m/s
DESCEND_SPEED = 0.03  # m/s
LIFT_SPEED = 0.05  # m/s
CLOSE_S = 0.5  # s for the fingers to close and settle
EMPTY_WIDTH = 0.001  # m: fingers closer than this hold nothing
HELD_TOLERANCE = 0.01  # m: the grasp anchor within this of the tool point: held


class Pick(MotionSkill):
    """Parameters: `approach_offset_x/y` (m, world axes) added to the believed grasp point:
    where the fingers close, so that a part whose position the world model has wrong by a
    systematic error is grasped where it is; `grasp_force` (N per finger)."""

    ARGUMENTS = ("arm", "obj", "where", "approach")
    PARAMETERS = ("approach_offset_x", "approach_offset_y", "grasp_force")

    def initialise(self) -> None:
        super().initialise()
        backend = self.backend
        if backend is None:
            return
        self.obj = self.args["obj"]
        self.held = False
        if backend.gripper is None:
            return  # update() fails, saying why
        backend.gripper.open()
        self.grasp = backend.believed_anchor(self.obj, GRASP)
        self.grasp[:2] += [self.number("approach_offset_x"), self.number("approach_offset_y")]
        self.move("pregrasp", self.grasp + np.array([0.0, 0.0, PREGRASP_HEIGHT]), APPROACH_SPEED)

    def _holding(self) -> bool:
        backend = self.backend
        assert backend is not None
        if self.obj not in backend.scene.objects:
            return False
        distance = np.linalg.norm(backend.anchor(self.obj, GRASP) - backend.tool_position())
        return bool(distance <= HELD_TOLERANCE and backend.gripper.width() > EMPTY_WIDTH)

    def update(self) -> Status:
        backend = self.backend
        if backend is None:
            return self.no_backend()
        if backend.gripper is None:
            return self.no_gripper()
        phase = self.phase.name
        if phase in ("pregrasp", "descend", "lift"):
            arrived = self.arrival()
            if arrived != Status.SUCCESS:
                return arrived
            if phase == "pregrasp":
                self.move("descend", self.grasp, DESCEND_SPEED)
            elif phase == "descend":
                backend.gripper.close(self.number("grasp_force"))
                self.enter("close")
            else:
                self.held = self._holding()
                if not self.held:
                    self.feedback_message = f"'{self.obj}' is not in the gripper after the lift"
                    backend.grasped(self.obj, False)
                    return Status.FAILURE
                self.feedback_message = f"holding '{self.obj}'"
                return Status.SUCCESS
        elif phase == "close" and self.in_phase() >= CLOSE_S:
            if backend.gripper.width() <= EMPTY_WIDTH:
                self.feedback_message = "the fingers closed on nothing"
                return Status.FAILURE
            backend.grasped(self.obj)
            self.move("lift", backend.believed_position(self.args["approach"]), LIFT_SPEED)
        self.feedback_message = self.phase.name
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.backend is not None and new_status != Status.SUCCESS:
            self.backend.hold()

    def observe(self, condition: Condition) -> bool | None:
        if condition.predicate == "holding" and not condition.negated:
            return self.held
        return None
