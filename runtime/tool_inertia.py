"""A tool's mass and inertia as pinocchio sees it: lumped onto the body it is mounted on.

MuJoCo simulates a tool's bodies (a gripper's base and fingers) as children of the robot's
mount body; the controller's pinocchio model only has the arm. With the tool's moving parts at
rest relative to the mount (fingers not moving), the arm's joint-space inertia and bias forces
are those of the arm with the tool rigidly lumped onto the mount body, so `RobotModel` adds the
`tool_inertia` computed here to its last joint's body and agrees with MuJoCo (tests/
test_gripper.py). The lumped inertia depends on the fingers' positions only, not on the arm's:
recompute it when the fingers have moved (it changes by the fingers' mass times their travel).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin


def subtree_bodies(model: mujoco.MjModel, root: int) -> list[int]:
    """The ids of every body below `root` (its descendants, not `root` itself)."""
    below: list[int] = []
    for b in range(root + 1, model.nbody):  # a parent's id is smaller than its children's
        parent = int(model.body_parentid[b])
        if parent == root or parent in below:
            below.append(b)
    return below


def tool_inertia(model: mujoco.MjModel, data: mujoco.MjData, mount: str | int) -> pin.Inertia:
    """The lumped inertia (kg, m, kg m^2) of every body in the subtree of the `mount` body
    except the mount itself, at the current joint positions, expressed in the mount body's
    frame. Needs the kinematics of `data` (`mj_kinematics` or `mj_forward`) to be current.
    Zero (`pin.Inertia.Zero()`) for a tool without bodies of its own."""
    root = model.body(mount).id
    origin, axes = data.xpos[root], data.xmat[root].reshape(3, 3)
    total = pin.Inertia.Zero()
    for b in subtree_bodies(model, root):
        mass = float(model.body_mass[b])
        if mass <= 0.0:
            continue
        principal = data.ximat[b].reshape(3, 3)
        world = principal @ np.diag(model.body_inertia[b]) @ principal.T  # at the COM
        lever = axes.T @ (data.xipos[b] - origin)
        total += pin.Inertia(mass, lever, axes.T @ world @ axes)
    return total
