"""What the standard skills share: the tool orientation and the motion-skill base class."""

from __future__ import annotations

import numpy as np
import py_trees

from skilang.bt.skill_behaviour import SkillBehaviour

#: The tool pointing straight down (flange z = -world z; flange x = -world x).
TOOL_DOWN = np.diag([-1.0, 1.0, -1.0])

Status = py_trees.common.Status


class MotionSkill(SkillBehaviour):
    """A skill that drives `runtime.backend.SimulationBackend`; fails cleanly without one."""

    def initialise(self) -> None:
        super().initialise()
        self.started = None if self.backend is None else float(self.backend.time)

    def elapsed(self) -> float:
        assert self.backend is not None and self.started is not None
        return float(self.backend.time) - self.started

    def no_backend(self) -> Status:
        self.feedback_message = "no simulation backend on the blackboard"
        return Status.FAILURE

    def number(self, name: str) -> float:
        value = self.parameters[name]
        assert isinstance(value, int | float), f"{self.skill.name}.{name} is not a number"
        return float(value)
