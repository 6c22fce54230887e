"""Say why a task cannot work before simulating (issue 28, point 4): every pose a plan step may
target is checked for the arm's reach, the tool down, within the joint limits, from the start
configurations and at the extremes of the randomisation (E626, W110). The kinematics the
checker declares as data (skilang/kinematics.py) are checked here against the robot's MJCF,
the runtime's tools and controller and the standard skills, so that the two cannot drift.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from skilang import kinematics
from skilang.check import reach
from skilang.diagnostics import Diagnostic
from skilang.frontend import check_file
from skilang.kinematics import IIWA14_REACH, TOOL_DOWN, SerialChain
from skilang.plugins import (
    ROBOT_PLUGINS,
    ROBOT_REACH_PLUGINS,
    TOOL_PLUGINS,
    TOOL_POINT_PLUGINS,
    PluginFamily,
)

ROOT = Path(__file__).resolve().parent.parent
PEG_TASK = ROOT / "tasks" / "peg_in_hole.sk"
#: the paper's peg task with its hole box 0.80 m from the robot's base (issue 28)
FAR = "pose (0.80, 0.0, 0.30) m"
#: the peg task's learning starts
STARTS = [
    (0, 0.2652, 0, -1.5307, 0, 1.3456, 0),
    (0.1674, 0.2068, 0.1093, -1.6832, -0.0236, 1.2528, 0.0817),
    (-0.1674, 0.2068, -0.1093, -1.6832, 0.0236, 1.2528, -0.0817),
]


def far_task(tmp_path: Path, box: str = FAR) -> Path:
    text = PEG_TASK.read_text()
    assert "pose (0.55, 0.0, 0.30) m" in text
    path = tmp_path / "far.sk"
    path.write_text(text.replace("pose (0.55, 0.0, 0.30) m", box))
    return path


def codes(found: list[Diagnostic]) -> list[tuple[str, int, int]]:
    return [(d.code, d.line, d.column) for d in found]


def _line_of(path: Path, text: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if text in line)


# ---- the task that cannot work --------------------------------------------------------------


def test_a_hole_box_0_80_m_away_is_e626_at_its_approach_pose(tmp_path: Path) -> None:
    path = far_task(tmp_path)
    result = check_file(str(path))
    line = _line_of(path, "above_box: Pose")
    assert codes(result.diagnostics) == [("E626", line, 5)] and not result.ok
    (d,) = result.diagnostics
    assert d.message == (
        "pose 'above_box' is 11.3 mm beyond the reach of iiwa14 (tool down, within its joint "
        "limits)"
    )
    assert "the tool point would be at (0.8, 0, 0.4) m" in d.notes[0]
    assert "the tool 'peg' puts it 60 mm beyond the flange" in d.notes[0]
    assert "(home, start2, start3, start4, start5, u1 and 9 more)" in d.notes[0]
    assert (
        d.notes[1]
        == f"'above_box' is placed relative to 'box' (line {line - 6}): move either closer"
    )


def test_skilang_check_reports_it_with_the_source_line(tmp_path: Path) -> None:
    path = far_task(tmp_path)
    r = subprocess.run(
        [sys.executable, "-m", "skilang", "check", str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, r.stderr
    line = _line_of(path, "above_box: Pose")
    assert f"{path}:{line}:5: error[E626]: pose 'above_box' is 11.3 mm beyond" in r.stderr
    assert "above_box: Pose { relative_to box, offset (0, 0, 0.10) m }" in r.stderr
    assert "^^^^^^^^^" in r.stderr


def test_a_box_the_randomisation_can_push_out_of_reach_is_w110_at_the_pose(
    tmp_path: Path,
) -> None:
    """0.785 m is within reach (8.1 mm inside), the +8 mm clip is 4.6 mm beyond it."""
    path = far_task(tmp_path, "pose (0.785, 0.0, 0.30) m")
    result = check_file(str(path))
    line = _line_of(path, "above_box: Pose")
    assert codes(result.diagnostics) == [("W110", line, 5)] and result.ok
    (d,) = result.diagnostics
    assert d.message.startswith("the randomisation can put pose 'above_box' 4.6")
    assert d.message.endswith("beyond the reach of iiwa14 (tool down, within its joint limits)")
    x, y = _line_of(path, "box.pose.x +="), _line_of(path, "box.pose.y +=")
    assert d.notes[0] == f"with the randomisation of box.pose.x (line {x}), box.pose.y (line {y})"
    assert "the tool point would be at (0.793, " in d.notes[1]


def test_an_unclipped_normal_is_counted_at_three_standard_deviations(tmp_path: Path) -> None:
    text = far_task(tmp_path, "pose (0.78, 0.0, 0.30) m").read_text()
    path = tmp_path / "sigma.sk"
    # 3 sigma of 5 mm: 0.795 m, out of reach; 1 sigma of the clip (2 mm) would not be
    path.write_text(text.replace("normal(0, 8) mm clip 8 mm", "normal(0, 5) mm", 1))
    (d,) = check_file(str(path)).diagnostics
    assert d.code == "W110" and "mean +- 3 standard deviations" in " ".join(d.notes)


def test_every_shipped_task_reaches_its_poses() -> None:
    for path in sorted((ROOT / "tasks").glob("*.sk")):
        found = [d.code for d in check_file(str(path)).diagnostics]
        assert "E626" not in found and "W110" not in found, (path, found)


def test_a_pose_no_fact_or_goal_names_is_not_a_step_target(tmp_path: Path) -> None:
    text = PEG_TASK.read_text().replace(
        "    at(arm, home)\n", "    spare: Pose { position (2, 0, 0.3) m }\n    at(arm, home)\n"
    )
    path = tmp_path / "spare.sk"
    path.write_text(text)
    assert [d.code for d in check_file(str(path)).diagnostics] == ["W102"]  # unused, not E626
    named = text.replace(
        "approach_of(above_box, box)", "approach_of(above_box, box)\n    approach_of(spare, box)"
    )
    path.write_text(named)
    found = check_file(str(path)).diagnostics
    assert [d.code for d in found] == ["E626"] and "'spare' is 1.184 m beyond" in found[0].message


def test_without_start_joints_the_robot_s_own_seed_is_used(tmp_path: Path) -> None:
    text = far_task(tmp_path).read_text().replace("start home, ", "")
    start = text.index("    arm.start from known")
    end = text.index("\n", text.index("unknown", start)) + 1
    path = tmp_path / "no_starts.sk"
    path.write_text(text[:start] + text[end:])
    (d,) = [d for d in check_file(str(path)).diagnostics if d.code == "E626"]
    assert "11.3 mm" in d.message
    assert "solved from the iiwa14's own start (no start configuration has joints)" in d.notes[0]


# ---- what the plug-ins answer --------------------------------------------------------------


def test_the_reach_is_the_shell_the_iiwa_s_spherical_wrist_can_reach() -> None:
    """With the tool down, the wrist centre (on joint 6's axis, 0.081 + 0.045 m above the
    flange, itself the tool's length above the tool point) is fixed by the target, and its
    distance from the shoulder (joint 2, 0.36 m high) is set by joint 4 alone: from the folded
    0.428 m (|q4| at its limit less the 0.05 rad margin) to the stretched 0.82 m. Where that
    binds, the solver's answer is the distance to that shell, within 0.1 % (the orientation's
    weight lets the tool tilt by microradians towards a target out of reach)."""
    q4 = 2.0944 - 0.05
    inner = math.sqrt(0.42**2 + 0.4**2 + 2 * 0.42 * 0.4 * math.cos(q4))
    tool = 0.06
    targets = [(0.80, 0.0, 0.40), (0.0, 0.85, 0.30), (0.60, -0.55, 0.45), (0.2, 0.0, 0.2)]
    got = IIWA14_REACH(targets, STARTS, tool)
    for (x, y, z), d in zip(targets, got, strict=True):
        wrist = math.dist((x, y, z + tool + 0.045 + 0.081), (0.0, 0.0, 0.36))
        shell = max(0.0, wrist - 0.82, inner - wrist)
        assert d == pytest.approx(shell, rel=1e-3, abs=1e-6), ((x, y, z), d, shell)
    assert got[0] == pytest.approx(0.01131, abs=1e-5)


def test_a_reachable_pose_is_reached_and_a_start_at_a_singularity_converges() -> None:
    rng = np.random.default_rng(3)
    targets = [tuple(p) for p in rng.uniform((0.4, -0.3, 0.15), (0.65, 0.3, 0.5), (40, 3))]
    assert max(IIWA14_REACH(targets, STARTS, 0.06)) < 1e-6
    # straight up (every axis but 2, 4 and 6 along z): the tool points up, half a turn away
    assert max(IIWA14_REACH(targets[:10], [(0.0,) * 7], 0.1)) < 1e-6
    assert max(IIWA14_REACH(targets[:10], [], 0.1)) < 1e-6  # the robot's own seed


def test_the_solver_keeps_the_joint_limits() -> None:
    low, high = IIWA14_REACH.limits()
    # a joint range cut to nothing but home's: the arm can only reach home's tool point
    home = IIWA14_REACH.seeds[0]
    pinned = SerialChain(
        "pinned",
        tuple(
            kinematics.Joint(j.name, j.origin, j.rotation, q - 0.05 - 1e-9, q + 0.05 + 1e-9)
            for j, q in zip(IIWA14_REACH.joints, home, strict=True)
        ),
        IIWA14_REACH.flange,
        0.05,
        (home,),
    )
    at, _ = IIWA14_REACH.tool_pose(home, 0.06)
    moved = (at[0] + 0.05, at[1], at[2])
    assert pinned([tuple(at), moved], [home], 0.06) == pytest.approx([0.0, 0.05], abs=1e-7)
    assert (low < high).all()


def test_reach_is_fast_and_gives_one_answer_per_target() -> None:
    rng = np.random.default_rng(0)
    targets = [tuple(p) for p in rng.uniform((-1, -1, 0), (1, 1, 1), (100, 3))]
    began = time.perf_counter()
    got = IIWA14_REACH(targets, STARTS * 5, 0.06)
    assert time.perf_counter() - began < 2.0  # 1500 solves; ~0.1 s alone on one core
    assert len(got) == 100 and all(d >= 0 and math.isfinite(d) for d in got)
    assert IIWA14_REACH([], STARTS, 0.06) == []
    assert IIWA14_REACH([(0.5, 0, 0.4)], [(0.0, 0.0)], 0.06)[0] < 1e-6  # wrong length: seed


# ---- the declared data is the runtime's ---------------------------------------------------------


@pytest.mark.parametrize("name", ["iiwa14", "fr3"])
def test_a_robot_s_chain_is_its_mjcf_and_its_controller_s(name: str) -> None:
    from skilang.runtime import plugins
    from skilang.runtime.control.controller import ControllerConfig

    assert set(ROBOT_REACH_PLUGINS.names()) == set(ROBOT_PLUGINS.names()) == {"fr3", "iiwa14"}
    chain = ROBOT_REACH_PLUGINS.load(name)
    assert isinstance(chain, SerialChain)
    robot = plugins.robot(name)
    model = mujoco.MjModel.from_xml_path(str(robot.mjcf))
    data = mujoco.MjData(model)
    flange = model.site(robot.flange_site).id
    arm = robot.arm
    assert len(chain.joints) == arm.n
    for i, j in enumerate(chain.joints):
        assert model.joint(i).name == j.name
        assert (j.lower, j.upper) == pytest.approx(tuple(model.jnt_range[i]), abs=1e-12)
    assert chain.margin == ControllerConfig().position_margin
    assert chain.seeds[0] == pytest.approx(tuple(arm.home))
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(arm.position_lower, arm.position_upper)
        data.qpos[: arm.n] = q
        mujoco.mj_kinematics(model, data)
        p, r = chain.tool_pose(q, 0.07)
        frame = data.site_xmat[flange].reshape(3, 3)
        assert p == pytest.approx(data.site_xpos[flange] + frame @ [0, 0, 0.07], abs=1e-12)
        assert r == pytest.approx(frame, abs=1e-12)


def test_the_tool_points_are_the_runtime_s_tools(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The checker's tool point (a tool's length, a held peg's) is where the runtime's scene
    puts the tool tip, for every tool, with and without a held peg."""
    from skilang.runtime.scene import build_scene
    from skilang.runtime.world import nominal_world

    assert set(TOOL_POINT_PLUGINS.names()) == set(TOOL_PLUGINS.names())
    seen: list[float] = []
    checked = reach._check_arm

    def spy(ctx: reach.World, arm: reach._Arm, targets: list[reach._Target]) -> None:
        seen.append(arm.tool_offset)
        checked(ctx, arm, targets)

    monkeypatch.setattr(reach, "_check_arm", spy)
    for tool in TOOL_POINT_PLUGINS.names():
        for length in ("60 mm", "85 mm", None):
            text = PEG_TASK.read_text().replace('tool "peg"', f'tool "{tool}"')
            if length is None:
                text = (
                    text.replace("    holding(arm, peg)\n", "")
                    .replace("goal inserted(peg, box)", "goal at(arm, above_box)")
                    .replace("peg: Peg {", "peg: Peg { pose (0.4, -0.3, 0) m,")
                )
            else:
                text = text.replace("length 60 mm", f"length {length}")
            path = tmp_path / "tool.sk"
            path.write_text(text)
            seen.clear()
            result = check_file(str(path))
            assert result.task is not None, [d.message for d in result.diagnostics]
            scene = build_scene(result.task, nominal_world(result.task))
            assert seen == [pytest.approx(scene.tool_offset, abs=1e-12)], (tool, length)


def test_the_tool_orientation_and_the_tolerance_are_the_standard_skills_() -> None:
    from skilang.stdlib import common

    assert np.asarray(TOOL_DOWN) == pytest.approx(common.TOOL_DOWN)
    assert reach.REACH_TOLERANCE == common.POSITION_TOLERANCE


# ---- plug-ins that cannot answer -------------------------------------------------------------


def test_a_reach_that_fails_or_cannot_load_is_e313_at_the_arm(tmp_path: Path) -> None:
    path = far_task(tmp_path)
    arm = _line_of(path, "arm: Arm")
    lenient: PluginFamily[object] = PluginFamily(ROBOT_REACH_PLUGINS.group, "reach", "any")

    def broken(*args: object) -> list[float]:
        raise RuntimeError("no solution")

    with ROBOT_REACH_PLUGINS.registered_as("iiwa14", broken):
        found = check_file(str(path)).diagnostics
    assert codes(found) == [("E313", arm, 5)]
    assert "its reach failed: RuntimeError: no solution" in found[0].message
    with ROBOT_REACH_PLUGINS.registered_as("iiwa14", lambda *a: ["far"]):
        found = check_file(str(path)).diagnostics
    assert codes(found) == [("E313", arm, 5)] and "answered ['far']" in found[0].message
    with lenient.registered_as("iiwa14", 42):
        found = check_file(str(path)).diagnostics
    assert codes(found) == [("E313", arm, 5)]
    assert "the robot reach 'iiwa14' cannot be loaded" in found[0].message
    # a robot or a tool without declared data is not checked
    with TOOL_PLUGINS.registered_as("wand", lambda *a: None):
        (tmp_path / "wand.sk").write_text(path.read_text().replace('tool "peg"', 'tool "wand"'))
        assert check_file(str(tmp_path / "wand.sk")).diagnostics == []
    with ROBOT_PLUGINS.registered_as("toy", object()):
        (tmp_path / "toy.sk").write_text(path.read_text().replace('"iiwa14"', '"toy"'))
        assert check_file(str(tmp_path / "toy.sk")).diagnostics == []


def test_checking_the_reach_loads_no_runtime(tmp_path: Path) -> None:
    path = far_task(tmp_path)
    code = (
        "import sys\nfrom skilang.frontend import check_file\n"
        f"assert [d.code for d in check_file({str(path)!r}).diagnostics] == ['E626']\n"
        "bad = [m for m in sys.modules if m.startswith(('skilang.runtime', 'mujoco', "
        "'pinocchio'))]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120)
