"""The gripper skills in real episodes: pick, place, insertion from a grasp (real planner,
MuJoCo, controller)."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
from helpers import PICK_WITH_A_PEG_TOOL, ROOT, SEARCH, skilang

from skilang.compiler import CompileResult, compile_file
from skilang.runtime.control_adapter import make_controller
from skilang.runtime.episode import run_episode
from skilang.runtime.world import sample_world

pytestmark = pytest.mark.slow


def _compiled(path: Path) -> CompileResult:
    compiled = compile_file(str(path))
    assert compiled.ok and compiled.task and compiled.tree, compiled.diagnostics
    return compiled


@pytest.fixture(scope="module")
def pick_and_insert() -> CompileResult:
    return _compiled(ROOT / "tasks" / "pick_and_insert.sk")


def test_a_grasped_peg_does_not_slip_under_the_largest_force(
    pick_and_insert: CompileResult,
) -> None:
    """Pressed down with -10 N (the learnable range's end) while the spiral searches, the peg
    moves less than 1 mm in the fingers: its position in link 7's frame, from the touchdown
    on the box to the release."""
    task, tree = pick_and_insert.task, pick_and_insert.tree
    assert task and tree
    world = sample_world(task, 1, 4)  # a box displaced far enough for a search on its top
    mouth = world.obj("box").position
    assert mouth is not None
    rel: list[np.ndarray] = []

    def on_step(model: mujoco.MjModel, data: mujoco.MjData, n: int) -> None:
        peg, hand = model.body("obj:peg").id, model.body("link7").id
        fingers = data.qpos[7:9]
        tip = data.xpos[peg]
        at_box = tip[2] < mouth[2] + 0.002 and np.hypot(*(tip[:2] - mouth[:2])) < 0.03
        if at_box and fingers.min() > 0.003 and fingers.max() < 0.007:
            r = data.xmat[hand].reshape(3, 3)
            rel.append(r.T @ (data.xpos[peg] - data.xpos[hand]))

    params = {**SEARCH, "peg_insertion.force": -10.0}
    result = run_episode(task, tree, world, make_controller, params, 30.0, on_step=on_step)
    assert result.status in ("success", "timeout"), result.message  # pressed hard, it may stick
    moved = np.linalg.norm(np.array(rel) - rel[0], axis=1)
    print(f"{len(rel)} steps in the hole's reach, peg moved at most {moved.max() * 1000:.3f} mm")
    assert len(rel) > 100 and moved.max() < 0.001


#: helpers' pick-and-place task with a gripper, its tray 0.1 m lower
PICK_PLACE = PICK_WITH_A_PEG_TOOL.replace('tool "peg"', 'tool "gripper"').replace(
    "(0.45, -0.2, 0.3) m", "(0.45, -0.2, 0.2) m"
)


def test_pick_and_place_move_a_peg_between_slots(tmp_path: Path) -> None:
    path = tmp_path / "move.sk"
    path.write_text(PICK_PLACE)
    compiled = _compiled(path)
    task, tree = compiled.task, compiled.tree
    assert task and tree
    assert [n.skill for n in tree.run_nodes()] == ["go_to_linear", "pick", "go_to_linear", "place"]
    result = run_episode(task, tree, sample_world(task, 0, 0), make_controller, {}, 30.0)
    assert result.success, result.message
    final = result.trace.objects["peg"][-1]
    assert final == pytest.approx([0.53, -0.2, 0.2], abs=0.003)


def test_a_pick_that_closes_on_nothing_fails_naming_the_step(tmp_path: Path) -> None:
    # the world model puts the peg in slot a; the simulated peg stands 10 cm away
    path = tmp_path / "moved.sk"
    path.write_text(PICK_PLACE + "randomize {\n    tray.pose.y += uniform(0.1, 0.11) m\n}\n")
    compiled = _compiled(path)
    task, tree = compiled.task, compiled.tree
    assert task and tree
    result = run_episode(task, tree, sample_world(task, 0, 0), make_controller, {}, 30.0)
    assert result.status == "failure"
    assert result.failed_step is not None and "pick" in result.failed_step
    assert "closed on nothing" in result.message


def test_pick_without_a_gripper_fails_with_the_reason(tmp_path: Path) -> None:
    path = tmp_path / "nogripper.sk"
    # the tray 0.1 m further out: slot a is too close to the base for the longer pusher (E626)
    text = PICK_PLACE.replace('tool "gripper"', 'tool "pusher"')
    path.write_text(text.replace("pose (0.45, -0.2, 0.2) m", "pose (0.55, -0.2, 0.2) m"))
    compiled = _compiled(path)
    task, tree = compiled.task, compiled.tree
    assert task and tree
    result = run_episode(task, tree, sample_world(task, 0, 0), make_controller, {}, 30.0)
    assert result.status == "failure" and "cannot grasp" in result.message


def test_peg_sorting_inserts_all_three_pegs_or_names_the_step() -> None:
    compiled = _compiled(ROOT / "tasks" / "peg_sorting.sk")
    task, tree = compiled.task, compiled.tree
    assert task and tree and len(tree.run_nodes()) == 12
    world = sample_world(task, 1, 0)
    horizon = task.learn_settings.episode_s
    result = run_episode(task, tree, world, make_controller, SEARCH, horizon)
    assert result.success, result.message
    for i in (1, 2, 3):
        box = world.obj(f"box{i}").position
        assert box is not None
        tip = result.trace.objects[f"peg{i}"][-1]
        assert np.hypot(*(tip[:2] - box[:2])) < 0.0075 and tip[2] < box[2] - 0.02
    stuck = run_episode(task, tree, world, make_controller, {}, horizon)  # no search
    assert stuck.status == "timeout"
    assert stuck.failed_step is not None and stuck.failed_step.startswith("step 4 peg_insertion")
    assert "was running (searching)" in stuck.message


def test_evaluate_starts_a_task_without_start_choices_from_its_arm_s_start(
    tmp_path: Path,
) -> None:
    r = skilang(
        "evaluate", "tasks/pick_and_insert.sk", "--baseline", "planner", "--episodes", "1",
        "--episode", "1", "--out", str(tmp_path), "--json", "--workers", "1",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["start_names"] == ["home"]
    r = skilang("evaluate", "tasks/pick_and_insert.sk", "--baseline", "planner", "--starts", "all")
    assert r.returncode == 1 and "draws no start configurations" in r.stderr


#: tasks/slot_transfer.sk without its learn block, its target tray displaced by 4 mm in x and
#: -2 mm in y in every world (the world model keeps the nominal pose)
TRANSFER = (ROOT / "tasks" / "slot_transfer.sk").read_text().split("\nlearn {")[0]
for axis, noise in (("x", "uniform(3.9, 4.1) mm"), ("y", "uniform(-2.1, -1.9) mm")):
    line = f"target.pose.{axis} += normal(0, 3) mm clip 9 mm"
    assert line in TRANSFER
    TRANSFER = TRANSFER.replace(line, f"target.pose.{axis} += {noise}")


@pytest.fixture(scope="module")
def displaced_slot(tmp_path_factory: pytest.TempPathFactory) -> CompileResult:
    path = tmp_path_factory.mktemp("transfer") / "transfer.sk"
    path.write_text(TRANSFER)
    return _compiled(path)


def test_place_absorbs_a_few_mm_of_slot_error(displaced_slot: CompileResult) -> None:
    """The target slot is 4.5 mm from where the world model has it, more than the slot's 2 mm
    of play: the peg lands on the collar, which place senses (it stops 13-15 mm high), finds
    the opening with its spiral and lets go on the tray's plate. Without the search it fails
    saying how high the peg stands; an approach offset that makes up for the error places it
    without one (a systematic error learned away)."""
    task, tree = displaced_slot.task, displaced_slot.tree
    assert task and tree
    world = sample_world(task, 0, 0)
    slot = world.obj("to_slot").position
    assert slot is not None
    believed = np.array([0.55, 0.10, 0.20])
    assert 0.004 < np.hypot(*(slot[:2] - believed[:2])) < 0.005

    result = run_episode(task, tree, world, make_controller, {}, 30.0)
    assert result.success, result.message
    tip = result.trace.objects["peg"][-1]
    # in the collar (a 12-gon around 7 mm: up to 2.25 mm of play), on the plate
    assert np.hypot(*(tip[:2] - slot[:2])) < 0.0025 and abs(tip[2] - slot[2]) < 0.002
    assert result.peaks.max_N < 50.0  # lowered at 10 mm/s, released at 5 N

    stuck = run_episode(task, tree, world, make_controller, {"place.search_radius": 0.0}, 30.0)
    assert stuck.status == "failure" and stuck.failed_step is not None
    assert stuck.failed_step.startswith("step 4 place")
    assert "above 'to_slot' (no search" in stuck.message
    high = float(stuck.message.split("stands ")[1].split(" mm")[0])
    assert 10.0 < high < 17.0  # the collar is 15 mm high

    offset = slot[:2] - believed[:2]
    aimed = {
        "place.search_radius": 0.0,
        "place.approach_offset_x": float(offset[0]),
        "place.approach_offset_y": float(offset[1]),
    }
    result = run_episode(task, tree, world, make_controller, aimed, 30.0)
    assert result.success, result.message


def test_pick_and_place_parameters_are_learnable(displaced_slot: CompileResult) -> None:
    """The compliant pick and place's parameters are learnable wherever they are planned, in
    SI with the unit the library declares them in; tasks/slot_transfer.sk narrows and fixes
    some in its learn block."""
    scenario = displaced_slot.scenario
    assert scenario is not None
    params = {p.name: p for p in scenario.parameters}
    expected = {
        "pick.approach_offset_x": (-0.005, 0.005, 0.0, "mm"),
        "pick.approach_offset_y": (-0.005, 0.005, 0.0, "mm"),
        "place.approach_offset_x": (-0.005, 0.005, 0.0, "mm"),
        "place.approach_offset_y": (-0.005, 0.005, 0.0, "mm"),
        "place.search_radius": (0.0, 0.015, 0.008, "mm"),
        "place.lowering_speed": (0.005, 0.04, 0.01, "mm/s"),
        "place.release_force": (1.0, 20.0, 5.0, "N"),
    }
    assert set(params) == set(expected)
    for name, (low, high, default, unit) in expected.items():
        p = params[name]
        assert (p.low, p.high, p.default) == pytest.approx((low, high, default)), name
        assert p.declared_unit == unit, name

    task = _compiled(ROOT / "tasks" / "slot_transfer.sk").scenario
    assert task is not None
    learned = {p.name: [p.low, p.high] for p in task.parameters}
    narrowed = {
        "place.approach_offset_x": [-0.002, 0.002],
        "place.approach_offset_y": [-0.002, 0.002],
        "place.search_radius": [0.008, 0.015],
        "place.lowering_speed": [0.005, 0.04],
        "place.release_force": [1.0, 20.0],
    }
    assert set(learned) == set(narrowed)
    for name, bounds in narrowed.items():
        assert learned[name] == pytest.approx(bounds), name
    assert {f.name for f in task.fixed} >= {"pick.approach_offset_x", "pick.approach_offset_y"}
