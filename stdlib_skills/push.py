"""push: approach the object's side, then push it to its goal while pressing on the table.

Phases: `approach` (to the `from` pose plus the start offsets, at most TOUCH_CLEARANCE above
the surface the object stands on: its believed bottom), `touch` (still position-controlled, the
reference is lowered at TOUCH_SPEED until the sensed contact force pushes the tool up by
TOUCH_FORCE, more than sideways, or the tool has stopped TOUCH_LAG above its lowered reference:
it stands on something; no surface within TOUCH_DEPTH below the believed one fails the skill),
`push` (z force-controlled, pressing `pressing_force`, as the paper's push does, while the
reference moves along the line to the goal plus the goal offsets), 0.5 s to settle.
Touching down slowly under compliance, before moving sideways, keeps the touchdown low:
before, the pusher was switched to force control 5 mm above the table and fell onto it
(167-370 N); touching down while already sliding sideways made it hop on the table (30-60 N
at 10 mm/s).
"""

from __future__ import annotations

import numpy as np

from skilang.model import Condition
from skilang.runtime.motion import LinearMotion
from skilang.runtime.objects.base import BOTTOM
from skilang.stdlib.common import (
    TOOL_DOWN,
    TOUCH_FORCE,
    Descent,
    MotionSkill,
    Status,
    supported,
)

STIFFNESS = 700.0  # N/m
ROT_STIFFNESS = 50.0  # Nm/rad
APPROACH_SPEED = 0.1  # m/s
PUSH_SPEED = 0.05  # m/s
#: m/s^2: the push starts sliding gently (at the default 0.5 the pusher hopped on the table
#: as it began to slide, 49 N within the touchdown's 0.3 s; 25 N at this)
PUSH_ACCEL = 0.2
SETTLE = 0.5  # s after the push before the object is judged
TOUCH_CLEARANCE = 0.005  # m: the approach ends at most this above the believed surface
#: m/s: the descent onto the surface. The normal force at impact is ~3-5 N per mm/s of the
#: tool's speed (which swings 2 mm/s about the reference's): 8 mm/s touches down at 18-38 N;
#: slower costs time the 12 s push episodes do not have (a push ends 10.4-11.6 s in).
TOUCH_SPEED = 0.008
TOUCH_DEPTH = 0.005  # m below the believed surface: the descent stops there untouched
TOUCH_LAG = 0.001  # m: the tool this far above its lowered reference, still: it stands on it
STILL = 0.002  # m/s


class Push(MotionSkill):
    """Parameters: `start_offset_x/y` (m) added to the `from` pose, `goal_offset_x/y` (m) added
    to the `goal` location (both world axes), `pressing_force` (N along world z; negative
    presses down), `position_tolerance` (m) and `angle_tolerance` (rad) of the object's final
    pose. Succeeds when the object ends within both tolerances of the goal. The pusher
    presses on the surface the object stands on (the object's believed bottom) once it has
    touched it, sensed by the contact force."""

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
        self.surface = float(backend.believed_anchor(self.obj, BOTTOM)[2])
        start[2] = min(start[2], self.surface + TOUCH_CLEARANCE)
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

    def _touching(self) -> bool:
        """Whether the tool stands on the surface now: the sensed contact force pushes it up
        more than sideways (support from below, not the friction of the object's side that
        the tool slides down along), or the descent is over and the tool stays TOUCH_LAG above
        its reference, still (from the joint state)."""
        backend = self.backend
        assert backend is not None
        if supported(backend, TOUCH_FORCE):
            return True
        lag = float(backend.tool_position()[2] - backend.command.effective_reference()[2])
        speed = abs(float(backend.tool_velocity()[2]))
        return self.descent.done and lag >= TOUCH_LAG and speed < STILL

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
            start = backend.command.effective_reference()
            above = float(start[2]) - self.surface
            self.descent = Descent(depth=max(0.0, above + TOUCH_DEPTH), speed=TOUCH_SPEED)
            backend.set_motion(None, self.descent)
            # the descent's duration, and a second to settle on what it found
            self._touch_s = self.descent.depth / TOUCH_SPEED + 1.0
            self.enter("touch")
        elif self.phase.name == "touch" and self._touching():
            backend.hold(here=True)
            backend.set_compliance(
                stiffness=np.array([STIFFNESS, STIFFNESS, 0.0]),
                wrench=np.array([0.0, 0.0, self.number("pressing_force"), 0.0, 0.0, 0.0]),
            )
            self.end[2] = backend.command.reference[2]
            self.motion = LinearMotion(
                backend.command.reference, self.end, PUSH_SPEED, accel=PUSH_ACCEL
            )
            backend.set_motion(self.motion)
            self.enter("push")
        elif self.phase.name == "touch" and self.descent.done and self.in_phase() > self._touch_s:
            backend.hold()
            self.feedback_message = (
                f"touch: no surface within {TOUCH_DEPTH * 1000:.0f} mm below the believed one"
            )
            return Status.FAILURE
        if self.phase.name == "push" and self.motion.done:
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
