"""`skilang evaluate`: parameter sets scored per start configuration, learned or baseline.

A *set* is a labelled parameter assignment (parameter_sets.ParameterSet): a Pareto solution of
a run (`DIR#K`, or every one with `DIR#all`: parameter_sets.policy_sets), the planner's
baseline (the skills' declared defaults: no search motion, zero offsets) or random sets drawn
uniformly from the learnable ranges. Each set runs `episodes` worlds from every start
configuration of the chosen start set, with the task's randomisation and the given seed: from
start j, worlds `j*episodes ... j*episodes + episodes-1`, the same worlds for every set (a
paired comparison), on the learning loop's executor. The report gives, per set, the success
rate and mean objective values per start and overall; it is written as
`evaluation-<what>-<starts>.json` so reports can be rebuilt without simulating again.
"""

from __future__ import annotations

import json
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path
from typing import Any

import numpy as np

from skilang.compiler import CompileResult
from skilang.fileio import atomic_write
from skilang.runtime.learning.evaluation import Evaluation, Problem, Request
from skilang.runtime.learning.executor import make_executor
from skilang.runtime.learning.objectives import mean_objectives
from skilang.runtime.learning.parameter_sets import ParameterSet
from skilang.runtime.learning.space import SearchSpace
from skilang.runtime.runner import check_runnable
from skilang.runtime.world import StartSet, start_names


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
