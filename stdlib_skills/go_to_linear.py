"""go_to_linear: move the tool in a straight line to a pose, the tool pointing down."""

from __future__ import annotations

from skilang.stdlib.common import MotionSkill, Status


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
        self.move("move", target, self.number("speed"), self.number("stiffness"))

    def update(self) -> Status:
        if self.backend is None:
            return self.no_backend()
        return self.arrival()

    def terminate(self, new_status: Status) -> None:
        if self.backend is not None and new_status != Status.SUCCESS:
            self.backend.hold()
