"""The whole compile pipeline on every example task, with the real planners and VAL."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import PICK_WITH_A_PEG_TOOL

from skilang.compiler import OUTPUT_FILES, compile_file, write_outputs
from skilang.val import parse_pddl, validate_plan

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
TASKS = sorted((ROOT / "tasks").glob("*.sk"))
PLANNERS = ["fast-downward", "pyperplan"]


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_every_task_compiles_and_its_plan_validates(
    task: Path, planner: str, tmp_path: Path
) -> None:
    result = compile_file(str(task), planner=planner)
    assert result.ok, [d.message for d in result.diagnostics]
    assert result.pddl is not None and result.plan is not None
    written = write_outputs(result, tmp_path)
    assert [p.name for p in written] == list(OUTPUT_FILES)
    domain = (tmp_path / "domain.pddl").read_text()
    problem = (tmp_path / "problem.pddl").read_text()
    parsed = parse_pddl(domain, problem)
    assert parsed.ok, parsed.output
    check = validate_plan(domain, problem, (tmp_path / "plan.txt").read_text())
    assert check.ok, check.output


def test_paper_tasks_have_two_step_plans() -> None:
    peg = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert peg.plan is not None and peg.scenario is not None
    assert [s.skill for s in peg.plan.steps] == ["go_to_linear", "peg_insertion"]
    assert peg.plan.steps[1].args == {
        "arm": "arm",
        "peg": "peg",
        "box": "box",
        "approach": "above_box",
    }
    assert [p.name for p in peg.scenario.parameters] == [
        "peg_insertion.force",
        "peg_insertion.radius",
        "peg_insertion.path_velocity",
    ]
    force = peg.scenario.parameters[0]
    assert (force.low, force.high, force.unit) == (-10.0, 0.0, "N")
    assert force.prior is not None and force.prior.kind == "normal"
    radius = peg.scenario.parameters[1]
    assert radius.high == pytest.approx(0.07) and radius.unit == "m"
    push = compile_file(str(ROOT / "tasks" / "push.sk"))
    assert push.plan is not None and push.scenario is not None
    assert [s.skill for s in push.plan.steps] == ["go_to_linear", "push"]
    assert len(push.scenario.parameters) == 4


def test_planning_task_needs_many_steps() -> None:
    result = compile_file(str(ROOT / "tasks" / "peg_sorting.sk"))
    assert result.plan is not None and len(result.plan.steps) >= 8


def test_outputs_are_byte_identical(tmp_path: Path) -> None:
    task = ROOT / "tasks" / "peg_in_hole.sk"
    for out in ("a", "b"):
        write_outputs(compile_file(str(task)), tmp_path / out)
    for name in OUTPUT_FILES:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_scenario_is_complete_json(tmp_path: Path) -> None:
    write_outputs(compile_file(str(ROOT / "tasks" / "peg_in_hole.sk")), tmp_path)
    data = json.loads((tmp_path / "scenario.json").read_text())
    assert data["budget"] == {
        "evaluations": 400,
        "worlds": 7,
        "episode_s": 18.0,
        "seed": 0,
        "race": None,
        "episodes": None,
    }
    assert data["optimizer"] == {"name": "default", "options": {"initial_samples": 60}}
    assert [o["name"] for o in data["objectives"]] == ["insertion", "force"]
    assert data["require_success"] == 0.9  # `require success >= 90 %`
    assert data["task"]["learning"]["require_success"] == 0.9
    perturb = data["randomization"]["perturbations"][0]
    assert perturb["clip_high"] == pytest.approx(0.008)
    assert data["randomization"]["starts"][0]["unknown"][0] == "u1"
    from skilang.scenario import Scenario

    assert Scenario.model_validate(data).parameter("peg_insertion.force") is not None


UNSOLVABLE = """use stdlib.manipulation
world {
    arm: Arm { start home }
    home: Pose { joints (0, 0, 0, 0, 0, 0, 0) rad }
    slot: Pose { position (0.55, 0, 0.3) m }  // in reach: 0.4 m bends the elbow too far
    peg: Peg { radius 5 mm }
    object_at(peg, slot)
    at(arm, home)
}
// pick needs hand_empty, which nothing ever makes true here
goal holding(arm, peg)
"""


def test_unreachable_and_unsolvable_goals(tmp_path: Path) -> None:
    result = compile_file(str(tmp_path / "t.sk"), text=UNSOLVABLE)
    codes = [d.code for d in result.diagnostics]
    assert "E801" in codes  # hand_empty is never added: relaxed reachability catches it
    # Held, the peg is nowhere; placed, it is not held: both at once is impossible.
    held = "    holding(arm, peg)\n    approach_of(home, home)\n"  # place(.., home, home) applies
    blocked = UNSOLVABLE.replace("    object_at(peg, slot)\n", held).replace(
        "goal holding(arm, peg)", "goal holding(arm, peg), object_at(peg, home)"
    )
    for planner in PLANNERS:
        result = compile_file(str(tmp_path / "t.sk"), text=blocked, planner=planner)
        errors = [d for d in result.diagnostics if d.severity == "error"]
        assert [d.code for d in errors] == ["E802"], [d.message for d in errors]
        goal_line = blocked.splitlines().index("goal holding(arm, peg), object_at(peg, home)")
        assert errors[0].line == goal_line + 1


def test_missing_implementation_is_a_warning() -> None:
    result = compile_file(str(ROOT / "tasks" / "blocksworld.sk"))
    assert result.ok
    warned = sorted({d.message.split("'")[1] for d in result.diagnostics if d.code == "W103"})
    assert warned and set(warned) <= {"pick_up", "put_down", "stack", "unstack"}
    (d,) = [d for d in result.diagnostics if d.code == "W103" and "'stack'" in d.message]
    assert d.line == 23 and d.column == 1


def test_a_plan_with_nothing_to_learn_is_warned_with_the_free_line(tmp_path: Path) -> None:
    # the paper's peg task with its three learnables fixed: `skilang learn` would refuse it
    text = (ROOT / "tasks" / "peg_in_hole.sk").read_text()
    fixed = text.replace(
        "    evaluations 400\n",
        "    evaluations 400\n    fix peg_insertion.force = -3 N\n"
        "    fix peg_insertion.radius = 12 mm\n    fix peg_insertion.path_velocity = 0.03 m/s\n",
    )
    result = compile_file(str(tmp_path / "t.sk"), text=fixed)
    assert result.ok and result.scenario is not None and not result.scenario.parameters
    (d,) = [d for d in result.diagnostics if d.code == "W108"]
    assert d.severity == "warning"
    assert (d.line, d.column) == (fixed.splitlines().index("learn {") + 1, 1)  # the learn block
    assert "no learnable parameter" in d.message
    assert "free it in the learn block, e.g. `free go_to_linear.speed`" in d.message
    assert "peg_insertion.force" in d.message  # the fixed ones are named
    # a task with learnables, or a planning-only task (no learn block, no parameters): none
    for task in ("peg_in_hole.sk", "blocksworld.sk"):
        plain = compile_file(str(ROOT / "tasks" / task))
        assert plain.ok and "W108" not in {d.code for d in plain.diagnostics}


def test_a_peg_tool_without_a_held_peg_is_warned_where_it_is_named(tmp_path: Path) -> None:
    result = compile_file(str(tmp_path / "t.sk"), text=PICK_WITH_A_PEG_TOOL)
    assert result.ok
    (d,) = [d for d in result.diagnostics if d.code == "W109"]
    assert (d.line, d.column) == (3, 28)  # at `tool "peg"`
    assert "'arm' has the tool \"peg\"" in d.message and "flange is bare" in d.message
    assert "step 2 pick(arm, peg, a, above_a) cannot grasp with it" in d.message
    assert 'give the arm `tool "gripper"`' in d.message and "`holding(arm, peg)`" in d.message
    # the default tool is the peg tool: warned at the arm, since a planned step grasps
    default = PICK_WITH_A_PEG_TOOL.replace(', tool "peg"', "")
    (d,) = [d for d in compile_file(str(tmp_path / "t.sk"), text=default).diagnostics
            if d.code == "W109"]  # fmt: skip
    assert (d.line, d.column) == (3, 5)
    # a gripper, or a peg tool holding its peg (the paper's task): nothing to say
    gripper = PICK_WITH_A_PEG_TOOL.replace('tool "peg"', 'tool "gripper"')
    for ok in (compile_file(str(tmp_path / "t.sk"), text=gripper),
               compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))):  # fmt: skip
        assert ok.ok and "W109" not in {d.code for d in ok.diagnostics}
    # an explicit peg tool with nothing to grasp is still a bare flange, said so
    moved = """use stdlib.manipulation
world {
    arm: Arm { start home, tool "peg" }
    home: Pose { joints (0, 0.2652, 0, -1.5307, 0, 1.3456, 0) rad }
    there: Pose { position (0.5, 0, 0.4) m }
    at(arm, home)
}
goal at(arm, there)
"""
    (d,) = [d for d in compile_file(str(tmp_path / "t.sk"), text=moved).diagnostics
            if d.code == "W109"]  # fmt: skip
    assert (d.line, d.column) == (3, 28) and 'or write `tool "none"`' in d.message
    assert "W109" not in {
        d.code
        for d in compile_file(
            str(tmp_path / "t.sk"), text=moved.replace(', tool "peg"', "")
        ).diagnostics
    }  # the default tool, never asked to grasp: a bare flange is what it is
