"""A success requirement: feasible evaluations, the feasible front, and how the records carry
it (constrained multi-objective learning, docs/learning.md#the-success-requirement)."""

from __future__ import annotations

from pathlib import Path

import pytest

from skilang.compiler import compile_file
from skilang.model import Objective
from skilang.runtime.learning.evaluation import Evaluation, Requirement, WorldOutcome
from skilang.runtime.learning.records import RunDirectory, RunDirectoryError
from skilang.runtime.learning.space import SearchSpace
from skilang.runtime.learning.summary import front_of, summary_dict

ROOT = Path(__file__).resolve().parent.parent
OBJECTIVES = [Objective(name="insertion", direction="maximize", terms=[])]
OBJECTIVES.append(Objective(name="force", direction="minimize", terms=[]))


def _evaluation(
    i: int, successes: int, insertion: float, force: float, error: str = ""
) -> Evaluation:
    worlds = [
        WorldOutcome(4 * i + w, "success" if w < successes else "timeout", w < successes, {}, 1.0)
        for w in range(4)
    ]
    params = {
        "peg_insertion.force": -3.0,
        "peg_insertion.radius": 0.001 * i,
        "peg_insertion.path_velocity": 0.05,
    }
    return Evaluation(i, params, {"insertion": insertion, "force": force}, worlds, 0.1, 1.0, error)


def test_violation_and_feasibility() -> None:
    ev = _evaluation(0, 3, 1.0, 1.0)  # 75 %
    assert ev.violation(None) is None and ev.feasible(None)
    assert ev.violation(0.9) == pytest.approx(0.15) and not ev.feasible(0.9)
    assert ev.violation(0.75) == pytest.approx(0.0) and ev.feasible(0.75)
    failed = _evaluation(1, 4, float("nan"), float("nan"), error="every world failed")
    assert failed.violation(0.1) == 1.0 and not failed.feasible(0.1)


def test_the_front_holds_only_feasible_evaluations() -> None:
    evs = [
        _evaluation(0, 1, 100.0, 1.0),  # the best objectives, but 25 % success
        _evaluation(1, 4, 50.0, 5.0),
        _evaluation(2, 4, 60.0, 9.0),
        _evaluation(3, 3, 90.0, 2.0),  # 75 %
    ]
    everything = front_of(evs, OBJECTIVES)
    assert [e.id for e in everything.evaluations] == [0]
    front = front_of(evs, OBJECTIVES, required=0.9)
    assert sorted(e.id for e in front.evaluations) == [1, 2] and front.feasible == 2
    assert front.closest == []
    assert (front.reference == everything.reference).all()  # the reference does not move
    perfect = front_of(evs, OBJECTIVES, required=1.0)
    assert sorted(e.id for e in perfect.evaluations) == [1, 2]  # 4 of 4 meets 100 %
    strict = front_of(evs[:1] + evs[3:], OBJECTIVES, required=0.9)
    assert strict.evaluations == [] and strict.feasible == 0 and strict.hypervolume == 0.0
    assert [e.id for e in strict.closest] == [3, 0]  # highest success first
    summary = summary_dict(evs, OBJECTIVES, strict, {}, {})
    assert summary["requirement"] == {"success_at_least": 0.9, "feasible_evaluations": 0}
    assert [c["id"] for c in summary["closest"]] == [3, 0] and summary["front"] == []
    assert summary["closest"][0]["successes"] == 3 and summary["closest"][0]["worlds"] == 4


def test_the_closest_are_ranked_by_what_their_worlds_show() -> None:
    """Under a race evaluations run different numbers of worlds: one the budget cut short at
    1 of 1 (100 %) shows less than 9 of 10 does."""

    def raced(i: int, outcomes: str) -> Evaluation:
        worlds = [WorldOutcome(i * 10 + w, "x", c == "s", {}, 1.0) for w, c in enumerate(outcomes)]
        return Evaluation(i, {}, {"insertion": 1.0, "force": 1.0}, worlds, 0.1, 1.0)

    evs = [raced(0, "s"), raced(1, "sssssssssf"), raced(2, "sss"), raced(3, "f")]
    front = front_of(evs, OBJECTIVES, required=Requirement(0.9, 10))
    assert front.evaluations == [] and [e.id for e in front.closest] == [1, 2, 0, 3]


@pytest.fixture(scope="module")
def space() -> SearchSpace:
    compiled = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert compiled.scenario is not None
    return SearchSpace(compiled.scenario.parameters)


def test_evaluations_csv_marks_feasibility_and_reads_it_back(
    tmp_path: Path, space: SearchSpace
) -> None:
    run = RunDirectory(tmp_path, space, ["insertion", "force"], required=0.75)
    for ev in (_evaluation(0, 3, 1.0, 1.0), _evaluation(1, 2, 2.0, 2.0)):
        run.append(ev, 0.001)
    text = (tmp_path / "evaluations.csv").read_text().splitlines()
    assert text[0].split(",").index("feasible") == text[0].split(",").index("success_rate") + 1
    assert [line.split(",")[text[0].split(",").index("feasible")] for line in text[1:]] == [
        "1",
        "0",
    ]
    back, _ = run.recover()
    assert [ev.feasible(0.75) for ev, _ in back] == [True, False]
    # the same file read as a run without a requirement, or with a stricter one, is refused
    with pytest.raises(RunDirectoryError, match="feasible '1': expected empty"):
        RunDirectory(tmp_path, space, ["insertion", "force"]).recover()
    with pytest.raises(RunDirectoryError, match="feasible '1': does not match"):
        RunDirectory(tmp_path, space, ["insertion", "force"], required=0.9).recover()
    plain = tmp_path / "plain"
    plain.mkdir()
    RunDirectory(plain, space, ["insertion", "force"]).append(_evaluation(0, 3, 1.0, 1.0), 0.0)
    assert (plain / "evaluations.csv").read_text().splitlines()[1].split(",")[
        text[0].split(",").index("feasible")
    ] == ""


def test_the_random_baseline_draws_from_given_ranges() -> None:
    from skilang.runtime.learning.assessment import random_sets
    from skilang.runtime.learning.cli import baseline_ranges

    compiled = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert compiled.scenario is not None
    ranges = baseline_ranges(
        compiled.scenario,
        ["peg_insertion.force=-7.5..-2.5N", "peg_insertion.radius=0..60mm"],
    )
    assert ranges == {
        "peg_insertion.force": (-7.5, -2.5),
        "peg_insertion.radius": pytest.approx((0.0, 0.06)),
    }
    sets = random_sets(compiled, 50, 3, ranges)
    assert all(-7.5 <= s.params["peg_insertion.force"] <= -2.5 for s in sets)
    assert all(0.0 <= s.params["peg_insertion.radius"] <= 0.06 for s in sets)
    assert max(s.params["peg_insertion.path_velocity"] for s in sets) > 0.2  # its own range
    assert sets[0].source["ranges"]["peg_insertion.force"] == [-7.5, -2.5]
    for bad, why in [
        ("peg_insertion.force=-20..-2N", "outside"),
        ("peg_insertion.force=-2..-3N", "LOW must be below HIGH"),
        ("peg_insertion.force=-3", "expected SKILL.PARAM=LOW..HIGH"),
        ("peg_insertion.force=-3..-2m", "not a unit of"),
    ]:
        with pytest.raises(ValueError, match=why):
            baseline_ranges(compiled.scenario, [bad])


def test_the_feasible_hypervolume_counts_only_feasible_evaluations() -> None:
    from skilang.runtime.learning.summary import hypervolume_curve

    evs = [_evaluation(0, 1, 100.0, 1.0), _evaluation(1, 4, 50.0, 5.0)]
    reference = front_of(evs, OBJECTIVES).reference
    every = hypervolume_curve(evs, OBJECTIVES, reference)
    feasible = hypervolume_curve(evs, OBJECTIVES, reference, required=0.9)
    assert every[0] > 0.0 and feasible[0] == 0.0  # the first is infeasible
    assert 0.0 < feasible[1] < every[1]
    assert feasible[1] == pytest.approx(front_of(evs, OBJECTIVES, reference, 0.9).hypervolume)


@pytest.mark.slow
def test_a_run_where_nothing_is_feasible_says_so(tmp_path: Path) -> None:
    from helpers import skilang

    out = tmp_path / "run"
    r = skilang(
        "learn", "tasks/peg_in_hole.sk", "--evaluations", "3", "--worlds", "1", "--episode",
        "1", "--optimizer", "random", "--out", str(out), "--workers", "1",
    )  # fmt: skip  # a 1 s episode never inserts: nothing meets the 90 % requirement
    assert r.returncode == 0, r.stderr
    assert "no evaluation met success >= 90 %; the closest:" in r.stdout
    settings = (out / "run.json").read_text()
    assert '"require_success": 0.9' in settings
    lines = (out / "evaluations.csv").read_text().splitlines()
    column = lines[0].split(",").index("feasible")
    assert [line.split(",")[column] for line in lines[1:]] == ["0", "0", "0"]
    assert (out / "pareto.csv").read_text().splitlines()[1:] == []
    shown = skilang("pareto", str(out))
    assert shown.returncode == 0 and "0 of 0 feasible, 3 evaluations" in shown.stdout
    r = skilang("run", "tasks/peg_in_hole.sk", "--policy", f"{out}#0")
    assert r.returncode == 1 and "empty front" in r.stderr
    resumed = skilang("learn", "--resume", str(out), "--evaluations", "4", "--quiet")
    assert resumed.returncode == 0, resumed.stderr
