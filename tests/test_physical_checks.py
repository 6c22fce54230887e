"""The checker refuses worlds the cell cannot hold (issue 27, point 3): objects far away, under
the floor, inside the robot's base or inside each other, parts that cannot fit where the task
puts them, implausible masses and unclipped randomisations that draw anything; and a type cycle
is one bounded diagnostic. Each was accepted silently before. The geometry the checker knows is
checked against the runtime's builders and the robot's MJCF here, so that the two cannot drift.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skilang.check import geometry
from skilang.check.physical import IDENTITY, _lowest, penetration, prism_piece
from skilang.diagnostics import Diagnostic
from skilang.frontend import check_file
from skilang.plugins import (
    OBJECT_PLUGINS,
    ROBOT_PLUGINS,
    ROBOT_VOLUME_PLUGINS,
    SHAPE_PLUGINS,
    PluginFamily,
)
from skilang.shapes import Box, Cylinder

ROOT = Path(__file__).resolve().parent.parent

TASK = """use stdlib.manipulation
world {
    iiwa: Robot { model "iiwa14" }
    arm: Arm { robot iiwa, start home, tool "peg" }
    home: Pose { joints (0, 0.2652, 0, -1.5307, 0, 1.3456, 0) rad }
    peg: Peg { radius PEG, length 60 mm, mass 0.05 kg }
    box: HoleBox { pose BOX, size (120, 120, 100) mm, hole_radius 7.5 mm HOLE }
    above_box: Pose { relative_to box, offset (0, 0, 0.10) m }
WORLD
    at(arm, home)
    holding(arm, peg)
    approach_of(above_box, box)
}
goal inserted(peg, box)
REST
"""


def check(
    tmp_path: Path,
    box: str = "(0.55, 0, 0.3) m",
    peg: str = "5 mm",
    hole: str = ", hole_depth 40 mm",
    world: str = "",
    rest: str = "",
) -> list[Diagnostic]:
    text = (
        TASK.replace("BOX", box)
        .replace("PEG", peg)
        .replace(" HOLE", hole)
        .replace("WORLD", world)
        .replace("REST", rest)
    )
    path = tmp_path / "task.sk"
    path.write_text(text)
    return check_file(str(path)).diagnostics


def located(found: list[Diagnostic]) -> list[tuple[str, int, int]]:
    return [(d.code, d.line, d.column) for d in found]


def test_the_base_task_is_clean(tmp_path: Path) -> None:
    assert check(tmp_path) == []


@pytest.mark.parametrize("path", sorted((ROOT / "tasks").glob("*.sk")), ids=lambda p: p.stem)
def test_every_shipped_task_is_physically_sound(path: Path) -> None:
    assert check_file(str(path)).diagnostics == []


# ---- the findings ----------------------------------------------------------------------------


def test_a_box_a_million_metres_away_is_e621(tmp_path: Path) -> None:
    found = check(tmp_path, box="(1e6, 0, 0.3) m")
    # one error: `above_box`, placed relative to it, is as far because of it
    assert located(found) == [("E621", 7, 25)]
    assert "1e+06 m from the robot base" in found[0].message


def test_a_box_below_the_floor_is_e620_at_its_height(tmp_path: Path) -> None:
    # its pose is the centre of its top face: 100 mm high, it reaches 50 mm below the floor
    found = check(tmp_path, box="(0.55, 0, 0.05) m")
    assert located(found) == [("E620", 7, 35)]
    assert "50 mm below the floor" in found[0].message
    assert check(tmp_path, box="(0.55, 0, 0.1) m") == []  # standing on the floor


def test_a_box_inside_the_robot_s_base_is_e622(tmp_path: Path) -> None:
    """The runtime's start check (runtime/scene.py) sees only the moving links: the base is
    welded to the world, and MuJoCo makes no contact between two bodies fixed to the world."""
    found = check(tmp_path, box="(0.05, 0, 0.1) m")
    assert located(found) == [("E622", 7, 25)]
    assert "iiwa14's base" in found[0].message
    # link 1 turns about its own axis: it fills the same space in every configuration
    found = check(tmp_path, box="(0.05, 0, 0.3) m")
    assert [d.code for d in found] == ["E622"] and "link1" in found[0].message
    # 40 mm beside the base: no overlap; its approach pose, 0.2 m from the base axis and 0.2 m
    # high, is 226 mm out of the arm's reach with the tool down (skilang/check/reach.py)
    assert located(check(tmp_path, box="(0.2, 0, 0.1) m")) == [("E626", 8, 5)]


def test_a_10_mm_peg_for_a_7_5_mm_hole_is_e624_at_the_goal(tmp_path: Path) -> None:
    found = check(tmp_path, peg="10 mm")
    assert located(found) == [("E624", 14, 6)]
    assert "radius is 10 mm" in found[0].message and "7.5 mm" in found[0].message
    assert [d.code for d in check(tmp_path, peg="7.5 mm")] == ["E624"]  # no clearance
    assert check(tmp_path, peg="7 mm") == []


def test_a_hole_deeper_than_its_box_is_e625(tmp_path: Path) -> None:
    found = check(tmp_path, hole=", hole_depth 140 mm")
    assert located(found) == [("E625", 7, 99)]
    assert check(tmp_path, hole=", hole_depth 100 mm") == []  # through the whole height
    assert check(tmp_path, hole="") == []  # the whole height


def errors(found: list[Diagnostic]) -> list[str]:
    return [d.code for d in found if d.severity == "error"]


def test_an_implausible_mass_is_e614(tmp_path: Path) -> None:
    found = check(tmp_path, world="    crate: PushObject { pose (0.4, 0.3, 0) m, mass 1e30 kg }")
    assert [(c, line, col) for c, line, col in located(found) if c != "W102"] == [("E614", 9, 52)]
    assert "must be > 0 kg and <= 1000 kg" in found[0].message
    tonne = check(tmp_path, world="    crate: PushObject { pose (0.4, 0.3, 0) m, mass 1000 kg }")
    assert errors(tonne) == []


def test_a_mass_without_declared_bounds_is_still_bounded(tmp_path: Path) -> None:
    """Any property of dimension mass, in a type of the task's own: its values and defaults."""
    text = (
        "type Block {\n    mass: mass\n    spare: mass = 2000 kg\n}\n"
        "world {\n    b: Block { mass -1 kg }\n}\n"
    )
    path = tmp_path / "t.sk"
    path.write_text(text)
    found = check_file(str(path)).diagnostics
    assert [(d.code, d.line) for d in found if d.code == "E614"] == [("E614", 3), ("E614", 6)]


def test_a_randomised_mass_must_stay_plausible(tmp_path: Path) -> None:
    world = "    crate: PushObject { pose (0.4, 0.3, 0) m, mass 0.5 kg }"
    found = check(
        tmp_path, world=world, rest="randomize {\n    crate.mass = uniform(0.4, 2e3) kg\n}"
    )
    assert located(found)[:1] == [("E614", 16, 18)]
    assert "can reach 2000 kg" in found[0].message


def test_an_unclipped_normal_of_1e300_m_is_e615(tmp_path: Path) -> None:
    found = check(tmp_path, rest="randomize {\n    box.pose.x += normal(0, 1e300) m\n}")
    assert located(found) == [("E615", 16, 29)]
    assert "clip" in found[0].notes[0]
    assert check(tmp_path, rest="randomize {\n    box.pose.x += normal(0, 8) mm\n}") == []
    clipped = check(tmp_path, rest="randomize {\n    box.pose.x += normal(0, 1) m clip 8 mm\n}")
    assert clipped == []
    angle = check(tmp_path, rest="randomize {\n    box.pose.yaw += normal(0, 200) deg\n}")
    assert [d.code for d in angle] == ["E615"]


def test_a_10k_type_cycle_is_one_small_diagnostic(tmp_path: Path) -> None:
    """Before: one error per type, each listing the whole cycle (10k types: 890 MB of output).
    Now one per cycle, its message bounded; measured on the command's output."""
    n = 10_000
    text = "".join(f"type T{i} : T{(i + 1) % n}\n" for i in range(n))
    text += "type Behind : T5\ntype Own : Own\n"  # a type behind the cycle, a second cycle
    path = tmp_path / "cycle.sk"
    path.write_text(text)
    found = check_file(str(path)).diagnostics
    assert located(found) == [("E208", 1, 11), ("E208", n + 2, 12)]
    assert "a cycle of 10000 types" in found[0].message
    out = subprocess.run(
        [sys.executable, "-m", "skilang.cli", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 1
    assert len(out.stdout) + len(out.stderr) < 2000, len(out.stdout) + len(out.stderr)


# ---- overlaps --------------------------------------------------------------------------------


def test_two_boxes_in_one_place_are_e623_at_the_second(tmp_path: Path) -> None:
    world = "    box2: HoleBox { pose (0.6, 0, 0.3) m, hole_radius 5 mm }"
    found = check(tmp_path, world=world)
    assert [(d.code, d.line) for d in found if d.severity == "error"] == [("E623", 9)]
    assert "'box2' overlaps 'box'" in found[0].message and "line 7" in found[0].notes[0]


def test_solids_that_touch_do_not_overlap(tmp_path: Path) -> None:
    # side by side (120 mm apart, 120 mm wide), and a crate standing on the box's top face
    world = (
        "    box2: HoleBox { pose (0.55, 0.12, 0.3) m, hole_radius 5 mm }\n"
        "    crate: PushObject { pose (0.55, 0.04, 0.3) m }"
    )
    assert errors(check(tmp_path, world=world)) == []


def test_a_peg_in_its_hole_at_the_start_does_not_overlap_the_box(tmp_path: Path) -> None:
    # a second peg standing 30 mm deep in the hole: inside the hole's square, not in the wall
    world = "    peg2: Peg { pose (0.55, 0, 0.27) m, radius 5 mm }\n    inserted(peg2, box)"
    assert [d.code for d in check(tmp_path, world=world)] == []
    off = "    peg2: Peg { pose (0.56, 0, 0.27) m, radius 5 mm }\n    inserted(peg2, box)"
    assert [d.code for d in check(tmp_path, world=off)] == ["E623"]  # 10 mm off: in the wall


def test_a_peg_the_arm_holds_is_not_checked_where_its_pose_is(tmp_path: Path) -> None:
    text = TASK.replace("mass 0.05 kg }", "mass 0.05 kg, pose (0.55, 0, 0.25) m }")
    for key, value in (("BOX", "(0.55, 0, 0.3) m"), ("PEG", "5 mm"), (" HOLE", "")):
        text = text.replace(key, value)
    path = tmp_path / "t.sk"
    path.write_text(text.replace("WORLD", "").replace("REST", ""))
    assert check_file(str(path)).diagnostics == []  # the peg tool carries it


def test_a_rotated_box_is_placed_by_its_rotation(tmp_path: Path) -> None:
    # upside down, a hole box (its pose the centre of its top face) stands up from its pose
    assert check(tmp_path, box="(0.55, 0, 0.01) m rpy (180, 0, 0) deg") == []
    # on its side, 120 mm wide: 60 mm of it below a pose 30 mm high
    found = check(tmp_path, box="(0.55, 0, 0.03) m rpy (90, 0, 0) deg")
    assert [d.code for d in found] == ["E620"]


def test_objects_placed_relative_to_others_are_checked_where_they_end_up(tmp_path: Path) -> None:
    text = TASK.replace(
        "world {",
        "type Part: PushObject {\n    relative_to: any\n    offset: length[3]\n}\nworld {",
    )
    for key, value in (("BOX", "(0.55, 0, 0.3) m"), ("PEG", "5 mm"), (" HOLE", "")):
        text = text.replace(key, value)
    world = (
        "    part: Part { relative_to box, offset (0, 0.2, -0.35) m }\n    approach_of(home, part)"
    )
    path = tmp_path / "t.sk"
    path.write_text(text.replace("WORLD", world).replace("REST", ""))
    found = check_file(str(path)).diagnostics
    assert located(found) == [("E620", 13, 51)]  # at the offset that puts it there


def _fixture_subtype_task(tmp_path: Path) -> Path:
    """The task with its hole box as a `Fixture: HoleBox` standing 50 mm above the floor."""
    text = TASK.replace("world {", "type Fixture: HoleBox\nworld {").replace(
        "box: HoleBox", "box: Fixture"
    )
    for key, value in (("BOX", "(0.55, 0, 0.05) m"), ("PEG", "5 mm"), (" HOLE", "")):
        text = text.replace(key, value)
    path = tmp_path / "t.sk"
    path.write_text(text.replace("WORLD", "").replace("REST", ""))
    return path


def test_a_subtype_gets_the_checks_of_its_builder_s_type(tmp_path: Path) -> None:
    path = _fixture_subtype_task(tmp_path)
    assert [d.code for d in check_file(str(path)).diagnostics] == ["E620"]


def test_an_object_without_a_builder_is_no_solid(tmp_path: Path) -> None:
    """A location under the floor and inside the base is a point, not a solid: only its
    distance from the robot and whether the arm reaches it are checked."""
    used = "\n    approach_of(spot, box)"
    spot = check(tmp_path, world="    spot: Pose { position (0, 0, -0.1) m }" + used)
    assert located(spot) == [("E626", 9, 5)]
    far = check(tmp_path, world="    spot: Pose { position (0, 30, 0) m }" + used)
    assert located(far) == [("E621", 9, 27)]


def test_a_value_in_error_is_reported_once(tmp_path: Path) -> None:
    """A hole box at the origin with a negative hole radius: the radius's E310, not also the
    floor and the robot's base for an object that is already wrong."""
    found = check(tmp_path, world="    q: HoleBox { pose (0, 0, 0) m, hole_radius -1 mm }")
    assert errors(found) == ["E310"]


# ---- fits ------------------------------------------------------------------------------------

SLOTS = """use stdlib.manipulation
world {
    iiwa: Robot { model "iiwa14" }
    arm: Arm { robot iiwa, start home, tool "gripper" }
    home: Pose { joints (0, 0.2652, 0, -1.5307, 0, 1.3456, 0) rad }
    tray: Tray { pose (0.40, -0.35, 0.20) m, size (300, 80, 20) mm SLOT }
    slot: Pose { relative_to tray, offset (-0.08, 0, 0) m }
    above_slot: Pose { relative_to slot, offset (0, 0, 0.20) m }
    peg: Peg { radius 5 mm, length 60 mm }
    box: HoleBox { pose (0.6, 0.1, 0.3) m, size (120, 120, 120) mm, hole_radius 7.5 mm }
    above_box: Pose { relative_to box, offset (0, 0, 0.15) m }
    at(arm, home)
    hand_empty(arm)
    object_at(peg, slot)
    approach_of(above_slot, peg)
    approach_of(above_box, box)
}
goal inserted(peg, box)
"""


def _slots(tmp_path: Path, slot: str) -> list[Diagnostic]:
    path = tmp_path / "t.sk"
    path.write_text(SLOTS.replace(" SLOT", slot))
    return check_file(str(path)).diagnostics


def test_a_peg_wider_than_its_slot_is_e624_at_the_fact(tmp_path: Path) -> None:
    assert _slots(tmp_path, "") == []  # the default slot, 7 mm
    found = _slots(tmp_path, ", slot_radius 4 mm")
    assert located(found) == [("E624", 14, 5)]
    assert "the slot 'slot' of 'tray'" in found[0].message


def test_a_box_put_into_a_hole_is_measured_by_its_half_diagonal(tmp_path: Path) -> None:
    world = "    crate: PushObject { size (10, 10, 10) mm }\n    object_at(crate, box)"
    ok = check(tmp_path, world=world)  # half diagonal 7.07 mm < 7.5 mm
    assert "E624" not in [d.code for d in ok]
    world = "    crate: PushObject { size (11, 11, 10) mm }\n    object_at(crate, box)"
    found = check(tmp_path, world=world)
    assert "E624" in [d.code for d in found] and "half diagonal" in found[0].message


# ---- randomised worlds -------------------------------------------------------------------------


def test_a_randomisation_that_can_misfit_is_a_warning_at_it(tmp_path: Path) -> None:
    found = check(tmp_path, rest="randomize {\n    peg.radius += uniform(-1, 3) mm\n}")
    assert [(d.severity, d.code, d.line, d.column) for d in found] == [("warning", "W106", 16, 19)]
    both = check(
        tmp_path,
        peg="6.5 mm",
        rest="randomize {\n    peg.radius += uniform(-0.5, 0.5) mm\n"
        "    box.hole_radius += uniform(-0.5, 0.5) mm\n}",
    )
    # apart they fit (7 mm < 7.5 mm and 6.5 mm < 7 mm); drawn together they can touch
    assert [d.code for d in both] == ["W106"] and "line 17" in both[0].notes[0]


def test_randomisations_that_can_sink_or_deepen_the_box_are_warnings(tmp_path: Path) -> None:
    found = check(
        tmp_path,
        rest="randomize {\n    box.pose.z += uniform(-0.3, 0) m\n"
        "    box.hole_depth += uniform(0, 70) mm\n}",
    )
    assert [(d.code, d.line) for d in found] == [("W106", 16), ("W106", 17)]
    assert all(d.severity == "warning" for d in found)
    far = check(tmp_path, rest="randomize {\n    box.pose.x += uniform(0, 20) m\n}")
    assert [(d.code, d.line) for d in far] == [("W106", 16)]  # once, not for above_box too


def test_an_unclipped_normal_counts_three_standard_deviations(tmp_path: Path) -> None:
    # the box's bottom is 200 mm high: 3 sigma of 50 mm is 150 mm, of 80 mm 240 mm
    assert check(tmp_path, rest="randomize {\n    box.pose.z += normal(0, 50) mm\n}") == []
    found = check(tmp_path, rest="randomize {\n    box.pose.z += normal(0, 80) mm\n}")
    assert [d.code for d in found] == ["W106"] and "3 standard" in found[0].notes[-1]


# ---- the declared data: looked up through the plug-in families -----------------------------


def test_a_builder_without_a_shape_is_a_point_and_a_shape_is_looked_up_along_the_types(
    tmp_path: Path,
) -> None:
    """A subtype with a builder of its own but no declared shape is its pose: it can stand 50
    mm into the floor that a hole box of its size reaches, only its pose is checked."""
    path = _fixture_subtype_task(tmp_path)
    builder = _builder("HoleBox")
    with OBJECT_PLUGINS.registered_as("Fixture", builder):
        assert check_file(str(path)).diagnostics == []
        sunk = path.read_text().replace("(0.55, 0, 0.05) m", "(0.55, 0, -0.05) m")
        path.write_text(sunk)
        (d,) = check_file(str(path)).diagnostics
        assert d.code == "E620" and "its pose is at z = -50 mm" in d.message
    # with a shape of its own (no builder needed), it is that solid: a box standing on its
    # pose, 50 mm above the floor, is clear of it
    slab = Box("size", (0.12, 0.12, 0.02), "bottom")
    path.write_text(sunk.replace("-0.05) m", "0.05) m"))
    with SHAPE_PLUGINS.registered_as("Fixture", slab):
        assert check_file(str(path)).diagnostics == []


def test_a_shape_that_cannot_be_loaded_is_e313_once_and_its_objects_are_points(
    tmp_path: Path,
) -> None:
    lenient: PluginFamily[object] = PluginFamily(SHAPE_PLUGINS.group, "shape", "anything")
    world = (
        "    crate: PushObject { pose (0.3, 0.3, 0) m }\n"
        "    low: PushObject { pose (0.3, -0.3, -0.1) m }"
    )
    with lenient.registered_as("PushObject", Box("size", (0.1, -1.0, 0.05), "bottom")):
        found = check(tmp_path, world=world)
    assert located(found) == [("E313", 9, 12), ("E620", 10, 40)]
    assert "the shape of 'PushObject' cannot be loaded" in found[0].message
    assert "default[1] is -1.0, not a positive finite length" in found[0].message
    assert "its pose is at z = -100 mm" in found[1].message


def test_the_robot_s_fixed_volumes_are_its_declared_data(tmp_path: Path) -> None:
    """The volumes are looked up by the robot's name, and an arm that names no robot has the
    robots family's default; a robot declaring none has none; an entry that cannot be loaded
    is E313 at the robot's name."""
    inside = "(0.05, 0, 0.1) m"
    assert [d.code for d in check(tmp_path, box=inside)] == ["E622"]
    path = tmp_path / "task.sk"
    text = path.read_text().replace('    iiwa: Robot { model "iiwa14" }\n', "")
    path.write_text(text.replace("robot iiwa, ", ""))
    assert ROBOT_PLUGINS.default == "iiwa14"
    (d,) = check_file(str(path)).diagnostics
    assert d.code == "E622" and "iiwa14's base" in d.message
    lenient: PluginFamily[object] = PluginFamily(ROBOT_VOLUME_PLUGINS.group, "volumes", "any")
    with ROBOT_VOLUME_PLUGINS.registered_as("iiwa14", ()):
        # none declared: nothing fixed to check (the pose above the box is out of reach)
        assert [d.code for d in check(tmp_path, box=inside)] == ["E626"]
    with lenient.registered_as("iiwa14", "not volumes"):
        found = check(tmp_path, box=inside)
    assert located(found) == [("E313", 3, 25)]
    assert "the fixed volumes of the robot 'iiwa14' cannot be loaded" in found[0].message


# ---- the geometry the checker knows, against the runtime's -----------------------------------


def _own(group: str) -> dict[str, str]:
    """skilang's own entry points of `group` (pyproject.toml): name -> value."""
    import importlib.metadata

    dist = importlib.metadata.distribution("skilang")
    return {ep.name: ep.value for ep in dist.entry_points if ep.group == group}


def test_every_own_object_builder_has_a_shape_of_its_name() -> None:
    assert set(_own(OBJECT_PLUGINS.group)) == set(_own(SHAPE_PLUGINS.group))
    assert set(_own(ROBOT_VOLUME_PLUGINS.group)) <= set(_own(ROBOT_PLUGINS.group))


def _builder(name: str) -> Any:
    return OBJECT_PLUGINS.load(name)


@pytest.mark.parametrize("name", sorted(_own(SHAPE_PLUGINS.group)))
def test_each_shape_is_its_builder_s_geometry(name: str) -> None:
    """Defaults, the height of the top and bottom faces over the pose and the lowest point
    agree with the builder's geometry, for its defaults and for other values."""
    from skilang.runtime.world import WorldInstance, WorldObjectState

    shape = SHAPE_PLUGINS.load(name)
    rng = np.random.default_rng(0)
    for trial in range(4):
        props: dict[str, object] = {}
        if isinstance(shape, Box):
            if shape.hole is not None:
                props[shape.hole.radius] = 0.006
            dims: tuple[float, ...] = shape.default
            if trial:
                dims = tuple(float(v) for v in rng.uniform(0.02, 0.5, 3))
                props[shape.size] = np.array(dims)
        else:
            dims = (shape.radius_default, shape.length_default)
            if trial:
                dims = (float(rng.uniform(0.002, 0.05)), float(rng.uniform(0.02, 0.3)))
                props[shape.radius], props[shape.length] = dims
        world = WorldInstance(0, 0, {"o": WorldObjectState("o", name, props)}, {}, {})
        g = _builder(name).geometry(world, "o")
        assert g.bottom == pytest.approx(_lowest(shape, IDENTITY, 0.0, dims))
        height = dims[2] if isinstance(shape, Box) else dims[1]
        assert g.anchor("top")[2] - g.anchor("bottom")[2] == pytest.approx(height)
        if isinstance(shape, Box) and shape.hole is not None:
            assert g.extra["hole_depth"] == pytest.approx(height)  # the whole height
        if isinstance(shape, Cylinder):
            assert g.extra["radius"] == pytest.approx(dims[0])


@pytest.mark.parametrize("name", sorted(_own(SHAPE_PLUGINS.group)))
def test_each_shape_names_properties_of_its_type(name: str, tmp_path: Path) -> None:
    """The properties a shape reads are those its type declares (stdlib_skills/manipulation.sk):
    an object giving each of them is clean."""
    shape = SHAPE_PLUGINS.load(name)
    given = []
    if isinstance(shape, Box):
        given.append(f"{shape.size} (0.1, 0.1, 0.1) m")
        if shape.hole is not None:
            given += [f"{shape.hole.radius} 5 mm", f"{shape.hole.depth} 50 mm"]
        if shape.slots is not None:
            given += [f"{shape.slots.radius} 5 mm", f"{shape.slots.depth} 10 mm"]
    else:
        given += [f"{shape.radius} 5 mm", f"{shape.length} 50 mm"]
    path = tmp_path / "t.sk"
    path.write_text(
        f"use stdlib.manipulation\nworld {{\n    o: {name} {{ {', '.join(given)} }}\n}}\n"
        "goal hand_empty(o)\n"
    )
    codes = [d.code for d in check_file(str(path)).diagnostics]
    assert "E303" not in codes and "E304" not in codes, codes


def test_the_floor_and_the_penetration_are_the_runtime_s() -> None:
    from skilang.runtime import scene

    assert geometry.PENETRATION == scene.START_PENETRATION


def test_the_robot_s_fixed_volumes_lie_inside_its_geometry_in_every_configuration() -> None:
    """Each volume is a vertical cylinder about the base axis inside one geom of the robot's
    MJCF, for random joint values too (link 1's capsule turns about its own axis)."""
    from skilang.runtime import plugins

    assert set(ROBOT_VOLUME_PLUGINS.names()) <= set(ROBOT_PLUGINS.names())
    for model_name in ROBOT_VOLUME_PLUGINS.names():
        volumes = ROBOT_VOLUME_PLUGINS.load(model_name)
        robot = plugins.robot(model_name)
        model = mujoco.MjModel.from_xml_path(str(robot.mjcf))
        data = mujoco.MjData(model)
        rng = np.random.default_rng(1)
        for trial in range(5):
            data.qpos[: robot.arm.n] = rng.uniform(-2, 2, robot.arm.n) if trial else 0.0
            mujoco.mj_forward(model, data)
            for v in volumes:
                g = model.geom(f"{v.part}_col")
                kind, size = int(g.type[0]), g.size
                axis = data.geom_xmat[g.id].reshape(3, 3)[:, 2]
                centre = data.geom_xpos[g.id]
                assert abs(abs(axis[2]) - 1) < 1e-9 and np.hypot(*centre[:2]) < 1e-9
                assert kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE)
                assert v.radius <= size[0] + 1e-12
                assert centre[2] - size[1] <= v.z_low + 1e-12
                assert v.z_high <= centre[2] + size[1] + 1e-12


def test_penetration_is_the_overlap_of_two_solids() -> None:
    a = prism_piece((0.0, 0.0, 0.0), IDENTITY, 0.05, 0.1)
    b = prism_piece((0.08, 0.0, 0.0), IDENTITY, 0.05, 0.1)
    c = prism_piece((0.2, 0.0, 0.0), IDENTITY, 0.05, 0.1)
    # the inscribed prisms overlap less than the cylinders (20 mm), more than their inscribed
    # circles
    inscribed = 0.05 * math.cos(math.pi / 12)
    assert 2 * inscribed - 0.08 < penetration(a, b) <= 0.02 + 1e-12
    assert penetration(a, c) == 0.0


# ---- any values: located diagnostics, never a traceback -------------------------------------

_number = st.one_of(
    st.floats(-1e6, 1e6, allow_nan=False),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1e300, 1.7e308]),
)


@settings(max_examples=60, deadline=None)
@given(
    pose=st.lists(_number, min_size=6, max_size=6),
    size=st.lists(_number, min_size=3, max_size=3),
    radius=_number,
    noise=st.tuples(_number, _number),
)
def test_any_geometry_gives_located_diagnostics(
    pose: list[float], size: list[float], radius: float, noise: tuple[float, float]
) -> None:
    import tempfile

    p = ", ".join(f"{v!r}" for v in pose[:3])
    r = ", ".join(f"{v!r}" for v in pose[3:])
    world = (
        f"    crate: PushObject {{ pose ({p}) m rpy ({r}) deg, "
        f"size ({', '.join(f'{v!r}' for v in size)}) mm }}\n"
        f"    peg2: Peg {{ pose ({p}) m, radius {radius!r} mm }}\n"
        "    inserted(peg2, box)"
    )
    low, high = sorted(noise)
    rest = f"randomize {{\n    crate.pose.z += uniform({low!r}, {high + 1!r}) mm\n}}"
    with tempfile.TemporaryDirectory() as d:
        found = check(Path(d), world=world, rest=rest)
    for diag in found:
        assert diag.line >= 1 and diag.column >= 1 and diag.code
