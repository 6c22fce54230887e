"""`skilang validate`: the Wilson interval against published values, the pick rule, a real
tiny run validated (its learning records untouched, `pareto` showing the rates, `run --policy`
still working) and bad inputs as one error line."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
from helpers import ROOT, learn_tiny, peg_without_requirement, skilang
from hypothesis import given, settings
from hypothesis import strategies as st

from skilang.runtime.learning.records import RunSettings
from skilang.runtime.learning.validation import SEED_OFFSET, derived_seed, validate
from skilang.runtime.learning.validation_file import ValidateError, chosen, front_validations
from skilang.runtime.learning.wilson import wilson_interval

#: The learning records a validation must leave byte for byte as they were.
RECORDS = (
    "evaluations.csv", "pareto.csv", "summary.json", "run.json", "scenario.json", "workers.log",
)  # fmt: skip
PARAMS = {
    "peg_insertion.force": -3.0,
    "peg_insertion.radius": 0.012,
    "peg_insertion.path_velocity": 0.03,
}


# ---- the interval ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("successes", "n", "low", "high"),
    [
        # Newcombe (1998), Statistics in Medicine 17:857-872, table I, method 3 (Wilson score)
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
        # the ends of a 10-world validation: 1 - 0.7225 = 0.2775 by symmetry
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (5, 10, 0.2366, 0.7634),
    ],
)
def test_wilson_interval_matches_published_values(
    successes: int, n: int, low: float, high: float
) -> None:
    lo, hi = wilson_interval(successes, n)
    assert lo == pytest.approx(low, abs=5e-5) and hi == pytest.approx(high, abs=5e-5)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 2000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_interval_agrees_with_scipy_and_is_symmetric(case: tuple[int, int]) -> None:
    from scipy.stats import binomtest

    k, n = case
    lo, hi = wilson_interval(k, n)
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert lo == pytest.approx(ref.low, abs=1e-9) and hi == pytest.approx(ref.high, abs=1e-9)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    mirror = wilson_interval(n - k, n)
    assert lo == pytest.approx(1.0 - mirror[1], abs=1e-12)


@pytest.mark.parametrize(("k", "n"), [(0, 0), (-1, 5), (6, 5)])
def test_wilson_interval_refuses_impossible_counts(k: int, n: int) -> None:
    with pytest.raises(ValueError):
        wilson_interval(k, n)


def test_the_derived_seed_is_never_the_runs_own() -> None:
    for seed in (0, 1, 1000, 2**32 - 1, 2**32 - SEED_OFFSET):
        assert derived_seed(seed) != seed and 0 <= derived_seed(seed) < 2**32


# ---- the pick rule -------------------------------------------------------------------------------


def _solution(rank: int, k: int, n: int, insertion: float | None) -> dict[str, object]:
    return {
        "rank": rank,
        "id": 10 + rank,
        "successes": k,
        "episodes": n,
        "success_rate": k / n,
        "interval": list(wilson_interval(k, n)),
        "objectives": {"insertion": insertion, "force": 1.0},
    }


def _document(*solutions: dict[str, object], direction: str = "maximize") -> dict[str, object]:
    return {
        "objectives": [{"name": "insertion", "direction": direction}, {"name": "force"}],
        "solutions": list(solutions),
    }


def test_chosen_is_the_highest_lower_bound_then_the_first_objective() -> None:
    # 45/50 beats 10/10: a lower rate, but far more evidence that it is high
    doc = _document(_solution(0, 10, 10, 9.0), _solution(1, 45, 50, 1.0))
    assert wilson_interval(45, 50)[0] > wilson_interval(10, 10)[0]
    assert chosen(doc)["rank"] == 1
    # equal evidence: the first objective in its sense, a missing value last, then the rank
    doc = _document(_solution(0, 8, 10, 2.0), _solution(1, 8, 10, 5.0), _solution(2, 8, 10, None))
    assert chosen(doc)["rank"] == 1
    doc["objectives"][0]["direction"] = "minimize"  # type: ignore[index]
    assert chosen(doc)["rank"] == 0
    doc = _document(_solution(0, 3, 10, 1.0), _solution(1, 3, 10, 1.0))
    assert chosen(doc)["rank"] == 0


# ---- a real tiny run -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("validate")
    task = peg_without_requirement(folder)
    return learn_tiny(task, folder / "run", evaluations=4, episode_s=2.0)


def _records(run: Path) -> dict[str, bytes]:
    return {name: (run / name).read_bytes() for name in RECORDS}


@pytest.mark.slow
def test_validate_a_real_run(tiny_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    before = _records(run)
    r = skilang("validate", str(run), "--worlds", "2", "--top", "1", "--workers", "1")
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout and "replacing" not in r.stdout
    document = json.loads((run / "validation-known.json").read_text())
    summary = json.loads((run / "summary.json").read_text())
    assert document["validated"] == 1 and document["front_size"] == len(summary["front"]) >= 1
    assert document["seed"] == derived_seed(summary["settings"]["seed"])
    assert str(document["seed"]) in r.stdout and "derived" in r.stdout
    (solution,) = document["solutions"]
    assert solution["id"] == summary["front"][0]["id"] and solution["rank"] == 0
    assert solution["episodes"] == 2 * len(document["start_names"]) == 10  # 5 known starts
    assert solution["interval"] == list(
        wilson_interval(solution["successes"], solution["episodes"])
    )
    assert sorted(solution["per_start"]) == sorted(document["start_names"])
    assert set(solution["objectives"]) == {"insertion", "force"}
    assert document["chosen"] == 0
    assert _records(run) == before  # the learning records are untouched

    shown = skilang("pareto", str(run))
    assert shown.returncode == 0, shown.stderr
    first = next(line for line in shown.stdout.splitlines() if line.lstrip().startswith("#0"))
    low, high = (round(x * 100) for x in solution["interval"])
    assert f"validated known {round(solution['success_rate'] * 100)} % [{low}-{high}]" in first
    assert "of 10" in first
    as_json = json.loads(skilang("pareto", str(run), "--json").stdout)
    (entry,) = as_json["validations"]
    assert entry["starts"] == "known" and list(entry["solutions"]) == [str(solution["id"])]

    # another --worlds replaces that start set's file; the records stay as they were
    r = skilang("validate", str(run), "--worlds", "1", "--workers", "1", "--json")
    assert r.returncode == 0, r.stderr
    again = json.loads((run / "validation-known.json").read_text())
    assert again["worlds_per_start"] == 1 and again["validated"] == len(summary["front"])
    assert json.loads(r.stdout)["file"] == str(run / "validation-known.json")
    assert _records(run) == before

    # the policy of a validated run still runs
    task = tiny_run.parent / "peg.sk"
    r = skilang("run", str(task), "--policy", f"{run}#0", "--episode", "2")
    assert r.returncode == 0, r.stderr
    assert "success rate" in r.stdout
    # ... and so does the solution its validation on known starts chooses
    r = skilang("run", str(task), "--policy", f"{run}#chosen", "--episode", "2", "--json")
    assert r.returncode == 0, r.stderr
    pick = chosen(again)
    rank = next(i["rank"] for i in summary["front"] if i["id"] == pick["id"])
    assert json.loads(r.stdout)["parameters"] == summary["front"][rank]["params"]
    (run / "validation-known.json").unlink()
    r = skilang("run", str(task), "--policy", f"{run}#chosen", "--episode", "2")
    assert r.returncode == 1 and "no validation on known starts" in r.stderr


@pytest.mark.slow
def test_validate_a_run_whose_task_moved(tiny_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    settings = json.loads((run / "run.json").read_text())
    moved = tmp_path / "moved.sk"
    shutil.copy(tiny_run / settings["task_file"], moved)  # run.json: relative to the run
    settings["task_file"] = str(tmp_path / "gone" / "peg.sk")
    (run / "run.json").write_text(json.dumps(settings))
    r = skilang("validate", str(run), "--worlds", "1", "--top", "1")
    assert r.returncode == 1 and r.stderr.startswith("error: ") and r.stderr.count("\n") == 1
    assert "no longer exists" in r.stderr and "--task" in r.stderr
    assert not (run / "validation-known.json").exists()
    r = skilang("validate", str(run), "--worlds", "1", "--top", "1", "--task", str(moved))
    assert r.returncode == 0, r.stderr
    assert json.loads((run / "validation-known.json").read_text())["task_file"] == str(moved)


@pytest.mark.slow
def test_validate_states_the_runs_requirement(tmp_path: Path) -> None:
    run = _fake_run(tmp_path, required=0.9)
    r = skilang("validate", str(run), "--worlds", "1", "--workers", "1")
    assert r.returncode == 0, r.stderr
    document = json.loads((run / "validation-known.json").read_text())
    (solution,) = document["solutions"]
    assert document["required_success"] == 0.9
    assert solution["meets_requirement"] == (solution["success_rate"] >= 0.9)
    assert "success >= 90 %" in r.stdout


# ---- bad inputs (nothing simulated) --------------------------------------------------------------


def _fake_run(
    folder: Path, front: list[dict[str, object]] | None = None, required: float | None = None
) -> Path:
    """A run directory as `learn` leaves it, as far as validation reads it (run.json,
    summary.json, pareto.csv), for the peg task without its requirement."""
    run = folder / "run"
    run.mkdir()
    task = peg_without_requirement(folder)
    settings = RunSettings(
        task_file=str(task), optimizer="random", options={}, seed=7, evaluations=4, worlds=1,
        episode_s=2.0, workers=1, created="2024-01-01T00:00:00+00:00", require_success=required,
    )  # fmt: skip
    (run / "run.json").write_text(settings.to_json())
    if front is None:
        front = [
            {"rank": 0, "id": 3, "params": PARAMS, "objectives": {"insertion": 1.0, "force": 2.0},
             "success_rate": 1.0},
        ]  # fmt: skip
    summary = {
        "evaluations": 4,
        "objectives": [
            {"name": "insertion", "direction": "maximize"},
            {"name": "force", "direction": "minimize"},
        ],
        "front": front,
    }
    (run / "summary.json").write_text(json.dumps(summary))
    with (run / "pareto.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rank", "id", *PARAMS, "insertion", "force", "success_rate", "feasible"])
        for item in front:
            w.writerow([item["rank"], item["id"], *PARAMS.values(), 1.0, 2.0, 1, ""])
    return run


@pytest.mark.parametrize(
    ("damage", "fragment"),
    [
        (lambda run: (run / "run.json").unlink(), "not a learning run directory"),
        (lambda run: (run / "pareto.csv").unlink(), "pareto.csv: no such file"),
        (lambda run: (run / "summary.json").unlink(), "summary.json: no such file"),
        (lambda run: (run / "pareto.csv").write_text("rank,id\n0,9\n"), "different fronts"),
        (lambda run: (run / "pareto.csv").write_text("rank,id\n1,3\n"), "rank 1, expected 0"),
        (lambda run: (run / "pareto.csv").write_text("rank,id\nx,3\n"), "whole numbers"),
        (
            lambda run: (run / "run.json").write_text(
                (run / "run.json").read_text().replace("peg.sk", "elsewhere.sk")
            ),
            "no longer exists (moved or deleted?)",
        ),
    ],
)
def test_a_run_that_cannot_be_validated_says_why(
    damage: object, fragment: str, tmp_path: Path
) -> None:
    run = _fake_run(tmp_path)
    damage(run)  # type: ignore[operator]
    with pytest.raises(ValidateError) as info:
        validate(run, worlds=1)
    assert fragment in str(info.value) and "\n" not in str(info.value)
    assert not (run / "validation-known.json").exists()


def test_bad_requests_are_refused_before_anything_runs(tmp_path: Path) -> None:
    run = _fake_run(tmp_path)
    for kwargs, fragment in [
        ({"top": 0}, "at least one solution"),
        ({"ranks": [0, 99]}, r"--ranks: the front has solutions 0\.\.\d+, not \[99\]"),
        ({"ranks": []}, "--ranks"),
        ({"seed": 7}, "the run's own seed"),
        ({"task_file": str(ROOT / "tasks" / "push.sk")}, "the task changed since the run"),
        ({"task_file": str(tmp_path / "none.sk")}, "--task"),
    ]:
        with pytest.raises(ValidateError, match=fragment):
            validate(run, worlds=1, **kwargs)  # type: ignore[arg-type]
    (tmp_path / "empty").mkdir()
    empty = _fake_run(tmp_path / "empty", front=[])
    with pytest.raises(ValidateError, match="the Pareto front is empty"):
        validate(empty, worlds=1)


@pytest.mark.slow
def test_bad_inputs_end_to_end(tmp_path: Path) -> None:
    r = skilang("validate", str(tmp_path / "nope"))
    assert r.returncode == 2 and "no such directory" in r.stderr and "Traceback" not in r.stderr
    r = skilang("validate", str(tmp_path), "--top", "0")
    assert r.returncode == 2 and "argument --top" in r.stderr and "Traceback" not in r.stderr
    for bad in ("1,1", "-1", "x"):
        r = skilang("validate", str(tmp_path), "--ranks", bad)
        assert r.returncode == 2 and "argument --ranks" in r.stderr and "Traceback" not in r.stderr
    r = skilang("validate", str(tmp_path), "--ranks", "0", "--top", "1")
    assert r.returncode == 2 and "not allowed with" in r.stderr
    r = skilang("validate", str(tmp_path))
    assert r.returncode == 1 and r.stderr.startswith("error: ") and r.stderr.count("\n") == 1
    assert "not a learning run directory" in r.stderr


def test_pareto_shows_only_validations_of_the_current_front(tmp_path: Path) -> None:
    run = _fake_run(tmp_path)
    front = json.loads((run / "summary.json").read_text())["front"]
    assert front_validations(run, front) == ([], [])
    stored = {"format": 1, "seed": 5, "worlds_per_start": 2, "solutions": [
        {**_solution(0, 9, 10, 1.0), "id": 3}, {**_solution(1, 1, 10, 1.0), "id": 99}]}  # fmt: skip
    (run / "validation-known.json").write_text(json.dumps(stored))
    (run / "validation-all.json").write_text(json.dumps({**stored, "solutions": []}))
    (run / "validation-unknown.json").write_text("{not json")
    validations, warnings = front_validations(run, front)
    assert [v["starts"] for v in validations] == ["known"]
    assert list(validations[0]["solutions"]) == [3]  # evaluation 99 left the front
    assert any("validation-unknown.json: cannot be read" in w for w in warnings)
    assert any("validation-all.json: none of its solutions" in w for w in warnings)
    r = skilang("pareto", str(run))
    assert r.returncode == 0, r.stderr
    assert "validated known 90 % [60-98] of 10" in r.stdout
    assert r.stderr.count("warning: ") == 2 and "Traceback" not in r.stderr
