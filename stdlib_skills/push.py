"""push: approach the object's side, then push it to its goal while pressing on the table."""

from __future__ import annotations

import numpy as np

from skilang.model import Condition
from skilang.runtime.motion import LinearMotion
from skilang.stdlib.common import TOOL_DOWN, MotionSkill, Status

STIFFNESS = 700.0  # N/m
ROT_STIFFNESS = 50.0  # Nm/rad
APPROACH_SPEED = 0.1  # m/s
PUSH_SPEED = 0.05  # m/s
SETTLE = 0.5  # s after the push before the object is judged


class Push(MotionSkill):
    """Parameters: `start_offset_x/y` (m) added to the `from` pose, `goal_offset_x/y` (m) added
    to the `goal` location (both world axes), `pressing_force` (N along world z; negative
    presses down), `position_tolerance` (m) and `angle_tolerance` (rad) of the object's final
    pose. Succeeds when the object ends within both tolerances of the goal."""

    ARGUMENTS = ("arm", "obj", "from", "goal")
    PARAMETERS = (
        "start_offset_x",
        "start_offset_y",
        "goal_offset_x",
        "goal_offset_y",
        "pressing_force",
        "position_tolerance",
        "angle_tolerance",
    )

    def initialise(self) -> None:
        super().initialise()
        backend = self.backend
        if backend is None:
            return
        self.obj = self.args["obj"]
        start = backend.believed_position(self.args["from"])
        start[:2] += [self.number("start_offset_x"), self.number("start_offset_y")]
        self.goal = backend.believed_position(self.args["goal"])
        self.end = self.goal.copy()
        self.end[:2] += [self.number("goal_offset_x"), self.number("goal_offset_y")]
        self.end[2] = start[2]
        backend.command.rotation = TOOL_DOWN.copy()
        backend.set_compliance(
            stiffness=np.full(3, STIFFNESS),
            rot_stiffness=np.full(3, ROT_STIFFNESS),
            wrench=np.zeros(6),
        )
        self.enter("approach")
        self.motion = LinearMotion(backend.command.effective_reference(), start, APPROACH_SPEED)
        backend.set_motion(self.motion)
        self.pushed_at: float | None = None
        self.at_goal = False

    def _at_goal(self) -> bool:
        backend = self.backend
        assert backend is not None
        position = backend.object_position(self.obj)
        distance = float(np.hypot(*(position[:2] - self.goal[:2])))
        angle = abs(backend.object_yaw(self.obj))
        return distance <= self.number("position_tolerance") and angle <= self.number(
            "angle_tolerance"
        )

    def update(self) -> Status:
        backend = self.backend
        if backend is None:
            return self.no_backend()
        if self.phase.name == "approach" and self.motion.done:
            backend.set_compliance(
                stiffness=np.array([STIFFNESS, STIFFNESS, 0.0]),
                wrench=np.array([0.0, 0.0, self.number("pressing_force"), 0.0, 0.0, 0.0]),
            )
            self.motion = LinearMotion(backend.command.effective_reference(), self.end, PUSH_SPEED)
            backend.set_motion(self.motion)
            self.enter("push")
        elif self.phase.name == "push" and self.motion.done:
            if self.pushed_at is None:
                self.pushed_at = float(backend.time)
            elif backend.time - self.pushed_at >= SETTLE:
                self.at_goal = self._at_goal()
                self.feedback_message = "at the goal" if self.at_goal else "missed the goal"
                return Status.SUCCESS if self.at_goal else Status.FAILURE
        self.feedback_message = self.phase.name
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.backend is not None:
            self.backend.set_compliance(wrench=np.zeros(6))
            self.backend.hold()

    def observe(self, condition: Condition) -> bool | None:
        if condition.predicate == "object_at" and not condition.negated:
            return self.at_goal
        return None
