"""Driving a compiled scene's two-finger gripper (runtime/tools.py `gripper`).

Each finger is a slide joint (m, 0 = closed) under a position actuator whose force limit
(`model.actuator_forcerange`, N) is the grasp force: closing commands position 0, and a finger
blocked by an object saturates its actuator and squeezes with exactly that force. Grasping is by
contact and friction only (no weld), so a grasped object can slip as it would in a real hand.

Nothing here runs per physics step: a skill calls `open()` / `close()` once, and reads
`width()` / `finger_forces()` when it decides (e.g. at a control step).
"""

from __future__ import annotations

import mujoco
import numpy as np

from skilang.runtime.tools import GripperDrive


class Gripper:
    """The fingers of `drive` in (`model`, `data`). Writes `data.ctrl` and
    `model.actuator_forcerange` of its actuators only (the grasp force is a model value in
    MuJoCo: a scene's model is not shared between episodes running at once)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, drive: GripperDrive) -> None:
        self.model, self.data, self.drive = model, data, drive
        self.actuators = np.array([model.actuator(a).id for a in drive.actuators])
        joints = [model.joint(j).id for j in drive.joints]
        self.qpos = np.array([model.jnt_qposadr[j] for j in joints])
        self.dofs = np.array([model.jnt_dofadr[j] for j in joints])
        self.pads = np.array([model.geom(p).id for p in drive.pads], dtype=int)
        # one pad per finger measures the opening: the first on each finger's body
        bodies = [model.jnt_bodyid[j] for j in joints]
        first = [next((g for g in self.pads if model.geom_bodyid[g] == b), -1) for b in bodies]
        self._width_pads = (first[0], first[1]) if len(first) == 2 and min(first) >= 0 else None
        #: the grasp force the model was compiled with (N per finger)
        self.default_force = float(model.actuator_forcerange[self.actuators[0], 1])
        self.force = self.default_force

    def open(self) -> None:
        """Commands both fingers fully open (at the current force limit)."""
        self.data.ctrl[self.actuators] = self.drive.open_position

    def close(self, force: float | None = None) -> None:
        """Commands both fingers closed, each squeezing with `force` (N, default: the model's)
        once blocked by an object.

        Raises:
            ValueError: `force` not in (0, drive.max_force].
        """
        force = self.default_force if force is None else float(force)
        if not 0.0 < force <= self.drive.max_force:
            raise ValueError(f"grasp force {force:g} N is outside (0, {self.drive.max_force:g}] N")
        self.model.actuator_forcerange[self.actuators] = (-force, force)
        self.force = force
        self.data.ctrl[self.actuators] = 0.0

    def positions(self) -> np.ndarray:
        """Each finger's joint position (m, 0 = closed)."""
        return self.data.qpos[self.qpos].copy()

    def width(self) -> float:
        """The current opening between the pads' inner faces (m), along the first pad's normal
        (its y axis), from the geoms' world poses of the last forward pass."""
        if self._width_pads is None:
            return float(self.positions().sum())
        a, b = self._width_pads
        normal = self.data.geom_xmat[a].reshape(3, 3)[:, 1]
        centres = float(abs(normal @ (self.data.geom_xpos[a] - self.data.geom_xpos[b])))
        return centres - float(self.model.geom_size[a, 1] + self.model.geom_size[b, 1])

    def finger_forces(self) -> np.ndarray:
        """Each finger's actuator force (N), positive when squeezing (closing)."""
        return -self.data.actuator_force[self.actuators]

    def stopped(self, speed: float = 1e-3) -> bool:
        """Whether both fingers are at rest (|velocity| < `speed`, m/s)."""
        return bool(np.all(np.abs(self.data.qvel[self.dofs]) < speed))

    def closed_on_object(self, min_width: float = 1e-3, speed: float = 1e-3) -> bool:
        """Whether the fingers were commanded closed and came to rest on something: stopped
        more than `min_width` (m) apart, each squeezing at (over 90 % of) the grasp force."""
        commanded = bool(np.all(self.data.ctrl[self.actuators] == 0.0))
        squeezing = bool(np.all(self.finger_forces() > 0.9 * self.force))
        return commanded and squeezing and self.stopped(speed) and self.width() > min_width
