"""Robots as their models: one MJCF file per robot, shared by MuJoCo (simulation) and
pinocchio (the controller), and what the runtime reads from it (`RobotDescription.arm`: the
joints, their limits, home, the flange).

Frames and units: joint positions in rad, velocities in rad/s, torques in Nm; the world frame
is the robot base frame (z up); the tool point is the robot's flange site (the iiwa's:
REFERENCE section 3), or a tool tip offset from it along the flange's z axis. Jacobians are
6 x n (n the arm's joints), linear rows first, in the LOCAL_WORLD_ALIGNED convention (the
point's velocity and the body's angular velocity, both in world axes), which is what
`mujoco.mj_jacSite` returns.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

ASSETS = Path(__file__).resolve().parent / "assets"
IIWA14_XML = ASSETS / "iiwa14.xml"


class RobotModelError(ValueError):
    """A robot's model file does not describe an arm the runtime can drive (the reason)."""


@dataclass(frozen=True, eq=False)
class Arm:
    """What a robot's model file says of its arm (`read_arm`): the joints on the path from the
    world to the flange, base first, with their limits and the home posture. SI units: rad,
    rad/s, Nm. Joint i is the model's qpos[i], qvel[i] and actuator i (a motor driving it)."""

    joints: tuple[str, ...]
    position_lower: np.ndarray  # rad
    position_upper: np.ndarray  # rad
    velocity_limits: np.ndarray  # rad/s
    torque_limits: np.ndarray  # Nm, symmetric
    home: np.ndarray  # rad
    damping: np.ndarray  # Nm s/rad: the joints' viscous damping (MuJoCo's qfrc_passive)
    friction: np.ndarray  # Nm: the joints' dry friction (MuJoCo's frictionloss)
    #: the flange site's position and orientation (quaternion w, x, y, z) in the mount body
    flange_pos: np.ndarray
    flange_quat: np.ndarray

    @property
    def n(self) -> int:
        """The number of arm joints."""
        return len(self.joints)


def _numeric(model: mujoco.MjModel, name: str, n: int, where: Path) -> np.ndarray:
    try:
        data = np.array(model.numeric(name).data, dtype=float)
    except KeyError:
        raise RobotModelError(
            f'{where}: no <custom><numeric name="{name}"> (MJCF has no element for it)'
        ) from None
    if data.shape != (n,) or not np.all(np.isfinite(data)):
        raise RobotModelError(f"{where}: numeric '{name}' needs {n} finite values, one per joint")
    return data


def read_arm(mjcf: Path, flange_site: str, mount_body: str) -> Arm:
    """The arm of the robot in `mjcf` (as mink reads jnt_range, nq and nv from the MjModel):
    the hinge joints on the path from the world to `flange_site`'s body, which must be the
    model's first joints, each limited and driven by the actuator of the same index (a motor,
    its torque limit `ctrlrange` x gear); velocity limits and home from the file's <custom>
    numerics `velocity_limits` and `home`. Raises RobotModelError with the reason."""
    try:
        model = mujoco.MjModel.from_xml_path(str(mjcf))
    except (ValueError, OSError) as exc:  # MuJoCo's own message names the element
        raise RobotModelError(f"{mjcf}: {exc}") from None
    try:
        site = model.site(flange_site)
        mount = model.body(mount_body)
    except KeyError as exc:
        raise RobotModelError(f"{mjcf}: no {exc.args[0]}") from None
    chain: list[int] = []
    body = int(model.site_bodyid[site.id])
    while body > 0:
        start, count = model.body_jntadr[body], model.body_jntnum[body]
        chain[:0] = range(start, start + count)
        body = int(model.body_parentid[body])
    n = len(chain)
    if n == 0:
        raise RobotModelError(f"{mjcf}: no joint between the world and site '{flange_site}'")
    names = tuple(model.joint(j).name for j in chain)
    for i, j in enumerate(chain):
        what = f"{mjcf}: joint '{names[i]}'"
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise RobotModelError(f"{what}: an arm joint must be a hinge")
        if j != i or model.jnt_qposadr[j] != i or model.jnt_dofadr[j] != i:
            raise RobotModelError(f"{what}: the arm's joints must be the model's first, in order")
        if not model.jnt_limited[j]:
            raise RobotModelError(f"{what}: has no range (its position limits)")
        if model.nu <= i or model.actuator_trnid[i, 0] != j:
            raise RobotModelError(f"{what}: actuator {i} must be the motor that drives it")
        low, high = model.actuator_ctrlrange[i] * model.actuator_gear[i, 0]
        if not model.actuator_ctrllimited[i] or not np.isclose(-low, high) or high <= 0:
            raise RobotModelError(f"{what}: its motor needs a symmetric ctrlrange (its torque)")
    ranges = model.jnt_range[chain]
    velocity = _numeric(model, "velocity_limits", n, mjcf)
    home = _numeric(model, "home", n, mjcf)
    if np.any(velocity <= 0):
        raise RobotModelError(f"{mjcf}: numeric 'velocity_limits' must be > 0")
    if np.any(home < ranges[:, 0]) or np.any(home > ranges[:, 1]):
        raise RobotModelError(f"{mjcf}: numeric 'home' lies outside the joints' ranges")
    if int(site.bodyid[0]) != mount.id:
        raise RobotModelError(f"{mjcf}: site '{flange_site}' must be on body '{mount_body}'")
    return Arm(
        joints=names,
        position_lower=ranges[:, 0].copy(),
        position_upper=ranges[:, 1].copy(),
        velocity_limits=velocity,
        torque_limits=model.actuator_ctrlrange[:n, 1] * model.actuator_gear[:n, 0],
        home=home,
        damping=np.array(model.dof_damping[:n], dtype=float),
        friction=np.array(model.dof_frictionloss[:n], dtype=float),
        flange_pos=np.array(model.site_pos[site.id], dtype=float),
        flange_quat=np.array(model.site_quat[site.id], dtype=float),
    )


@dataclass(frozen=True)
class RobotDescription:
    """A robot the runtime simulates: the MJCF file MuJoCo and pinocchio both load, the flange
    site and the body tools are mounted on (the site's). Everything else is the model's: `arm`
    reads it from the file on first use. Registered by name in the entry-point group
    `skilang.robots` (a task's `Robot { model "NAME" }`): adding a robot is its model files
    and one entry point."""

    name: str
    mjcf: Path
    flange_site: str
    mount_body: str

    @cached_property
    def arm(self) -> Arm:
        """The arm's joints, limits, home and flange, from the model file (`read_arm`)."""
        return read_arm(self.mjcf, self.flange_site, self.mount_body)


#: The KUKA LBR iiwa 14 R820 (runtime/assets/iiwa14.xml); entry point `iiwa14`. The parts of it
#: fixed in every configuration, which the checker reads without the runtime, are declared
#: with the compiler's data: `skilang.shapes.IIWA14_VOLUMES` (entry point `iiwa14` of
#: `skilang.robot_volumes`).
IIWA14 = RobotDescription("iiwa14", IIWA14_XML, "flange", "link7")
#: The Franka Research 3 arm (runtime/assets/fr3/fr3.xml, from franky-sim's Menagerie model:
#: NOTICE there); entry point `fr3`. Its gripper is a tool, built on the flange.
FR3 = RobotDescription("fr3", ASSETS / "fr3" / "fr3.xml", "flange", "link7")


@dataclass
class RobotState:
    """Everything the controller needs at one instant, from pinocchio.

    `position` (m) and `rotation` (3x3): the tool point's pose, world frame; `jac`: 6 x n tool
    Jacobian (n the arm's joints); `djac_dq`: dJ/dt * dq (6,); `mass`: joint-space inertia incl.
    armature (n x n); `bias`: Coriolis, centrifugal and gravity torques (n,).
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
    """Pinocchio's view of the same MJCF file MuJoCo simulates (the `robot`'s), with an
    optional tool point `tool_offset` (m) along the flange's z axis and an optional
    `tool_inertia`: the tool's bodies lumped into one inertia in the frame of the body the
    flange is on (runtime/tool_inertia.py), added to that body's inertia (without it, the tool
    is massless for the controller)."""

    def __init__(
        self,
        robot: RobotDescription,
        tool_offset: float = 0.0,
        tool_inertia: pin.Inertia | None = None,
    ) -> None:
        self.description = robot
        self.arm = robot.arm
        self.model = pin.buildModelFromMJCF(str(robot.mjcf))
        if self.model.nq != self.arm.n or self.model.nv != self.arm.n:
            raise RobotModelError(
                f"{robot.mjcf}: pinocchio reads {self.model.nq} joints, the arm has {self.arm.n}"
            )
        flange = self.model.getFrameId(robot.flange_site)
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
        self._zero = np.zeros(self.arm.n)
        self._lower = np.tril_indices(self.arm.n, -1)

    @property
    def torque_limits(self) -> np.ndarray:
        return self.arm.torque_limits.copy()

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
