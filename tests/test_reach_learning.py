"""A learning run that cannot succeed stops (issue 28, point 4): when every world of its first
evaluations fails before the first plan step with a learnable parameter, `skilang learn`
stops with that reason (printed, in summary.json, exit 1) instead of spending the budget, and
a resumed run stops the same way at once (runtime/learning/hopeless.py)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest
from helpers import cli_in_process

from skilang.bt.spec import TreeSpec
from skilang.compiler import compile_file
from skilang.plugins import ROBOT_PLUGINS
from skilang.runtime.learning.evaluation import Evaluation, WorldOutcome
from skilang.runtime.learning.hopeless import (
    FIRST_EVALUATIONS,
    FIRST_WORLDS,
    first_learnable_step,
    hopeless,
    step_index,
)

ROOT = Path(__file__).resolve().parent.parent
PEG_TASK = ROOT / "tasks" / "peg_in_hole.sk"
MOVE = "step 1 go_to_linear(arm, home, above_box)"
INSERT = "step 2 peg_insertion(arm, peg, box, above_box)"


@cache
def _tree(text: str | None = None) -> TreeSpec:
    compiled = compile_file(str(PEG_TASK), text)
    assert compiled.tree is not None, [d.message for d in compiled.diagnostics]
    return compiled.tree


def _world(index: int, status: str, step: str, message: str = "") -> WorldOutcome:
    return WorldOutcome(index, status, status == "success", {}, 1.0, message, failed_step=step)


def _evaluation(eid: int, *worlds: WorldOutcome, error: str = "") -> Evaluation:
    return Evaluation(eid, {"peg_insertion.force": -3.0}, {}, list(worlds), 1.0, 1.0, error)


def _short(eid: int, k: int = 0) -> WorldOutcome:
    return _world(k, "failure", MOVE, f"{MOVE}: move: stopped 8.{eid} mm short")


# ---- the decision ---------------------------------------------------------------------------


def test_the_first_learnable_step_of_the_peg_task_is_the_insertion() -> None:
    assert first_learnable_step(_tree()) == (2, INSERT)
    assert step_index(MOVE) == 1 and step_index("") is None and step_index("step x") is None
    freed = PEG_TASK.read_text().replace("learn {\n", "learn {\n    free go_to_linear.speed\n")
    assert first_learnable_step(_tree(freed)) == (1, MOVE)


def test_every_world_failing_before_the_learnable_step_is_hopeless() -> None:
    evaluations = [_evaluation(i, *(_short(i, k) for k in range(3))) for i in range(3)]
    assert FIRST_EVALUATIONS * 3 == FIRST_WORLDS
    reason = hopeless(evaluations, _tree())
    assert reason == (
        "every world of the first 3 evaluations (9 worlds) failed before step 2 "
        "peg_insertion(arm, peg, box, above_box), the first step with a learnable parameter, so "
        "no value the run could learn changes the outcome: step 1 "
        "go_to_linear(arm, home, above_box) in 9 (e.g. move: stopped 8.0 mm short)"
    )
    # the same decision in any order of the records, with later evaluations beside them
    later = [_evaluation(3, _world(0, "success", ""))]
    assert hopeless([*reversed(evaluations), *later], _tree()) == reason
    # the protective stop in an earlier step counts too
    guard = _world(0, "guard", MOVE, f"{MOVE}: protective stop: 160 N")
    guarded = _evaluation(2, guard, _short(2, 1), _short(2, 2))
    assert hopeless([*evaluations[:2], guarded], _tree()) is not None


def test_a_raced_run_is_judged_on_as_many_worlds() -> None:
    """A race's first evaluations run one world each: it takes FIRST_WORLDS of them."""
    one_each = [_evaluation(i, _short(i)) for i in range(FIRST_WORLDS)]
    assert hopeless(one_each[:-1], _tree()) is None
    reason = hopeless(one_each, _tree())
    assert reason is not None and reason.startswith(
        f"every world of the first {FIRST_WORLDS} evaluations ({FIRST_WORLDS} worlds)"
    )


@pytest.mark.parametrize(
    "third",
    [
        _world(0, "success", ""),  # one success
        _world(0, "failure", INSERT, "searching"),  # it reached the learnable step
        _world(0, "timeout", MOVE, "time out"),  # a longer episode would reach it
        _world(0, "invalid", "", "start collides"),  # no step ran: nothing said of the plan
        _world(0, "limit", MOVE, "limit touchdown 41 N > 30 N"),  # the episode went on
    ],
    ids=["success", "reached", "timeout", "invalid", "limit"],
)
def test_one_world_that_does_not_fail_early_keeps_the_run_going(third: WorldOutcome) -> None:
    evaluations = [_evaluation(i, *(_short(i, k) for k in range(3))) for i in range(2)]
    last = _evaluation(2, _short(2), _short(2, 1), third)
    assert hopeless([*evaluations, last], _tree()) is None


def test_nothing_is_decided_before_the_first_evaluations_are_recorded() -> None:
    assert hopeless([], _tree()) is None
    assert hopeless([_evaluation(0, _short(0)), _evaluation(1, _short(1))], _tree()) is None
    # ids 0, 1, 3: evaluation 2 is still running
    gap = [_evaluation(i, *(_short(i, k) for k in range(3))) for i in (0, 1, 3)]
    assert hopeless(gap, _tree()) is None
    broken = _evaluation(2, _world(-1, "error", "", "worker died"), error="worker died")
    assert hopeless([*gap[:2], broken], _tree()) is None
    # a tree whose first step learns: nothing fails before it
    freed = PEG_TASK.read_text().replace("learn {\n", "learn {\n    free go_to_linear.speed\n")
    evaluations = [_evaluation(i, *(_short(i, k) for k in range(3))) for i in range(3)]
    assert hopeless(evaluations, _tree(freed)) is None


# ---- the runs ---------------------------------------------------------------------------------


def _far_task(folder: Path, model: str) -> Path:
    """The paper's peg task with its hole box 0.80 m from the robot's base (issue 28)."""
    text = PEG_TASK.read_text()
    assert "pose (0.55, 0.0, 0.30) m" in text and 'model "iiwa14"' in text
    path = folder / "far.sk"
    path.write_text(
        text.replace("pose (0.55, 0.0, 0.30) m", "pose (0.80, 0.0, 0.30) m").replace(
            'model "iiwa14"', f'model "{model}"'
        )
    )
    return path


@pytest.mark.slow
def test_learn_refuses_the_0_80_m_task_before_simulating(tmp_path: Path) -> None:
    """The reach check (E626) sees it: nothing is simulated, no run directory is made."""
    task, out = _far_task(tmp_path, "iiwa14"), tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "skilang", "learn", str(task), "--out", str(out), "--quiet"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 1, r.stderr
    assert "error[E626]: pose 'above_box' is 11.3 mm beyond the reach of iiwa14" in r.stderr
    assert not out.exists()


@pytest.mark.slow
def test_learn_on_the_0_80_m_task_stops_after_its_first_evaluations(tmp_path: Path) -> None:
    """The same task on a robot whose package declares no reach (the iiwa 14 registered under
    another name): the checker cannot say it, the simulation shows it. Every world fails in
    step 1 (`move: stopped 8.1 mm short`, as in the issue), before the spiral search learns
    anything: raced by default, one world each, the run stops after FIRST_WORLDS (9) of its 10
    evaluations' worth, saying why, and a resumed run with a larger budget stops at once. The
    episodes are long enough for a move near the edge of the reach to stop short rather than run
    out of time (a timeout says nothing of the plan)."""
    from skilang.runtime.robot import IIWA14

    task, out = _far_task(tmp_path, "iiwa14-unchecked"), tmp_path / "run"
    common = ["--workers", "1", "--worlds", "2", "--episode", "12", "--optimizer", "random"]
    with ROBOT_PLUGINS.registered_as("iiwa14-unchecked", IIWA14):
        code, err = cli_in_process(
            ["learn", str(task), "--out", str(out), "--evaluations", "10", *common, "--quiet"]
        )
        assert code == 1, err
        assert (
            "error: every world of the first 9 evaluations (9 worlds) failed before step 2" in err
        )
        assert "step 1 go_to_linear(arm, home, above_box) in 9 (e.g. move: stopped 8" in err
        assert f"the run stopped after 9 evaluations (its summary records why): {out}" in err
        rows = list(csv.DictReader((out / "evaluations.csv").open()))
        assert [row["id"] for row in rows] == [str(i) for i in range(9)]
        summary = json.loads((out / "summary.json").read_text())
        assert summary["evaluations"] == 9
        assert summary["stopped"].startswith("every world of the first 9 evaluations")
        code, err = cli_in_process(["learn", "--resume", str(out), "--evaluations", "20"])
        assert code == 1 and "the run stopped after 9 evaluations" in err, err
        assert len(list(csv.DictReader((out / "evaluations.csv").open()))) == 9
