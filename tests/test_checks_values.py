"""The checker refuses nonsense values: property bounds (world values, defaults, randomised
values), plug-in names, free ranges, reward arguments, learn settings, relative poses and
start configurations. Every refusal is a located diagnostic, never a traceback."""

from __future__ import annotations

import math
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skilang.formatter import format_text
from skilang.frontend import check_file
from skilang.schema import (
    LEARN_SETTINGS,
    MAX_SEED,
    OPTIMIZERS,
    PLUGIN_FAMILIES,
    REWARD_TERMS,
    WEIGHT,
    plugin_names,
)

ROOT = Path(__file__).resolve().parent.parent

TASK = """use stdlib.manipulation
world {
    iiwa: Robot { model "iiwa14" }
    arm: Arm { robot iiwa, start home, tool "peg" }
    home: Pose { joints (0, 0, 0, 0, 0, 0, 0) rad }
    peg: Peg { radius 5 mm, length 60 mm, mass 0.05 kg }
    box: HoleBox { pose (0.5, 0, 0.3) m, size (120, 120, 100) mm, hole_radius 7.5 mm }
    above: Pose { relative_to box, offset (0, 0, 0.1) m }
    at(arm, home)
    holding(arm, peg)
    approach_of(above, box)
WORLD
}
goal inserted(peg, box)
REST
"""

Diag = tuple[str, int, int, str]


def diagnostics(
    tmp_path: Path, world: str = "", rest: str = "", text: str | None = None
) -> list[Diag]:
    path = tmp_path / "task.sk"
    path.write_text(
        text if text is not None else TASK.replace("WORLD", world).replace("REST", rest)
    )
    result = check_file(str(path))
    return [
        (d.code, d.line, d.column, d.message) for d in result.diagnostics if d.severity == "error"
    ]


def codes(found: list[Diag]) -> list[str]:
    return [d[0] for d in found]


# ---- bounds of world values ------------------------------------------------------------------


@pytest.mark.parametrize(
    "obj",
    [
        "q: Peg { radius -5 mm }",
        "q: Peg { radius 0 mm }",
        "q: Peg { length 0 m }",
        "q: Peg { mass -1 kg }",
        "q: Peg { mass 0 g }",
        "q: HoleBox { pose (0, 0, 0) m, hole_radius -1 mm }",
        "q: HoleBox { pose (0, 0, 0) m, hole_depth 0 mm }",
        "q: HoleBox { pose (0, 0, 0) m, size (100, -1, 100) mm }",
        "q: PushObject { pose (0, 0, 0) m, size (0, 100, 100) mm }",
        "q: PushObject { pose (0, 0, 0) m, friction -0.1 }",
    ],
)
def test_stdlib_values_outside_their_bounds_are_e310(tmp_path: Path, obj: str) -> None:
    found = diagnostics(tmp_path, f"    {obj}")
    assert codes(found) == ["E310"], found
    _, line, column, message = found[0]
    assert line == 12
    # located at the offending value (for a vector: the component)
    assert column > obj.index("{") + 4 and "must be" in message
    assert any(word in message for word in ("> 0", ">= 0")), message
    assert "'q'" in message


def test_bound_values_themselves_follow_open_and_closed_ends(tmp_path: Path) -> None:
    ok = "    q: PushObject { pose (0, 0, 0) m, size (1, 1, 1) um, friction 0, mass 1 g }"
    assert diagnostics(tmp_path, ok) == []


def test_vector_component_is_located(tmp_path: Path) -> None:
    obj = "    q: HoleBox { pose (0, 0, 0) m, size (100, 100, -5) mm }"
    (found,) = diagnostics(tmp_path, obj)
    assert found[:3] == ("E310", 12, obj.index("-5") + 1)
    assert "component 3" in found[3]


@settings(max_examples=40, deadline=None)
@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_any_radius_is_refused_exactly_when_not_positive(value: float) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        found = diagnostics(Path(d), f"    q: Peg {{ radius {value!r} mm }}")
    assert codes(found) == ([] if value * 1e-3 > 0 else ["E310"])  # compared in SI (m)


def test_bounds_are_a_language_mechanism_not_a_stdlib_list(tmp_path: Path) -> None:
    text = """type Tank {
    volume: scalar in [0, 10]
    level: length >= 1 mm < 2 m = 5 mm
    pressure: force > 0 <= 10 kN
}
world {
    t1: Tank { volume 11, level 0.5 mm, pressure 10 kN }
    t2: Tank { volume 10, pressure 10001 N }
}
"""
    found = [d for d in diagnostics(tmp_path, text=text) if d[0] != "E601"]  # no goal: fine
    lines = text.splitlines()
    assert [(c, line, col) for c, line, col, _ in found] == [
        ("E310", 7, lines[6].index("11") + 1),
        ("E310", 7, lines[6].index("0.5") + 1),
        ("E310", 8, lines[7].index("10001") + 1),
    ]
    assert "in [0, 10]" in found[0][3]
    assert ">= 0.001 m and < 2 m" in found[1][3]


@pytest.mark.parametrize(
    ("decl", "column"),
    [
        ("x: string > 0", 15),  # not a quantity
        ("x: pose >= 0", 13),
        ("x: length > 0 > 1 m", 19),  # two lower bounds
        ("x: length > 1 m < 1 m", 15),  # admits nothing
        ("x: length in [2, 1] m", 19),
    ],
)
def test_bad_bounds_are_e311(tmp_path: Path, decl: str, column: int) -> None:
    found = diagnostics(tmp_path, text=f"type A {{\n    {decl}\n}}\n")
    assert [(c, line) for c, line, _, _ in found] == [("E311", 2)], found
    assert found[0][2] == column


def test_a_bound_needs_a_unit_unless_it_is_zero(tmp_path: Path) -> None:
    found = diagnostics(tmp_path, text="type A {\n    x: length > 5\n}\n")
    assert codes(found) == ["E403"]


def test_a_default_outside_the_bounds_is_e310(tmp_path: Path) -> None:
    found = diagnostics(tmp_path, text="type A {\n    x: length > 0 = -1 mm\n}\n")
    assert [(c, line, col) for c, line, col, _ in found] == [("E310", 2, 21)]


def test_the_task_model_carries_the_bounds(tmp_path: Path) -> None:
    path = tmp_path / "t.sk"
    path.write_text(TASK.replace("WORLD", "").replace("REST", ""))
    task = check_file(str(path)).task
    assert task is not None
    peg = task.type("Peg")
    assert peg is not None
    radius = next(p for p in peg.properties if p.name == "radius")
    assert radius.bounds is not None
    assert (radius.bounds.low, radius.bounds.low_open, radius.bounds.high) == (0.0, True, None)


def test_formatter_keeps_comparisons_whole() -> None:
    text = "type A {\n    x: length >= 0 <= 5 mm\n    y: mass > 0\n}\n"
    assert format_text(text) == text
    assert format_text("type A {\n    x: length>=0<=5 mm\n}\n") == (
        "type A {\n    x: length >= 0 <= 5 mm\n}\n"
    )


# ---- randomised values -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("line", "ok"),
    [
        ("peg.radius += normal(0, 1) mm", False),  # unbounded
        ("peg.radius += normal(0, 1) mm clip 4 mm", True),
        ("peg.radius += normal(0, 1) mm clip 5 mm", False),  # reaches 0
        ("peg.radius += uniform(-4, 4) mm", True),
        ("peg.radius += uniform(-6, 4) mm clip [-4, 4] mm", True),  # the clip keeps it in
        ("peg.radius = uniform(1, 9) mm", True),
        ("peg.radius = uniform(-1, 9) mm", False),
        ("peg.radius = normal(5, 1) mm clip [1, 9] mm", True),
        ("peg.radius = normal(5, 1) mm", False),
        ("box.size.z += uniform(-99, 0) mm", True),
        ("box.size.z += uniform(-100, 0) mm", False),
        ("peg.mass = uniform(0, 1) kg", False),
        ("box.pose.z += normal(0, 1) mm", True),  # a pose has no bounds
    ],
)
def test_randomisations_that_can_leave_the_bounds_are_e610(
    tmp_path: Path, line: str, ok: bool
) -> None:
    found = diagnostics(tmp_path, rest=f"randomize {{\n    {line}\n}}")
    if ok:
        assert found == []
    else:
        assert codes(found) == ["E610"]
        start = line.index("normal" if "normal" in line else "uniform")
        assert found[0][1:3] == (16, start + 5)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(min_value=-20, max_value=20, allow_nan=False),
    st.floats(min_value=0.01, max_value=20, allow_nan=False),
)
def test_uniform_noise_on_a_radius_is_checked_at_both_ends(low: float, width: float) -> None:
    import tempfile

    high = low + width
    line = f"peg.radius += uniform({low!r}, {high!r}) mm"
    with tempfile.TemporaryDirectory() as d:
        found = diagnostics(Path(d), rest=f"randomize {{\n    {line}\n}}")
    reachable_low = 0.005 + low * 1e-3
    assert codes(found) == ([] if reachable_low > 0 else ["E610"])


def test_setting_one_component_of_a_missing_vector_is_e603(tmp_path: Path) -> None:
    found = diagnostics(
        tmp_path,
        "    p: Pose { joints (0, 0) rad }",
        "randomize {\n    p.position.x = uniform(0, 1) m\n}",
    )
    assert [(c, line, col) for c, line, col, _ in found] == [("E603", 16, 5)]


def test_a_component_beyond_a_vector_of_any_length_is_e603(tmp_path: Path) -> None:
    found = diagnostics(tmp_path, rest="randomize {\n    home.joints.z += uniform(0, 1) rad\n}")
    assert [(c, line, col) for c, line, col, _ in found] == []  # home has 7 joints
    world = "    s2: Pose { joints (0, 0) rad }"
    found = diagnostics(tmp_path, world, "randomize {\n    s2.joints.z += uniform(0, 1) rad\n}")
    assert [(c, line, col) for c, line, col, _ in found] == [("E603", 16, 5)]
    assert "only 2 components" in found[0][3]


# ---- plug-in names ---------------------------------------------------------------------------


def test_plugin_names_come_from_the_entry_points() -> None:
    for family in PLUGIN_FAMILIES.values():
        installed = sorted({ep.name for ep in entry_points(group=family.group)})
        assert list(plugin_names(family.group)) == installed
    assert {"peg", "pusher", "none"} <= set(plugin_names("skilang.tools"))
    assert "iiwa14" in plugin_names("skilang.robots")


@pytest.mark.parametrize(
    ("obj", "listed"),
    [
        ('a2: Arm { tool "hammer" }', "peg"),
        ("a2: Arm { tool hammer }", "pusher"),
        ('r2: Robot { model "/etc/passwd" }', "iiwa14"),
        ('r2: Robot { model "" }', "iiwa14"),
    ],
)
def test_unknown_tools_and_robots_are_e312(tmp_path: Path, obj: str, listed: str) -> None:
    found = diagnostics(tmp_path, f"    {obj}")
    assert [(c, line) for c, line, _, _ in found] == [("E312", 12)]
    path = tmp_path / "task.sk"
    (d,) = [d for d in check_file(str(path)).diagnostics if d.code == "E312"]
    assert listed in " ".join(d.notes)
    assert d.column == 5 + obj.index(obj.split()[-2])


def test_tools_and_robots_may_be_names_or_strings(tmp_path: Path) -> None:
    world = "    a2: Arm { robot r2, tool pusher, start home }\n    r2: Robot { model iiwa14 }"
    found = diagnostics(tmp_path, world)
    assert found == []


def test_a_plugin_value_of_the_wrong_shape_is_e304(tmp_path: Path) -> None:
    assert codes(diagnostics(tmp_path, "    a2: Arm { tool 3 }")) == ["E304"]


def test_checking_plugin_names_imports_no_runtime(tmp_path: Path) -> None:
    path = tmp_path / "t.sk"
    path.write_text(TASK.replace("WORLD", "").replace("REST", ""))
    code = (
        "import sys\nfrom skilang.frontend import check_file\n"
        f"assert check_file({str(path)!r}).ok\n"
        "bad = [m for m in sys.modules if m.startswith(('skilang.runtime', 'mujoco'))]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


# ---- free ranges -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("line", "ok"),
    [
        ("free peg_insertion.path_distance in [0, 30] mm", True),
        ("free peg_insertion.path_distance in [1, 20] mm", True),
        ("free peg_insertion.path_distance in [0, 31] mm", False),
        ("free peg_insertion.path_distance in [-1, 30] mm", False),
        ("free go_to_linear.speed in [0.01, 0.5] m/s", False),
    ],
)
def test_a_free_range_wider_than_the_declared_one_is_e706(
    tmp_path: Path, line: str, ok: bool
) -> None:
    found = diagnostics(
        tmp_path, rest=f"learn {{\n    {line}\n    objective o maximize {{ applied_wrench }}\n}}"
    )
    if ok:
        assert found == []
    else:
        assert [(c, line_, col) for c, line_, col, _ in found] == [
            ("E706", 16, line.index(" in [") + 6)
        ]
        assert "wider than its declared range" in found[0][3]


# ---- reward arguments, learn settings --------------------------------------------------------


def test_every_default_satisfies_its_own_bounds() -> None:
    specs = [WEIGHT, *LEARN_SETTINGS.values()]
    for table in (REWARD_TERMS, OPTIMIZERS):
        specs += [a for t in table.values() for a in t.args.values()]
    for spec in specs:
        if isinstance(spec.default, float | int) and spec.kind not in ("enum", "object"):
            assert spec.violation(float(spec.default)) is None, spec


def test_every_kernel_width_has_a_floor_that_keeps_the_kernel_finite() -> None:
    for term in REWARD_TERMS.values():
        width = term.args.get("width")
        if width is None:
            continue
        assert width.minimum is not None and width.minimum > 0
        assert 0.5 / (width.minimum * width.minimum) < math.inf
        assert width.violation(0.0) is not None and width.violation(1e-200) is not None


@pytest.mark.parametrize(
    "term",
    [
        "ee_distance_to_goal { width 0 }",
        "ee_distance_to_goal { width -1 }",
        "ee_distance_to_goal { width 1e-300 }",
        "ee_distance_to_reference { width 0 mm }",
        "object_pose_divergence { object box, width 0 }",
        "ee_distance_to_box { width 0, min_dist 1 mm }",
        "ee_distance_to_box { width 1 }",  # min_dist 0 would make 1/0 on the axis
        "ee_distance_to_box { width 1, min_dist 0 }",
        "task_completion { value 1e300 }",
        "task_completion weight 1e300",
        "ee_distance_to_goal { min_dist -1 }",
    ],
)
def test_nan_or_inf_making_reward_arguments_are_e702(tmp_path: Path, term: str) -> None:
    found = diagnostics(tmp_path, rest=f"learn {{\n    objective o maximize {{ {term} }}\n}}")
    assert codes(found) == ["E702"], found
    assert found[0][1] == 16


@pytest.mark.parametrize(
    "setting",
    [
        "worlds 0",
        "evaluations 0",
        "evaluations -3",
        "evaluations 1e300",
        "worlds 2000000000",
        "episode 0 s",
        "episode -1 s",
        "episode 1e9 s",
        "episode nan",
        "episode inf",
        "seed -1",
        f"seed {MAX_SEED + 1}",
        "seed 1e30",
        "seed 0.5",
    ],
)
def test_bad_learn_settings_are_e705(tmp_path: Path, setting: str) -> None:
    found = diagnostics(
        tmp_path, rest=f"learn {{\n    {setting}\n    objective o maximize {{ applied_wrench }}\n}}"
    )
    assert [(c, line, col) for c, line, col, _ in found] == [
        ("E705", 16, len(setting.split()[0]) + 6)
    ]


@settings(max_examples=30, deadline=None)
@given(st.integers(min_value=-(2**40), max_value=2**40))
def test_seeds_are_unsigned_32_bit(seed: int) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        found = diagnostics(
            Path(d),
            rest=f"learn {{\n    seed {seed}\n    objective o maximize {{ applied_wrench }}\n}}",
        )
    assert codes(found) == ([] if 0 <= seed <= MAX_SEED else ["E705"])
    assert (LEARN_SETTINGS["seed"].violation(seed) is None) == (0 <= seed <= MAX_SEED)


def test_violation_refuses_non_finite_values() -> None:
    episode = LEARN_SETTINGS["episode"]
    for bad in (math.nan, math.inf, -math.inf, 0.0, -1.0, 1e9):
        assert episode.violation(bad) is not None
    assert episode.violation(18.0) is None
    assert "whole number" in (LEARN_SETTINGS["worlds"].violation(1.5) or "")


# ---- relative poses --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("world", "expected"),
    [
        ("    p1: Pose { relative_to p1 }", [("E611", 12, 28)]),
        ("    p1: Pose { relative_to p2 }\n    p2: Pose { relative_to p1 }", [("E611", 12, 28)]),
        (
            "    p1: Pose { relative_to p2 }\n    p2: Pose { relative_to p3 }\n"
            "    p3: Pose { relative_to p1 }\n    p4: Pose { relative_to p3 }",
            [("E611", 12, 28)],
        ),
        ("    p1: Pose { relative_to arm, offset (0, 0, 1) m }", [("E612", 12, 28)]),
        ("    p1: Pose { relative_to home }", [("E612", 12, 28)]),
        # only where the chain ends: p2 and p3 depend on p1's error
        (
            "    p1: Pose { relative_to iiwa }\n    p2: Pose { relative_to p1 }\n"
            "    p3: Pose { relative_to p2 }",
            [("E612", 12, 28)],
        ),
        ("    p1: Pose { relative_to above }\n    p2: Pose { relative_to p1 }", []),
        ("    p1: Pose { relative_to arm, position (0, 0, 1) m }", []),  # placed by position
    ],
)
def test_relative_poses_must_resolve(
    tmp_path: Path, world: str, expected: list[tuple[str, int, int]]
) -> None:
    found = diagnostics(tmp_path, world)
    assert [(c, line, col) for c, line, col, _ in found] == expected, found


def test_a_deep_relative_chain_is_checked_without_recursion(tmp_path: Path) -> None:
    n = 2000  # deeper than Python's recursion limit
    objs = "\n".join(f"    c{i}: Pose {{ relative_to c{i + 1} }}" for i in range(n))
    found = diagnostics(tmp_path, objs + f"\n    c{n}: Pose {{ relative_to c0 }}")
    assert codes(found) == ["E611"]
    ok = diagnostics(tmp_path, objs + f"\n    c{n}: Pose {{ relative_to box }}")
    assert ok == []


# ---- start configurations --------------------------------------------------------------------


def test_a_one_value_vector_is_not_broadcast(tmp_path: Path) -> None:
    found = diagnostics(tmp_path, "    s2: Pose { joints (0.5) rad }")
    assert [(c, line, col) for c, line, col, _ in found] == [("E304", 12, 23)]
    assert "one value" in found[0][3]


def test_a_one_value_vector_is_fine_where_one_is_declared(tmp_path: Path) -> None:
    text = "type A {\n    q: angle[1]\n}\nworld {\n    a: A { q (0.5) rad }\n}\n"
    assert codes(diagnostics(tmp_path, text=text)) == ["E601"]  # no goal, nothing else


@pytest.mark.parametrize("n", [2, 6, 8, 20])
def test_start_configurations_of_other_lengths_are_e613(tmp_path: Path, n: int) -> None:
    joints = ", ".join(["0"] * n)
    world = f"    s2: Pose {{ joints ({joints}) rad }}"
    rand = "randomize {\n    arm.start from known { home } unknown { s2 }\n}"
    found = diagnostics(tmp_path, world, rand)
    assert [(c, line, col) for c, line, col, _ in found] == [("E613", 12, 23)]
    assert f"{n} joint values" in found[0][3] and "'home' has 7" in found[0][3]


def test_the_nominal_start_counts_as_a_start_configuration(tmp_path: Path) -> None:
    world = "    s2: Pose { joints (0, 0, 0) rad }\n    a2: Arm { robot iiwa, start s2 }"
    found = diagnostics(tmp_path, world)
    assert codes(found) == ["E613"]


def test_start_configurations_of_one_length_are_accepted(tmp_path: Path) -> None:
    world = "    s2: Pose { joints (0, 0, 0, 0, 0, 0, 1) rad }"
    rand = "randomize {\n    arm.start from known { home, s2 }\n}"
    assert diagnostics(tmp_path, world, rand) == []


# ---- the example tasks -----------------------------------------------------------------------


@pytest.mark.parametrize("path", sorted((ROOT / "tasks").glob("*.sk")), ids=lambda p: p.name)
def test_example_tasks_still_check(path: Path) -> None:
    assert check_file(str(path)).ok
