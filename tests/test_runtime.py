"""Episodes in real physics: the skills drive the QP impedance controller in MuJoCo."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import SEARCH, skilang

from skilang.compiler import CompileResult, compile_file
from skilang.runtime.control_adapter import make_controller
from skilang.runtime.episode import run_episode
from skilang.runtime.robot import IIWA14
from skilang.runtime.world import sample_world

#: the iiwa 14's arm as its model file describes it
ARM = IIWA14.arm

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def peg() -> CompileResult:
    result = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert result.ok
    return result


def test_spiral_search_inserts_the_peg(peg: CompileResult) -> None:
    assert peg.task and peg.tree
    world = sample_world(peg.task, 0, 1)
    result = run_episode(peg.task, peg.tree, world, make_controller, SEARCH, 18.0)
    assert result.status == "success", result.message
    tr = result.trace
    # the approach ended above the box, then the peg went into the hole
    assert tr.tool[:, 2].min() < 0.30 - 0.02
    assert np.all(np.abs(tr.tau) <= ARM.torque_limits + 1e-9)


def test_without_search_the_peg_rests_on_the_box(peg: CompileResult) -> None:
    assert peg.task and peg.tree
    world = sample_world(peg.task, 0, 1)  # this world's hole is 8 mm off
    assert max(abs(v) for v in world.samples.values()) > 0.005
    result = run_episode(peg.task, peg.tree, world, make_controller, {}, 8.0)
    assert result.status == "timeout"
    assert result.trace.tool[-1, 2] == pytest.approx(0.30, abs=0.003)  # on the top face
    assert result.trace.contact[-1, 2] == pytest.approx(5.0, rel=0.2)  # pressing with 5 N


def test_mujoco_and_pinocchio_state_sources_run_the_same_episode(peg: CompileResult) -> None:
    """The loop's default state (MuJoCo's forward pass) and pinocchio's drive the same motion:
    the approach of a peg episode agrees to a micrometre."""
    assert peg.task and peg.tree
    world = sample_world(peg.task, 0, 2)
    runs = [
        run_episode(peg.task, peg.tree, world, make_controller, SEARCH, 1.5, dynamics=source)
        for source in ("mujoco", "pinocchio")
    ]
    a, b = (r.trace for r in runs)
    assert len(a.t) == len(b.t) == 750
    assert np.abs(a.tool - b.tool).max() < 1e-6
    assert np.abs(a.tau - b.tau).max() < 1e-3


def test_run_command_reports_json(tmp_path: Path) -> None:
    r = skilang(
        "run",
        "tasks/peg_in_hole.sk",
        "--worlds",
        "1",
        "--episode",
        "4",
        "--json",
        "--set",
        "peg_insertion.radius=12mm",
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert 0.0 <= report["success_rate"] <= 1.0
    assert report["parameters"] == {"peg_insertion.radius": pytest.approx(0.012)}
    (world,) = report["worlds"]
    assert world["status"] in ("success", "timeout", "failure")
    bad = skilang("run", "tasks/peg_in_hole.sk", "--set", "peg_insertion.radius=3N", timeout=120)
    assert bad.returncode == 1 and "not a unit of m" in bad.stderr


def test_joint_limits_hold_during_an_episode(peg: CompileResult) -> None:
    assert peg.task and peg.tree
    world = sample_world(peg.task, 3, 0, "unknown")
    result = run_episode(peg.task, peg.tree, world, make_controller, SEARCH, 6.0)
    tr = result.trace
    assert np.all(np.abs(tr.tau) <= ARM.torque_limits + 1e-9)
    assert np.all(np.abs(tr.q) <= ARM.position_upper)
    assert np.all(np.abs(tr.dq) <= ARM.velocity_limits)
    assert result.status in ("success", "timeout")


def test_push_with_offsets_reaches_the_goal_and_without_misses_it() -> None:
    push = compile_file(str(ROOT / "tasks" / "push.sk"))
    assert push.ok and push.task and push.tree
    world = sample_world(push.task, 0, 0)
    offsets = {
        "push.start_offset_x": 0.02,
        "push.goal_offset_x": -0.03,
        "push.goal_offset_y": -0.06,
    }
    hit = run_episode(push.task, push.tree, world, make_controller, offsets, 12.0)
    assert hit.status == "success", hit.message
    quat = hit.trace.orientations["crate"][-1]
    assert abs(np.linalg.norm(quat) - 1.0) < 1e-9
    assert 2 * np.degrees(np.arccos(min(1.0, abs(quat[0])))) < 10.0  # turned less than 10 deg
    miss = run_episode(push.task, push.tree, world, make_controller, {}, 12.0)
    assert miss.status == "failure" and "missed the goal" in miss.message
    assert miss.failed_step == "step 2 push(arm, crate, push_start, push_goal)"


def test_video_renders_offscreen(tmp_path: Path) -> None:
    """Renders with the offscreen OpenGL platform this machine has (EGL or OSMesa, probed in
    child processes); skipped, with each platform's reason, only where none works."""
    from skilang.runtime.render import available_gl

    backend, reasons = available_gl()
    if backend is None:
        pytest.skip(f"no offscreen OpenGL platform works here: {reasons}")
    out = tmp_path / "peg.mp4"
    r = skilang("run", "tasks/peg_in_hole.sk", "--episode", "1", "--video", str(out), timeout=300)
    assert r.returncode == 0, r.stderr
    assert "wrote 25 frames" in r.stderr
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    frames = list(reader)
    assert meta["size"] == (640, 480) and len(frames) == 25


class _BrokenController:
    """A controller gone wrong (NaN torques): the episode must end as a recorded failure."""

    last_wrench = np.zeros(6)

    def torques(self, state, command, dt):  # type: ignore[no-untyped-def]
        return np.full(7, np.nan)


def test_an_unstable_simulation_is_a_recorded_outcome(peg: CompileResult) -> None:
    assert peg.task and peg.tree
    world = sample_world(peg.task, 0, 0)
    result = run_episode(peg.task, peg.tree, world, lambda r, s: _BrokenController(), {}, 5.0)
    assert result.status == "unstable" and not result.success
    assert "unstable" in result.message
    assert result.duration_s < 5.0
