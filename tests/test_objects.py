"""Scene objects as an extension point: builders found through the type hierarchy, anchors,
location facts, and the standard library's skills all implemented (real MuJoCo)."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
from helpers import ROOT

from skilang import registry
from skilang.frontend import check_file
from skilang.model import TaskModel
from skilang.runtime import objects
from skilang.runtime.objects.base import BOTTOM, GRASP, MOUTH, TOP
from skilang.runtime.objects.peg import PegBuilder
from skilang.runtime.scene import build_scene, place_start
from skilang.runtime.world import WorldError, nominal_world, sample_world

SORTING = """use stdlib.manipulation
type MyPeg: Peg
type Thing: Object
world {
    iiwa: Robot { model "iiwa14" }
    arm: Arm { robot iiwa, start home, tool "gripper" }
    home: Pose { joints (0, 0.2652, 0, -1.5307, 0, 1.3456, 0) rad }
    tray: Tray { pose (0.40, -0.35, 0.20) m, size (300, 80, 20) mm }
    slot1: Pose { relative_to tray, offset (-0.08, 0, 0) m }
    slot2: Pose { relative_to tray, offset (0.08, 0, 0) m }
    high: Pose { relative_to tray, offset (0, 0, 0.2) m }
    peg1: MyPeg { radius 5 mm, length 60 mm }
    peg2: Peg { radius 4 mm, length 50 mm }
    thing: Thing { pose (0.3, 0.3, 0.3) m }
    box: HoleBox { pose (0.6, 0.1, 0.3) m, size (120, 120, 120) mm, hole_radius 7.5 mm }
    above_box: Pose { relative_to box, offset (0, 0, 0.15) m }
    at(arm, home)
    hand_empty(arm)
    object_at(peg1, slot1)
    object_at(peg2, slot2)
    approach_of(high, peg1)
    approach_of(above_box, box)
}
goal inserted(peg1, box)
"""


def _task(tmp_path: Path, text: str = SORTING) -> TaskModel:
    path = tmp_path / "task.sk"
    path.write_text(text)
    result = check_file(str(path))
    assert result.ok, result.diagnostics
    assert result.task is not None
    return result.task


def test_builders_are_found_through_the_type_hierarchy(tmp_path: Path) -> None:
    task = _task(tmp_path)
    assert {"HoleBox", "PushObject", "Peg", "Tray"} <= set(objects.names())
    assert isinstance(objects.builder(task, "MyPeg"), PegBuilder)  # Peg's, its parent's
    assert objects.builder(task, "Thing") is None  # Object has none: not simulated
    assert objects.builder(task, "Pose") is None


def test_location_facts_place_objects_where_their_location_is(tmp_path: Path) -> None:
    task = _task(tmp_path)
    for world in (nominal_world(task), sample_world(task, 3, 1)):
        assert world.obj("peg1").position == pytest.approx([0.32, -0.35, 0.20])
        assert world.obj("peg2").position == pytest.approx([0.48, -0.35, 0.20])
        assert world.obj("arm").position is None  # `at(arm, home)`: home has no position
    extra = "    hand_empty(arm)\n    object_at(peg1, slot2)\n"
    two = SORTING.replace("    hand_empty(arm)\n", extra)
    with pytest.raises(WorldError, match="'peg1' at both 'slot1' and 'slot2'"):
        nominal_world(_task(tmp_path, two))


def test_anchors_and_regions_come_from_the_builders(tmp_path: Path) -> None:
    task = _task(tmp_path)
    world = nominal_world(task)
    assert objects.anchor(task, world, "box", MOUTH) == pytest.approx([0.6, 0.1, 0.3])
    assert objects.anchor(task, world, "box", BOTTOM) == pytest.approx([0.6, 0.1, 0.18])
    assert objects.anchor(task, world, "peg1", TOP) == pytest.approx([0.32, -0.35, 0.26])
    assert objects.anchor(task, world, "peg1", GRASP) == pytest.approx([0.32, -0.35, 0.245])
    lo, hi = objects.region(task, world, "box")  # the hole's axis, mouth to bottom
    assert lo == pytest.approx([0.6, 0.1, 0.18]) and hi == pytest.approx([0.6, 0.1, 0.3])
    assert objects.anchor(task, world, "thing") == pytest.approx([0.3, 0.3, 0.3])
    with pytest.raises(KeyError, match="no geometry"):
        objects.anchor(task, world, "thing", MOUTH)
    with pytest.raises(KeyError, match="has no anchor 'mouth'"):
        objects.anchor(task, world, "peg1", MOUTH)


def test_the_tray_holds_its_pegs_upright_in_their_slots(tmp_path: Path) -> None:
    task = _task(tmp_path)
    world = nominal_world(task)
    scene = build_scene(task, world)
    m, d = scene.model, scene.data
    collars = [m.geom(i).name for i in range(m.ngeom) if "/collar" in m.geom(i).name]
    assert {n.split("/")[1] for n in collars} == {"slot1", "slot2"}  # `high` is no slot
    assert "thing" not in scene.objects and set(scene.free_bodies) == {"peg1", "peg2"}
    place_start(scene, world)
    d.ctrl[:] = 0
    for _ in range(1500):
        d.qfrc_applied[:7] = d.qfrc_bias[:7]  # the arm holds still; the objects settle
        mujoco.mj_step(m, d)
    for peg in ("peg1", "peg2"):
        body = scene.free_bodies[peg]
        assert d.xpos[body] == pytest.approx(world.obj(peg).position, abs=1e-3)
        up = d.xmat[body].reshape(3, 3)[:, 2]
        assert up[2] > np.cos(np.radians(1.0))


def _bodies(task: TaskModel) -> set[str]:
    model = build_scene(task, nominal_world(task)).model
    return {model.body(b).name for b in range(model.nbody)}


def test_a_world_with_its_own_table_gets_no_default_one(tmp_path: Path) -> None:
    assert "table" in _bodies(_task(tmp_path))
    bench = "    bench: Table { pose (0.6, 0, 0.18) m }\n    thing: Thing"
    names = _bodies(_task(tmp_path, SORTING.replace("    thing: Thing", bench)))
    assert "obj:bench" in names and "table" not in names


def test_every_standard_skill_has_an_implementation() -> None:
    text = (ROOT / "stdlib_skills" / "manipulation.sk").read_text()
    skills = re.findall(r"^skill (\w+)\(", text, flags=re.MULTILINE)
    assert {"go_to_linear", "peg_insertion", "push", "pick", "place"} <= set(skills)
    for skill in skills:
        assert registry.implementation(skill) is not None


CORE = [
    p for p in (ROOT / "runtime").rglob("*.py") if "objects" not in p.parts and p.name != "tools.py"
]


def test_the_core_runtime_does_not_branch_on_the_library_s_type_names() -> None:
    names = set(objects.names())
    for path in CORE:
        for name in names:
            assert f'"{name}"' not in path.read_text(), f"{path} names the type {name}"
