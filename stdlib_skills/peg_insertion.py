"""peg_insertion: press the peg down into the hole while a spiral search moves it sideways.

Phases: `approach` (a position-controlled move until the peg's tip is APPROACH_CLEARANCE above
the believed mouth of the hole), `touch` (the last TOUCH_DEPTH down at TOUCH_SPEED, still
position-controlled: touching down slowly keeps the contact force low), `insert` (z force-
controlled with the learned `force`, x and y compliant around the believed mouth plus the
Archimedes spiral), then, when the arm's tool can let go (a gripper), `release` (open the
fingers) and `retreat` (back up to the approach pose). The peg is the one the arm holds: on the
flange (tool "peg") or in the gripper's fingers, wherever it sits in them.
"""

from __future__ import annotations

import numpy as np

from skilang.model import Condition
from skilang.runtime.motion import LinearMotion, SpiralOverlay
from skilang.runtime.objects.base import BOTTOM, MOUTH
from skilang.stdlib.common import TOOL_DOWN, MotionSkill, Status

LATERAL_STIFFNESS = 500.0  # N/m in x and y; z is force-controlled (stiffness 0)
ROT_STIFFNESS = 50.0  # Nm/rad
DESCENT_SPEED = 0.05  # m/s of the reference towards the hole's bottom
APPROACH_SPEED = 0.05  # m/s
APPROACH_CLEARANCE = 0.005  # m above the believed mouth
TOUCH_SPEED = 0.005  # m/s
TOUCH_DEPTH = 0.0065  # m: from the clearance to 1.5 mm below the believed mouth
RELEASE_S = 0.4  # s for the fingers to open
RETREAT_SPEED = 0.1  # m/s


class PegInsertion(MotionSkill):
    """Parameters: `force` (N along world z; negative presses down), `radius` (m),
    `path_velocity` (m/s) and `path_distance` (m) of the Archimedes spiral, and
    `insertion_depth` (m): inserted once the peg's tip is that far below the box's mouth and
    inside the hole. It aims at the hole where the world model puts it; the simulated box
    may be displaced (the randomisation), which the search has to make up for. It never fails
    by itself: a peg that does not go in searches until the episode's time is up."""

    ARGUMENTS = ("arm", "peg", "box", "approach")
    PARAMETERS = ("force", "radius", "path_velocity", "path_distance", "insertion_depth")

    def initialise(self) -> None:
        super().initialise()
        backend = self.backend
        if backend is None:
            return
        self.peg, self.box = self.args["peg"], self.args["box"]
        self.inserted = False
        self.mouth = backend.believed_anchor(self.box, MOUTH)
        # the tool point to peg tip vector, as the peg sits now (in a gripper: where it is held)
        self.tip_offset = self.held_point(self.peg, BOTTOM) - backend.tool_position()
        above = self.mouth + np.array([0.0, 0.0, APPROACH_CLEARANCE]) - self.tip_offset
        self.move("approach", above, APPROACH_SPEED)

    def _start_insertion(self) -> None:
        backend = self.backend
        assert backend is not None
        depth = self.number("insertion_depth")
        goal = self.mouth - self.tip_offset - np.array([0.0, 0.0, depth + 0.01])
        backend.command.rotation = TOOL_DOWN.copy()
        backend.set_compliance(
            stiffness=np.array([LATERAL_STIFFNESS, LATERAL_STIFFNESS, 0.0]),
            rot_stiffness=np.full(3, ROT_STIFFNESS),
            wrench=np.array([0.0, 0.0, self.number("force"), 0.0, 0.0, 0.0]),
        )
        start = backend.command.effective_reference()
        goal[:2] = start[:2]
        overlay = SpiralOverlay(
            radius=self.number("radius"),
            velocity=self.number("path_velocity"),
            distance=self.number("path_distance"),
        )
        backend.set_motion(LinearMotion(start, goal, DESCENT_SPEED), overlay)
        self.enter("insert")

    def _is_inserted(self) -> bool:
        backend = self.backend
        assert backend is not None
        mouth = backend.anchor(self.box, MOUTH)
        tip = self.held_point(self.peg, BOTTOM)
        radius = backend.world.scalar(self.box, "hole_radius")
        lateral = float(np.hypot(*(tip[:2] - mouth[:2])))
        return bool(tip[2] <= mouth[2] - self.number("insertion_depth") and lateral <= radius)

    def update(self) -> Status:
        backend = self.backend
        if backend is None:
            return self.no_backend()
        phase = self.phase.name
        if phase in ("approach", "touch", "retreat"):
            arrived = self.arrival()
            if arrived != Status.SUCCESS:
                return arrived
            if phase == "approach":
                self.move("touch", self.target - [0.0, 0.0, TOUCH_DEPTH], TOUCH_SPEED)
                return Status.RUNNING
            if phase == "retreat":
                self.feedback_message = "inserted and released"
                return Status.SUCCESS
            self._start_insertion()
        if self.phase.name == "insert":
            self.inserted = self._is_inserted()
            if not self.inserted:
                self.feedback_message = "searching"
                return Status.RUNNING
            if backend.gripper is None:  # a flange-mounted peg stays on the flange
                self.feedback_message = "inserted"
                return Status.SUCCESS
            backend.hold(here=True)
            backend.set_compliance(stiffness=np.full(3, LATERAL_STIFFNESS), wrench=np.zeros(6))
            backend.gripper.open()
            backend.grasped(self.peg, False)
            self.enter("release")
        if self.phase.name == "release" and self.in_phase() >= RELEASE_S:
            approach = backend.believed_position(self.args["approach"])
            self.move("retreat", approach, RETREAT_SPEED)
        self.feedback_message = self.phase.name
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.backend is not None:
            self.backend.set_motion(None)

    def observe(self, condition: Condition) -> bool | None:
        if condition.predicate == "inserted" and not condition.negated:
            return self.inserted
        return None
