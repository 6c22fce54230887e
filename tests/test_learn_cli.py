"""Command-line values of `learn`, `evaluate`, `pareto` (and `run --policy`): every bad value
gets one clear error line and exit 1 (or argparse's 2), never a traceback or a silent default.
The argparse types are fed directly (hypothesis: numbers as strings, garbage), plus a few
end-to-end runs of the real command."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
from pathlib import Path

import pytest
from helpers import skilang
from hypothesis import given, settings
from hypothesis import strategies as st

from skilang.runtime import cli_values as values
from skilang.runtime.learning.cli import policy_parameters
from skilang.runtime.learning.parameter_sets import policy_sets
from skilang.runtime.learning.summary_file import SummaryError, read_summary
from skilang.schema import LEARN_SETTINGS, MAX_EPISODE_S, MAX_SEED, MAX_WORKERS

TASK = "tasks/peg_in_hole.sk"

NUMBERS = st.one_of(
    st.sampled_from(
        ["nan", "NaN", "inf", "-inf", "Infinity", "-0", "0", "-1", "1e309", "1e-400", "0x10",
         "1_000", "١٢", "", " ", "1e9", "3600", "3600.0000001", "4294967295", "4294967296",
         "9" * 5000, "1.5", "+3", " 7 ", "7\x00", "\u2028"]
    ),
    st.integers(min_value=-(2**70), max_value=2**70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=20),
)  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(
    st.one_of(NUMBERS, NUMBERS.map(lambda t: t + "%"), NUMBERS.map(lambda t: t + " %")),
    st.sampled_from(["seed", "evaluations", "worlds", "count", "workers", "episode", "rate"]),
)
def test_number_types_return_a_value_in_range_or_refuse(text: str, kind: str) -> None:
    parse = values.TYPES[kind]
    try:
        value = parse(text)
    except argparse.ArgumentTypeError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    if kind == "rate":  # a fraction, however it was written
        assert isinstance(value, float) and 0 < value <= 1
    elif kind == "episode":
        assert isinstance(value, float) and math.isfinite(value)
        assert 0 < value <= MAX_EPISODE_S
    else:
        assert isinstance(value, int) and value >= 1 - (kind == "seed")
        assert kind != "seed" or value <= MAX_SEED
        assert kind != "workers" or value <= MAX_WORKERS


@settings(max_examples=150, deadline=None)
@given(st.text(max_size=40), st.sampled_from(["out_dir", "run_dir", "policy", "optimizer_options"]))
def test_other_types_return_or_refuse(text: str, kind: str) -> None:
    try:
        values.TYPES[kind](text)
    except argparse.ArgumentTypeError as exc:
        assert str(exc) and "\n" not in str(exc)


@pytest.mark.parametrize(
    ("kind", "text"),
    [("seed", "-1"), ("seed", str(2**32)), ("seed", str(2**64)), ("worlds", "0"),
     ("evaluations", "0"), ("workers", "0"), ("episode", "0"), ("episode", "-1"),
     ("episode", "nan"), ("episode", "inf"), ("episode", "1e9"), ("episode", "1e309")],
)  # fmt: skip
def test_the_issue_values_are_refused(kind: str, text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        values.TYPES[kind](text)


def test_a_required_rate_is_a_percentage_or_a_fraction() -> None:
    # `run --require` reads P as `require success >= P` does
    assert values.rate("90%") == values.rate("90 %") == values.rate(" 0.9 ") == 0.9
    assert values.rate("100%") == values.rate("1") == 1.0
    for text, reason in [
        ("90", "a percentage takes %: 90%"),
        ("0", "(0, 100] %"),
        ("120%", "(0, 100] %"),
        ("-5%", "(0, 100] %"),
        ("nan%", "expected"),
        ("%", "expected"),
        ("0.9 N", "expected"),
        ("1e309%", "(0, 100]"),
    ]:
        with pytest.raises(argparse.ArgumentTypeError, match=re.escape(reason)):
            values.rate(text)  # fmt: skip


def test_values_are_shown_in_the_unit_the_task_declared() -> None:
    from skilang.frontend import check_file
    from skilang.units import shown_value

    task = check_file(TASK).task
    assert task is not None
    skill = task.skill("peg_insertion")
    assert skill is not None
    radius, force, speed = (skill.parameter(n) for n in ("radius", "force", "path_velocity"))
    assert radius is not None and force is not None and speed is not None
    assert (radius.unit, radius.declared_unit) == ("m", "mm")  # `in [0, 70] mm`
    assert shown_value(0.028248, radius.unit, "real", radius.declared_unit, 4) == "28.25 mm"
    assert shown_value(-5.6523, force.unit, "real", force.declared_unit, 4) == "-5.652 N"
    assert speed.declared_unit == "m/s"  # `in [0, 0.3] m/s`: m/s out too, not mm/s
    assert shown_value(0.07373, speed.unit, "real", speed.declared_unit, 4) == "0.07373 m/s"
    # without a declared unit (or a wrong one), the readable unit of the dimension
    assert shown_value(0.012, "m", "real", None) == "12 mm"
    assert shown_value(0.012, "m", "real", "N") == "12 mm"


def test_bounds_come_from_the_learn_settings() -> None:
    from skilang.runtime.episode import Rates

    assert LEARN_SETTINGS["episode"].maximum == MAX_EPISODE_S == 3600.0
    assert values.seed(str(MAX_SEED)) == MAX_SEED
    assert values.episode("3600") == 3600.0
    assert values.episode(str(Rates().control_dt)) > 0


def test_paths(tmp_path: Path) -> None:
    afile = tmp_path / "file"
    afile.write_text("x")
    with pytest.raises(argparse.ArgumentTypeError, match="not a directory"):
        values.out_dir(str(afile))
    with pytest.raises(argparse.ArgumentTypeError, match="not a directory"):
        values.out_dir(str(afile / "below"))
    assert values.out_dir(str(tmp_path / "new" / "run")) == tmp_path / "new" / "run"
    with pytest.raises(argparse.ArgumentTypeError):
        values.out_dir("x" * 5000)
    with pytest.raises(argparse.ArgumentTypeError):
        values.out_dir("a\0b")
    if os.geteuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        with pytest.raises(argparse.ArgumentTypeError, match="cannot create"):
            values.out_dir(str(locked / "run"))
    with pytest.raises(argparse.ArgumentTypeError, match="no such directory"):
        values.run_dir(str(tmp_path / "missing"))


def test_options() -> None:
    assert values.optimizer_options("initial_samples=20, sampler=nsga2") == {
        "initial_samples": 20,
        "sampler": "nsga2",
    }
    for bad in ["", "initial_samples", "initial_samples=", "=3", "nope=1", "initial_samples=x",
                "initial_samples=1,initial_samples=2", "initial_samples=1e3"]:  # fmt: skip
        with pytest.raises(argparse.ArgumentTypeError):
            values.optimizer_options(bad)


# ---- summary.json: pareto and --policy --------------------------------------------------------


def _summary(front: list[dict[str, object]] | None = None) -> dict[str, object]:
    item = {"rank": 0, "id": 3, "params": {"s.a": 0.5, "s.c": "u"}, "success_rate": 1.0}
    item["objectives"] = {"o": 1.0}
    return {
        "evaluations": 4,
        "objectives": [{"name": "o", "direction": "maximize"}],
        "front": [item] if front is None else front,
    }


BAD_SUMMARIES = [
    "",
    "   \n",
    "{",
    "[]",
    "null",
    json.dumps({"front": []}),
    json.dumps({**_summary(), "front": "x"}),
    json.dumps(_summary([{"rank": "0"}])),
    json.dumps(_summary([{**_summary()["front"][0], "rank": 1}])),  # type: ignore[index]
    json.dumps(_summary([{**_summary()["front"][0], "objectives": {}}])),  # type: ignore[index]
    json.dumps(_summary([{**_summary()["front"][0], "success_rate": 2}])),  # type: ignore[index]
    json.dumps(_summary()).replace("0.5", "NaN"),
    "\xff\xfe",
]


@pytest.mark.parametrize("text", BAD_SUMMARIES)
def test_a_bad_summary_is_one_error_naming_the_file(text: str, tmp_path: Path) -> None:
    (tmp_path / "summary.json").write_bytes(text.encode("utf-8", "surrogateescape"))
    with pytest.raises(SummaryError) as info:
        read_summary(tmp_path)
    assert str(tmp_path / "summary.json") in str(info.value)
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match=r"summary\.json"):
        policy_parameters(f"{tmp_path}#0")


def test_policy_specs(tmp_path: Path) -> None:
    (tmp_path / "summary.json").write_text(json.dumps(_summary()))
    assert policy_parameters(f"{tmp_path}#0") == {"s.a": 0.5, "s.c": "u"}
    assert len(policy_sets(f"{tmp_path}#all")) == 1
    for spec, fragment in [
        (f"{tmp_path}#1", "has solutions 0..0"),
        (f"{tmp_path}#99999999999999999999999", "has solutions 0..0"),
        (f"{tmp_path}#-1", "rank"),
        (f"{tmp_path}#x", "rank"),
        (f"{tmp_path}#1.0", "rank"),
        (f"{tmp_path}#", "rank"),
        (str(tmp_path), "DIR#K"),
        ("#0", "DIR#K"),
        (f"{tmp_path / 'missing'}#0", "no such file"),
        (f"{tmp_path}#all", "evaluate runs them all"),
    ]:
        with pytest.raises(ValueError, match=fragment):
            policy_parameters(spec)
    (tmp_path / "summary.json").write_text(json.dumps(_summary([])))
    with pytest.raises(ValueError, match="an empty front"):
        policy_parameters(f"{tmp_path}#0")


@pytest.mark.slow
def test_pareto_end_to_end(tmp_path: Path) -> None:
    r = skilang("pareto", str(tmp_path))
    assert r.returncode == 1 and r.stderr.startswith("error: ") and "no such file" in r.stderr
    (tmp_path / "summary.json").write_text("")
    r = skilang("pareto", str(tmp_path))
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "empty file" in r.stderr
    (tmp_path / "summary.json").write_text(json.dumps(_summary()))
    r = skilang("pareto", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "s.c=u" in r.stdout  # a choice parameter is printed, not formatted as a number
    r = skilang("pareto", str(tmp_path / "nope"))
    assert r.returncode == 2 and "no such directory" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_pareto_and_the_closest_list_show_the_task_s_units(tmp_path: Path) -> None:
    params = {"peg_insertion.force": -5.652372, "peg_insertion.radius": 0.0282481,
              "peg_insertion.path_velocity": 0.0737263}  # fmt: skip
    item = {"rank": 0, "id": 3, "params": params, "success_rate": 1.0, "objectives": {"o": 1.0}}
    summary = {**_summary([item]), "settings": {"task_file": str(Path(TASK).resolve())}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    r = skilang("pareto", str(tmp_path))
    assert r.returncode == 0, r.stderr
    shown = "peg_insertion.force=-5.652 N, peg_insertion.radius=28.25 mm, "
    shown += "peg_insertion.path_velocity=0.07373 m/s"
    assert shown in r.stdout
    # nothing feasible: the closest list is shown the same way
    closest = {"id": 3, "params": params, "success_rate": 0.5}
    requirement = {"success_at_least": 0.9, "feasible_evaluations": 0}
    summary = {**summary, "front": [], "requirement": requirement, "closest": [closest]}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    r = skilang("pareto", str(tmp_path))
    assert r.returncode == 0 and "the closest:" in r.stdout and shown in r.stdout, r.stdout
    # a raced run's: how many of how many worlds, and that its N worlds must show it
    raced = {**closest, "success_rate": 0.9, "successes": 9, "worlds": 10, "interval": [0.6, 1]}
    racing = {**requirement, "raced_worlds": 15}
    (tmp_path / "summary.json").write_text(
        json.dumps({**summary, "requirement": racing, "closest": [raced]})
    )
    r = skilang("pareto", str(tmp_path))
    assert "success 90 % (9 of 10)" in r.stdout and "15 worlds must show it" in r.stdout, r.stdout
    # a task file that is gone: the summary's SI numbers, as before
    summary["settings"] = {"task_file": str(tmp_path / "gone.sk")}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    r = skilang("pareto", str(tmp_path))
    assert r.returncode == 0 and "peg_insertion.radius=0.02825," in r.stdout, r.stdout


@pytest.mark.parametrize(
    "args",
    [["--seed", "-1"], ["--seed", str(2**40)], ["--worlds", "0"], ["--evaluations", "0"],
     ["--episode", "0"], ["--episode", "nan"], ["--episode", "1e9"], ["--workers", "0"],
     ["--options", "nope=1"], ["--options", "initial_samples"]],
)  # fmt: skip
def test_learn_refuses_bad_values_end_to_end(args: list[str], tmp_path: Path) -> None:
    r = skilang("learn", TASK, "--out", str(tmp_path / "run"), "--quiet", *args)
    assert r.returncode == 2, r.stderr
    assert "error: argument" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_learn_refuses_a_file_or_a_bad_option_value(tmp_path: Path) -> None:
    afile = tmp_path / "file"
    afile.write_text("")
    r = skilang("learn", TASK, "--out", str(afile), "--quiet")
    assert r.returncode == 2 and "not a directory" in r.stderr and "Traceback" not in r.stderr
    # a value the chosen back end refuses: one line, exit 1, nothing simulated
    r = skilang(
        "learn", TASK, "--out", str(tmp_path / "run"), "--quiet", "--evaluations", "1",
        "--optimizer", "optuna", "--options", "sampler=cma",
    )  # fmt: skip
    assert r.returncode == 1, r.stderr
    assert r.stderr.startswith("error: ") and "cma" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_run_policy_end_to_end(tmp_path: Path) -> None:
    (tmp_path / "summary.json").write_text("{}")
    for spec in (f"{tmp_path}#0", f"{tmp_path}#x", f"{tmp_path / 'nope'}#0"):
        r = skilang("run", TASK, "--policy", spec)
        assert r.returncode in (1, 2), r.stderr
        assert "error" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_options_the_chosen_optimiser_does_not_take_are_refused(tmp_path: Path) -> None:
    """`--options` of another back end used to be stored in run.json and ignored: now an
    error listing the keys the chosen one takes, before anything is written."""
    peg = str(Path(__file__).resolve().parent.parent / "tasks" / "peg_in_hole.sk")
    out = tmp_path / "run"
    for optimizer, options, accepted in [
        ("random", "sampler=nsga2", "initial_samples"),
        ("optuna", "initial_samples=3,candidates=100", "initial_samples, sampler"),
        ("gp", "model=random_forest", "acquisition, candidates, initial_samples"),
    ]:
        r = skilang("learn", peg, "--optimizer", optimizer, "--options", options,
                    "--out", str(out), "--quiet")  # fmt: skip
        assert r.returncode == 1 and "Traceback" not in r.stderr
        key = options.split(",")[-1].split("=")[0]
        assert r.stderr.strip().splitlines()[-1] == (
            f"error: --options {key}: not an option of the {optimizer} optimiser "
            f"(its options: {accepted})"
        )
        assert not out.exists()
    r = skilang("learn", "--resume", str(tmp_path), "--options", "initial_samples=3")
    assert r.returncode == 1 and "drop --optimizer and --options" in r.stderr


@pytest.mark.slow
def test_the_learn_blocks_options_of_an_overridden_optimiser_are_not_stored(
    tmp_path: Path,
) -> None:
    """A task whose learn block picks optuna with a sampler, learned with --optimizer random:
    the sampler is dropped with a warning, not stored in run.json."""
    from helpers import peg_without_requirement

    task = peg_without_requirement(tmp_path)
    text = task.read_text()
    assert "optimizer default { initial_samples 60 }" in text
    block = "optimizer optuna { sampler nsga2, initial_samples 60 }"
    task.write_text(text.replace("optimizer default { initial_samples 60 }", block))
    out = tmp_path / "run"
    r = skilang(
        "learn", str(task), "--optimizer", "random", "--evaluations", "1", "--worlds", "1",
        "--episode", "0.05", "--workers", "1", "--out", str(out), "--quiet",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (
        "warning: the learn block's option sampler of its own optimiser: not used by random "
        "(--optimizer)"
    ) in r.stderr.splitlines()
    settings = json.loads((out / "run.json").read_text())
    assert settings["optimizer"] == "random" and settings["options"] == {"initial_samples": 60}


def test_a_front_its_worlds_cannot_show_says_so() -> None:
    """3 of 3 worlds at `require success >= 90 %` is luck (Wilson lower end 75 %): the front
    says so and what to do; 15 of 15 shows it and gets no note, nor does an older summary."""
    import io

    from skilang.runtime.learning.cli import _print_front

    requirement = {"success_at_least": 0.9, "feasible_evaluations": 1}

    def shown(**counts: int) -> str:
        item = {**_summary()["front"][0], **counts}  # type: ignore[index]
        out = io.StringIO()
        _print_front({**_summary([item]), "requirement": requirement}, out)
        return out.getvalue()

    lucky = shown(successes=3, worlds=3)
    assert "note: 3 of 3 worlds cannot show 90 % (Wilson lower end 75 %)" in lucky, lucky
    assert "skilang validate" in lucky and "race 15" in lucky
    assert "note:" not in shown(successes=15, worlds=15) and "note:" not in shown()
