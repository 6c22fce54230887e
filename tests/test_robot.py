"""The controller's model is the simulated one: pinocchio and MuJoCo load the same MJCF and
agree on the dynamics, and the state the episode loop reads from MuJoCo equals pinocchio's."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from skilang.compiler import compile_file
from skilang.runtime.episode import controller_model
from skilang.runtime.mujoco_state import MujocoStateReader
from skilang.runtime.robot import IIWA14, RobotModel
from skilang.runtime.scene import build_scene
from skilang.runtime.world import sample_world

#: the iiwa 14's arm as its model file describes it
ARM = IIWA14.arm

ROOT = Path(__file__).resolve().parent.parent
TOL = 1e-8


def random_states(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    return [
        (
            rng.uniform(-0.95, 0.95, ARM.n) * ARM.position_upper,
            rng.uniform(-1, 1, ARM.n) * ARM.velocity_limits,
        )
        for _ in range(n)
    ]


def test_mjcf_carries_the_iiwa_limits() -> None:
    model = mujoco.MjModel.from_xml_path(str(IIWA14.mjcf))
    assert model.nu == ARM.n and model.nq == ARM.n
    assert model.jnt_range[:, 1] == pytest.approx(ARM.position_upper)
    assert model.actuator_ctrlrange[:, 1] == pytest.approx(ARM.torque_limits)
    assert all(model.actuator_gainprm[i, 0] == 1.0 for i in range(ARM.n))  # torque motors


def test_pinocchio_dynamics_equal_mujoco() -> None:
    """M, the flange Jacobian and the bias forces agree to 1e-8 on 200 random states."""
    model = mujoco.MjModel.from_xml_path(str(IIWA14.mjcf))
    data = mujoco.MjData(model)
    robot = RobotModel(IIWA14)
    site = model.site("flange").id
    full = np.zeros((ARM.n, ARM.n))
    jacp, jacr = np.zeros((3, ARM.n)), np.zeros((3, ARM.n))
    for q, dq in random_states(np.random.default_rng(0), 200):
        data.qpos[:], data.qvel[:] = q, dq
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        mujoco.mj_jacSite(model, data, jacp, jacr, site)
        state = robot.state(q, dq)
        assert np.abs(state.mass - full).max() <= TOL
        assert np.abs(state.jac - np.vstack([jacp, jacr])).max() <= TOL
        assert np.abs(state.bias - data.qfrc_bias).max() <= TOL
        assert np.abs(state.position - data.site_xpos[site]).max() <= TOL
        assert np.abs(state.rotation - data.site_xmat[site].reshape(3, 3)).max() <= TOL


@pytest.mark.parametrize("task", ["peg_in_hole", "push", "pick_and_insert", "peg_sorting"])
def test_state_read_from_mujoco_equals_pinocchio(task: str) -> None:
    """In a task's scene (tool tip offset, a gripper's bodies, free objects after the arm's
    and fingers' dofs) the state the loop reads between mj_step1 and mj_step2 is the state
    pinocchio computes for the same (q, dq) with the model the episode gives the controller
    (the gripper's mass and inertia lumped onto link 7; fingers at rest)."""
    compiled = compile_file(str(ROOT / "tasks" / f"{task}.sk"))
    assert compiled.task is not None
    world = sample_world(compiled.task, 0, 0)
    scene = build_scene(compiled.task, world)
    model, data = scene.model, scene.data
    reader = MujocoStateReader(model, data, scene.tool_site, ARM.n, jacobian_derivative=True)
    mujoco.mj_forward(model, data)
    robot = controller_model(scene)
    assert scene.tool_offset > 0.0
    for q, dq in random_states(np.random.default_rng(1), 50):
        data.qpos[: ARM.n], data.qvel[: ARM.n] = q, dq
        data.qvel[ARM.n :] = 0.0  # the fingers and the objects at rest
        mujoco.mj_step1(model, data)
        got, want = reader.read(), robot.state(q, dq)
        for name in ("q", "dq", "position", "rotation", "jac", "mass", "bias", "djac_dq"):
            assert np.abs(getattr(got, name) - getattr(want, name)).max() <= TOL, name
    if scene.gripper is not None:  # leaving the gripper out of pinocchio's model is wrong
        bare = RobotModel(IIWA14, tool_offset=scene.tool_offset).state(ARM.home, np.zeros(ARM.n))
        data.qpos[: ARM.n], data.qvel[:] = ARM.home, 0.0
        mujoco.mj_step1(model, data)
        assert np.abs(reader.read().bias - bare.bias).max() > 1.0  # Nm of gravity
    data.qpos[: ARM.n] = ARM.home
    mujoco.mj_forward(model, data)
    assert reader.read().position == pytest.approx(robot.state(ARM.home, np.zeros(ARM.n)).position)
