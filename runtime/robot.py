"""The robot: the iiwa 14 model shared by MuJoCo (simulation) and pinocchio (the controller).

Frames and units: joint positions in rad, velocities in rad/s, torques in Nm; the world frame
is the robot base frame (z up); the tool point is the `flange` site (REFERENCE section 3), or a
tool tip offset from it along the flange's z axis. Jacobians are 6 x 7, linear rows first, in
the LOCAL_WORLD_ALIGNED convention (the point's velocity and the body's angular velocity, both
in world axes), which is what `mujoco.mj_jacSite` returns.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin

ASSETS = Path(__file__).resolve().parent / "assets"
IIWA14_XML = ASSETS / "iiwa14.xml"

#: iiwa 14 R820 limits (REFERENCE section 3).
TORQUE_LIMITS = np.array([320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0])  # Nm
VELOCITY_LIMITS = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])  # rad/s
POSITION_LIMITS = np.array([2.96706, 2.0944, 2.96706, 2.0944, 2.96706, 2.0944, 3.05433])  # rad
HOME = np.array([0.0, 0.785398, 0.0, -1.5708, 0.0, 0.785398, 0.0])  # rad
FLANGE = "flange"
NQ = 7


@dataclass(frozen=True)
class RobotDescription:
    """A robot the runtime simulates: the MJCF file MuJoCo and pinocchio both load, the
    number of arm joints (the first `joints` of the model's qpos, rad), the flange site and the
    body tools are mounted on. Registered by name in the entry-point group `skilang.robots`
    (a task's `Robot { model "NAME" }`)."""

    name: str
    mjcf: Path
    joints: int
    flange_site: str
    mount_body: str


#: The KUKA LBR iiwa 14 R820 (runtime/assets/iiwa14.xml); entry point `iiwa14`. The parts of it
#: fixed in every configuration, which the checker reads without the runtime, are declared
#: with the compiler's data: `skilang.shapes.IIWA14_VOLUMES` (entry point `iiwa14` of
#: `skilang.robot_volumes`).
IIWA14 = RobotDescription("iiwa14", IIWA14_XML, NQ, FLANGE, "link7")


@dataclass
class RobotState:
    """Everything the controller needs at one instant, from pinocchio.

    `position` (m) and `rotation` (3x3): the tool point's pose, world frame; `jac`: 6x7 tool
    Jacobian; `djac_dq`: dJ/dt * dq (6,); `mass`: joint-space inertia incl. armature (7x7);
    `bias`: Coriolis, centrifugal and gravity torques (7,).
    """

    q: np.ndarray
    dq: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    jac: np.ndarray
    djac_dq: np.ndarray | None  # None where the source skips it (runtime.mujoco_state)
    mass: np.ndarray
    bias: np.ndarray


class RobotModel:
    """Pinocchio's view of the same MJCF file MuJoCo simulates, with an optional tool point
    `tool_offset` (m) along the flange's z axis and an optional `tool_inertia`: the tool's bodies
    lumped into one inertia in the frame of the body the flange is on (runtime/tool_inertia.py),
    added to that body's inertia (without it, the tool is massless for the controller)."""

    def __init__(
        self,
        xml: Path = IIWA14_XML,
        tool_offset: float = 0.0,
        tool_inertia: pin.Inertia | None = None,
    ) -> None:
        self.xml = xml
        self.model = pin.buildModelFromMJCF(str(xml))
        flange = self.model.getFrameId(FLANGE)
        if tool_inertia is not None:
            body = self.model.frames[self.model.frames[flange].parentFrame]
            joint = body.parentJoint
            lumped = self.model.inertias[joint] + body.placement.act(tool_inertia)
            self.model.inertias[joint] = lumped
        self.data = self.model.createData()
        if tool_offset:
            parent = self.model.frames[flange]
            placement = parent.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, tool_offset]))
            frame = pin.Frame("tool", parent.parentJoint, flange, placement, pin.FrameType.OP_FRAME)
            self.frame = self.model.addFrame(frame)
            self.data = self.model.createData()
        else:
            self.frame = flange
        self.tool_offset = tool_offset
        self._zero = np.zeros(NQ)
        self._lower = np.tril_indices(NQ, -1)

    @cached_property
    def torque_limits(self) -> np.ndarray:
        return TORQUE_LIMITS.copy()

    def state(self, q: np.ndarray, dq: np.ndarray) -> RobotState:
        """The dynamics and tool kinematics at (q, dq), ~10 us: only what the controller uses
        (`computeAllTerms` would take ~25 us)."""
        m, d, f = self.model, self.data, self.frame
        # Kinematics with zero joint acceleration: the frame's classical acceleration is then
        # exactly dJ/dt * dq.
        pin.forwardKinematics(m, d, q, dq, self._zero)
        pin.updateFramePlacement(m, d, f)
        acc = pin.getFrameClassicalAcceleration(m, d, f, pin.LOCAL_WORLD_ALIGNED)
        djac_dq = np.concatenate([acc.linear, acc.angular])
        oMf = d.oMf[f]
        position, rotation = oMf.translation.copy(), oMf.rotation.copy()
        jac = pin.computeFrameJacobian(m, d, q, f, pin.LOCAL_WORLD_ALIGNED).copy()
        mass = pin.crba(m, d, q).copy()  # upper triangle only
        mass[self._lower] = mass.T[self._lower]
        bias = pin.nonLinearEffects(m, d, q, dq).copy()
        return RobotState(
            q=q.copy(),
            dq=dq.copy(),
            position=position,
            rotation=rotation,
            jac=jac,
            djac_dq=djac_dq,
            mass=mass,
            bias=bias,
        )
