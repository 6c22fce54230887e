"""Connects the skills' `Command` to the QP Cartesian impedance controller."""

from __future__ import annotations

import numpy as np

from skilang.runtime.backend import Command
from skilang.runtime.control.controller import CartesianImpedanceController, ControllerConfig
from skilang.runtime.control.impedance import ImpedanceTarget
from skilang.runtime.robot import RobotModel, RobotState
from skilang.runtime.scene import Scene


class ImpedanceAdapter:
    """Keeps one `ImpedanceTarget`, updated from the command every control step.

    The target reads the command's own orientation, stiffness and wrench arrays (the controller
    never writes a target's arrays, and a skill may change them in place or replace them: both
    reach the controller), so only the position, reference + offset, is computed per step;
    copying the rest cost ~1.2 µs per step. The nullspace rests at the posture the episode
    started in, so the redundant elbow keeps its configuration instead of drifting."""

    def __init__(self, robot: RobotModel, config: ControllerConfig | None = None) -> None:
        self.controller = CartesianImpedanceController(robot.arm, config)
        self.target: ImpedanceTarget | None = None

    def torques(self, state: RobotState, command: Command, dt: float) -> np.ndarray:
        target = self.target
        if target is None:
            target = self.target = ImpedanceTarget.hold(state)
            self.controller.reset()
        np.add(command.reference, command.offset, out=target.position)
        target.rotation = command.rotation
        target.translational_stiffness = command.stiffness
        target.rotational_stiffness = command.rot_stiffness
        target.wrench = command.wrench
        return self.controller.compute(state, target, dt)

    @property
    def last_wrench(self) -> np.ndarray:
        """The commanded task-space wrench of the last step (N, Nm, world)."""
        return self.controller.diagnostics.wrench


def make_controller(robot: RobotModel, scene: Scene) -> ImpedanceAdapter:
    """The controller factory the episode loop uses."""
    del scene  # the controller reads everything else from the state each step
    return ImpedanceAdapter(robot)
