"""Safety on the real pipeline: the arm's protective stop (`Arm { contact_guard }`) and the
task's per-episode limits (`require touchdown <= 30 N`), from the episode to the records.

The guard's promise: no episode records a contact force above the guard plus what one control
period adds, i.e. every recorded sample but the one that tripped the stop is at most the
guard, and the episode ends at that sample as `guard`, naming the force and the step."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from helpers import skilang

from skilang.compiler import CompileResult, compile_file
from skilang.measures import DEFAULT_CONTACT_GUARD_N

if TYPE_CHECKING:
    from skilang.runtime.episode import EpisodeResult
    from skilang.runtime.learning.space import SearchSpace

ROOT = Path(__file__).resolve().parent.parent
TASKS = ROOT / "tasks"


def _compiled(tmp_path: Path, source: str, name: str = "task.sk") -> CompileResult:
    path = tmp_path / name
    path.write_text(source)
    compiled = compile_file(str(path))
    errors = [d for d in compiled.diagnostics if d.severity == "error"]
    assert not errors, errors
    assert compiled.task and compiled.tree and compiled.scenario
    return compiled


def _with_guard(task: str, arm: str, guard: str | None) -> str:
    """`task`'s source with `contact_guard GUARD` added to the arm declared as `arm`."""
    assert arm in task
    return task if guard is None else task.replace(arm, arm.replace(" }", f", {guard} }}"), 1)


PUSH_ARM = 'arm: Arm { robot iiwa, start home, tool "pusher" }'
PEG_ARM = 'arm: Arm { robot iiwa, start home, tool "gripper" }'


def _two_pegs() -> str:
    """tasks/peg_sorting.sk cut to two pegs into two boxes (the layout the issue measured)."""
    text = (TASKS / "peg_sorting.sk").read_text()
    keep = [
        line
        for line in text.splitlines()
        if not re.search(r"\b(slot3|peg3|box3)\b", line) or line.startswith("goal")
    ]
    out = "\n".join(keep) + "\n"
    return out.replace(", inserted(peg3, box3)", "")


def _guard_respected(result: EpisodeResult, guard: float) -> None:
    force = np.linalg.norm(result.trace.contact, axis=1)
    if result.status == "guard":
        assert force[-1] > guard and np.all(force[:-1] <= guard)
        assert result.message.startswith("protective stop: contact force")
        assert f"> guard {guard:g} N in step " in result.message
    else:
        assert np.all(force <= guard), (result.status, force.max())


def test_the_guard_defaults_to_150_n_and_a_task_sets_its_own(tmp_path: Path) -> None:
    from skilang.runtime.limits import contact_guard
    from skilang.runtime.scene import build_scene
    from skilang.runtime.world import sample_world

    for guard, expected in ((None, DEFAULT_CONTACT_GUARD_N), ("contact_guard 0.04 kN", 40.0)):
        source = _with_guard((TASKS / "push.sk").read_text(), PUSH_ARM, guard)
        compiled = _compiled(tmp_path, source)
        assert compiled.task is not None
        world = sample_world(compiled.task, 0, 0)
        scene = build_scene(compiled.task, world)
        assert contact_guard(compiled.task, world, scene.arm) == pytest.approx(expected)


FAST_SPIRAL = {"peg_insertion.force": -10.0, "peg_insertion.path_velocity": 0.3}


@pytest.mark.slow
@pytest.mark.parametrize(
    ("task", "guard", "params", "trips"),
    [
        ("push", 30.0, {}, True),
        ("push", None, {}, False),
        ("two_pegs", 20.0, {**FAST_SPIRAL, "peg_insertion.radius": 0.02}, True),
        # a wide fast spiral knocks the second peg against its box: the 150 N default trips
        ("two_pegs", None, {**FAST_SPIRAL, "peg_insertion.radius": 0.07}, True),
    ],
)
def test_no_episode_exceeds_the_guard_by_more_than_one_control_period(
    task: str, guard: float | None, params: dict[str, float], trips: bool, tmp_path: Path
) -> None:
    from skilang.runtime.control_adapter import make_controller
    from skilang.runtime.episode import run_episode
    from skilang.runtime.world import sample_world

    source, arm = (
        ((TASKS / "push.sk").read_text(), PUSH_ARM) if task == "push" else (_two_pegs(), PEG_ARM)
    )
    written = None if guard is None else f"contact_guard {guard:g} N"
    compiled = _compiled(tmp_path, _with_guard(source, arm, written))
    assert compiled.task and compiled.tree
    limit = DEFAULT_CONTACT_GUARD_N if guard is None else guard
    statuses = []
    for index in range(2):
        world = sample_world(compiled.task, 3, index)
        result = run_episode(compiled.task, compiled.tree, world, make_controller, params, 60.0)
        _guard_respected(result, limit)
        statuses.append(result.status)
    if trips:
        assert "guard" in statuses


@pytest.mark.slow
def test_skilang_run_says_why_the_guard_stopped_an_episode(tmp_path: Path) -> None:
    source = _with_guard((TASKS / "push.sk").read_text(), PUSH_ARM, "contact_guard 30 N")
    (tmp_path / "push.sk").write_text(source)
    done = skilang("run", str(tmp_path / "push.sk"), "--json")
    (world,) = json.loads(done.stdout)["worlds"]
    assert world["status"] == "guard", world
    stop = r"protective stop: contact force \d+(\.\d+)? N > guard 30 N in step \d+ "
    assert re.match(stop, world["message"]), world["message"]
    done = skilang("run", str(tmp_path / "push.sk"))
    assert re.search(stop, done.stdout + done.stderr)


PEG_LIMITED = """
learn {
    evaluations 2
    worlds 2
    episode 8 s
    seed 1
    optimizer random
    require success >= 50 %
    require touchdown <= 1 N
    objective insertion maximize { task_completion }
}
"""


@pytest.mark.slow
def test_an_episode_over_a_limit_fails_with_its_reason_in_the_records(tmp_path: Path) -> None:
    """peg_in_hole with `require touchdown <= 1 N`: every insertion touches down harder, so
    no world succeeds: one that finished is a `limit` failure whose reason names the measure,
    the value and the step, one that failed otherwise has the limit added to its reason;
    run.json, summary.json and `skilang pareto` carry the limit."""
    from skilang.runtime.learning.loop import learn
    from skilang.runtime.learning.records import RunDirectory

    text = (TASKS / "peg_in_hole.sk").read_text()
    source = re.sub(r"\nlearn \{.*?\n\}\n", PEG_LIMITED, text, count=1, flags=re.S)
    assert "touchdown <= 1 N" in source
    compiled = _compiled(tmp_path, source)
    assert compiled.scenario is not None
    assert [limit.text() for limit in compiled.scenario.limits] == ["touchdown <= 1 N"]
    result = learn(str(tmp_path / "task.sk"), out=tmp_path / "run", workers=1)
    settings = RunDirectory.read_settings(result.path)
    assert [limit.text() for limit in settings.limits] == ["touchdown <= 1 N"]
    statuses = [w for ev in result.evaluations for w in ev.worlds]
    assert statuses and not any(w.success for w in statuses)
    assert any(w.status == "limit" for w in statuses)
    over = r"limit touchdown (\d+\.\d) N > 1 N in (step \d+ peg_insertion\(.*\))"
    for w in statuses:  # a limit failure, or the limit added to another failure's reason
        found = re.fullmatch(over, w.message) or re.search(f"; {over}$", w.message)
        assert found, w.message
        assert w.status != "limit" or w.failed_step == found.group(2)
        assert float(found.group(1)) == pytest.approx(w.touchdown_N, abs=0.051)
    summary = json.loads((result.path / "summary.json").read_text())
    assert summary["settings"]["limits"] == [{"measure": "touchdown", "bound": 1.0, "unit": "N"}]
    recorded = RunDirectory(result.path, _space(compiled), ["insertion"], 0.5).read()
    assert [w.message for ev, _ in recorded for w in ev.worlds] == [w.message for w in statuses]
    done = skilang("pareto", str(result.path))
    assert "limits: touchdown <= 1 N" in done.stdout, done.stdout + done.stderr


def _space(compiled: CompileResult) -> SearchSpace:
    from skilang.runtime.learning.space import SearchSpace

    assert compiled.scenario is not None
    return SearchSpace(compiled.scenario.parameters)
