"""The exported XML in the real BehaviorTree.CPP (4.10): it loads, builds and ticks like py_trees.

The harness (tests/btcpp/harness.cpp, built by tests/btcpp/build.py from the vendored source
archive or against an install: docs/planning.md#checked-by-behaviortreecpp) registers a
generic node class for every model of the document's `<TreeNodesModel>`, lets BT.CPP build the
tree (it checks the port names and converts the literals to the declared types), ticks it with
scripted skill outcomes and prints what ran, the port values each node read and the world
model at the end. The same script runs the py_trees tree of the same `TreeSpec` (`Scripted`
below, a `SkillBehaviour` from the registry); both sides evaluate the world-model leaves
(`CheckConditions`, `ApplyEffects`) against the same initial world and must agree on every
leaf tick, every value read and the final world.

Without BehaviorTree.CPP (no install, no archive, or no cmake/ninja/c++) the tests skip with
the reason; the module is `slow`: a cold build takes minutes (cached afterwards, outside the
clone).
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

import py_trees
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skilang import registry
from skilang.bt.btcpp import skill_node_ids, to_btcpp_xml
from skilang.bt.pytrees_builder import build_pytrees, resolve_parameters, world_model
from skilang.bt.skill_behaviour import ParameterValue, SkillBehaviour
from skilang.bt.spec import CheckConditionsNode, TreeSpec
from skilang.bt.world_behaviours import ApplyEffects, CheckConditions
from skilang.compiler import CompileResult, compile_file, write_outputs
from skilang.model import Condition, TaskModel

ROOT = Path(__file__).resolve().parent.parent
TASKS = sorted((ROOT / "tasks").glob("*.sk"))
Status = py_trees.common.Status

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("clean_trees")]


def _load_builder() -> ModuleType:
    spec = importlib.util.spec_from_file_location("btcpp_build", ROOT / "tests/btcpp/build.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


builder = _load_builder()


@pytest.fixture(scope="session")
def harness() -> Path:
    why = builder.availability()
    if why is not None:
        pytest.skip(f"BehaviorTree.CPP harness not built: {why}")
    return Path(builder.build().executable)


@cache
def _compiled(name: str) -> CompileResult:
    result = compile_file(str(ROOT / "tasks" / f"{name}.sk"))
    assert result.ok, [d.message for d in result.diagnostics]
    return result


# ---- one script, two executors ------------------------------------------------------------


@dataclass
class Script:
    """What the skills do: the k-th skill execution returns `outcomes[k]` (SUCCESS after the
    list), a skill node observes `observations[node][condition]` of a postcondition (absent:
    it cannot tell); `world`: the initial world model, ground atoms."""

    world: list[str]
    outcomes: list[str] = field(default_factory=list)
    observations: dict[str, dict[str, bool]] = field(default_factory=dict)


def _atom_text(fact: tuple[str, ...]) -> str:
    return f"{fact[0]}({', '.join(fact[1:])})"


def _initial_world(task: TaskModel) -> list[str]:
    return [_atom_text(f) for f in task.world_graph().facts()]


def run_btcpp(
    harness: Path,
    xml: str,
    script: Script,
    tmp_path: Path,
    blackboard: Mapping[str, ParameterValue] | None = None,
) -> dict[str, Any]:
    """The harness's JSON report of one run (asserts that BT.CPP accepted the document)."""
    done = _harness_process(harness, xml, script, tmp_path, blackboard)
    assert done.returncode == 0, done.stderr
    report: dict[str, Any] = json.loads(done.stdout)
    return report


def _harness_process(
    harness: Path,
    xml: str,
    script: Script,
    tmp_path: Path,
    blackboard: Mapping[str, ParameterValue] | None = None,
) -> subprocess.CompletedProcess[str]:
    tree = tmp_path / "tree.xml"
    tree.write_text(xml, encoding="utf-8")
    doc = {
        "world": script.world,
        "outcomes": script.outcomes,
        "observations": script.observations,
        "blackboard": dict(blackboard or {}),
    }
    (tmp_path / "script.json").write_text(json.dumps(doc))
    return subprocess.run(
        [str(harness), str(tree), str(tmp_path / "script.json")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def run_pytrees(
    spec: TreeSpec,
    task: TaskModel,
    script: Script,
    parameters: Mapping[str, ParameterValue] | None = None,
) -> dict[str, Any]:
    """The py_trees tree of `spec` run with `script`, reported as the harness reports."""
    ran: list[dict[str, Any]] = []

    class Scripted(SkillBehaviour):
        def update(self) -> py_trees.common.Status:
            k = len(ran)
            outcome = script.outcomes[k] if k < len(script.outcomes) else "SUCCESS"
            ran.append({**self.args, **self.parameters})
            return Status.SUCCESS if outcome == "SUCCESS" else Status.FAILURE

        def observe(self, condition: Condition) -> bool | None:
            return script.observations.get(self.name, {}).get(condition.text())

    for node in spec.run_nodes():
        registry.register(node.skill, Scripted)
    world = task.world_graph()
    for fact in world.facts():
        world.remove_fact(*fact)
    for atom in script.world:
        predicate, _, rest = atom.partition("(")
        args = [a for a in rest.rstrip(")").split(", ") if a]
        world.add_fact(predicate, *args)
    tree = build_pytrees(spec, task, "implementations", parameters, world=world)
    ticked = _LeafTrace()
    tree.visitors.append(ticked)
    ticks = 0
    while ticks == 0 or tree.root.status == Status.RUNNING:
        tree.tick()
        ticks += 1
    skills = iter(ran)
    trace = [e | {"ports": next(skills)} if e["kind"] == "skill" else e for e in ticked.entries]
    return {
        "status": tree.root.status.name,
        "ticks": ticks,
        "nodes": len(list(tree.root.iterate())),
        "trace": trace,
        "world": sorted(_atom_text(f) for f in world_model().facts()),
    }


class _LeafTrace(py_trees.visitors.VisitorBase):
    """Every leaf ticked, in tick order, as the harness reports it: the status its tick
    returned and, for a condition check, what it found then (skill ports are added from the
    skills' own record)."""

    def __init__(self) -> None:
        super().__init__(full=False)
        self.entries: list[dict[str, Any]] = []

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        if behaviour.children:
            return
        entry: dict[str, Any] = {"node": behaviour.name, "status": behaviour.status.name}
        if isinstance(behaviour, CheckConditions):
            entry |= {
                "kind": "check",
                "role": behaviour.role,
                "violated": [c.text() for c in behaviour.violated],
                "trusted": [c.text() for c in behaviour.trusted],
            }
        else:
            entry["kind"] = "effects" if isinstance(behaviour, ApplyEffects) else "skill"
        self.entries.append(entry)


def comparable(report: dict[str, Any]) -> dict[str, Any]:
    """A harness report without what only BT.CPP knows (node IDs, registered models)."""
    trace = [{k: v for k, v in e.items() if k != "id"} for e in report["trace"]]
    return {k: report[k] for k in ("status", "ticks", "nodes", "world")} | {"trace": trace}


def _values(task: TaskModel) -> dict[str, ParameterValue]:
    """Every learnable parameter's value (its default) by blackboard key."""
    return resolve_parameters(task, {})


# ---- every example task ---------------------------------------------------------------------


@pytest.mark.parametrize("path", TASKS, ids=[p.stem for p in TASKS])
def test_every_compiled_task_loads_and_ticks_in_btcpp_as_in_py_trees(
    harness: Path, path: Path, tmp_path: Path
) -> None:
    result = _compiled(path.stem)
    assert result.tree is not None and result.task is not None
    write_outputs(result, tmp_path / "out")  # what `skilang compile` writes
    xml = (tmp_path / "out" / "bt.xml").read_text(encoding="utf-8")
    task, spec = result.task, result.tree
    script = Script(world=_initial_world(task))
    values = _values(task)

    report = run_btcpp(harness, xml, script, tmp_path, blackboard=values)
    expected = run_pytrees(spec, task, script)
    assert comparable(report) == expected
    assert report["status"] == "SUCCESS" and report["tree"] == spec.name
    assert report["nodes"] == len(list(spec.nodes()))
    # every skill ran once per plan step, in plan order, reading its objects and values
    skills = [e for e in report["trace"] if e["kind"] == "skill"]
    assert [e["node"] for e in skills] == [n.name for n in spec.run_nodes()]
    ids = skill_node_ids(n.skill for n in spec.run_nodes())
    for entry, node in zip(skills, spec.run_nodes(), strict=True):
        learned = {name: values[key] for name, key in node.learnable.items() if key in values}
        assert entry["id"] == ids[node.skill]
        assert entry["ports"] == node.args | node.fixed | learned
    # BT.CPP registered every model with the types the exporter declared
    types = {"real": "double", "int": "int", "choice": "std::string"}
    for node in spec.run_nodes():
        model = report["models"][ids[node.skill]]
        assert model["category"] == "Action"
        assert model["ports"] == dict.fromkeys(node.args, "std::string") | {
            p.name: types[p.type] for p in node.parameters
        }
    assert report["models"]["CheckConditions"]["category"] == "Condition"
    for goal in (g for g in task.goal if not g.is_equality):
        assert (goal.text().removeprefix("not ") in report["world"]) != goal.negated


# ---- scripted failures -------------------------------------------------------------------------


def test_a_failing_skill_stops_both_trees_at_that_step(harness: Path, tmp_path: Path) -> None:
    result = _compiled("peg_sorting")
    assert result.tree is not None and result.task is not None
    task, spec = result.task, result.tree
    script = Script(world=_initial_world(task), outcomes=["SUCCESS", "SUCCESS", "FAILURE"])
    report = run_btcpp(harness, to_btcpp_xml(spec), script, tmp_path, _values(task))
    assert comparable(report) == run_pytrees(spec, task, script)
    assert report["status"] == "FAILURE"
    skills = [e for e in report["trace"] if e["kind"] == "skill"]
    assert [e["status"] for e in skills] == ["SUCCESS", "SUCCESS", "FAILURE"]
    assert report["trace"][-1] == skills[-1]  # nothing ticks after the failure
    assert "inserted(peg1, box1)" not in report["world"]


def test_world_model_checks_are_evaluated_alike(harness: Path, tmp_path: Path) -> None:
    """A precondition missing from the world fails the pre-check; a postcondition the skill
    observes as false fails the post-check before the effects; both trees agree."""
    result = _compiled("peg_in_hole")
    assert result.tree is not None and result.task is not None
    task, spec = result.task, result.tree
    world = _initial_world(task)
    values = _values(task)

    observed = Script(world=world, observations={"step2_run": {"inserted(peg, box)": False}})
    report = run_btcpp(harness, to_btcpp_xml(spec), observed, tmp_path, values)
    assert comparable(report) == run_pytrees(spec, task, observed)
    post = next(e for e in report["trace"] if e["node"] == "step2_post")
    assert post["status"] == "FAILURE" and post["violated"] == ["inserted(peg, box)"]
    assert post["trusted"] == ["not holding(arm, peg)", "hand_empty(arm)"]
    assert report["trace"][-1] == post and report["world"] == sorted(
        set(world) - {"at(arm, home)"} | {"at(arm, above_box)"}
    )

    py_trees.blackboard.Blackboard.clear()
    missing = Script(world=[a for a in world if a != "holding(arm, peg)"])
    report = run_btcpp(harness, to_btcpp_xml(spec), missing, tmp_path, values)
    assert comparable(report) == run_pytrees(spec, task, missing)
    assert report["trace"][-1]["node"] == "step2_pre"
    assert report["trace"][-1]["violated"] == ["holding(arm, peg)"]


@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_any_script_runs_alike_in_btcpp_and_py_trees(
    harness: Path, tmp_path: Path, data: st.DataObject
) -> None:
    result = _compiled("peg_sorting")
    assert result.tree is not None and result.task is not None
    task, spec = result.task, result.tree
    world = _initial_world(task)
    dropped = data.draw(st.sets(st.sampled_from(world), max_size=2), label="dropped facts")
    outcomes = data.draw(
        st.lists(st.sampled_from(["SUCCESS", "FAILURE"]), max_size=12), label="outcomes"
    )
    posts = {
        n.observer: [c.text() for c in n.conditions]
        for n in spec.leaves()
        if isinstance(n, CheckConditionsNode) and n.observer is not None
    }
    observations: dict[str, dict[str, bool]] = {}
    for name in data.draw(st.lists(st.sampled_from(sorted(posts)), max_size=3), label="observers"):
        condition = data.draw(st.sampled_from(posts[name]), label=f"{name} observes")
        observations.setdefault(name, {})[condition] = data.draw(st.booleans())
    script = Script([a for a in world if a not in dropped], outcomes, observations)
    py_trees.blackboard.Blackboard.clear()
    report = run_btcpp(harness, to_btcpp_xml(spec), script, tmp_path, _values(task))
    assert comparable(report) == run_pytrees(spec, task, script)


# ---- learned values -------------------------------------------------------------------------

TUNED_TASK = """\
type Thing
predicate done(t: Thing)

skill tune(t: Thing) {
    pre not done(t)
    post done(t)
    learn gain: real in [0, 2] = 0.5
    learn repeats: int in [0, 9] = 1
    learn mode: choice { slow, fast } = slow
}

world {
    widget: Thing
}

goal done(widget)
"""


@pytest.mark.parametrize("case", ["peg_in_hole", "typed"])
def test_learned_values_are_the_values_btcpp_ports_read(
    harness: Path, tmp_path: Path, case: str
) -> None:
    """An exported policy's XML (learned values as literals, what `skilang export --xml`
    writes) needs no blackboard: BT.CPP parses each literal to the port's declared type, to
    the value py_trees gets (reals round-trip exactly; ints stay ints, choices strings)."""
    values: dict[str, ParameterValue]
    if case == "typed":
        (tmp_path / "tuned.sk").write_text(TUNED_TASK)
        result = compile_file(str(tmp_path / "tuned.sk"))
        assert result.ok, [d.message for d in result.diagnostics]
        values = {"tune.gain": 1e-05, "tune.repeats": 7, "tune.mode": "fast"}
    else:
        result = _compiled("peg_in_hole")
        values = {
            "peg_insertion.force": -3.25,
            "peg_insertion.radius": 0.0123456789,
            "peg_insertion.path_velocity": 0.042,
        }
    assert result.tree is not None and result.task is not None
    task, spec = result.task, result.tree
    xml = to_btcpp_xml(spec, values)
    assert "{" not in xml.partition("<TreeNodesModel>")[0]  # no blackboard reference is left
    script = Script(world=_initial_world(task))
    report = run_btcpp(harness, xml, script, tmp_path)  # no blackboard entries given
    assert comparable(report) == run_pytrees(spec, task, script, values)
    skills = {e["node"]: e["ports"] for e in report["trace"] if e["kind"] == "skill"}
    read = {
        key: skills[node.name][name]
        for node in spec.run_nodes()
        for name, key in node.learnable.items()
    }
    assert read == values
    assert {k: type(v) for k, v in read.items()} == {k: type(v) for k, v in values.items()}


# ---- BT.CPP checks the document --------------------------------------------------------------


def _peg_xml(values: Mapping[str, ParameterValue] | None = None) -> str:
    result = _compiled("peg_in_hole")
    assert result.tree is not None
    return to_btcpp_xml(result.tree, values)


LEARNED = {
    "peg_insertion.force": -3.0,
    "peg_insertion.radius": 0.012,
    "peg_insertion.path_velocity": 0.03,
}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        # a port the node's model does not declare
        (
            lambda xml: xml.replace('<PegInsertion name="step2_run"', '<PegInsertion forse="-3"'),
            r"a port with name \[forse\] is found in the XML",
        ),
        # a literal that is no number on a port the model declares `double`
        (
            lambda xml: xml.replace('force="-3.0"', 'force="hard"'),
            r'The port with name "force" and value "hard" can not be converted to double',
        ),
        # a node ID without a model: nothing is registered under it
        (
            lambda xml: re.sub(r'\s*<Action ID="PegInsertion">.*?</Action>', "", xml, flags=re.S),
            r"Node not recognized: PegInsertion",
        ),
    ],
    ids=["unknown-port", "wrong-type", "unregistered-id"],
)
def test_btcpp_refuses_a_wrong_document(
    harness: Path, tmp_path: Path, edit: Any, message: str
) -> None:
    good = _peg_xml(LEARNED)
    bad = edit(good)
    assert bad != good
    task = _compiled("peg_in_hole").task
    assert task is not None
    script = Script(world=_initial_world(task))
    assert _harness_process(harness, good, script, tmp_path).returncode == 0
    done = _harness_process(harness, bad, script, tmp_path)
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr.startswith("error: ") and re.search(message, done.stderr), done.stderr


# ---- without BehaviorTree.CPP ----------------------------------------------------------------


@pytest.mark.parametrize("setting", ["nothing", "bad-prefix"])
def test_without_btcpp_the_reason_is_given(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, setting: str
) -> None:
    monkeypatch.delenv("CMAKE_PREFIX_PATH", raising=False)
    monkeypatch.setenv("SKILANG_BTCPP_ARCHIVE", str(tmp_path / "missing.tar.gz"))
    if setting == "bad-prefix":
        monkeypatch.setenv("SKILANG_BTCPP_PREFIX", str(tmp_path))
        assert f"SKILANG_BTCPP_PREFIX={tmp_path} holds no" in builder.availability()
    else:
        monkeypatch.delenv("SKILANG_BTCPP_PREFIX", raising=False)
        assert "no BehaviorTree.CPP: set SKILANG_BTCPP_PREFIX" in builder.availability()
    with pytest.raises(builder.Unavailable):
        builder.build()
