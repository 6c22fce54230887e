"""What the standard skills share: the tool orientation, the motion-skill base class and its
phases (a position-controlled straight move, what the arm holds)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import py_trees

from skilang.bt.skill_behaviour import SkillBehaviour
from skilang.runtime.motion import LinearMotion

#: The tool pointing straight down (flange z = -world z; flange x = -world x).
TOOL_DOWN = np.diag([-1.0, 1.0, -1.0])
STIFFNESS = 500.0  # N/m: position-controlled moves, every axis
ROT_STIFFNESS = 50.0  # Nm/rad
POSITION_TOLERANCE = 0.003  # m: a move has arrived within this of its target ...
VELOCITY_TOLERANCE = 0.02  # m/s: ... nearly still
SETTLE_MARGIN = 3.0  # s a move may take beyond its reference's duration

Status = py_trees.common.Status


@dataclass
class Phase:
    """One phase of a skill: its name and when it started (s, simulated)."""

    name: str
    started: float


class MotionSkill(SkillBehaviour):
    """A skill that drives `runtime.backend.SimulationBackend`; fails cleanly without one."""

    def initialise(self) -> None:
        super().initialise()
        self.started = None if self.backend is None else float(self.backend.time)
        self.phase = Phase("start", 0.0 if self.started is None else self.started)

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

    # ---- phases ------------------------------------------------------------------------------
    def enter(self, name: str) -> None:
        assert self.backend is not None
        self.phase = Phase(name, float(self.backend.time))

    def in_phase(self) -> float:
        """Seconds (simulated) since the current phase began."""
        assert self.backend is not None
        return float(self.backend.time) - self.phase.started

    def move(
        self, name: str, target: np.ndarray, speed: float, stiffness: float = STIFFNESS
    ) -> None:
        """Enters phase `name`: a straight, position-controlled move of the tool point to
        `target` (m, world) at `speed` (m/s), `stiffness` (N/m) on every axis, the tool
        pointing down."""
        backend = self.backend
        assert backend is not None
        backend.command.rotation = TOOL_DOWN.copy()
        backend.set_compliance(
            stiffness=np.full(3, stiffness),
            rot_stiffness=np.full(3, ROT_STIFFNESS),
            wrench=np.zeros(6),
        )
        self.target = np.asarray(target, dtype=float).copy()
        self.motion = LinearMotion(backend.command.effective_reference(), self.target, speed)
        backend.set_motion(self.motion)
        self.enter(name)

    def arrival(self, tolerance: float = POSITION_TOLERANCE) -> Status:
        """RUNNING while the move of the current phase goes on; SUCCESS once the tool point is
        within `tolerance` (m) of its target and nearly still; FAILURE (with the message) when
        it has not got there SETTLE_MARGIN s after its reference has."""
        backend = self.backend
        assert backend is not None
        error = float(np.linalg.norm(backend.tool_position() - self.target))
        speed = float(np.linalg.norm(backend.tool_velocity()))
        if self.motion.done and error < tolerance and speed < VELOCITY_TOLERANCE:
            return Status.SUCCESS
        if self.in_phase() > self.motion.duration + SETTLE_MARGIN:
            self.feedback_message = f"{self.phase.name}: stopped {error * 1000:.1f} mm short"
            return Status.FAILURE
        self.feedback_message = f"{self.phase.name}: {error * 1000:.1f} mm to go"
        return Status.RUNNING

    def no_gripper(self) -> Status:
        """FAILURE, saying why: the arm's tool cannot grasp."""
        assert self.backend is not None
        self.feedback_message = (
            f"the arm's tool '{self.backend.scene.tool}' cannot grasp (give the arm "
            '`tool "gripper"`)'
        )
        return Status.FAILURE

    def held_point(self, obj: str, which: str) -> np.ndarray:
        """Where anchor `which` of the object the arm holds is now (m, world): on its simulated
        body (in a gripper: wherever it sits in the fingers), the tool point for an object
        that is not simulated."""
        assert self.backend is not None
        if obj in self.backend.scene.objects:
            return self.backend.anchor(obj, which)
        return self.backend.tool_position()
