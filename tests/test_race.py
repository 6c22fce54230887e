"""Racing evaluations over worlds (runtime/learning/race.py) and budgets in episodes: the
race's decisions on small cases, then the real loop on the peg task with short budgets."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from skilang.model import DEFAULT_RACE, raced_budget, raced_over
from skilang.runtime.learning.evaluation import Evaluation, Requirement, WorldOutcome
from skilang.runtime.learning.race import Race, dominated

ROOT = Path(__file__).resolve().parent.parent
PEG = str(ROOT / "tasks" / "peg_in_hole.sk")


def _ev(outcomes: str, error: str = "") -> Evaluation:
    """An evaluation whose worlds succeeded (`s`) or failed (`f`), in order."""
    worlds = [
        WorldOutcome(i, "success" if c == "s" else "timeout", c == "s", {}, 1.0)
        for i, c in enumerate(outcomes)
    ]
    return Evaluation(0, {}, {"a": 1.0}, worlds, 1.0, 1.0, error)


NONE = np.empty((0, 2))
RACE = Race(rate=0.9, most=10, stage=3)


@pytest.mark.parametrize(
    ("worlds", "more"),
    [
        ("s", 3),  # one success: on to W more
        ("f", 0),  # one failure in the first world: a 90 % race is over
        ("ssss", 3),
        ("ssf", 0),  # 2 of 3: the Wilson interval's upper end is 86 %
        ("ssff", 0),  # at most 8 of 10 now
        ("sssssss", 3),
        ("sssssssss", 1),  # the last stage is cut at N
        ("sssssssf", 0),  # 9 of 10 would not show 90 %: a 90 % race of 10 needs all 10
        ("ssssssssss", 0),  # all N run
    ],
)
def test_a_race_goes_on_while_the_requirement_is_open(worlds: str, more: int) -> None:
    assert RACE.more(_ev(worlds), [0.0, 0.0], NONE) == more


def test_a_race_at_a_lower_rate_or_over_more_worlds_tolerates_failures() -> None:
    race = Race(rate=0.7, most=20, stage=3)
    assert race.more(_ev("ssf"), [0.0, 0.0], NONE) == 3
    assert race.more(_ev("ssff"), [0.0, 0.0], NONE) == 3  # Wilson [28, 72] %
    assert race.more(_ev("sssfff"), [0.0, 0.0], NONE) == 0  # Wilson [31, 69] %
    assert race.more(_ev("sssssssssfff"), [0.0, 0.0], NONE) == 3
    assert race.more(_ev("sssssssssffff"), [0.0, 0.0], NONE) == 0  # 16 of 20 at most
    assert Race(rate=0.9, most=30, stage=3).more(_ev("sssssssf"), [0.0, 0.0], NONE) == 3


def test_a_race_stops_what_could_not_enter_the_front() -> None:
    front = np.array([[-2.0, 1.0], [0.0, -1.0]])
    assert RACE.more(_ev("s"), [-1.0, 2.0], front) == 0  # beaten by the first member
    assert RACE.more(_ev("s"), [-3.0, 2.0], front) == 3  # the best first objective
    assert RACE.more(_ev("s"), None, front) == 0  # no usable world: nothing to race
    assert RACE.more(_ev("s", error="boom"), [-3.0, 2.0], front) == 0
    assert dominated(np.array([np.nan, 0.0]), front) and not dominated(np.array([0.0]), NONE)


def test_only_n_worlds_that_show_the_rate_meet_a_raced_requirement() -> None:
    raced = Requirement(0.9, 10)
    assert not _ev("sssssssss").feasible(raced)  # 9 of 9, one world short of N
    assert _ev("ssssssssss").feasible(raced)
    assert not _ev("sssssssssf").feasible(raced)  # 90 %, Wilson (z = 1) from 77 %
    assert _ev("sssssssf").feasible(0.85) and not _ev("sssssssf").feasible(Requirement(0.85, 8))
    # where N of N cannot show the rate (N / (N + 1) below it), N of N is what it asks
    assert _ev("sssss").feasible(Requirement(0.9, 5)) and _ev("sss").feasible(Requirement(1.0, 3))
    assert not _ev("ssssf").feasible(Requirement(0.8, 5))  # 80 % of 5: Wilson from 58 %
    # with worlds to show it, a failure or two: 24 of 25 at 90 %, 28 of 30 at 85 %
    assert _ev("s" * 24 + "f").feasible(Requirement(0.9, 25))
    assert _ev("s" * 28 + "ff").feasible(Requirement(0.85, 30))
    assert not _ev("s" * 23 + "ff").feasible(Requirement(0.9, 25))
    assert _ev("sss").feasible(0.9) and _ev("sss").feasible(Requirement(0.9))  # not raced
    assert _ev("sss").violation(raced) == pytest.approx(-0.1)  # what the optimiser is told


def _rows(run: Path) -> list[dict[str, str]]:
    with (run / "evaluations.csv").open(newline="") as f:
        return [
            {k: v for k, v in r.items() if k not in ("wall_s", "optimizer_s")}
            for r in csv.DictReader(f)
        ]


@pytest.mark.slow
def test_a_raced_run_spends_its_episode_budget_where_it_decides(tmp_path: Path) -> None:
    """The peg task raced to 7 worlds over a budget of 24 episodes: no evaluation gets more
    than N, the budget is never exceeded, a failure in a first world ends its race, only a
    7-world evaluation can be feasible, and run.json and summary.json say how it was run."""
    import json

    from skilang.runtime.learning.loop import learn

    out = tmp_path / "run"
    result = learn(
        PEG, out=out, evaluations=1000, worlds=3, race=7, episodes=24, workers=1,
        optimizer="random", seed=4, episode_s=9.0,
    )  # fmt: skip
    worlds = [len(ev.worlds) for ev in result.evaluations]
    assert sum(worlds) <= 24 and max(worlds) <= 7 and len(worlds) > 24 // 7
    for ev in result.evaluations:
        if ev.worlds[0].status != "success" and len(ev.worlds) < 24:
            assert len(ev.worlds) == 1  # a failed first world ends the race
        assert ev.feasible(Requirement(0.9, 7)) == (len(ev.worlds) == 7 and ev.success_rate >= 0.9)
    settings = json.loads((out / "run.json").read_text())
    assert (settings["race"], settings["episodes"]) == (7, 24)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["requirement"]["raced_worlds"] == 7
    for item in summary["front"]:
        assert item["worlds"] == 7 and 0.0 <= item["interval"][0] <= item["interval"][1] <= 1.0
    # world indices are each evaluation's own: id * N + w
    for ev in result.evaluations:
        assert [w.index for w in ev.worlds] == [ev.id * 7 + w for w in range(len(ev.worlds))]


@pytest.mark.slow
def test_a_raced_run_is_the_same_with_one_or_two_workers_and_when_resumed(tmp_path: Path) -> None:
    from skilang.runtime.learning.loop import learn

    common = dict(worlds=2, race=5, optimizer="random", seed=2, episode_s=9.0)
    learn(PEG, out=tmp_path / "one", evaluations=6, workers=1, **common)  # type: ignore[arg-type]
    learn(PEG, out=tmp_path / "two", evaluations=6, workers=2, **common)  # type: ignore[arg-type]
    learn(PEG, out=tmp_path / "cut", evaluations=3, workers=2, **common)  # type: ignore[arg-type]
    learn(resume=tmp_path / "cut", evaluations=6)
    assert _rows(tmp_path / "one") == _rows(tmp_path / "two") == _rows(tmp_path / "cut")
    assert any(int(r["worlds"]) > 1 for r in _rows(tmp_path / "one"))  # something raced


def test_a_race_needs_a_requirement_and_more_worlds_than_w(tmp_path: Path) -> None:
    from skilang.runtime.learning.loop import LearnError, learn

    with pytest.raises(
        LearnError, match=r"--race 3: must be above the worlds per evaluation \(3\)"
    ):
        learn(PEG, out=tmp_path / "a", worlds=3, race=3)
    text = Path(PEG).read_text().replace("    require success >= 90 %\n", "")
    (tmp_path / "free.sk").write_text(text)
    with pytest.raises(LearnError, match="a race decides a success requirement"):
        learn(str(tmp_path / "free.sk"), out=tmp_path / "b", worlds=3, race=9)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@pytest.mark.parametrize(
    ("race", "required", "worlds", "raced"),
    [
        (None, 0.9, 3, DEFAULT_RACE),  # unset under a requirement: the default race
        (None, 0.9, DEFAULT_RACE, None),  # as many worlds as the race: nothing to race
        (None, None, 3, None),  # no requirement: nothing to decide
        ("off", 0.9, 3, None),
        (9, 0.9, 3, 9),
    ],
)
def test_a_run_with_a_success_requirement_races_unless_told_not_to(
    race: int | str | None, required: float | None, worlds: int, raced: int | None
) -> None:
    assert raced_over(race, required, worlds) == raced  # type: ignore[arg-type]


def test_a_raced_run_gets_its_evaluations_worth_of_episodes() -> None:
    assert raced_budget(60, 3, 15, None) == (180, 180)  # as many evaluations as they pay for
    assert raced_budget(60, 3, 15, 100) == (60, 100)  # a stated budget is kept
    assert raced_budget(60, 3, None, None) == (60, None)  # unraced: evaluations alone


def test_race_off_and_the_default_in_the_learn_block() -> None:
    from skilang.compiler import compile_file

    text = Path(PEG).read_text()
    assert "race" not in text  # the peg task races by default
    unset = compile_file(PEG, text)
    assert unset.scenario is not None and unset.scenario.budget.race is None
    off = compile_file(PEG, text.replace("learn {", "learn {\n    race off", 1))
    assert off.scenario is not None and off.scenario.budget.race == "off"
    bad = compile_file(PEG, text.replace("learn {", "learn {\n    race never", 1))
    assert bad.scenario is None
    assert [(d.code, d.message) for d in bad.diagnostics if d.severity == "error"] == [
        ("E705", "learn setting 'race' takes a number or off")
    ]


def test_race_off_on_the_command_line() -> None:
    import argparse

    from skilang.runtime import cli_values

    assert cli_values.race("off") == "off" and cli_values.race("12") == 12
    with pytest.raises(argparse.ArgumentTypeError):
        cli_values.race("1")
    with pytest.raises(argparse.ArgumentTypeError, match="a whole number or off, got 'never'"):
        cli_values.race("never")


@pytest.mark.slow
def test_a_run_races_by_default_over_its_evaluations_worth(tmp_path: Path) -> None:
    """The peg task (`require success >= 90 %`, no `race`): 3 evaluations of 2 worlds are a
    budget of 6 episodes, raced over DEFAULT_RACE worlds; `race off` runs 2 worlds each."""
    import json

    from skilang.runtime.learning.loop import learn

    common = dict(worlds=2, evaluations=3, workers=1, optimizer="random", seed=1, episode_s=9.0)
    result = learn(PEG, out=tmp_path / "raced", **common)  # type: ignore[arg-type]
    settings = json.loads((tmp_path / "raced" / "run.json").read_text())
    assert (settings["race"], settings["episodes"]) == (DEFAULT_RACE, 6)
    spent = sum(len(ev.worlds) for ev in result.evaluations)
    assert settings["spent"] == spent and spent <= 6
    plain = learn(PEG, out=tmp_path / "plain", race="off", **common)  # type: ignore[arg-type]
    settings = json.loads((tmp_path / "plain" / "run.json").read_text())
    assert (settings["race"], settings["episodes"]) == (None, None)
    assert [len(ev.worlds) for ev in plain.evaluations] == [2, 2, 2]


def test_a_raced_run_is_done_when_its_episodes_are_spent() -> None:
    """What the console calls `done`: the evaluations recorded, or an episode budget too small
    for another first stage (one world raced, W unraced)."""
    from skilang.runtime.learning.records import RunSettings

    common = dict(
        task_file="t.sk", optimizer="random", options={}, seed=0, episode_s=1.0, workers=1,
        created="now", require_success=0.9,
    )  # fmt: skip
    raced = RunSettings(evaluations=180, worlds=3, race=15, episodes=180, spent=179, **common)
    assert not raced.budget_spent(60) and raced.first_stage == 1
    raced.spent = 180
    assert raced.budget_spent(60)
    plain = RunSettings(evaluations=60, worlds=3, episodes=100, spent=98, **common)
    assert plain.first_stage == 3 and plain.budget_spent(30)  # 2 left: no evaluation of 3
    assert RunSettings(evaluations=60, worlds=3, **common).budget_spent(60)


def test_compile_says_how_the_run_is_raced(tmp_path: Path) -> None:
    import subprocess
    import sys

    def said(text: str) -> str:
        (tmp_path / "t.sk").write_text(text)
        r = subprocess.run(
            [sys.executable, "-m", "skilang", "compile", str(tmp_path / "t.sk"), "--out",
             str(tmp_path / "out")],
            capture_output=True, text=True, timeout=120, cwd=ROOT,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        return next(line for line in r.stdout.splitlines() if line.startswith("learning requires"))

    text = Path(PEG).read_text()
    assert said(text) == (
        "learning requires success >= 90 %, each evaluation raced over up to 15 worlds "
        "(`race off`: 7 each)"
    )
    assert said(text.replace("learn {", "learn {\n    race off", 1)) == (
        "learning requires success >= 90 %"
    )


@pytest.mark.parametrize(
    ("first", "count", "parts", "chunks"),
    [
        (1, 7, 2, [(1, 4), (5, 3)]),  # a race's second stage over two workers
        (8, 7, 2, [(8, 4), (12, 3)]),
        (3, 1, 2, [(3, 1)]),  # fewer worlds than workers
        (0, 5, 1, [(0, 5)]),  # one worker: the stage whole
        (1, 14, 4, [(1, 4), (5, 4), (9, 3), (12, 3)]),
    ],
)
def test_a_stage_is_split_over_the_workers_in_order(
    first: int, count: int, parts: int, chunks: list[tuple[int, int]]
) -> None:
    from skilang.runtime.learning.loop import _chunks

    assert _chunks(first, count, parts) == chunks
    assert sum(n for _, n in chunks) == count
