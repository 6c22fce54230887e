"""One bad input per diagnostic code: each asserts the code, the line and the column.

In every source below, `@@` marks where the diagnostic must point; it is removed before
checking. Planner-level codes (E802, E803) and W103, W108, W109 are covered in
tests/test_compile.py.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path

import pytest

from skilang.codes import CODES
from skilang.diagnostics import render_text
from skilang.frontend import check_file
from skilang.plugins import REWARD_PLUGINS, PluginFamily

WORLD = """use stdlib.manipulation
world {
    iiwa: Robot { model "iiwa14" }
    arm: Arm { robot iiwa, start home }
    home: Pose { joints (0, 0, 0, 0, 0, 0, 0) rad }
    p2: Pose { position (0.5, 0, 0.3) m }
    peg: Peg { radius 5 mm }
    box: HoleBox { pose (0.5, 0, 0.3) m }
    at(arm, home)
    holding(arm, peg)
    approach_of(p2, box)
%s
}
goal inserted(peg, box)
"""

#: The box of WORLD, to give it more properties.
BOX = "box: HoleBox { pose (0.5, 0, 0.3) m"

LEARN = (
    WORLD.replace("%s", "")
    + """learn {
    evaluations 10
%s
}
"""
)

CASES: dict[str, str] = {
    "E001": "type A : @@: B\n",
    "E002": "type A {\n    x: length@@",
    "E201": "type A\ntype @@A\n",
    "E202": "type A : @@Missing\n",
    "E203": "use stdlib.manipulation\nskill s(a: Arm) {\n    pre @@nothing(a)\n"
    "    post hand_empty(a)\n}\n",
    "E204": WORLD % "    at(arm, @@nowhere)",
    "E205": LEARN % "    fix @@no_skill.force = 1 N",
    "E206": LEARN % "    fix peg_insertion.@@nothing = 1 N",
    "E207": "use stdlib.manipulation\nskill s(a: Arm) {\n    pre at(a, @@where)\n"
    "    post hand_empty(a)\n}\n",
    "E208": "type A : @@B\ntype B : A\n",
    "E209": "skill s() {\n    param @@name: real = 1\n}\n",
    "E210": "use stdlib.manipulation\nskill s(a: Arm, b: Arm) {\n    pre hand_empty(a)\n"
    "    post hand_empty(b), @@a != b\n}\n",
    "E211": "use stdlib.manipulation\nskill s(a: Arm) {\n    pre hand_empty(a), @@a == a\n"
    "    post not hand_empty(a)\n}\n",
    "E301": WORLD % "    holding(arm, @@home)",
    "E302": WORLD % "    @@hand_empty(arm, peg)",
    "E303": WORLD % "    q: Peg { @@colour 3 }",
    "E304": WORLD % "    q: Peg { radius @@(1, 2) mm }",
    "E305": "type A {\n    width: @@bananas\n}\n",
    "E306": "type A {\n    width: @@length[1.5]\n}\n",
    "E310": WORLD % "    q: Peg { radius @@-5 mm }",
    "E311": "type A {\n    name: string @@> 0\n}\n",
    "E312": WORLD % '    a2: Arm { tool @@"hammer" }',
    "E313": LEARN % "    objective o maximize { @@broken_term }",
    "E401": WORLD % "    q: Peg { radius 5 @@furlong }",
    "E402": WORLD % "    q: Peg { radius 5 @@N }",
    "E403": WORLD % "    q: Peg { radius @@5 }",
    "E404": WORLD % "    q: Peg { radius @@1e400 mm }",
    "E501": "skill s() {\n    learn x: real @@in [5, 1] N\n}\n",
    "E502": "skill s() {\n    learn x: real in [0, 1] N = @@2\n}\n",
    "E503": "skill s() {\n    learn x: real in [0, 1] N prior normal(0.5, @@0) N\n}\n",
    "E504": "skill s() {\n    learn x: choice { a, b } = @@c\n}\n",
    "E505": "skill s() {\n    learn @@x: real\n}\n",
    "E506": "skill s() {\n    learn n: int in [0, 5] = @@1.5\n}\n",
    "E507": 'skill s() {\n    param x: real in [0, 5] = @@"fast"\n}\n',
    "E601": "use stdlib.manipulation\n@@world {\n    iiwa: Robot\n}\n",
    "E602": WORLD.replace("goal", "randomize {\n    arm.start from known { home, @@p2 }\n}\ngoal")
    % "",
    "E603": WORLD.replace("goal", "randomize {\n    @@box.pose.w += normal(0, 1) mm\n}\ngoal") % "",
    "E604": WORLD.replace("goal", "randomize {\n    box.pose.x += normal(0, @@0) mm\n}\ngoal") % "",
    "E605": WORLD.replace(
        "goal",
        "randomize {\n    box.pose.x += normal(0, 1) mm\n    @@box.pose.x += uniform(0, 1) mm\n}"
        "\ngoal",
    )
    % "",
    "E606": "use stdlib.manipulation\n@@goal hand_empty(arm)\n",
    "E610": WORLD.replace("goal", "randomize {\n    peg.radius += @@normal(0, 1) mm\n}\ngoal") % "",
    "E611": WORLD % "    a1: Pose { relative_to @@a2 }\n    a2: Pose { relative_to a1 }",
    "E612": WORLD % "    a1: Pose { relative_to @@arm, offset (0, 0, 1) m }",
    "E613": WORLD.replace("goal", "randomize {\n    arm.start from known { home, s2 }\n}\ngoal")
    % "    s2: Pose { joints @@(0, 0) rad }",
    "E614": WORLD % "    q: Peg { mass @@2000 kg }",
    "E615": WORLD.replace("goal", "randomize {\n    box.pose.x += normal(0, @@1) m\n}\ngoal") % "",
    "E620": WORLD % "    q: PushObject { pose (0.3, 0.3, @@-0.1) m }",
    "E621": WORLD % "    q: Pose { position @@(20, 0, 0) m }",
    "E622": WORLD % "    q: PushObject { pose @@(0, 0, 0) m }",
    "E623": WORLD
    % "    q: PushObject { pose (0.3, 0.3, 0) m }\n    r: PushObject { pose @@(0.32, 0.3, 0) m }",
    "E624": WORLD.replace(BOX, BOX + ", hole_radius 4 mm").replace("goal ins", "goal @@ins") % "",
    "E625": WORLD.replace(BOX, BOX + ", hole_depth @@200 mm") % "",
    "E626": WORLD % "    @@far: Pose { position (0.95, 0, 0.3) m }\n    approach_of(far, box)",
    "E701": LEARN % "    objective o maximize { @@no_such_term }",
    "E702": LEARN % "    objective o maximize { ee_distance_to_goal { @@colour 3 } }",
    "E703": LEARN % "    optimizer @@simulated_annealing",
    "E704": LEARN % "    optimizer hypermapper { @@temperature 3 }",
    "E705": LEARN % "    @@budget 3",
    "E706": LEARN % "    fix peg_insertion.force = -3 N\n    free @@peg_insertion.force",
    "E707": LEARN % "    @@objective o maximize { }",
    "E720": LEARN % "    require @@speed >= 90 %",
    "E721": LEARN % "    require success >= @@120 %",
    "E722": LEARN % "    require success >= 90 %\n    @@require success >= 0.8",
    "E723": LEARN % "    require success @@> 90 %",
    "E724": LEARN % "    require touchdown <= @@30 %",
    "E725": LEARN % "    race @@4",
    "E801": WORLD.replace("goal inserted(peg, box)", "goal @@approach_of(home, box)") % "",
    "W101": WORLD.replace(
        "world {",
        "predicate rested(a: Arm)\nskill @@rest(a: Arm) {\n"
        "    pre hand_empty(a)\n    post rested(a)\n}\nworld {",
    )
    % "",
    "W102": WORLD % "    @@spare: Peg { radius 5 mm }",
    "W104": WORLD.replace("%s", "") + "@@learn {\n    evaluations 3\n}\n",
    "W107": LEARN % "    @@require touchdown <= 30 N",
    "W106": WORLD.replace("goal", "randomize {\n    box.pose.z += @@uniform(-0.5, 0) m\n}\ngoal")
    % "",
    "W110": WORLD.replace("goal", "randomize {\n    box.pose.x += uniform(0, 0.4) m\n}\ngoal")
    % "    @@above: Pose { relative_to box, offset (0, 0, 0.1) m }\n    approach_of(above, box)",
}


def _broken_reward_term() -> AbstractContextManager[object]:
    """An installed reward term that is not one: registered in code through a view of its
    family that checks nothing, so that loading it through the family fails the interface
    check, as a broken installed plug-in does."""
    lenient: PluginFamily[object] = PluginFamily(REWARD_PLUGINS.group, "reward term", "anything")
    return lenient.registered_as("broken_term", object())


#: What a case needs in this process besides its source.
SETUP: dict[str, Callable[[], AbstractContextManager[object]]] = {"E313": _broken_reward_term}

# Tested below, in test_compile.py or (W105, a planner time limit) in test_planners.py.
NOT_HERE = {"E003", "E101", "E102", "E802", "E803", "W103", "W105", "W108", "W109"}
NOT_HERE |= {"E004", "E005", "E006", "E103", "E104", "E105"}  # files and `use`: test_inputs.py


def _locate(marked: str) -> tuple[str, int, int]:
    index = marked.index("@@")
    text = marked.replace("@@", "", 1)
    line = marked.count("\n", 0, index) + 1
    column = index - (marked.rfind("\n", 0, index) + 1) + 1
    return text, line, column


def test_every_code_has_a_case() -> None:
    assert set(CASES) | NOT_HERE == set(CODES)


@pytest.mark.parametrize("code", sorted(CASES))
def test_diagnostic(code: str, tmp_path: Path) -> None:
    text, line, column = _locate(CASES[code])
    path = tmp_path / "task.sk"
    path.write_text(text)
    with SETUP.get(code, contextlib.nullcontext)():
        result = check_file(str(path))
    found = [d for d in result.diagnostics if d.code == code]
    assert found, f"expected {code}, got {[(d.code, d.message) for d in result.diagnostics]}"
    d = found[0]
    assert (d.line, d.column) == (line, column), render_text(d, result.sources)
    assert d.file == str(path)
    rendered = render_text(d, result.sources)
    assert rendered.startswith(f"{path}:{line}:{column}: {d.severity}[{code}]: ")
    assert "^" in rendered
    if code.startswith("E"):
        assert not result.ok


def test_unreadable_file_is_e003(tmp_path: Path) -> None:
    path = tmp_path / "bad.sk"
    path.write_bytes(b"type A\n\xff\xfe\n")
    result = check_file(str(path))
    assert [d.code for d in result.diagnostics] == ["E003"]
    missing = check_file(str(tmp_path / "missing.sk"))
    assert [d.code for d in missing.diagnostics] == ["E003"]


def test_missing_module_is_e101(tmp_path: Path) -> None:
    path = tmp_path / "t.sk"
    path.write_text("type A\nuse stdlib.no_such_module\n")
    (d,) = check_file(str(path)).diagnostics
    assert (d.code, d.line, d.column) == ("E101", 2, 1)


def test_world_in_module_is_e102(tmp_path: Path) -> None:
    (tmp_path / "lib.sk").write_text("type A\nworld {\n    a: A\n}\n")
    path = tmp_path / "t.sk"
    path.write_text('use "lib.sk"\n')
    diags = check_file(str(path)).diagnostics
    (d,) = [d for d in diags if d.code == "E102"]
    assert (d.line, d.column) == (2, 1)
    assert d.file.endswith("lib.sk")


def test_all_semantic_errors_in_one_run(tmp_path: Path) -> None:
    text = WORLD % "    at(arm, nowhere)\n    holding(arm, home)\n    q: Peg { radius 5 N }"
    path = tmp_path / "t.sk"
    path.write_text(text)
    codes = sorted(d.code for d in check_file(str(path)).diagnostics)
    assert codes == ["E204", "E301", "E402"]


def test_force_in_mm_names_both_units(tmp_path: Path) -> None:
    path = tmp_path / "t.sk"
    path.write_text("skill s() {\n    learn f: real in [-10, 0] N = 3 mm\n}\n")
    (d,) = check_file(str(path)).diagnostics
    assert d.code == "E402"
    assert "force" in d.message and "'mm'" in d.message and "length" in d.message


def test_e801_names_the_precondition_that_can_never_hold(tmp_path: Path) -> None:
    # the paper's peg task without `holding(arm, peg)`: the insertion needs the held peg, and
    # the one skill that could give it (pick) needs an approach pose of the peg nothing states
    path = tmp_path / "t.sk"
    path.write_text(WORLD.replace("    holding(arm, peg)\n", "") % "")
    (d,) = [d for d in check_file(str(path)).diagnostics if d.code == "E801"]
    assert (d.line, d.column) == (13, 6)  # the goal literal, as before
    assert "peg_insertion, the skill that adds it, needs 'holding(arm, peg)'" in d.message
    assert "which can never hold: no world fact states it" in d.message
    assert "pick, the skill that adds it, needs 'approach_of(?approach, peg)'" in d.message
    assert d.message.endswith("which no world fact states and no skill adds")
    # a precondition no skill adds at all is named with that reason directly
    lone = tmp_path / "lone.sk"
    lone.write_text(
        "type T\npredicate ready(x: T)\npredicate done(x: T)\n"
        "skill finish(x: T) {\n    pre ready(x)\n    post done(x)\n}\n"
        "world {\n    a: T\n}\ngoal done(a)\n"
    )
    (d,) = [d for d in check_file(str(lone)).diagnostics if d.code == "E801"]
    assert d.message == (
        "goal 'done(a)' is unreachable: finish, the skill that adds it, needs 'ready(a)', "
        "which no world fact states and no skill adds"
    )
