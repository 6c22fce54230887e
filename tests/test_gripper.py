"""The parallel two-finger gripper (tool "gripper"): it mounts on the iiwa without disturbing the
arm's degrees of freedom, its fingers squeeze with the commanded force, the controller's
pinocchio model with the gripper's lumped inertia is MuJoCo's, and a grasped peg does not slip
under the largest learnable insertion force. Real MuJoCo and pinocchio; no weld, and no
constraint but the linkage coupling the two fingers to each other."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from skilang.runtime import contact, plugins
from skilang.runtime.gripper import Gripper
from skilang.runtime.mujoco_state import MujocoStateReader
from skilang.runtime.robot import IIWA14, RobotModel
from skilang.runtime.scene import flange_frame
from skilang.runtime.tool_inertia import tool_inertia
from skilang.runtime.tools import GRIPPER_MAX_FORCE, MountedTool, gripper

#: the iiwa 14's arm as its model file describes it
ARM = IIWA14.arm
TOL = 1e-8
PEG_RADIUS, PEG_LENGTH, PEG_MASS = 0.005, 0.060, 0.05  # m, m, kg
GRASP_BELOW_TOP = 0.015  # m: the pads' centre below the peg's top face


def arm_with_gripper(
    blocker_width: float | None = None,
) -> tuple[mujoco.MjModel, mujoco.MjData, MountedTool]:
    """The iiwa with the gripper on link 7 and a `tool_tip` site at the grasp centre, built as
    the scene does (the builder needs no task). With `blocker_width` (m), a box fixture of that
    width along the fingers' closing axis sits between the pads with the arm at ARM.home."""
    spec = mujoco.MjSpec.from_file(str(IIWA14.mjcf))
    flange = flange_frame(spec, IIWA14)
    tool = gripper(flange, None, None, "arm")  # type: ignore[arg-type]
    tip = flange.add_site()
    tip.name = "tool_tip"
    tip.pos = [0, 0, tool.length]
    if blocker_width is not None:
        model = spec.compile()
        data = mujoco.MjData(model)
        data.qpos[: ARM.n] = ARM.home
        mujoco.mj_forward(model, data)
        body = spec.worldbody.add_body()
        body.pos = data.site_xpos[model.site("tool_tip").id].tolist()
        body.quat = data.xquat[model.body(IIWA14.mount_body).id].tolist()
        g = body.add_geom()
        g.name = "blocker"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = [0.01, blocker_width / 2, 0.01]
        contact.apply(g)
    model = spec.compile()
    return model, mujoco.MjData(model), tool


def held_step(model: mujoco.MjModel, data: mujoco.MjData, n: int) -> None:
    """`n` physics steps with the arm held at ARM.home by its motors (gravity compensation and a
    stiff joint PD), so that only the fingers and objects move."""
    for _ in range(n):
        mujoco.mj_step1(model, data)
        q, dq = data.qpos[: ARM.n], data.qvel[: ARM.n]
        data.ctrl[: ARM.n] = data.qfrc_bias[: ARM.n] + 2000.0 * (ARM.home - q) - 50.0 * dq
        mujoco.mj_step2(model, data)


def pad_normal_forces(model: mujoco.MjModel, data: mujoco.MjData, grip: Gripper) -> np.ndarray:
    """The total contact normal force (N) on each finger's pads."""
    fingers = [model.jnt_bodyid[model.joint(j).id] for j in grip.drive.joints]
    total = np.zeros(2)
    f6 = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        for g in (c.geom1, c.geom2):
            if g in grip.pads:
                mujoco.mj_contactForce(model, data, i, f6)
                total[fingers.index(model.geom_bodyid[g])] += f6[0]
    return total


def test_gripper_is_a_registered_tool() -> None:
    assert plugins.tool("gripper") is gripper


def test_gripper_mounts_on_the_iiwa_and_squeezes_with_the_commanded_force() -> None:
    model, data, tool = arm_with_gripper(blocker_width=0.02)
    assert tool.gripper is not None and tool.carries is None
    # the arm's dofs stay the scene's first 7 (the state reader checks it)
    MujocoStateReader(model, data, model.site("tool_tip").id, ARM.n)
    assert model.nu == ARM.n + 2 and model.nv == ARM.n + 2
    subtree = model.body_subtreemass[model.body("gripper/base").id]
    print(f"gripper mass {subtree:.3f} kg")
    assert 0.6 <= subtree <= 0.9
    assert_holds_by_contact_only(model)
    # the tool point is the grasp centre, between the pads
    data.qpos[: ARM.n] = ARM.home
    mujoco.mj_forward(model, data)
    pads = np.array([data.geom_xpos[model.geom(p).id] for p in tool.gripper.pads])
    centre = data.site_xpos[model.site("tool_tip").id]
    assert np.linalg.norm(pads.mean(axis=0) - centre) < 1e-9

    grip = Gripper(model, data, tool.gripper)
    assert grip.default_force == pytest.approx(20.0)
    data.qvel[:] = 0.0
    grip.open()
    held_step(model, data, 400)
    assert grip.width() == pytest.approx(2 * tool.gripper.open_position, abs=1e-4)
    for force in (20.0, 45.0):
        grip.close(force)
        held_step(model, data, 600)
        assert grip.closed_on_object()
        assert grip.width() == pytest.approx(0.02, abs=2e-4)  # stopped on the 20 mm blocker
        squeeze = pad_normal_forces(model, data, grip)
        print(
            f"commanded {force} N: pad normal forces {squeeze} N, actuators {grip.finger_forces()}"
        )
        assert squeeze == pytest.approx([force, force], rel=0.1)
        assert grip.finger_forces() == pytest.approx([force, force], rel=1e-6)
        grip.open()
        held_step(model, data, 400)
        assert not grip.closed_on_object()
    with pytest.raises(ValueError, match="grasp force"):
        grip.close(GRIPPER_MAX_FORCE + 1)
    with pytest.raises(ValueError, match="grasp force"):
        grip.close(0.0)


def test_fingers_close_fully_on_nothing() -> None:
    model, data, tool = arm_with_gripper()
    assert tool.gripper is not None
    grip = Gripper(model, data, tool.gripper)
    data.qpos[: ARM.n] = ARM.home
    grip.close()
    held_step(model, data, 600)
    assert grip.width() == pytest.approx(0.0, abs=1e-4)
    assert not grip.closed_on_object()  # closed, but on nothing


def test_pinocchio_with_the_lumped_gripper_equals_mujoco() -> None:
    """With the gripper's bodies lumped onto link 7 (fingers at rest, at several openings), M,
    the bias forces and the tool point's Jacobian and pose agree to 1e-8; without the lumped
    inertia they are off by the gripper's 0.7 kg."""
    model, data, tool = arm_with_gripper()
    assert tool.gripper is not None
    site = model.site("tool_tip").id
    fingers = [model.jnt_qposadr[model.joint(j).id] for j in tool.gripper.joints]
    nv = model.nv
    full = np.zeros((nv, nv))
    jacp, jacr = np.zeros((3, nv)), np.zeros((3, nv))
    rng = np.random.default_rng(3)
    worst_bare = {"mass": 0.0, "bias": 0.0}
    for opening in (0.0, 0.013, tool.gripper.open_position):
        data.qpos[fingers] = opening
        mujoco.mj_forward(model, data)
        inertia = tool_inertia(model, data, IIWA14.mount_body)
        assert inertia.mass == pytest.approx(0.7)
        robot = RobotModel(IIWA14, tool_offset=tool.length, tool_inertia=inertia)
        bare = RobotModel(IIWA14, tool_offset=tool.length)
        for _ in range(30):
            q = rng.uniform(-0.95, 0.95, ARM.n) * ARM.position_upper
            dq = rng.uniform(-1, 1, ARM.n) * ARM.velocity_limits
            data.qpos[: ARM.n], data.qvel[: ARM.n] = q, dq
            data.qvel[ARM.n :] = 0.0
            mujoco.mj_forward(model, data)
            mujoco.mj_fullM(model, data, full)
            mujoco.mj_jacSite(model, data, jacp, jacr, site)
            state = robot.state(q, dq)
            assert np.abs(state.mass - full[: ARM.n, : ARM.n]).max() <= TOL
            assert np.abs(state.bias - data.qfrc_bias[: ARM.n]).max() <= TOL
            assert np.abs(state.jac - np.vstack([jacp, jacr])[:, : ARM.n]).max() <= TOL
            assert np.abs(state.position - data.site_xpos[site]).max() <= TOL
            without = bare.state(q, dq)
            worst_bare["mass"] = max(
                worst_bare["mass"], np.abs(without.mass - full[: ARM.n, : ARM.n]).max()
            )
            worst_bare["bias"] = max(
                worst_bare["bias"], np.abs(without.bias - data.qfrc_bias[: ARM.n]).max()
            )
    print(
        f"without the gripper's inertia: max |dM| {worst_bare['mass']:.3g} kg m^2, "
        f"max |d bias| {worst_bare['bias']:.3g} Nm"
    )
    assert worst_bare["mass"] > 1e-2 and worst_bare["bias"] > 1.0


def test_lumped_inertia_is_zero_without_tool_bodies() -> None:
    model = mujoco.MjModel.from_xml_path(str(IIWA14.mjcf))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert tool_inertia(model, data, IIWA14.mount_body).mass == 0.0
    zero = RobotModel(IIWA14, tool_inertia=pin.Inertia.Zero()).state(ARM.home, np.zeros(ARM.n))
    plain = RobotModel(IIWA14).state(ARM.home, np.zeros(ARM.n))
    assert np.array_equal(zero.mass, plain.mass) and np.array_equal(zero.bias, plain.bias)


def gripper_holding_a_peg() -> tuple[mujoco.MjModel, mujoco.MjData, MountedTool, int]:
    """The gripper alone, its base fixed in the world pointing down (as above a hole), with the
    scene's physics options (those of iiwa14.xml, the arm removed) and a free peg between its
    open fingers, the pads' centre `GRASP_BELOW_TOP` below the peg's top."""
    spec = mujoco.MjSpec.from_file(str(IIWA14.mjcf))
    spec.delete(spec.body("base"))  # the arm and its actuators: keeps the test about the fingers
    mount = spec.worldbody.add_body()
    mount.name = "mount"
    mount.pos = [0, 0, 0.5]
    mount.quat = [0, 1, 0, 0]  # the flange's z axis points down
    flange = mount.add_frame()
    flange.pos = ARM.flange_pos  # where the iiwa's flange is on its link 7
    tool = gripper(flange, None, None, "arm")  # type: ignore[arg-type]
    peg = spec.worldbody.add_body()
    peg.name = "peg"
    top = 0.5 - ARM.flange_pos[2] - tool.length + GRASP_BELOW_TOP
    peg.pos = [0, 0, top - PEG_LENGTH]  # the frame at the tip, z up along the axis
    peg.add_freejoint()
    r, length, m = PEG_RADIUS, PEG_LENGTH, PEG_MASS
    peg.mass = m
    peg.ipos = [0, 0, length / 2]
    peg.inertia = [m * (3 * r * r + length * length) / 12] * 2 + [m * r * r / 2]
    peg.explicitinertial = True
    g = peg.add_geom()
    g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
    g.size = [r, length / 2, 0]
    g.pos = [0, 0, length / 2]
    g.mass = 0
    contact.apply(g)
    model = spec.compile()
    return model, mujoco.MjData(model), tool, model.body("peg").id


def assert_holds_by_contact_only(model: mujoco.MjModel) -> None:
    """No weld and no constraint on anything but the fingers: the one equality is the
    linkage coupling the two finger joints to each other (a parallel gripper's rack and
    pinion); a grasped object is held by the pads' contacts alone."""
    assert model.neq == 1
    assert model.eq_type[0] == mujoco.mjtEq.mjEQ_JOINT
    joints = {model.joint(int(model.eq_obj1id[0])).name, model.joint(int(model.eq_obj2id[0])).name}
    assert joints == {"gripper/left", "gripper/right"}


@pytest.mark.parametrize("lateral_axis", [0, 1])
def test_grasped_peg_does_not_slip_under_the_largest_insertion_force(lateral_axis: int) -> None:
    """Closed with the default 20 N, the peg moves < 1 mm relative to the pads over 5 s of 10 N
    along its axis into the hand (a hole's reaction to the largest learnable force) plus 2 N
    sideways (across the pads, x, or along the closing axis, y)."""
    model, data, tool, peg = gripper_holding_a_peg()
    assert tool.gripper is not None
    assert_holds_by_contact_only(model)
    grip = Gripper(model, data, tool.gripper)
    data.qpos[grip.qpos] = tool.gripper.open_position
    grip.open()
    mujoco.mj_forward(model, data)
    left, right = (model.geom(p).id for p in (tool.gripper.pads[0], tool.gripper.pads[-1]))
    mount = model.body("mount").id

    def in_pads() -> np.ndarray:
        """The peg's centre of mass relative to the pads' midpoint, in the gripper's axes (m)."""
        midpoint = (data.geom_xpos[left] + data.geom_xpos[right]) / 2
        return data.xmat[mount].reshape(3, 3).T @ (data.xipos[peg] - midpoint)

    grip.close()
    data.xfrc_applied[peg, 2] = PEG_MASS * 9.81  # the peg floats until the fingers hold it
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert grip.closed_on_object()
    data.xfrc_applied[peg] = 0.0
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert grip.closed_on_object()
    start = in_pads()
    quat0 = data.xquat[peg].copy()
    data.xfrc_applied[peg, 2] = 10.0  # world up = along the peg into the hand
    data.xfrc_applied[peg, lateral_axis] += 2.0
    worst = 0.0
    for _ in range(5000):
        mujoco.mj_step(model, data)
        worst = max(worst, float(np.linalg.norm(in_pads() - start)))
    turn = np.zeros(3)
    mujoco.mju_subQuat(turn, data.xquat[peg], quat0)
    print(
        f"lateral axis {'xy'[lateral_axis]}: worst slip {worst * 1e3:.3f} mm, "
        f"final {np.round((in_pads() - start) * 1e3, 4)} mm, turned "
        f"{np.rad2deg(np.linalg.norm(turn)):.4f} deg"
    )
    assert worst < 1e-3
    assert np.linalg.norm(turn) < np.deg2rad(1.0)
    assert grip.closed_on_object()
