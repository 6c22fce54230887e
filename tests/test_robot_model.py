"""A robot is its model (issue 29, point 1): the arm's joints, limits and home are read from the
robot's MJCF file, and a robot of another joint count, added as its model file and one
registration, runs a task."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import ROOT

from skilang.compiler import compile_file
from skilang.plugins import ROBOT_PLUGINS
from skilang.runtime.control_adapter import make_controller
from skilang.runtime.episode import controller_model, run_episode
from skilang.runtime.robot import IIWA14, RobotDescription, RobotModel, RobotModelError, read_arm
from skilang.runtime.scene import build_scene
from skilang.runtime.world import sample_world

IIWA_XML = (ROOT / "runtime" / "assets" / "iiwa14.xml").read_text()
#: the spiral that finds the hole (docs/runtime.md's measurements: 50 of 50 on the iiwa 14)
SEARCH = {
    "peg_insertion.force": -3.0,
    "peg_insertion.radius": 0.012,
    "peg_insertion.path_velocity": 0.03,
}


def _first(values: str, n: int) -> str:
    return " ".join(values.split()[:n])


def six_joint_iiwa(folder: Path) -> RobotDescription:
    """The iiwa 14 with its wrist's last joint welded: a 6-joint arm, as its own MJCF file."""
    text = re.sub(r'\s*<joint name="joint7"[^>]*/>', "", IIWA_XML)
    text = re.sub(r'\s*<motor class="iiwa" name="joint7"[^>]*/>', "", text)
    for name in ("velocity_limits", "home"):
        text = re.sub(
            rf'(<numeric name="{name}" data=")([^"]*)"',
            lambda m: f'{m.group(1)}{_first(m.group(2), 6)}"',
            text,
        )
    path = folder / "iiwa6.xml"
    path.write_text(text.replace('<mujoco model="iiwa14">', '<mujoco model="iiwa6">'))
    return RobotDescription("iiwa6", path, "flange", "link7")


def six_joint_task(folder: Path) -> Path:
    """tasks/peg_in_hole.sk on the 6-joint arm: its starts without the 7th joint (0 or small in
    every one of them; the search needs no rotation about the tool's axis)."""
    text = (ROOT / "tasks" / "peg_in_hole.sk").read_text().replace('"iiwa14"', '"iiwa6"')
    text = re.sub(
        r"(joints \()([^)]*)(\) rad)",
        lambda m: m.group(1) + ", ".join(v.strip() for v in m.group(2).split(",")[:6]) + m.group(3),
        text,
    )
    path = folder / "peg6.sk"
    path.write_text(text)
    return path


def test_the_iiwa_s_arm_is_read_from_its_model_file() -> None:
    """REFERENCE section 3's iiwa 14 R820, as runtime/assets/iiwa14.xml carries it."""
    arm = IIWA14.arm
    assert arm.joints == tuple(f"joint{i}" for i in range(1, 8)) and arm.n == 7
    degrees = np.deg2rad([170, 120, 170, 120, 170, 120, 175])
    assert arm.position_upper == pytest.approx(degrees, abs=1e-5)
    assert arm.position_lower == pytest.approx(-degrees, abs=1e-5)
    assert arm.velocity_limits == pytest.approx(np.deg2rad([85, 85, 100, 75, 130, 135, 135]))
    assert arm.torque_limits == pytest.approx([320, 320, 176, 176, 110, 40, 40])
    assert arm.home == pytest.approx([0, np.pi / 4, 0, -np.pi / 2, 0, np.pi / 4, 0], abs=1e-5)
    assert arm.flange_pos == pytest.approx([0, 0, 0.045]) and arm.flange_quat == pytest.approx(
        [1, 0, 0, 0]
    )


def test_a_robot_of_another_joint_count_runs_the_peg_task(tmp_path: Path) -> None:
    """Six joints, registered as one entry: the scene, the controller (its QP, limits and
    posture task), the state and the trace are sized by it, and the spiral search inserts."""
    robot = six_joint_iiwa(tmp_path)
    assert robot.arm.n == 6 and robot.arm.torque_limits == pytest.approx(
        [320, 320, 176, 176, 110, 40]
    )
    with ROBOT_PLUGINS.registered_as("iiwa6", robot):
        compiled = compile_file(str(six_joint_task(tmp_path)))
        assert compiled.task is not None and compiled.tree is not None, compiled.diagnostics
        successes = 0
        for index in range(3):
            world = sample_world(compiled.task, 0, index, "known")
            scene = build_scene(compiled.task, world)
            assert scene.robot is robot and scene.model.nu == 6
            model = controller_model(scene)
            assert model.arm.n == 6 and make_controller(model, scene).controller.n == 6
            result = run_episode(compiled.task, compiled.tree, world, make_controller, SEARCH, 18.0)
            assert result.trace.q.shape[1] == result.trace.tau.shape[1] == 6
            assert np.all(np.abs(result.trace.tau) <= robot.arm.torque_limits + 1e-9)
            successes += result.success
        assert successes == 3


def _broken(tmp_path: Path, old: str, new: str) -> Path:
    assert old in IIWA_XML
    path = tmp_path / "broken.xml"
    path.write_text(IIWA_XML.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "why"),
    [
        ('<numeric name="home"', '<numeric name="rest"', 'no <custom><numeric name="home">'),
        ('data="0 0.785398 0 -1.5708 0 0.785398 0"', 'data="0 0 0"', "needs 7 finite values"),
        ('data="0 0.785398 0 -1.5708 0 0.785398 0"', 'data="3 0 0 0 0 0 0"', "outside the joints"),
        ('<joint name="joint4" range="-2.0944 2.0944"/>', '<joint name="joint4"/>', "no range"),
        (
            '<joint name="joint4" range="-2.0944 2.0944"/>',
            '<joint name="joint4" type="slide" range="-0.1 0.1"/>',
            "must be a hinge",
        ),
        ('ctrlrange="-176 176"/>', 'ctrlrange="-100 176"/>', "symmetric ctrlrange"),
        (
            '<motor class="iiwa" name="joint1" joint="joint1" ctrlrange="-320 320"/>',
            "",
            "must be the motor that drives it",
        ),
        ('<site name="flange"', '<site name="tcp"', "no "),
    ],
)
def test_a_model_the_runtime_cannot_drive_is_refused_with_the_reason(
    tmp_path: Path, old: str, new: str, why: str
) -> None:
    path = _broken(tmp_path, old, new)
    with pytest.raises(RobotModelError, match=re.escape(why)) as info:
        read_arm(path, "flange", "link7")
    assert str(path) in str(info.value)


def test_no_constant_of_one_robot_is_left_in_the_runtime() -> None:
    """The acceptance's grep: no joint count, and no iiwa limit, as a module constant."""
    found = subprocess.run(
        ["grep", "-rnE", r"\bNQ\b|TORQUE_LIMITS|VELOCITY_LIMITS|POSITION_LIMITS|FLANGE_Z",
         "--include=*.py", "runtime", "stdlib_skills"],
        cwd=ROOT, capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert found.stdout == "", found.stdout


def test_the_fr3_is_its_model_file() -> None:
    """The Franka Research 3 (runtime/assets/fr3, from franky-sim's Menagerie model): its
    torque limits, the datasheet's velocity limits, and the flange pointing down at home in
    skilang's flange convention (the iiwa's: x backwards), joint 7 at the middle of its range."""
    from skilang.runtime import plugins
    from skilang.runtime.robot import FR3

    assert plugins.robot("fr3") is FR3
    arm = FR3.arm
    assert arm.n == 7 and arm.torque_limits == pytest.approx([87] * 4 + [12] * 3)
    assert arm.velocity_limits == pytest.approx([2.62] * 4 + [5.26, 4.18, 5.26])
    assert arm.friction == pytest.approx(np.zeros(7))  # compensated by the robot itself
    state = RobotModel(FR3).state(arm.home, np.zeros(7))
    assert state.rotation == pytest.approx(np.diag([-1.0, 1.0, -1.0]), abs=1e-3)
    assert arm.home[6] == pytest.approx(0.5 * (arm.position_lower[6] + arm.position_upper[6]))


def test_the_fr3_inserts_the_peg_from_its_home(tmp_path: Path) -> None:
    """tasks/peg_in_hole.sk with `Robot { model "fr3" }`, every start the FR3's home: the
    hand-picked spiral inserts in each of 3 randomised worlds."""
    text = (ROOT / "tasks" / "peg_in_hole.sk").read_text().replace('"iiwa14"', '"fr3"')
    text = re.sub(r"joints \([^)]*\) rad", "joints (0, 0, 0, -1.57, 0, 1.57, 0) rad", text)
    task = tmp_path / "peg_fr3.sk"
    task.write_text(text)
    compiled = compile_file(str(task))
    assert compiled.task is not None and compiled.tree is not None
    for index in range(3):
        world = sample_world(compiled.task, 0, index, "known")
        result = run_episode(compiled.task, compiled.tree, world, make_controller, SEARCH, 18.0)
        assert result.success, result.message
        assert result.peaks.max_N < 150.0
