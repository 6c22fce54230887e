"""The command line as a user runs it: real processes, exit codes, output formats."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from helpers import skilang

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent


def run(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return skilang(*args, cwd=cwd, timeout=120)


@pytest.mark.parametrize("command", [[], ["check"], ["compile"]])
def test_help_on_every_command(command: list[str]) -> None:
    r = run(*command, "--help")
    assert r.returncode == 0
    assert "usage: skilang" in r.stdout


def test_usage_errors_exit_2() -> None:
    assert run().returncode == 2
    assert run("frobnicate").returncode == 2
    assert run("compile", "tasks/peg_in_hole.sk", "--planner", "nope").returncode == 2


def test_check_ok_and_errors(tmp_path: Path) -> None:
    r = run("check", *(str(p) for p in sorted((ROOT / "tasks").glob("*.sk"))))
    assert r.returncode == 0, r.stderr
    bad = tmp_path / "bad.sk"
    bad.write_text(
        "use stdlib.manipulation\nworld {\n    peg: Peg { radius 5 N }\n}\n"
        "goal inserted(peg, nothing)\n"
    )
    r = run("check", str(bad))
    assert r.returncode == 1
    assert f"{bad}:3:25: error[E402]:" in r.stderr
    assert "    peg: Peg { radius 5 N }" in r.stderr
    assert "Traceback" not in r.stderr
    j = run("check", str(bad), "--format", "json")
    assert j.returncode == 1
    diags = json.loads(j.stdout)["diagnostics"]
    assert {(d["code"], d["line"], d["column"]) for d in diags} >= {
        ("E402", 3, 25),
        ("E204", 5, 20),
    }


def test_compile_writes_outputs(tmp_path: Path) -> None:
    out = tmp_path / "peg"
    r = run("compile", "tasks/peg_in_hole.sk", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert "go_to_linear(arm, home, above_box)" in r.stdout
    assert "peg_insertion.force" in r.stdout
    # in the units the skill declares its ranges in (mm in, mm out), not SI
    (radius,) = [line for line in r.stdout.splitlines() if "peg_insertion.radius" in line]
    assert "[0, 70] mm" in radius and radius.endswith("default 0 mm")
    (force,) = [line for line in r.stdout.splitlines() if "peg_insertion.force" in line]
    assert "[-10, 0] N" in force and force.endswith("default -5 N")
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        ["domain.pddl", "problem.pddl", "plan.txt", "bt.xml", "bt.txt", "scenario.json"]
    )
    j = run(
        "compile",
        "tasks/push.sk",
        "-o",
        str(tmp_path / "push"),
        "--format",
        "json",
        "--planner",
        "pyperplan",
    )
    assert j.returncode == 0, j.stderr
    assert json.loads(j.stdout)["plan"][1].startswith("push(")


def test_compile_refuses_modules_and_unwritable_outputs(tmp_path: Path) -> None:
    r = run("compile", "stdlib_skills/manipulation.sk", "-o", str(tmp_path / "lib"))
    assert r.returncode == 1 and "error[E606]" in r.stderr and "library module" in r.stderr
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = run("compile", "tasks/push.sk", "-o", str(blocker / "out"))
    assert r.returncode == 1 and "cannot write the outputs" in r.stderr
    assert "Traceback" not in r.stderr


def test_compile_error_exit_1(tmp_path: Path) -> None:
    bad = tmp_path / "t.sk"
    bad.write_text("use stdlib.manipulation\nworld {\n    arm: Arm\n}\ngoal hand_empty(arm)\n")
    r = run("compile", str(bad), "-o", str(tmp_path / "out"))
    assert r.returncode == 1
    assert "error[E801]" in r.stderr
    assert not (tmp_path / "out").exists()
