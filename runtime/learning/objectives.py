"""Objectives: weighted sums of reward terms over an episode, averaged over an evaluation's worlds.

An episode's objective value is sum_terms weight * sum_t r_t, with t running over the paper's
reward steps of 0.1 s (the tree's tick, SkiREIL's "RL step"): per control step (2 ms) a term
contributes r * dt / 0.1 s, so values match the paper's scale while using every recorded step.
An episode that ended early (the tree succeeded or failed, or the physics went unstable) is
credited each term's frozen value for the rest of the horizon (see rewards.py), so ending early
never changes an objective. An unstable episode's non-finite rows are dropped first.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from skilang.model import Objective, TaskModel
from skilang.runtime.episode import EpisodeResult
from skilang.runtime.learning.rewards import EpisodeView, compute

#: Seconds per reward step (the tree's tick period in SkiREIL).
REWARD_STEP_S = 0.1


def finite_prefix(result: EpisodeResult) -> EpisodeResult:
    """The episode with its trace cut before the first non-finite row (after instability)."""
    tr = result.trace
    rows = np.isfinite(tr.tool).all(axis=1) & np.isfinite(tr.wrench).all(axis=1)
    for arr in tr.objects.values():
        rows &= np.isfinite(arr).all(axis=1)
    bad = np.flatnonzero(~rows)
    if bad.size == 0:
        return result
    return replace(result, trace=tr.trim(int(bad[0])))


def episode_objectives(
    task: TaskModel,
    objectives: list[Objective],
    result: EpisodeResult,
    horizon_s: float,
    control_dt: float,
) -> dict[str, float]:
    """Each objective's value for one episode (its declared sense: larger is better for a
    maximised one)."""
    result = finite_prefix(result)
    view = EpisodeView(task, result)
    n_horizon = round(horizon_s / control_dt)
    scale = control_dt / REWARD_STEP_S
    values: dict[str, float] = {}
    for objective in objectives:
        total = 0.0
        for spec in objective.terms:
            v = compute(view, spec)
            remaining = max(n_horizon - len(v.steps), 0)
            total += spec.weight * (float(v.steps.sum()) + remaining * v.tail) * scale
        values[objective.name] = total
    return values


def mean_objectives(per_world: list[dict[str, float]], names: list[str]) -> dict[str, float]:
    """The evaluation's objectives: the mean over its worlds (NaN when no world has values)."""
    out: dict[str, float] = {}
    for name in names:
        vals = [w[name] for w in per_world if name in w and np.isfinite(w[name])]
        out[name] = float(np.mean(vals)) if vals else float("nan")
    return out
