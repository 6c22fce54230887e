"""The optimiser back ends on tiny budgets with real Optuna and HyperMapper: the same seed gives
the same suggestions (whatever order results come back in), a resumed back end never proposes a
completed parameter set again, HyperMapper's child works from any directory and fails loudly,
parameter names stay apart, options are checked against the schema. The model-based back ends
learn (their proposals follow the results they are told: a no-op `tell` fails that) and use
the constraint (a result's violation: proposals land in the feasible region more often)."""

from __future__ import annotations

import csv
import importlib.util
import json
import re
import shutil
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skilang.runtime.learning.optimizers import (
    Optimizer,
    OptimizerError,
    check_options,
    gp_backend,
    make_optimizer,
)
from skilang.runtime.learning.optimizers.gp_backend import latent
from skilang.runtime.learning.optimizers.hypermapper_backend import (
    HyperMapperOptimizer,
    hypermapper_names,
)
from skilang.runtime.learning.optimizers.optuna_backend import OptunaOptimizer
from skilang.runtime.learning.space import Params, SearchSpace
from skilang.scenario import LearnableParameter

HM = {"local_search_random_points": 50, "local_search_starting_points": 3}


def _space(*names: str) -> SearchSpace:
    names = names or ("a.x", "a.n", "a.c")
    kinds = [
        {"type": "real", "low": -1.0, "high": 1.0},
        {"type": "int", "low": 0.0, "high": 10.0},  # float bounds, as the compiler gives them
        {"type": "choice", "choices": ["u", "v"]},
    ]
    return SearchSpace(
        [
            LearnableParameter(
                name=n, skill=n.split(".")[0], parameter=n.split(".")[-1], steps=[1], **kinds[i % 3]
            )
            for i, n in enumerate(names)
        ]
    )


def _losses(p: Params) -> list[float]:
    x = float(p["a.x"])
    return [(x - 0.3) ** 2 + int(p["a.n"]) * 0.01, abs(x + 0.2) + (p["a.c"] == "u")]


#: A toy problem: a parameter set's losses and its violation (None: no requirement).
Problem = Callable[[Params], tuple[list[float], float | None]]


def _plain(p: Params) -> tuple[list[float], float | None]:
    return _losses(p), None


def _constrained(p: Params) -> tuple[list[float], float | None]:
    """`_losses` with a requirement that x <= -0.25 meets (the design of seed 11 misses it)."""
    return _losses(p), float(p["a.x"]) + 0.25


def _make(
    name: str, workdir: Path, workers: int = 1, *, budget: int = 10, seed: int = 11, **options: Any
) -> Optimizer:
    shutil.rmtree(workdir, ignore_errors=True)
    opts = {"initial_samples": 3, **(HM if name == "hypermapper" else {}), **options}
    return make_optimizer(
        name, opts, _space(), 2, seed, budget=budget, workers=workers, workdir=workdir
    )


def _drive(
    opt: Optimizer,
    n: int,
    workers: int,
    seen: list[Params],
    reverse: bool = False,
    problem: Problem = _plain,
) -> list[Params]:
    """Ask and tell until n results; a batch's results told in reverse when `reverse`."""
    try:
        while len(seen) < n:
            batch = opt.ask(min(workers, n - len(seen)))
            assert batch, f"{opt.name} suggested nothing after {len(seen)}"
            for s in reversed(batch) if reverse else batch:
                opt.tell(s.key, s.params, *problem(s.params))
            seen.extend(s.params for s in batch)
    finally:
        opt.close()
    return seen


BACKENDS = [
    ("random", {}),
    ("optuna", {"sampler": "tpe"}),
    ("optuna", {"sampler": "nsga2"}),
    ("gp", {"candidates": 300}),
]


@pytest.mark.parametrize("problem", [_plain, _constrained], ids=["plain", "constrained"])
@pytest.mark.parametrize(("name", "options"), BACKENDS)
@pytest.mark.slow
def test_same_seed_same_suggestions_and_a_resume_continues_them(
    name: str, options: dict[str, object], problem: Problem, tmp_path: Path
) -> None:
    """Also with violations: a fresh back end observing the results with their violations
    proposes exactly what the uninterrupted one does next."""
    full = _drive(_make(name, tmp_path / "a", **options), 10, 1, [], problem=problem)
    assert full == _drive(_make(name, tmp_path / "b", **options), 10, 1, [], problem=problem)
    part = _drive(_make(name, tmp_path / "c", **options), 6, 1, [], problem=problem)
    resumed = _make(name, tmp_path / "d", **options)
    for p in part:
        resumed.observe(p, *problem(p))
    assert _drive(resumed, 10, 1, list(part), problem=problem) == full


def test_gp_refits_its_hyperparameters_as_the_results_grow() -> None:
    """Every suggestion up to 20 results, then at each 10 % more: a function of n alone."""
    sizes = [gp_backend.fit_size(n) for n in range(1, 60)]
    assert sizes[:20] == list(range(1, 21))
    assert sorted(set(sizes[19:])) == [20, 22, 24, 26, 29, 32, 35, 38, 42, 46, 51, 56]
    assert all(gp_backend.fit_size(n) <= n for n in range(1, 500))
    assert len({gp_backend.fit_size(n) for n in range(400)}) < 60  # refits at 400 results


@pytest.mark.slow
def test_gp_models_condition_on_a_spread_subset_of_many_results() -> None:
    """Up to MODEL_POINTS results all of them; beyond, at most half of them the feasible ones,
    the rest the others, each spread over the run with the latest kept, a function of the
    feasibility flags alone."""
    few = np.zeros(50, dtype=bool)
    assert list(gp_backend.kept(few)) == list(range(50))
    flags = np.arange(1000) % 7 == 0  # 143 feasible
    rows = gp_backend.kept(flags)
    assert len(rows) == gp_backend.MODEL_POINTS and list(rows) == sorted(set(rows))
    assert flags[rows].sum() == 143  # fewer than half of the subset: all kept
    assert rows[-1] == 999 and 994 in rows  # the latest of each kind
    mostly = np.arange(1000) % 2 == 0
    rows = gp_backend.kept(mostly)
    assert len(rows) == gp_backend.MODEL_POINTS and mostly[rows].sum() == 150
    assert list(gp_backend.kept(mostly)) == list(rows)


def test_gp_computed_ahead_same_suggestions_whoever_finishes_first(tmp_path: Path) -> None:
    """Suggestion k is computed in the background from the results below k - workers, past
    the kernels' first refits: the same suggestions however asks and tells interleave (in
    batches, or one asked as each result is told, as the loop does), and resumed."""
    opts = {"candidates": 300, "initial_samples": 5, "budget": 30}
    full = _drive(_make("gp", tmp_path / "a", workers=2, **opts), 30, 2, [])
    rolling = _make("gp", tmp_path / "b", workers=2, **opts)
    inflight: list[Any] = []
    asked: list[Params] = []
    try:
        while len(asked) < 30 or inflight:
            while len(inflight) < 2 and len(asked) < 30:
                inflight.append(s := rolling.ask(1)[0])
                asked.append(s.params)
            s = inflight.pop(0)
            rolling.tell(s.key, s.params, *_plain(s.params))
    finally:
        rolling.close()
    assert asked == full
    part = full[:24]
    resumed = _make("gp", tmp_path / "c", workers=2, **opts)
    for p in part:
        resumed.observe(p, *_plain(p))
    assert _drive(resumed, 30, 2, list(part)) == full


def test_optuna_gp_without_torch_is_a_clear_error(tmp_path: Path) -> None:
    if importlib.util.find_spec("torch") is not None:
        full = _drive(_make("optuna", tmp_path / "a", sampler="gp"), 6, 1, [])
        assert full == _drive(_make("optuna", tmp_path / "b", sampler="gp"), 6, 1, [])
        return
    with pytest.raises(OptimizerError, match="needs PyTorch"):
        _make("optuna", tmp_path, sampler="gp")


@pytest.mark.parametrize("name", ["random", "optuna", "hypermapper", "gp"])
def test_a_resume_with_a_gap_in_the_design_proposes_only_the_missing_points(
    name: str, tmp_path: Path
) -> None:
    """Design points 0 and 2 completed, 1 was in flight: the resumed back end proposes 1, and
    nothing completed again."""
    reference = _make("random", tmp_path / "r", initial_samples=3)
    design = [s.params for s in reference.ask(3)]
    opt = _make(name, tmp_path / "o", initial_samples=3)
    try:
        for p in (design[0], design[2]):
            opt.observe(p, _losses(p))
        first = opt.ask(1)
        assert [s.params for s in first] == [design[1]]
    finally:
        opt.close()


@pytest.mark.slow
def test_hypermapper_same_seed_same_suggestions_in_any_completion_order(tmp_path: Path) -> None:
    """Batches of 2: the same seed gives the same suggestions past the initial design, also
    when a batch's results come back in the other order (the child had a random hash seed and
    took results in completion order)."""
    a = _drive(_make("hypermapper", tmp_path / "a", workers=2), 9, 2, [])
    b = _drive(_make("hypermapper", tmp_path / "b", workers=2), 9, 2, [], reverse=True)
    assert a == b
    log = (tmp_path / "a" / "hypermapper.log").read_text().lower()
    assert "optimization iteration" in log


@pytest.mark.slow
def test_hypermapper_resumed_continues_as_the_uninterrupted_run(tmp_path: Path) -> None:
    full = _drive(_make("hypermapper", tmp_path / "a"), 8, 1, [])
    part = _drive(_make("hypermapper", tmp_path / "b"), 5, 1, [])
    resumed = _make("hypermapper", tmp_path / "c")
    for p in part:
        resumed.observe(p, _losses(p))
    assert _drive(resumed, 8, 1, list(part)) == full


@pytest.mark.slow
def test_hypermapper_works_from_a_relative_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The child runs in its directory: a relative one used to make it miss its files (and
    the run fell back to prior sampling, silently)."""
    monkeypatch.chdir(tmp_path)
    opt = make_optimizer(
        "hypermapper", {"initial_samples": 2, **HM}, _space(), 2, 3, budget=4, workers=1,
        workdir=Path("run") / "optimizer",
    )  # fmt: skip
    seen = _drive(opt, 4, 1, [])
    assert len(seen) == 4
    log = (tmp_path / "run" / "optimizer" / "hypermapper.log").read_text().lower()
    assert "optimization iteration" in log


@pytest.mark.slow
def test_a_hypermapper_child_that_cannot_run_fails_with_its_reason(tmp_path: Path) -> None:
    opt = HyperMapperOptimizer(
        _space(), 2, 1, 2, budget=4, model="no_such_model", workdir=tmp_path / "hm"
    )
    try:
        for s in opt.ask(2):
            opt.tell(s.key, s.params, _losses(s.params))
        with pytest.raises(OptimizerError) as info:
            opt.ask(1)
    finally:
        opt.close()
    message = str(info.value)
    assert "hypermapper stopped" in message and "\n" not in message
    assert str(tmp_path / "hm" / "hypermapper.log") in message


def test_names_that_sanitise_alike_stay_two_inputs(tmp_path: Path) -> None:
    space = _space("a.x", "a.n", "a.c", "a_x.y", "a.x_y")
    opt = HyperMapperOptimizer(space, 2, 1, 2, budget=4, workdir=tmp_path)
    try:
        config = opt._config(0).read_text()
    finally:
        opt.close()
    assert config.count('"parameter_type"') == 5


@settings(max_examples=60, deadline=None)
@given(st.lists(st.text(min_size=1, max_size=12), min_size=1, max_size=8, unique=True))
def test_hypermapper_names_are_injective_and_in_its_alphabet(names: list[str]) -> None:
    mapped = hypermapper_names(names)
    assert len(set(mapped)) == len(names)
    assert all(re.fullmatch(r"[0-9a-zA-Z_-]+", m) for m in mapped)


def test_options_are_checked_against_the_schema() -> None:
    assert check_options("optuna", {"model": "random_forest"})["sampler"] == "tpe"  # another's
    assert check_options("random", {"initial_samples": 4})["initial_samples"] == 4
    for name, options, fragment in [
        ("optuna", {"nope": 1}, "unknown optimizer option 'nope'"),
        ("optuna", {"sampler": "cma"}, "expected one of tpe, gp, nsga2"),
        ("optuna", {"initial_samples": 0}, "must be >= 1"),
        ("hypermapper", {"initial_samples": "4"}, "expected a whole number"),
        ("hypermapper", {"local_search_random_points": True}, "expected a whole number"),
        ("nope", {}, "unknown optimizer 'nope'"),
    ]:
        with pytest.raises(OptimizerError, match=re.escape(fragment)):
            check_options(name, options)


# ---- the constraint, and learning at all ------------------------------------------------------


def _landscape(center: float) -> Problem:
    """Two objectives whose Pareto set is x in [center, center + 0.2], a requirement met
    within 0.5 of center: where a back end that learns proposes depends on center."""

    def problem(p: Params) -> tuple[list[float], float | None]:
        x = float(p["a.x"])
        losses = [
            (x - center) ** 2 + 0.01 * int(p["a.n"]),
            (x - center - 0.2) ** 2 + 0.3 * (p["a.c"] == "u"),
        ]
        return losses, abs(x - center) - 0.5

    return problem


def _optimum_out_of_bounds(p: Params) -> tuple[list[float], float | None]:
    """The objectives' Pareto set (x in [0.5, 0.8]) misses the requirement (met for x <= 0)."""
    x = float(p["a.x"])
    return [(x - 0.8) ** 2 + 0.01 * int(p["a.n"]), (x - 0.5) ** 2 + 0.2 * (p["a.c"] == "u")], x


def _unconstrained(problem: Problem) -> Problem:
    return lambda p: (problem(p)[0], None)


#: The model-based back ends, their options and a budget (evaluations) at which they have
#: learnt: NSGA-II breeds only after its first population (50).
LEARNERS = [
    pytest.param("optuna", {"sampler": "tpe"}, 40, id="optuna-tpe"),
    pytest.param("optuna", {"sampler": "nsga2"}, 160, id="optuna-nsga2"),
    pytest.param("gp", {"candidates": 300}, 30, id="gp"),
    pytest.param("hypermapper", {}, 26, id="hypermapper", marks=pytest.mark.slow),
]
DESIGN = 8


def _proposals(
    name: str, options: dict[str, object], n: int, problem: Problem, workdir: Path
) -> list[float]:
    """x of the proposals after the initial design, each told its result under `problem`."""
    opt = _make(name, workdir, budget=n, seed=5, initial_samples=DESIGN, **options)
    return [float(p["a.x"]) for p in _drive(opt, n, 1, [], problem=problem)[DESIGN:]]


def _followed(name: str, options: dict[str, object], n: int, workdir: Path) -> float:
    """How far the later half of the proposals (after a learner's start-up) follows the
    landscape they are told: their mean x told the one centred at +0.5 minus told the one at
    -0.5 (1 for proposals in the Pareto sets, 0 for a back end that ignores its results: the
    proposals are the seed's alone then)."""
    half = (n - DESIGN) // 2
    a = _proposals(name, options, n, _landscape(0.5), workdir / "a")[-half:]
    b = _proposals(name, options, n, _landscape(-0.5), workdir / "b")[-half:]
    return sum(a) / half - sum(b) / half


@pytest.mark.parametrize(("name", "options", "n"), LEARNERS)
@pytest.mark.slow
def test_a_model_based_back_end_proposes_where_its_results_are_good(
    name: str, options: dict[str, object], n: int, tmp_path: Path
) -> None:
    followed = _followed(name, options, n, tmp_path)
    assert followed > 0.5, followed


def test_a_back_end_whose_tell_does_nothing_fails_the_learning_check(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The check above is not met by a sampler that proposes from its seed alone."""
    monkeypatch.setattr(OptunaOptimizer, "_tell", lambda self, *args: None)
    assert _followed("optuna", {"sampler": "tpe"}, 40, tmp_path) == 0.0


def _feasible_share(
    name: str, options: dict[str, object], n: int, problem: Problem, workdir: Path
) -> float:
    xs = _proposals(name, options, n, problem, workdir)
    return sum(x <= 0.0 for x in xs) / len(xs)


@pytest.mark.parametrize(("name", "options", "n"), LEARNERS)
@pytest.mark.slow
def test_the_violation_steers_proposals_into_the_feasible_region(
    name: str, options: dict[str, object], n: int, tmp_path: Path
) -> None:
    """The objectives pull towards x in [0.5, 0.8], the requirement holds for x <= 0: told the
    violations, a back end proposes feasible parameters more often than told none."""
    problem = _optimum_out_of_bounds
    told = _feasible_share(name, options, n, problem, tmp_path / "c")
    blind = _feasible_share(name, options, n, _unconstrained(problem), tmp_path / "u")
    assert told > blind + 0.1, (told, blind)


def _needle(p: Params) -> tuple[list[float], float | None]:
    """Objectives whose Pareto set is x in [0.55, 0.65]; a requirement met only there, every
    result elsewhere failing alike (a flat violation: success 0 in every world)."""
    x = float(p["a.x"])
    losses = [(x - 0.55) ** 2 + 0.01 * int(p["a.n"]), (x - 0.65) ** 2 + 0.1 * (p["a.c"] == "u")]
    return losses, -0.1 if abs(x - 0.6) <= 0.08 else 0.9


def test_gp_follows_the_objectives_while_nothing_is_feasible(tmp_path: Path) -> None:
    """Before its first feasible result the objectives lead `gp` (every other suggestion
    aside); the probability of feasibility alone would fill the space (every result failed
    alike), landing in the narrow feasible band about once in 10 proposals."""
    opt = _make("gp", tmp_path, budget=DESIGN + 10, seed=9, initial_samples=DESIGN, candidates=300)
    proposals = _drive(opt, DESIGN + 10, 1, [], problem=_needle)
    assert all(_needle(p)[1] > 0 for p in proposals[:DESIGN])  # the design missed it
    feasible = sum(_needle(p)[1] <= 0 for p in proposals[DESIGN:])
    assert feasible >= 5, feasible


def _trap(p: Params) -> tuple[list[float], float | None]:
    """Objectives whose Pareto set (x in [0.5, 0.8]) never meets the requirement, met only for
    x in [-0.9, -0.6]; every result elsewhere failing alike."""
    x = float(p["a.x"])
    losses = [(x - 0.5) ** 2 + 0.01 * int(p["a.n"]), (x - 0.8) ** 2 + 0.1 * (p["a.c"] == "u")]
    return losses, -0.1 if -0.9 <= x <= -0.6 else 0.9


def test_gp_is_not_held_by_an_infeasible_optimum_of_the_objectives(tmp_path: Path) -> None:
    """Led by the objectives alone, `gp` would stay at their infeasible optimum; every other
    suggestion before a first feasible result is uniform, and one lands in the band."""
    opt = _make("gp", tmp_path, budget=DESIGN + 20, seed=1, initial_samples=DESIGN, candidates=300)
    proposals = _drive(opt, DESIGN + 20, 1, [], problem=_trap)
    assert all(_trap(p)[1] > 0 for p in proposals[:DESIGN])  # the design missed it
    assert any(_trap(p)[1] <= 0 for p in proposals[DESIGN:])
    assert sum(float(p["a.x"]) >= 0.3 for p in proposals[DESIGN:]) >= 5  # the objectives lead, too


def test_gp_believes_the_suggestions_in_flight(tmp_path: Path) -> None:
    """With a suggestion out (several workers), `gp`'s models are conditioned on it at their
    means: their uncertainty there shrinks (to about the noise level), so the next suggestion
    is not drawn next to it; told, it is out of the models again. (The one out: the design's
    last point, where the models of the 16 results before it are unsure.)"""
    opt = _make("gp", tmp_path, seed=5, initial_samples=17, candidates=300)
    problem = _landscape(0.5)
    _drive(opt, 16, 1, [], problem=problem)
    fits: list[tuple[list[Any], Any]] = []
    handed: list[list[Any]] = []
    believe = opt._believe  # type: ignore[attr-defined]

    def spy(models: list[Any], *args: Any) -> Any:
        fits.append((models, believed := believe(models, *args)))
        handed.append(args[-1])
        return believed

    # installed before `out` is asked: the next suggestion is computed as soon as it is
    opt._believe = spy  # type: ignore[attr-defined]
    out = opt.ask(1)[0]
    at = opt._encode(out.params)[None, :]  # type: ignore[attr-defined]
    opt.ask(1)
    ((models, (believed, front)),) = fits
    for plain, cond in zip(models, believed, strict=True):
        assert (
            cond.predict(at, return_std=True)[1][0] < 0.5 * plain.predict(at, return_std=True)[1][0]
        )
    assert any((row == at[0]).all() for row in front)
    assert handed[-1] == [out.params]
    opt.tell(out.key, out.params, *problem(out.params))
    opt.ask(1)  # reads out's result: believes only the one asked after it
    assert out.params not in handed[-1] and len(handed[-1]) == 1


def test_random_search_ignores_the_violation(tmp_path: Path) -> None:
    problem = _optimum_out_of_bounds
    told = _proposals("random", {}, 20, problem, tmp_path / "c")
    assert told == _proposals("random", {}, 20, _unconstrained(problem), tmp_path / "u")


def test_a_violation_must_be_finite(tmp_path: Path) -> None:
    opt = _make("optuna", tmp_path)
    s = opt.ask(1)[0]
    with pytest.raises(ValueError, match="finite"):
        opt.tell(s.key, s.params, _losses(s.params), float("nan"))


@pytest.mark.parametrize(
    ("violations", "declared"),
    [([None, None, None], False), ([-0.1, 0.0, -0.2], False), ([0.1, -0.1, 0.2], True)],
    ids=["no-requirement", "all-feasible", "met-and-missed"],
)
def test_hypermapper_declares_its_feasibility_output_once_results_meet_and_miss(
    violations: list[float | None], declared: bool, tmp_path: Path
) -> None:
    """HyperMapper's classifier needs feasible and infeasible results (it samples at random
    until it has both): the scenario declares the output, the resume data carry the flags,
    only then."""
    opt = HyperMapperOptimizer(_space(), 2, 1, 3, budget=6, workdir=tmp_path)
    try:
        for s, v in zip(opt.ask(3), violations, strict=True):
            opt.tell(s.key, s.params, _losses(s.params), v)
        config = json.loads(opt._config(3).read_text())
    finally:
        opt.close()
    assert ("feasible_output" in config) == declared
    with (tmp_path / "resume.csv").open() as f:
        rows = list(csv.DictReader(f))
    if declared:
        assert config["feasible_output"]["enable_feasible_predictor"] is True
        assert [row["feasible"] for row in rows] == ["False", "True", "False"]
    else:
        assert all("feasible" not in row for row in rows)


@pytest.mark.slow
def test_hypermapper_constrained_resumes_before_and_after_its_feasibility_restart(
    tmp_path: Path,
) -> None:
    """The design misses the requirement, a later result meets it: the child restarts with
    the feasibility output; a run resumed before or after that continues as the full one."""
    full = _drive(_make("hypermapper", tmp_path / "a"), 8, 1, [], problem=_constrained)
    assert all((_constrained(p)[1] or 0.0) > 0 for p in full[:3])  # so the restart path runs
    assert "feasible_output" in json.loads((tmp_path / "a" / "scenario.json").read_text())
    for cut in (4, 6):
        resumed = _make("hypermapper", tmp_path / f"r{cut}")
        for p in full[:cut]:
            resumed.observe(p, *_constrained(p))
        assert _drive(resumed, 8, 1, full[:cut], problem=_constrained) == full, cut


def _noisy(p: Params) -> tuple[list[float], float | None]:
    """`_landscape(0.5)` with noise (standard deviation 0.05, a function of the parameters)."""
    losses, violation = _landscape(0.5)(p)
    rng = np.random.default_rng(zlib.crc32(repr(sorted(p.items())).encode()))
    return [v + rng.normal(0.0, 0.05) for v in losses], violation


def test_gp_asks_about_the_noise_free_function(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A result evaluated many times is known: the noise-free posterior is sure of it there
    and the expected hypervolume improvement over a front holding it is next to nothing,
    while a new noisy result's deviation (scikit-learn's predict) keeps the noise. Counted with
    the noise, the best result keeps the improvement a lucky draw would bring, and is
    proposed again and again (peg: up to 46 of a run's last 55 suggestions at one point)."""
    opt = _make("gp", tmp_path, seed=3, initial_samples=DESIGN, candidates=300)
    _drive(opt, DESIGN, 1, [], problem=_noisy)
    best = {"a.x": 0.6, "a.n": 0, "a.c": "v"}  # on the Pareto set, lowest in both losses
    for i in range(12):
        losses, violation = _landscape(0.5)(best)
        noise = np.random.default_rng(i).normal(0.0, 0.05, 2)
        opt.observe(best, [v + e for v, e in zip(losses, noise, strict=True)], violation)
    x = np.array([opt._encode(p) for p, _, _ in opt.history])  # type: ignore[attr-defined]
    y = np.array([losses for _, losses, _ in opt.history])
    y = (y - y.min(axis=0)) / (y.max(axis=0) - y.min(axis=0))
    models = [opt._model(f"loss{j}", x, y[:, j]) for j in range(2)]  # type: ignore[attr-defined]
    at = opt._encode(best)[None, :]  # type: ignore[attr-defined]
    for model in models:
        assert latent(model, at)[1][0] < 0.5 * model.predict(at, return_std=True)[1][0]
    known = opt._ehvi(models, at, at, 0)[0]  # type: ignore[attr-defined]
    monkeypatch.setattr(gp_backend, "latent", lambda m, x: m.predict(x, return_std=True))
    assert known < 0.5 * opt._ehvi(models, at, at, 0)[0]  # type: ignore[attr-defined]
