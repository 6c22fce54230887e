"""`skilang evaluate`: parameter sets scored per start configuration, learned or baseline.

A *set* is a labelled parameter assignment: a Pareto solution of a run (`DIR#K`, or every
one with `DIR#all`), the planner's baseline (the skills' declared defaults: no search motion,
zero offsets) or random sets drawn uniformly from the learnable ranges. Each set runs
`episodes` worlds from every start configuration of the chosen start set, with the task's
randomisation and the given seed: from start j, worlds `j*episodes ... j*episodes +
episodes-1`, the same worlds for every set (a paired comparison), on the learning loop's
executor. The report gives, per set, the success rate and mean objective values per start and
overall; it is written as `evaluation-<what>-<starts>.json` so reports can be rebuilt without
simulating again.
"""

from __future__ import annotations

import json
import re
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, Field, StrictInt, StrictStr, ValidationError
from skilang.runtime.learning.evaluation import Evaluation, Problem, Request
from skilang.runtime.learning.executor import make_executor
from skilang.runtime.learning.objectives import mean_objectives
from skilang.runtime.learning.space import Params, SearchSpace
from skilang.runtime.runner import check_runnable
from skilang.runtime.world import StartSet, start_names

from skilang.compiler import CompileResult
from skilang.diagnostics import printable
from skilang.fileio import atomic_write
from skilang.jsonio import JSONInputError, loads_bounded, read_bounded


@dataclass(frozen=True)
class ParameterSet:
    label: str
    params: Params
    source: dict[str, Any]  # where it came from (run, rank, learning success, ...)


def planner_baseline(compiled: CompileResult) -> ParameterSet:
    assert compiled.scenario is not None
    defaults = {p.name: p.default for p in compiled.scenario.parameters}
    return ParameterSet("planner", {}, {"kind": "planner", "defaults": defaults})


def random_sets(
    compiled: CompileResult,
    n: int,
    seed: int,
    ranges: dict[str, tuple[float, float]] | None = None,
) -> list[ParameterSet]:
    """`n` sets drawn uniformly from the learnable ranges, or, for the parameters `ranges`
    names, from those (SI; within the learnable range, e.g. the paper's baseline ranges); the
    ranges used are in each set's source (the report states them)."""
    assert compiled.scenario is not None
    ranges = ranges or {}
    parameters = [
        p.model_copy(update={"low": ranges[p.name][0], "high": ranges[p.name][1]})
        if p.name in ranges
        else p
        for p in compiled.scenario.parameters
    ]
    space = SearchSpace(parameters)
    rng = np.random.default_rng([seed, 5])
    used = {p.name: [p.low, p.high] for p in parameters if p.low is not None}
    source = {"kind": "random", "ranges": used, "narrowed": sorted(ranges)}
    return [
        ParameterSet(f"random-{i}", space.sample_uniform(rng), {**source, "index": i})
        for i in range(n)
    ]


SUMMARY = "summary.json"
_SUMMARY_MAX_BYTES = 64 << 20


class SummaryError(ValueError):
    """A summary.json that cannot be read: the message names the file and the problem."""


Finite = Annotated[float, Field(allow_inf_nan=False, strict=True)]


class _Objective(BaseModel):
    name: StrictStr
    direction: StrictStr


class _Solution(BaseModel):
    rank: Annotated[StrictInt, Field(ge=0)]
    id: Annotated[StrictInt, Field(ge=0)]
    params: dict[StrictStr, StrictInt | Finite | StrictStr]
    objectives: dict[StrictStr, Finite | None]
    success_rate: Annotated[float, Field(ge=0.0, le=1.0, strict=True)]


class _Requirement(BaseModel):
    success_at_least: Annotated[float, Field(gt=0.0, le=1.0, strict=True)]
    feasible_evaluations: Annotated[StrictInt, Field(ge=0)]


class _Closest(BaseModel):
    id: Annotated[StrictInt, Field(ge=0)]
    params: dict[StrictStr, StrictInt | Finite | StrictStr]
    success_rate: Annotated[float, Field(ge=0.0, le=1.0, strict=True)]


class _Summary(BaseModel):
    """What `pareto` and `--policy` read of summary.json (summary.summary_dict writes it)."""

    evaluations: Annotated[StrictInt, Field(ge=0)]
    objectives: list[_Objective]
    front: list[_Solution]
    requirement: _Requirement | None = None
    closest: list[_Closest] = []


def read_summary(folder: Path) -> dict[str, Any]:
    """The summary of the run in `folder`, checked: a missing, empty, non-regular, oversized,
    non-JSON or malformed file raises SummaryError naming it (and the field)."""
    from skilang.runtime.learning.records import settings_error

    path = Path(folder) / SUMMARY
    where = printable(str(path))
    try:
        if not path.exists():
            raise SummaryError(
                f"{where}: no such file (is {printable(str(folder))} a finished learning run?)"
            )
        raw = read_bounded(path, max_bytes=_SUMMARY_MAX_BYTES, what=where)
        if not raw.strip():
            raise SummaryError(f"{where}: empty file")
        data = loads_bounded(raw, max_bytes=_SUMMARY_MAX_BYTES, what=where)
    except JSONInputError as exc:  # too large, too deep, not UTF-8, not JSON: one line
        raise SummaryError(str(exc)) from None
    try:
        summary = _Summary.model_validate(data)
    except ValidationError as exc:
        raise SummaryError(settings_error(where, exc)) from None
    names = [o.name for o in summary.objectives]
    for k, item in enumerate(summary.front):
        if item.rank != k:
            raise SummaryError(f"{where}: front solution {k} has rank {item.rank}")
        if sorted(item.objectives) != sorted(names):
            raise SummaryError(f"{where}: front solution {k} lacks the objectives {names}")
    assert isinstance(data, dict)
    return data


def policy_sets(
    spec: str, compiled: CompileResult | None = None, *, option: str = "--policy"
) -> list[ParameterSet]:
    """`DIR#K` or `DIR#all`: Pareto solutions of the run in DIR (K a rank: 0, 1, ...); or a
    policy file (policy_file.py), checked against `compiled`, the task it is to run (its
    content hash, parameters, units and ranges). Raises ValueError (SummaryError,
    PolicyError) with the reason for a bad spec, summary or policy; messages start with
    `option`."""
    from skilang.runtime.cli_values import is_policy_file
    from skilang.runtime.learning.policy_file import policy_set

    if is_policy_file(spec):
        if compiled is None or compiled.scenario is None or compiled.task is None:
            raise ValueError(f"{option} {printable(spec)!r}: a policy file needs its task")
        return [policy_set(spec, compiled, printable(compiled.task.file))]
    folder, sep, which = spec.rpartition("#")
    if not sep or not folder or "\0" in folder:
        raise ValueError(
            f"{option} {printable(spec)!r}: expected DIR#K or DIR#all (or a policy file)"
        )
    if which not in ("all", "chosen") and not re.fullmatch(r"[0-9]+", which):
        raise ValueError(
            f"{option} {printable(spec)!r}: K must be a solution's rank (0, 1, ...), chosen or all"
        )
    summary = read_summary(Path(folder))
    front = summary["front"]
    shown, where = repr(printable(spec)), printable(str(Path(folder) / SUMMARY))
    if which == "chosen":
        which = str(_validated_rank(Path(folder), front, f"{option} {shown}"))
    if which == "all":
        if not front:
            raise SummaryError(f"{option} {shown}: the Pareto front in {where} is empty")
        chosen = front
    elif len(which) > 18 or int(which) >= len(front):
        have = f"solutions 0..{len(front) - 1}" if front else "no solution (an empty front)"
        raise SummaryError(f"{option} {shown}: {where} has {have}")
    else:
        chosen = [front[int(which)]]
    return [
        ParameterSet(
            f"{Path(folder).name}#{item['rank']}",
            dict(item["params"]),
            {
                "kind": "learned",
                "run": str(folder),
                "rank": item["rank"],
                "evaluation": item["id"],
                "learning_success_rate": item["success_rate"],
                "learning_objectives": item["objectives"],
            },
        )
        for item in chosen
    ]


def _validated_rank(folder: Path, front: list[dict[str, Any]], shown: str) -> int:
    """The rank of the front solution the run's validation on known starts chooses
    (validation.chosen). Raises SummaryError (its message starting with `shown`, the option
    and its value) when there is no such validation or the one there is no longer covers the
    front."""
    from skilang.runtime.learning.validation import ValidateError, chosen, read_validation

    try:
        validation = read_validation(folder, "known")
    except ValidateError as exc:
        raise SummaryError(f"{shown}: {exc}") from None
    if validation is None:
        raise SummaryError(
            f"{shown}: the run has no validation on known starts: run "
            f"`skilang validate {printable(str(folder))} --starts known` first"
        )
    try:
        pick = chosen(validation)
    except (KeyError, TypeError, ValueError, IndexError):
        raise SummaryError(
            f"{shown}: the validation on known starts names no solution to choose"
        ) from None
    ranks = {int(item["id"]): int(item["rank"]) for item in front}
    if int(pick["id"]) not in ranks:
        raise SummaryError(
            f"{shown}: the validated choice (evaluation {pick['id']}) is no longer on "
            f"the front: validate {printable(str(folder))} again"
        )
    return ranks[int(pick["id"])]


def assess(
    compiled: CompileResult,
    sets: list[ParameterSet],
    *,
    starts: StartSet = "all",
    episodes: int = 3,
    seed: int = 1,
    workers: int | None = None,
    episode_s: float | None = None,
    log: Path | None = None,
    executor: str = "local",
    address: str | None = None,
) -> dict[str, Any]:
    """Every set from every start of `starts`, `episodes` randomised worlds each, on the
    `executor` (executor.make_executor)."""
    assert compiled.task and compiled.tree and compiled.scenario
    check_runnable(compiled.task, compiled.tree, starts)  # RunError before anything runs
    horizon = compiled.task.learn_settings.episode_s if episode_s is None else episode_s
    problem = Problem(
        task=compiled.task,
        tree=compiled.tree,
        scenario=compiled.scenario,
        seed=seed,
        worlds=episodes,
        horizon_s=horizon,
        starts="all",
    )
    names = start_names(compiled.task, starts)
    if not names:
        raise ValueError(f"the task has no {starts} start configurations")
    jobs = [(s, start) for s in range(len(sets)) for start in names]
    if log is not None:
        log.parent.mkdir(parents=True, exist_ok=True)
    pool = make_executor(problem, workers, log, executor, address)
    results: dict[tuple[int, str], Evaluation] = {}
    try:
        pending: dict[Future[Evaluation], tuple[int, str]] = {}
        queue = list(enumerate(jobs))
        while queue or pending:
            while queue and len(pending) < pool.workers:
                _, (s, start) = queue.pop(0)
                # the id picks the worlds: every set meets the same worlds from a start
                request = Request(names.index(start), sets[s].params, start)
                pending[pool.submit(request)] = (s, start)
            done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for future in done:
                results[pending.pop(future)] = future.result()
    finally:
        pool.shutdown()
    objective_names = [o.name for o in compiled.scenario.objectives]
    report_sets = []
    for s, pset in enumerate(sets):
        per_start = {}
        outcomes = []
        for start in names:
            ev = results[s, start]
            outcomes.extend(ev.worlds)
            per_start[start] = {
                "success_rate": ev.success_rate,
                "successes": ev.successes,
                "episodes": len(ev.worlds),
                "statuses": [w.status for w in ev.worlds],
                "objectives": ev.objectives,
            }
        successes = sum(1 for w in outcomes if w.success)
        report_sets.append(
            {
                "label": pset.label,
                "params": pset.params,
                "source": pset.source,
                "success_rate": successes / len(outcomes) if outcomes else 0.0,
                "successes": successes,
                "episodes": len(outcomes),
                "objectives": mean_objectives([w.objectives for w in outcomes], objective_names),
                "per_start": per_start,
            }
        )
    return {
        "task": compiled.task.name,
        "starts": starts,
        "start_names": names,
        "episodes_per_start": episodes,
        "seed": seed,
        "episode_s": horizon,
        "sets": report_sets,
    }


def write_report(report: dict[str, Any], folder: Path, what: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in what)
    path = folder / f"evaluation-{safe}-{report['starts']}.json"
    atomic_write(path, json.dumps(report, indent=2, default=float).encode("utf-8"))
    return path
