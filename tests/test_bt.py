"""The behaviour-tree back end: spec, BT.CPP export, text rendering, registry, py_trees."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import py_trees
import pytest

from skilang import registry
from skilang.bt.btcpp import to_btcpp_xml
from skilang.bt.pytrees_builder import build_pytrees, world_model
from skilang.bt.skill_behaviour import SkillBehaviour, SymbolicSkill
from skilang.bt.spec import (
    ApplyEffectsNode,
    CheckConditionsNode,
    ParallelNode,
    RunSkillNode,
    SelectorNode,
    SequenceNode,
    TreeBuildError,
    TreeSpec,
    build_tree,
)
from skilang.bt.text import render_text
from skilang.frontend import check_file
from skilang.model import Condition, TaskModel
from skilang.plan import Plan, PlanStep

Status = py_trees.common.Status
ROOT = Path(__file__).resolve().parent.parent


# ---- fixtures -------------------------------------------------------------------------------


def _task(name: str) -> TaskModel:
    result = check_file(str(ROOT / "tasks" / f"{name}.sk"))
    assert result.ok, result.diagnostics
    assert result.task is not None
    return result.task


@pytest.fixture(scope="module")
def peg_in_hole() -> TaskModel:
    return _task("peg_in_hole")


@pytest.fixture(scope="module")
def peg_sorting() -> TaskModel:
    return _task("peg_sorting")


pytestmark = pytest.mark.usefixtures("clean_trees")


def _plan(*steps: tuple[str, dict[str, str]]) -> Plan:
    return Plan(
        planner="hand",
        steps=[PlanStep(index=i, skill=s, args=a) for i, (s, a) in enumerate(steps, start=1)],
    )


def _go(frm: str, to: str) -> tuple[str, dict[str, str]]:
    return "go_to_linear", {"arm": "arm", "from": frm, "to": to}


def peg_in_hole_plan() -> Plan:
    return _plan(
        _go("home", "above_box"),
        ("peg_insertion", {"arm": "arm", "peg": "peg", "box": "box", "approach": "above_box"}),
    )


def peg_sorting_steps() -> list[tuple[str, dict[str, str]]]:
    steps: list[tuple[str, dict[str, str]]] = []
    current = "home"
    for i in (1, 2, 3):
        peg, slot, box, above = f"peg{i}", f"slot{i}", f"box{i}", f"above_box{i}"
        over = f"above_slot{i}"
        steps += [
            _go(current, over),
            ("pick", {"arm": "arm", "obj": peg, "where": slot, "approach": over}),
            _go(over, above),
            ("peg_insertion", {"arm": "arm", "peg": peg, "box": box, "approach": above}),
        ]
        current = above
    return steps


def _run(tree: py_trees.trees.BehaviourTree, max_ticks: int = 20) -> int:
    """Ticks until the root is no longer RUNNING; returns the number of ticks."""
    for tick in range(1, max_ticks + 1):
        tree.tick()
        if tree.root.status != Status.RUNNING:
            return tick
    raise AssertionError(f"still running after {max_ticks} ticks")


def _node(tree: py_trees.trees.BehaviourTree, name: str) -> py_trees.behaviour.Behaviour:
    return next(b for b in tree.root.iterate() if b.name == name)


# ---- the spec -------------------------------------------------------------------------------


def test_spec_has_one_subtree_per_step_with_stable_names(peg_sorting: TaskModel) -> None:
    spec = build_tree(peg_sorting, _plan(*peg_sorting_steps()))
    root = spec.root
    assert isinstance(root, SequenceNode) and root.memory and root.name == "peg_sorting"
    assert len(root.children) == 12
    first = root.children[0]
    assert isinstance(first, SequenceNode) and first.memory
    assert first.name == "step1_go_to_linear"
    assert [c.name for c in first.children] == [
        "step1_pre",
        "step1_run",
        "step1_post",
        "step1_effects",
    ]
    pre, run, post, effects = first.children
    assert isinstance(pre, CheckConditionsNode) and pre.role == "pre"
    assert [c.text() for c in pre.conditions] == ["at(arm, home)", "not at(arm, above_slot1)"]
    assert isinstance(run, RunSkillNode)
    assert run.args == {"arm": "arm", "from": "home", "to": "above_slot1"}
    assert run.fixed == {"speed": 0.15, "stiffness": 500.0} and run.learnable == {}
    assert isinstance(post, CheckConditionsNode) and post.role == "post"
    assert post.observer == "step1_run"
    assert isinstance(effects, ApplyEffectsNode)
    assert [a.text() for a in effects.add] == ["at(arm, above_slot1)"]
    assert [a.text() for a in effects.delete] == ["at(arm, home)"]
    names = [n.name for n in spec.nodes()]
    assert len(names) == len(set(names)) == 1 + 12 * 5
    assert TreeSpec.model_validate_json(spec.model_dump_json()) == spec


def test_spec_binds_learnable_parameters_to_blackboard_keys(peg_in_hole: TaskModel) -> None:
    run = build_tree(peg_in_hole, peg_in_hole_plan()).run_nodes()[1]
    assert run.learnable == {
        "force": "peg_insertion.force",
        "radius": "peg_insertion.radius",
        "path_velocity": "peg_insertion.path_velocity",
    }
    assert run.fixed == {
        "path_distance": pytest.approx(0.003),
        "insertion_depth": pytest.approx(0.02),
    }


@pytest.mark.parametrize(
    ("step", "message"),
    [
        (("fly", {"arm": "arm"}), "unknown skill 'fly'"),
        (("go_to_linear", {"arm": "arm", "from": "home"}), "missing to"),
        (_go("home", "nowhere"), "'nowhere' is not an object"),
        (_go("home", "peg"), "'peg' is a Peg, but 'to' needs a Pose"),
    ],
)
def test_spec_rejects_plans_that_do_not_fit_the_task(
    peg_in_hole: TaskModel, step: tuple[str, dict[str, str]], message: str
) -> None:
    with pytest.raises(TreeBuildError, match=message):
        build_tree(peg_in_hole, _plan(step))


# ---- symbolic execution -----------------------------------------------------------------------


def test_hand_written_plans_are_valid(peg_sorting: TaskModel) -> None:
    """The plans these tests build by hand are real plans: VAL accepts them."""
    from skilang.pddl import emit_pddl, plan_to_text
    from skilang.val import validate_plan

    pddl = emit_pddl(peg_sorting)
    plan = _plan(*peg_sorting_steps())
    result = validate_plan(pddl.domain, pddl.problem, plan_to_text(plan, pddl))
    assert result.ok, result.output


def test_peg_sorting_runs_symbolically_to_the_goal(peg_sorting: TaskModel) -> None:
    tree = build_pytrees(
        build_tree(peg_sorting, _plan(*peg_sorting_steps())), peg_sorting, "symbolic"
    )
    assert all(isinstance(b, SymbolicSkill) for b in tree.root.iterate() if b.name.endswith("_run"))
    assert _run(tree) == 1
    assert tree.root.status == Status.SUCCESS
    world = world_model()
    for goal in peg_sorting.goal:
        assert world.holds(goal.predicate, *goal.args) != goal.negated, goal.text()
    for i in (1, 2, 3):
        assert world.holds("inserted", f"peg{i}", f"box{i}")
        assert not world.holds("object_at", f"peg{i}", f"slot{i}")
        assert not world.holds("holding", "arm", f"peg{i}")
    assert not world.holds("at", "arm", "home")
    assert [f for f in world.facts() if f[0] == "at"] == [("at", "arm", "above_box3")]


def test_a_violated_precondition_fails_the_tree_at_that_step(peg_sorting: TaskModel) -> None:
    steps = peg_sorting_steps()
    steps[4], steps[5] = steps[5], steps[4]  # pick peg2 before moving to its slot
    world = peg_sorting.world_graph()
    tree = build_pytrees(
        build_tree(peg_sorting, _plan(*steps)), peg_sorting, "symbolic", world=world
    )
    _run(tree)
    assert tree.root.status == Status.FAILURE
    pre = _node(tree, "step5_pre")
    assert pre.status == Status.FAILURE
    assert "at(arm, above_slot2)" in pre.feedback_message
    assert _node(tree, "step4_effects").status == Status.SUCCESS
    for n in range(5, 13):
        assert _node(tree, f"step{n}_run").status == Status.INVALID
    assert world.holds("inserted", "peg1", "box1")
    assert not world.holds("holding", "arm", "peg2") and world.holds("hand_empty", "arm")


# ---- implementations from the registry ----------------------------------------------------------


class TwoTickSkill(SkillBehaviour):
    """Succeeds on its second tick and observes its postconditions as holding."""

    def initialise(self) -> None:
        super().initialise()
        self.ticks = 0
        self.observed: list[Condition] = []

    def update(self) -> py_trees.common.Status:
        self.ticks += 1
        return Status.SUCCESS if self.ticks >= 2 else Status.RUNNING

    def observe(self, condition: Condition) -> bool | None:
        self.observed.append(condition)
        return condition in self.postconditions


class MissesSkill(TwoTickSkill):
    """Finishes, but sees that its postconditions do not hold."""

    def observe(self, condition: Condition) -> bool | None:
        return False


MOVE = ("move", {"from": "room_a", "to": "room_b"})


def test_implementation_mode_needs_a_registered_implementation() -> None:
    gripper = _task("gripper")  # the classic domain: its skills are planning-only
    spec = build_tree(gripper, _plan(MOVE))
    assert not registry.has_implementation("move")
    with pytest.raises(registry.MissingImplementation, match="'move'") as error:
        build_pytrees(spec, gripper)
    assert error.value.skill == "move"
    assert registry.GROUP in str(error.value)


def test_registered_implementations_run_and_observe(peg_in_hole: TaskModel) -> None:
    registry.register("go_to_linear", TwoTickSkill)
    registry.register("peg_insertion", TwoTickSkill)
    assert registry.has_implementation("peg_insertion")
    assert registry.registered()["peg_insertion"].endswith(":TwoTickSkill")
    spec = build_tree(peg_in_hole, peg_in_hole_plan())
    tree = build_pytrees(spec, peg_in_hole, parameters={"peg_insertion.force": -3})
    assert _run(tree) == 3  # two ticks per skill; the second starts in the first's last tick
    assert tree.root.status == Status.SUCCESS
    insertion = _node(tree, "step2_run")
    assert isinstance(insertion, TwoTickSkill)
    assert insertion.parameters == {
        "force": -3.0,
        "radius": 0.0,
        "path_velocity": 0.0,
        "path_distance": pytest.approx(0.003),
        "insertion_depth": pytest.approx(0.02),
    }
    assert [c.text() for c in insertion.observed] == [
        "inserted(peg, box)",
        "not holding(arm, peg)",
        "hand_empty(arm)",
    ]
    assert _node(tree, "step2_post").trusted == []
    assert world_model().holds("inserted", "peg", "box")


def test_a_postcondition_observed_false_fails_before_the_effects(peg_in_hole: TaskModel) -> None:
    registry.register("go_to_linear", TwoTickSkill)
    registry.register("peg_insertion", MissesSkill)
    tree = build_pytrees(build_tree(peg_in_hole, peg_in_hole_plan()), peg_in_hole)
    _run(tree)
    assert tree.root.status == Status.FAILURE
    assert _node(tree, "step2_post").status == Status.FAILURE
    assert _node(tree, "step2_effects").status == Status.INVALID
    assert not world_model().holds("inserted", "peg", "box")


def test_installed_entry_points_are_found_without_importing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    module = "skilang_bt_testpkg"
    (tmp_path / f"{module}.py").write_text(
        "from skilang.bt.skill_behaviour import SymbolicSkill\n\n"
        "class Move(SymbolicSkill):\n    pass\n"
    )
    dist = tmp_path / f"{module}-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: skilang-bt-testpkg\nVersion: 0.1\n"
    )
    (dist / "entry_points.txt").write_text(f"[skilang.skills]\nmove = {module}:Move\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, module, raising=False)
    registry.refresh()
    assert registry.has_implementation("move")
    assert not registry.has_implementation("drop")
    assert registry.registered()["move"] == f"{module}:Move"
    assert module not in sys.modules
    cls = registry.implementation("move")
    assert cls.__name__ == "Move" and module in sys.modules
    gripper = _task("gripper")
    tree = build_pytrees(build_tree(gripper, _plan(MOVE)), gripper, "implementations")
    assert isinstance(_node(tree, "step1_run"), cls)
    monkeypatch.delitem(sys.modules, module)


def test_parameters_must_name_learnable_parameters(peg_in_hole: TaskModel) -> None:
    spec = build_tree(peg_in_hole, peg_in_hole_plan())
    with pytest.raises(ValueError, match=r"go_to_linear\.speed"):
        build_pytrees(spec, peg_in_hole, "symbolic", {"go_to_linear.speed": 0.1})
    with pytest.raises(TypeError, match=r"peg_insertion\.force"):
        build_pytrees(spec, peg_in_hole, "symbolic", {"peg_insertion.force": "hard"})


# ---- BehaviorTree.CPP XML ---------------------------------------------------------------------


def test_btcpp_xml_declares_every_leaf_and_port(peg_sorting: TaskModel) -> None:
    xml = to_btcpp_xml(build_tree(peg_sorting, _plan(*peg_sorting_steps())))
    root = ET.fromstring(xml)
    assert root.tag == "root" and root.get("BTCPP_format") == "4"
    assert root.get("main_tree_to_execute") == "peg_sorting"
    (tree,) = root.findall("BehaviorTree")
    assert tree.get("ID") == "peg_sorting"
    models = root.find("TreeNodesModel")
    assert models is not None
    declared = {m.get("ID"): {p.get("name") for p in m.findall("input_port")} for m in models}
    assert {m.tag for m in models} == {"Action", "Condition"}
    assert set(declared) == {"ApplyEffects", "CheckConditions", "GoToLinear", "Pick"} | {
        "PegInsertion",
    }
    composites = {"Sequence", "ReactiveSequence", "Fallback", "ReactiveFallback", "Parallel"}
    leaves = [e for e in tree.iter() if e.tag not in composites and e is not tree]
    assert len(leaves) == 12 * 4
    for leaf in leaves:
        assert leaf.tag in declared, leaf.tag
        assert set(leaf.attrib) - {"name"} <= declared[leaf.tag], leaf.tag
    assert all(e.tag == "Sequence" for e in tree.iter() if e.tag in composites)


def test_btcpp_xml_maps_learnable_parameters_to_blackboard_entries(
    peg_in_hole: TaskModel,
) -> None:
    root = ET.fromstring(to_btcpp_xml(build_tree(peg_in_hole, peg_in_hole_plan())))
    insertion = root.find(".//PegInsertion")
    assert insertion is not None
    assert insertion.get("force") == "{peg_insertion.force}"
    assert insertion.get("radius") == "{peg_insertion.radius}"
    assert insertion.get("path_distance") == "0.003"
    assert insertion.get("box") == "box"
    move = root.find(".//GoToLinear")
    assert move is not None and move.get("speed") == "0.15"


def test_btcpp_xml_is_byte_identical_across_builds(peg_sorting: TaskModel) -> None:
    plan = _plan(*peg_sorting_steps())
    first = to_btcpp_xml(build_tree(peg_sorting, plan))
    again = to_btcpp_xml(build_tree(_task("peg_sorting"), _plan(*peg_sorting_steps())))
    assert first.encode() == again.encode()
    assert first.startswith('<?xml version="1.0" encoding="UTF-8"?>\n<root')


def _composites_spec(peg_in_hole: TaskModel) -> TreeSpec:
    """Every kind of composite around the peg-in-hole leaves."""
    base = build_tree(peg_in_hole, peg_in_hole_plan()).root
    assert isinstance(base, SequenceNode)
    step1, step2 = base.children
    assert isinstance(step1, SequenceNode) and isinstance(step2, SequenceNode)
    root = SelectorNode(
        name="choose",
        memory=False,
        children=[
            ParallelNode(name="both", policy="success_on_all", children=[step1]),
            SelectorNode(
                name="fallback",
                memory=True,
                children=[
                    SequenceNode(name="reactive", memory=False, children=step2.children),
                    ParallelNode(name="first", policy="success_on_one", children=[]),
                ],
            ),
        ],
    )
    return TreeSpec(name="composites", planner="hand", root=root)


def test_composites_map_to_btcpp_and_py_trees(peg_in_hole: TaskModel) -> None:
    spec = _composites_spec(peg_in_hole)
    root = ET.fromstring(to_btcpp_xml(spec))
    tags = {e.get("name"): e for e in root.iter() if e.get("name")}
    assert tags["choose"].tag == "ReactiveFallback"
    assert tags["fallback"].tag == "Fallback"
    assert tags["reactive"].tag == "ReactiveSequence"
    assert tags["both"].tag == "Parallel" and tags["both"].get("success_count") == "1"
    assert tags["first"].get("success_count") == "1" and tags["first"].get("failure_count") == "1"
    tree = build_pytrees(spec, peg_in_hole, "symbolic")
    behaviours = {b.name: b for b in tree.root.iterate()}
    assert isinstance(behaviours["choose"], py_trees.composites.Selector)
    assert not behaviours["choose"].memory and behaviours["fallback"].memory
    assert isinstance(behaviours["reactive"], py_trees.composites.Sequence)
    assert not behaviours["reactive"].memory
    assert isinstance(behaviours["both"].policy, py_trees.common.ParallelPolicy.SuccessOnAll)
    assert isinstance(behaviours["first"].policy, py_trees.common.ParallelPolicy.SuccessOnOne)
    _run(tree)
    assert tree.root.status == Status.SUCCESS


def test_checker_rejects_a_port_name_clash(tmp_path: Path) -> None:
    """A skill parameter named like one of the skill's arguments would give two ports of the
    same name; the checker rejects it before any back end sees it."""
    text = (
        "use stdlib.manipulation\n"
        "skill nudge(arm: Arm, speed: Pose) {\n"
        "    pre at(arm, speed)\n    post not at(arm, speed)\n"
        "    param speed: real in [0.02, 0.5] m/s = 0.15\n}\n"
    )
    result = check_file(str(tmp_path / "clash.sk"), text)
    assert result.task is None
    assert [(d.code, d.line) for d in result.diagnostics] == [("E201", 5)]


# ---- text ---------------------------------------------------------------------------------------


def test_text_rendering_is_deterministic_and_mentions_every_step(peg_sorting: TaskModel) -> None:
    plan = _plan(*peg_sorting_steps())
    text = render_text(build_tree(peg_sorting, plan))
    assert text == render_text(build_tree(peg_sorting, plan))
    lines = text.splitlines()
    assert lines[0] == "{-} peg_sorting [sequence Ⓜ]"
    for n, step in enumerate(plan.steps, start=1):
        assert f"step{n}_{step.skill} [sequence Ⓜ]" in text
        assert f"step{n}_run: run {step.skill}(" in text
    assert "├── {-} step1_go_to_linear" in text and "└── {-} step12_peg_insertion" in text
    assert "check pre at(arm, home), not at(arm, above_slot1)" in text
    assert "apply add at(arm, above_slot1); delete at(arm, home)" in text


def test_text_shows_learnable_parameters_and_reactive_composites(peg_in_hole: TaskModel) -> None:
    text = render_text(_composites_spec(peg_in_hole))
    assert "[o] choose [selector, reactive]" in text
    assert "{o} fallback [selector Ⓜ]" in text
    assert "/_/ both [parallel, success_on_all]" in text
    assert "force={peg_insertion.force} (learnable, default -5 N)" in text


def test_compile_path_does_not_import_py_trees() -> None:
    import subprocess

    code = (
        "import sys, skilang.bt, skilang.bt.text, skilang.bt.btcpp, skilang.registry\n"
        "assert 'py_trees' not in sys.modules, 'py_trees imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
