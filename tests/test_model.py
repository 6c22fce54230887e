"""The task model: SI conversion, the type hierarchy, and the world model graph."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from skilang.frontend import check_file
from skilang.model import PoseValue, RefValue, ScalarValue, TaskModel, VectorValue
from skilang.units import parse_unit

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def peg() -> TaskModel:
    task = check_file(str(ROOT / "tasks" / "peg_in_hole.sk")).task
    assert task is not None
    return task


def test_units_convert_to_si() -> None:
    assert parse_unit("mm").scale == pytest.approx(1e-3)
    assert parse_unit("deg").scale == pytest.approx(math.pi / 180)
    assert parse_unit("Nm/rad").dim == (2, 1, -2, -1)
    assert parse_unit("mm/s").scale == pytest.approx(1e-3)
    assert parse_unit("m/s^2").dim == (1, 0, -2, 0)
    assert parse_unit("N*s/m").dim == (0, 1, -1, 0)


def test_properties_are_si(peg: TaskModel) -> None:
    box = peg.object("box")
    assert box is not None
    assert box.properties["hole_radius"] == ScalarValue(value=0.0075, unit="m")
    size = box.properties["size"]
    assert isinstance(size, VectorValue) and size.values == pytest.approx([0.12, 0.12, 0.1])
    pose = box.properties["pose"]
    assert isinstance(pose, PoseValue) and pose.position == pytest.approx((0.55, 0.0, 0.3))
    arm = peg.object("arm")
    assert arm is not None and arm.properties["start"] == RefValue(object="home")
    force = peg.skill("peg_insertion").parameter("force")  # type: ignore[union-attr]
    assert force is not None and force.prior is not None
    assert (force.prior.mean, force.prior.std) == (-3.0, 4.0)  # type: ignore[union-attr]


def test_rpy_in_degrees(tmp_path: Path) -> None:
    text = (
        (ROOT / "tasks" / "peg_in_hole.sk")
        .read_text()
        .replace("pose (0.55, 0.0, 0.30) m", "pose (0.55, 0.0, 0.30) m rpy (0, 0, 90) deg")
    )
    task = check_file(str(tmp_path / "t.sk"), text).task
    assert task is not None
    pose = task.object("box").properties["pose"]  # type: ignore[union-attr]
    assert isinstance(pose, PoseValue) and pose.rpy[2] == pytest.approx(math.pi / 2)


def test_type_hierarchy(peg: TaskModel) -> None:
    assert peg.ancestors("Peg") == ["Peg", "Object", "Entity"]
    assert peg.is_subtype("Pose", "Location") and not peg.is_subtype("Location", "Pose")
    assert {o.name for o in peg.objects_of_type("Object")} == {"peg", "box"}


def test_world_graph(peg: TaskModel) -> None:
    world = peg.world_graph()
    assert world.holds("at", "arm", "home")
    assert world.related("arm", "holding") == ["peg"]
    assert world.is_a("box", "Object") and world.type_of("box") == "HoleBox"
    assert "above_box" in world.objects_of_type("Location")
    world.remove_fact("at", "arm", "home")
    world.add_fact("at", "arm", "above_box")
    assert not world.holds("at", "arm", "home") and world.holds("at", "arm", "above_box")
    assert world.graph.has_edge("arm", "above_box", key="at")
    assert world.types.has_edge("Pose", "Location")
    world.add_fact("triple", "a", "b", "c")
    assert world.graph.nodes["triple(a,b,c)"]["kind"] == "fact"


def test_predicates_know_whether_they_are_fluents(peg: TaskModel) -> None:
    assert peg.predicate("at").fluent  # type: ignore[union-attr]
    assert not peg.predicate("approach_of").fluent  # type: ignore[union-attr]


def test_task_model_round_trips_and_is_deterministic(peg: TaskModel) -> None:
    again = check_file(str(ROOT / "tasks" / "peg_in_hole.sk")).task
    assert again is not None
    assert again.model_dump_json() == peg.model_dump_json()
    assert TaskModel.model_validate_json(peg.model_dump_json()) == peg


def test_fix_and_free(tmp_path: Path) -> None:
    text = (
        (ROOT / "tasks" / "peg_in_hole.sk")
        .read_text()
        .replace(
            "    evaluations 400",
            "    evaluations 400\n    fix peg_insertion.radius = 12 mm\n"
            "    free go_to_linear.speed in [50, 300] mm/s",
        )
    )
    task = check_file(str(tmp_path / "t.sk"), text).task
    assert task is not None
    radius = task.skill("peg_insertion").parameter("radius")  # type: ignore[union-attr]
    assert radius is not None and not radius.learnable and radius.default == pytest.approx(0.012)
    speed = task.skill("go_to_linear").parameter("speed")  # type: ignore[union-attr]
    assert speed is not None and speed.learnable
    assert (speed.low, speed.high) == pytest.approx((0.05, 0.3))
