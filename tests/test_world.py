"""Randomised worlds and the scenes built from them (real MuJoCo)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from skilang.frontend import check_file
from skilang.model import TaskModel
from skilang.runtime.objects.base import MOUTH
from skilang.runtime.objects.hole_box import HOLE_SEGMENTS
from skilang.runtime.scene import build_scene
from skilang.runtime.world import nominal_world, sample_world

ROOT = Path(__file__).resolve().parent.parent


def _task(name: str) -> TaskModel:
    task = check_file(str(ROOT / "tasks" / name)).task
    assert task is not None
    return task


@pytest.fixture(scope="module")
def peg() -> TaskModel:
    return _task("peg_in_hole.sk")


@pytest.fixture(scope="module")
def push() -> TaskModel:
    return _task("push.sk")


def test_sampling_is_reproducible_and_clipped(peg: TaskModel) -> None:
    a, b = sample_world(peg, 7, 3), sample_world(peg, 7, 3)
    assert a.samples == b.samples and a.starts == b.starts
    assert sample_world(peg, 7, 4).samples != a.samples
    noise = np.array([list(sample_world(peg, 1, i).samples.values()) for i in range(200)])
    assert np.abs(noise).max() <= 0.008 + 1e-12
    assert 0.004 < noise.std() < 0.008  # N(0, 8 mm) clipped at one sigma
    known = {sample_world(peg, 1, i).starts["arm.start"] for i in range(60)}
    assert known == {"home", "start2", "start3", "start4", "start5"}
    unknown = {sample_world(peg, 1, i, "unknown").starts["arm.start"] for i in range(100)}
    assert unknown == {f"u{i}" for i in range(1, 11)}


def test_relative_poses_follow_the_noise(peg: TaskModel) -> None:
    w = sample_world(peg, 0, 5)
    box, above = w.obj("box").position, w.obj("above_box").position
    assert box is not None and above is not None
    assert above == pytest.approx(box + np.array([0.0, 0.0, 0.10]))
    n = nominal_world(peg, w)
    assert n.obj("box").position == pytest.approx([0.55, 0.0, 0.30])
    assert n.starts == w.starts


def test_hole_is_a_ring_of_boxes_of_the_declared_radius(peg: TaskModel) -> None:
    scene = build_scene(peg, sample_world(peg, 0, 0))
    m = scene.model
    ring = [i for i in range(m.ngeom) if m.geom(i).name.startswith("obj:box/ring")]
    assert len(ring) == HOLE_SEGMENTS
    for i in ring:
        inner = np.hypot(*m.geom_pos[i][:2]) - m.geom_size[i][0]
        assert inner == pytest.approx(0.0075, abs=1e-9)
    frame = [i for i in range(m.ngeom) if m.geom(i).name.startswith("obj:box/frame")]
    assert len(frame) == 4
    d = scene.data
    mujoco.mj_forward(m, d)
    box = scene.objects["box"]
    top = d.xpos[box.body] + d.xmat[box.body].reshape(3, 3) @ box.geometry.anchor(MOUTH)
    assert top[2] == pytest.approx(0.30)
    assert scene.tool == "peg" and scene.tool_offset == pytest.approx(0.06)


def test_push_object_has_its_uneven_mass(push: TaskModel) -> None:
    scene = build_scene(push, sample_world(push, 0, 0))
    m = scene.model
    body = scene.free_bodies["crate"]
    assert m.body_mass[body] == pytest.approx(0.5)
    # the body's origin is the pose (the bottom-face centre); the 50 mm box's centre is 25 mm up
    assert m.body_ipos[body] == pytest.approx([-0.03, 0.0, 0.025])
    assert scene.tool == "pusher"
    d = scene.data
    d.qpos[:7] = [0, 0.2652, 0, -1.5307, 0, 1.3456, 0]
    for _ in range(200):
        mujoco.mj_step(m, d)
    # the crate rests on the table
    assert d.xpos[body][2] == pytest.approx(0.20, abs=1e-3)
