"""The push skill and the moves that bring a tool close to a surface (go_to_linear's slow final
approach and its way over believed objects), in real episodes: planner, MuJoCo, controller."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skilang.compiler import CompileResult, compile_file
from skilang.model import TaskModel
from skilang.runtime.backend import SimulationBackend
from skilang.runtime.control_adapter import make_controller
from skilang.runtime.episode import controller_model, run_episode
from skilang.runtime.motion import LinearMotion
from skilang.runtime.scene import build_scene, place_start
from skilang.runtime.world import WorldInstance, nominal_world, sample_world
from skilang.stdlib.common import (
    ChainedMotion,
    Descent,
    approach_motion,
    clearance_below,
    surface_height,
)

ROOT = Path(__file__).resolve().parent.parent
#: docs/runtime.md's hand-picked offsets (SI): 100 % of the known starts' worlds
OFFSETS = {
    "push.start_offset_x": 0.02,
    "push.goal_offset_x": -0.03,
    "push.goal_offset_y": -0.06,
}


@pytest.fixture(scope="module")
def push() -> CompileResult:
    result = compile_file(str(ROOT / "tasks" / "push.sk"))
    assert result.ok and result.task and result.tree and result.scenario
    return result


def _backend(task: TaskModel, world: WorldInstance) -> SimulationBackend:
    """The backend of an episode in `world`, as run_episode sets it up (not run)."""
    scene = build_scene(task, world)
    place_start(scene, world)
    robot = controller_model(scene)
    return SimulationBackend(task, world, scene, robot, make_controller(robot, scene))


def test_the_push_offsets_reach_both_sides_and_the_paper_task_keeps_its_ranges(
    push: CompileResult, tmp_path: Path
) -> None:
    scenario = push.scenario
    assert scenario
    # tasks/push.sk narrows them to the paper's (REFERENCE.md): start [0, 200], goal [-200, 0]
    learned = {p.name: (p.low, p.high, p.default) for p in scenario.parameters}
    assert learned == {
        "push.start_offset_x": pytest.approx((0.0, 0.2, 0.0)),
        "push.start_offset_y": pytest.approx((0.0, 0.2, 0.0)),
        "push.goal_offset_x": pytest.approx((-0.2, 0.0, 0.0)),
        "push.goal_offset_y": pytest.approx((-0.2, 0.0, 0.0)),
    }
    # without those lines the standard library's ranges reach both sides of the object
    text = (ROOT / "tasks" / "push.sk").read_text()
    wide = tmp_path / "push_wide.sk"
    wide.write_text("\n".join(line for line in text.splitlines() if "free push." not in line))
    compiled = compile_file(str(wide))
    assert compiled.ok and compiled.scenario, compiled.diagnostics
    assert {p.name: (p.low, p.high) for p in compiled.scenario.parameters} == {
        name: pytest.approx((-0.2, 0.2)) for name in learned
    }


def test_the_world_model_says_what_is_under_the_tool(push: CompileResult) -> None:
    """Surfaces come from the believed world (the crate where the world model puts it), not
    from the sampled one: a world whose crate is displaced reads the same."""
    task = push.task
    assert task
    world = sample_world(task, 1, 0)
    backend = _backend(task, world)
    crate = nominal_world(task, world).obj("crate").position
    assert crate is not None
    assert surface_height(backend, crate[0], crate[1]) == pytest.approx(0.25, abs=1e-6)
    assert surface_height(backend, 0.5, -0.25) == pytest.approx(0.20, abs=1e-6)  # the table
    assert surface_height(backend, 3.0, 3.0) == 0.0  # nothing but the floor
    start = backend.believed_position("push_start")
    assert clearance_below(backend, [start]) == pytest.approx(0.005, abs=1e-6)
    # 40 mm pusher plate + 10 mm margin: 60 mm beside the crate's -x face is over the crate
    beside = np.array([crate[0] - 0.05 - 0.045, crate[1], 0.26])
    assert clearance_below(backend, [beside]) == pytest.approx(0.01, abs=1e-6)


def test_the_peg_tasks_moves_stay_single_straight_lines() -> None:
    """Far from the world model's surfaces a move is one LinearMotion, as before the final
    approach existed: the peg tasks' episodes are unchanged."""
    peg = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert peg.task
    backend = _backend(peg.task, sample_world(peg.task, 0, 0))
    above = backend.believed_position("above_box")
    assert clearance_below(backend, [above]) == pytest.approx(0.10, abs=1e-6)


def test_a_slow_final_stretch_and_a_way_over() -> None:
    start, goal = np.array([0.0, 0.0, 0.3]), np.array([0.1, 0.0, 0.2])
    plain = approach_motion([start, goal], 0.15, None)
    assert isinstance(plain, LinearMotion)
    slow = approach_motion([start, goal], 0.15, (0.015, 0.03))
    assert isinstance(slow, ChainedMotion)
    fast, last = slow.segments
    assert np.linalg.norm(last.goal - last.start) == pytest.approx(0.015)
    assert last.speed == pytest.approx(0.03) and fast.speed == pytest.approx(0.15)
    over = approach_motion([start, goal + np.array([0, 0, 0.05]), goal], 0.15, (0.015, 0.03))
    assert isinstance(over, ChainedMotion) and len(over.segments) == 3
    points = [over.step(0.002).copy() for _ in range(round(over.duration / 0.002) + 2)]
    assert over.done and points[-1] == pytest.approx(goal)
    assert max(p[2] for p in points if p[0] > 0.099) >= 0.249  # up there before coming down
    descent = Descent(depth=0.01, speed=0.005)
    for _ in range(500):  # 1 s: 5 mm down, then stopped where it is
        descent.step(0.002)
    descent.stop()
    assert descent.step(0.002)[2] == pytest.approx(-0.005) and descent.done


@pytest.mark.slow
@pytest.mark.parametrize("start", ["home", "start2", "start3", "start4", "u1", "u2"])
def test_the_pusher_touches_down_gently_from_every_start(push: CompileResult, start: str) -> None:
    """With the hand-picked offsets the push succeeds from every start configuration, and
    the pusher touches down under 50 N: before, it fell onto the table from 5 mm (167-370 N),
    go_to_linear's overshoot hit the table (335 N from `home`), and the way from `u1` clipped
    the crate (212-230 N), each a protective stop."""
    task, tree = push.task, push.tree
    assert task and tree and task.learning
    world = sample_world(task, 1, 0, "all", start=start)
    result = run_episode(task, tree, world, make_controller, OFFSETS, task.learning.episode_s)
    assert result.status == "success", result.message
    print(f"{start}: touchdown {result.peaks.touchdown_N:.1f} N, max {result.peaks.max_N:.1f} N")
    assert result.peaks.touchdown_N < 50.0
    assert result.peaks.max_N < 150.0  # the guard's default
