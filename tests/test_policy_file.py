"""Policy files and `skilang export` (issue 15): a run's solution as a self-contained policy
(SI values with units, the task's content hash, where it came from) that `run` and `evaluate`
accept as strictly as a task file, and the BT.CPP XML with the learned values in its ports."""

from __future__ import annotations

import hashlib
import json
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from helpers import ROOT, learn_tiny, peg_without_requirement, skilang

# the fake run directory of the validation tests: run.json, summary.json, pareto.csv
from test_validate import PARAMS, _fake_run

from skilang.bt.btcpp import BtcppExportError, to_btcpp_xml
from skilang.compiler import CompileResult, compile_file
from skilang.frontend import check_file
from skilang.runtime import cli_values
from skilang.runtime.learning.export import export_files, export_solution, policy_document
from skilang.runtime.learning.parameter_sets import policy_sets
from skilang.runtime.learning.policy_file import (
    FORMAT,
    PolicyError,
    read_policy,
    shown_value,
    task_hash,
    write_policy,
)
from skilang.runtime.learning.wilson import wilson_interval

KEYS = {
    "format", "version", "task", "task_file", "task_hash", "run", "evaluation", "rank",
    "selected_by", "parameters", "limits", "learning", "created",
}  # fmt: skip


def _compiled(path: Path) -> CompileResult:
    compiled = compile_file(str(path))
    assert compiled.ok, compiled.diagnostics
    return compiled


# ---- the task's content hash ----------------------------------------------------------------


def test_the_task_hash_covers_every_module_and_no_path(tmp_path: Path) -> None:
    task = peg_without_requirement(tmp_path)
    check = check_file(str(task))
    assert check.ok
    # the definition (docs/learning.md): each module's length and bytes, imports first
    expected = hashlib.sha256(b"skilang-task-sources-1\n")
    for module in (ROOT / "stdlib_skills" / "manipulation.sk", task):
        data = module.read_bytes()
        expected.update(f"{len(data)}\n".encode() + data)
    assert task_hash(check) == "sha256:" + expected.hexdigest()
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    shutil.copy(task, moved / "other_name.sk")
    assert task_hash(check_file(str(moved / "other_name.sk"))) == task_hash(check)
    with task.open("a") as f:
        f.write("// a comment is an edit too\n")
    assert task_hash(check_file(str(task))) != task_hash(check)


def test_shown_values_read_well() -> None:
    assert shown_value(0.012, "m", "real") == "12 mm"
    assert shown_value(-3.5, "N", "real") == "-3.5 N"
    assert shown_value(0.03, "m/s", "real") == "30 mm/s"
    assert shown_value(3, "1", "int") == "3"
    assert shown_value("fast", "1", "choice") == "fast"


# ---- exporting ------------------------------------------------------------------------------


def _validation(run: Path, rate: tuple[int, int] = (9, 10)) -> None:
    """A stored validation on known starts of the fake run's one solution (evaluation 3)."""
    k, n = rate
    solution = {
        "rank": 0, "id": 3, "label": "run#0", "params": PARAMS, "successes": k, "episodes": n,
        "success_rate": k / n, "interval": list(wilson_interval(k, n)),
        "objectives": {"insertion": 2.0, "force": 1.0}, "meets_requirement": None,
    }  # fmt: skip
    document = {
        "format": 1, "seed": 5, "worlds_per_start": 2, "chosen": 0, "solutions": [solution],
        "objectives": [{"name": "insertion", "direction": "maximize"},
                       {"name": "force", "direction": "minimize"}],
    }  # fmt: skip
    (run / "validation-known.json").write_text(json.dumps(document))


def test_the_policy_document(tmp_path: Path) -> None:
    run = _fake_run(tmp_path)
    document = policy_document(run, 0)
    assert set(document) == KEYS
    assert document["format"] == FORMAT and document["version"] == 1
    assert document["run"] == str(run.resolve()) and document["task_file"] == str(
        (tmp_path / "peg.sk").resolve()
    )
    assert document["task_hash"] == task_hash(check_file(str(tmp_path / "peg.sk")))
    assert (document["evaluation"], document["rank"], document["selected_by"]) == (3, 0, "rank")
    assert document["parameters"] == {
        "peg_insertion.force": {"value": -3.0, "unit": "N", "shown": "-3 N"},
        "peg_insertion.radius": {"value": 0.012, "unit": "m", "shown": "12 mm"},
        "peg_insertion.path_velocity": {"value": 0.03, "unit": "m/s", "shown": "30 mm/s"},
    }
    assert document["learning"] == {
        "success_rate": 1.0,
        "objectives": {"insertion": 1.0, "force": 2.0},
        "feasible": None,  # the run had no requirement
    }
    assert document["limits"] == []  # the run had none
    path = write_policy(tmp_path / "policy.json", document)
    read = read_policy(path).model_dump(exclude_defaults=True)
    assert read == {k: v for k, v in document.items() if k != "limits"}


def test_the_validated_choice_carries_its_validation(tmp_path: Path) -> None:
    run = _fake_run(tmp_path, required=0.5)
    with pytest.raises(ValueError, match="no validation on known starts"):
        policy_document(run, "chosen")
    _validation(run)
    document = policy_document(run, "chosen")
    assert document["selected_by"] == "validation" and document["rank"] == 0
    assert document["learning"]["feasible"] is True
    known = document["validation"]["known"]
    assert (known["successes"], known["episodes"], known["seed"]) == (9, 10, 5)
    assert known["interval"] == list(wilson_interval(9, 10))
    # by rank too: the validation belongs to the evaluation, however it was picked
    assert policy_document(run, 0)["validation"] == document["validation"]
    stored = json.loads((run / "validation-known.json").read_text())
    del stored["seed"]  # damaged: left out of the policy, with a warning, not a failed export
    (run / "validation-known.json").write_text(json.dumps(stored))
    exported = export_solution(run, 0)
    assert "validation" not in exported.document
    (warning,) = exported.warnings
    assert "validation-known.json (left out): field 'seed'" in warning


def test_export_files_for_the_console(tmp_path: Path) -> None:
    run = _fake_run(tmp_path)
    (run / "exports").mkdir()
    policy, xml, document = export_files(run, "0", run / "exports")
    assert policy.name == "policy-eval-3.json" and xml.name == "bt-eval-3.xml"
    assert json.loads(policy.read_text()) == document
    port = ET.fromstring(xml.read_text()).find(".//PegInsertion")
    assert port is not None and float(port.get("radius", "nan")) == 0.012


@pytest.mark.parametrize(
    ("which", "fragment"),
    [(1, "has solutions 0..0"), ("all", "export one solution"), ("x", "rank")],
)
def test_a_bad_solution_is_refused(which: object, fragment: str, tmp_path: Path) -> None:
    run = _fake_run(tmp_path)
    with pytest.raises(ValueError, match=fragment):
        policy_document(run, which)  # type: ignore[arg-type]


def test_a_run_that_cannot_be_exported_says_why(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="an empty front"):
        policy_document(_fake_run(tmp_path / "empty", front=[]), 0)
    with pytest.raises(ValueError, match="not a learning run directory"):
        policy_document(tmp_path, 0)
    run = _fake_run(tmp_path)
    with pytest.raises(ValueError, match="the task changed since the run"):
        policy_document(run, 0, task_file=str(ROOT / "tasks" / "push.sk"))


# ---- reading a policy against a task ------------------------------------------------------------


@pytest.fixture
def exported(tmp_path: Path) -> tuple[Path, Path, Path]:
    """(the fake run, its task, its solution 0 as a policy file)."""
    run = _fake_run(tmp_path)
    path = write_policy(tmp_path / "policy.json", policy_document(run, 0))
    return run, tmp_path / "peg.sk", path


def test_a_policy_file_runs_the_runs_solution(exported: tuple[Path, Path, Path]) -> None:
    run, task, path = exported
    compiled = _compiled(task)
    (from_file,) = policy_sets(str(path), compiled)
    (from_run,) = policy_sets(f"{run}#0")
    assert from_file.params == from_run.params == PARAMS
    assert from_file.source["evaluation"] == from_run.source["evaluation"] == 3
    assert cli_values.policy(str(path)) == str(path)
    with pytest.raises(ValueError, match="needs its task"):
        policy_sets(str(path))


def _set(*keys: str, to: Any) -> Callable[[dict[str, Any]], None]:
    def change(document: dict[str, Any]) -> None:
        target = document
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = to

    return change


RADIUS = "peg_insertion.radius"
TAMPERED = [
    (_set("extra", to=1), "field 'extra': Extra inputs are not permitted"),
    (_set("parameters", RADIUS, "note", to="x"), "Extra inputs are not permitted"),
    (_set("version", to=2), "policy file version 2; this skilang reads version 1"),
    (_set("format", to="other"), "not a policy file"),
    (_set("task_hash", to="sha256:" + "0" * 64), "made for the task with content hash"),
    (_set("parameters", RADIUS, "unit", to="mm"), "a policy file holds SI values"),
    (_set("parameters", RADIUS, "unit", to="N"), "'N' is not a unit of length"),
    (_set("parameters", RADIUS, "unit", to="parsec"), "unknown unit 'parsec'"),
    (_set("parameters", RADIUS, "value", to=0.5), "0.5 m is outside its range [0, 0.07] m"),
    (_set("parameters", RADIUS, "value", to="wide"), "expected a number"),
    (_set("parameters", RADIUS, "value", to=True), "field 'parameters.peg_insertion.radius"),
    (_set("parameters", RADIUS, "value", to=0.013), "shown '12 mm' disagrees with the value"),
    (_set("parameters", RADIUS, "shown", to="12 N"), "disagrees with the value"),
    (_set("parameters", "peg_insertion.speed", to={"value": 1, "unit": "1", "shown": "1"}),
     "'peg_insertion.speed': "),
    (lambda d: d["parameters"].pop(RADIUS), "gives no value for peg_insertion.radius"),
    (lambda d: d.pop("task_hash"), "field 'task_hash': Field required"),
]  # fmt: skip


@pytest.mark.parametrize(("tamper", "fragment"), TAMPERED)
def test_a_tampered_policy_is_refused(
    tamper: Callable[[dict[str, Any]], None], fragment: str, exported: tuple[Path, Path, Path]
) -> None:
    _, task, path = exported
    document = json.loads(path.read_text())
    tamper(document)
    path.write_text(json.dumps(document))
    with pytest.raises(PolicyError) as info:
        policy_sets(str(path), _compiled(task))
    message = str(info.value)
    assert fragment in message and "\n" not in message
    assert message.startswith(str(path))


def test_a_policy_of_another_task_is_refused(exported: tuple[Path, Path, Path]) -> None:
    _, task, path = exported
    with task.open("a") as f:
        f.write("// edited after the export\n")
    with pytest.raises(PolicyError) as info:
        policy_sets(str(path), _compiled(task))
    written = json.loads(path.read_text())["task_hash"]
    message = str(info.value)
    assert written in message and task_hash(check_file(str(task))) in message
    assert "export the solution again" in message


@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"{not json",
        b"[]",
        b"\xff\xfe",
        json.dumps({"format": FORMAT}).encode(),
        b" " * (2 << 20),
    ],
)
def test_an_unreadable_policy_file_is_one_line(content: bytes, tmp_path: Path) -> None:
    path = tmp_path / "policy.json"
    path.write_bytes(content)
    with pytest.raises(PolicyError) as info:
        read_policy(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_the_policy_option_takes_a_file_or_dir_k(tmp_path: Path) -> None:
    import argparse

    for text in (str(tmp_path / "missing.json"), str(tmp_path)):
        with pytest.raises(argparse.ArgumentTypeError, match="or a policy file"):
            cli_values.policy(text)
    assert cli_values.policy(f"{tmp_path}#0") == f"{tmp_path}#0"


# ---- the BT.CPP XML ----------------------------------------------------------------------------


def test_the_xml_holds_the_learned_values(tmp_path: Path) -> None:
    compiled = _compiled(peg_without_requirement(tmp_path))
    assert compiled.tree is not None
    plain = to_btcpp_xml(compiled.tree)
    assert to_btcpp_xml(compiled.tree, None) == plain  # no values: today's document
    root = ET.fromstring(to_btcpp_xml(compiled.tree, PARAMS))
    node = root.find(".//PegInsertion")
    assert node is not None
    for name, value in PARAMS.items():
        assert float(node.get(name.split(".")[1], "nan")) == value  # a literal, SI, round trip
    assert node.get("path_distance") == "0.003" and node.get("box") == "box"
    # the declared ports are the same; their description says where the value comes from
    ports = {p.get("name"): p.text for p in root.findall(".//Action[@ID='PegInsertion']/*")}
    assert (
        ports["radius"]
        == "learnable real [m]: the learned value of peg_insertion.radius, default 0.0"
    )
    untuned = ET.fromstring(plain).find(".//PegInsertion")
    assert untuned is not None and untuned.get("radius") == "{peg_insertion.radius}"
    assert set(untuned.attrib) == set(node.attrib)
    with pytest.raises(BtcppExportError, match=r"no learnable parameter of the tree is named x\.y"):
        to_btcpp_xml(compiled.tree, {**PARAMS, "x.y": 1.0})


# ---- the command line ---------------------------------------------------------------------------


@pytest.mark.slow
def test_export_bad_inputs_are_one_error_line(exported: tuple[Path, Path, Path]) -> None:
    run, task, path = exported
    for args, fragment in [
        ([str(run)], "expected RUN_DIR#K"),
        ([f"{run}#5"], "has solutions 0..0"),
        ([f"{run.parent / 'none'}#0"], "not a learning run directory"),
        ([f"{run}#0", "--out", str(run / "no" / "p.json")], "cannot write"),
    ]:
        r = skilang("export", *args)
        assert r.returncode == 1, (args, r.stdout)
        assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1, r.stderr
        assert fragment in r.stderr and "Traceback" not in r.stderr
    with task.open("a") as f:
        f.write("// edited\n")
    r = skilang("run", str(task), "--policy", str(path), "--episode", "1")
    assert r.returncode == 1 and r.stderr.startswith("error: ") and r.stderr.count("\n") == 1
    assert "content hash" in r.stderr


@pytest.mark.slow
def test_export_a_real_run_and_run_it(tmp_path: Path) -> None:
    task = peg_without_requirement(tmp_path)
    run = learn_tiny(task, tmp_path / "run")
    policy, tree = tmp_path / "policy.json", tmp_path / "tree.xml"
    r = skilang("export", f"{run}#0", "--out", str(policy), "--xml", str(tree))
    assert r.returncode == 0, r.stderr
    assert f"wrote the policy to {policy}" in r.stdout
    shown = skilang("export", f"{run}#0")  # without --out: the document on stdout
    assert (
        shown.returncode == 0
        and json.loads(shown.stdout)["parameters"] == json.loads(policy.read_text())["parameters"]
    )
    ran = {}
    for spec in (str(policy), f"{run}#0"):
        r = skilang("run", str(task), "--policy", spec, "--episode", "1", "--json")
        assert r.returncode == 0, r.stderr
        ran[spec] = json.loads(r.stdout)
    assert ran[str(policy)]["parameters"] == ran[f"{run}#0"]["parameters"]
    assert ran[str(policy)]["worlds"][0]["status"] == ran[f"{run}#0"]["worlds"][0]["status"]
    front = json.loads((run / "summary.json").read_text())["front"]
    assert ran[str(policy)]["parameters"] == front[0]["params"]
    # the XML is the run's bt.xml with the learned values in place of the blackboard entries
    compiled = _compiled(task)
    assert compiled.tree is not None
    assert (run / "bt.xml").read_text() == to_btcpp_xml(compiled.tree)
    assert tree.read_text() == to_btcpp_xml(compiled.tree, front[0]["params"])
    r = skilang(
        "evaluate", str(task), "--policy", str(policy), "--starts", "known", "--episodes", "1",
        "--episode", "1", "--workers", "1", "--out", str(tmp_path / "reports"),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "reports" / "evaluation-policy-policy-known.json").read_text())
    (entry,) = report["sets"]
    assert entry["params"] == front[0]["params"] and entry["source"]["policy_file"] == str(policy)


@pytest.mark.slow
def test_run_policy_dir_k_checks_the_task_hash_as_a_policy_file_does(tmp_path: Path) -> None:
    """`run --policy DIR#K` used to run an edited task without a word: the task's content
    hash must be the one run.json recorded when the run learned (a run made before it was
    recorded runs with a warning)."""
    run = _fake_run(tmp_path)  # its run.json has no task_hash: an older run
    task = tmp_path / "peg.sk"
    argv = ["run", str(task), "--policy", f"{run}#0", "--episode", "0.05"]
    r = skilang(*argv)
    assert r.returncode == 0, r.stderr
    assert (
        f"warning: {run / 'run.json'} records no task hash (a run made before skilang recorded "
        f"one): cannot check that {task} is the task it learned on"
    ) in r.stderr.splitlines()
    settings = json.loads((run / "run.json").read_text())
    recorded = task_hash(check_file(str(task)))
    (run / "run.json").write_text(json.dumps({**settings, "task_hash": recorded}))
    r = skilang(*argv)
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    with task.open("a") as f:
        f.write("// edited\n")
    r = skilang(*argv)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    (line,) = r.stderr.strip().splitlines()  # refused before anything ran
    have = task_hash(check_file(str(task)))
    assert line == (
        f"error: --policy '{run}#0': {task} changed since the run learned on it (content hash "
        f"{have}; {run / 'run.json'} records {recorded}): its solutions were learned on another "
        f"task; run the version it learned on, or learn again (to try the values on this "
        f"version anyway, give them with --set: skilang pareto {run} lists them)"
    )
