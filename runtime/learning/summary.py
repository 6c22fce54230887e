"""The front of a run: `pareto.csv` and `summary.json` from its evaluations.

Both are written atomically (a tmp file, then os.replace): a reader, or a run killed or out of
disk space in mid-write, finds the previous version or the new one, never a part of one. A
failure raises the OSError (the loop decides what it costs the run)."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skilang.fileio import atomic_write
from skilang.model import Objective
from skilang.runtime.learning.evaluation import Evaluation, Requirement, required_rate
from skilang.runtime.learning.pareto import hypervolume, pareto_indices, reference_point
from skilang.runtime.learning.wilson import shown_rate, wilson_interval


def losses_of(ev: Evaluation, objectives: list[Objective]) -> list[float]:
    """An evaluation's objectives as losses (maximised ones negated)."""
    return as_losses(ev.objectives, objectives)


def as_losses(values: dict[str, float], objectives: list[Objective]) -> list[float]:
    """Objective values by name as losses (maximised ones negated)."""
    return [-values[o.name] if o.direction == "maximize" else values[o.name] for o in objectives]


def loss_matrix(evaluations: list[Evaluation], objectives: list[Objective]) -> np.ndarray:
    return np.array([losses_of(e, objectives) for e in evaluations], dtype=float).reshape(
        len(evaluations), len(objectives)
    )


#: How many of the closest evaluations a run without a feasible one shows.
CLOSEST = 5


@dataclass
class Front:
    """The Pareto set of a run's feasible evaluations (all of them without a requirement),
    sorted by the first objective; its hypervolume against `reference` (losses). `required`:
    the run's success requirement (a fraction, or a raced run's `Requirement`) or None;
    `feasible`: how many evaluations met it; `closest`: when none did, the evaluations nearest
    to it (highest success rate first)."""

    evaluations: list[Evaluation]
    reference: np.ndarray
    hypervolume: float
    required: Requirement | float | None = None
    feasible: int = 0
    closest: list[Evaluation] = field(default_factory=list)


def front_of(
    evaluations: list[Evaluation],
    objectives: list[Objective],
    reference: np.ndarray | None = None,
    required: Requirement | float | None = None,
) -> Front:
    """The front of the evaluations that meet `required` (a success fraction; None: all).
    The default reference comes from every evaluation's losses, feasible or not, so that it
    does not move when an evaluation becomes the first feasible one."""
    losses = loss_matrix(evaluations, objectives)
    ref = reference_point(losses) if reference is None else reference
    ok = [i for i, e in enumerate(evaluations) if e.feasible(required)]
    idx = [ok[i] for i in pareto_indices(losses[ok])] if ok else []
    members = sorted((evaluations[i] for i in idx), key=lambda e: losses_of(e, objectives)[0])
    hv = hypervolume(losses[idx], ref) if idx else 0.0
    closest: list[Evaluation] = []
    if not ok and evaluations:
        usable = [e for e in evaluations if not e.error and e.worlds]
        # by what their worlds show, not their rate: under a race, 1 of 1 (a race the budget
        # cut short) is 100 % and says less than 9 of 10
        closest = sorted(usable, key=lambda e: (-shown_rate(e.successes, len(e.worlds)), e.id))
        closest = closest[:CLOSEST]
    return Front(members, ref, hv, required, len(ok), closest)


def hypervolume_curve(
    evaluations: list[Evaluation],
    objectives: list[Objective],
    reference: np.ndarray,
    required: Requirement | float | None = None,
) -> list[float]:
    """Hypervolume of the front of the first k evaluations, k = 1..n (in id order); with a
    success requirement, of the feasible ones among them (the feasible hypervolume)."""
    ordered = sorted(evaluations, key=lambda e: e.id)
    losses = loss_matrix(ordered, objectives)
    for row, ev in zip(losses, ordered, strict=True):
        if not ev.feasible(required):
            row[:] = np.nan  # never joins the front
    out: list[float] = []
    front = np.empty((0, losses.shape[1]))
    hv = 0.0
    for point in losses:  # incremental: the front changes only when a point joins it
        if (
            np.isfinite(point).all()
            and not ((front <= point).all(axis=1) & (front < point).any(axis=1)).any()
            and not (front == point).all(axis=1).any()
        ):
            beaten = (point <= front).all(axis=1) & (point < front).any(axis=1)
            front = np.vstack([front[~beaten], point])
            hv = hypervolume(front, reference)
        out.append(hv)
    return out


def success_record(ev: Evaluation) -> dict[str, Any]:
    """An evaluation's successes, worlds and the 95 % Wilson interval of its success rate."""
    n = len(ev.worlds)
    interval = list(wilson_interval(ev.successes, n)) if n else [0.0, 1.0]
    return {"successes": ev.successes, "worlds": n, "interval": interval}


def _clean(x: float) -> float | None:
    return x if math.isfinite(x) else None


def write_front(path: Path, front: Front, objectives: list[Objective], names: list[str]) -> None:
    """pareto.csv: the front's members by rank; `feasible` is 1 for each under a requirement
    (the front holds only feasible evaluations; none when nothing met it), empty without one."""
    buffer = io.StringIO()
    w = csv.writer(buffer)
    w.writerow(["rank", "id", *names, *(o.name for o in objectives), "success_rate", "feasible"])
    for k, ev in enumerate(front.evaluations):
        w.writerow(
            [
                k,
                ev.id,
                *(ev.params[n] for n in names),
                *(repr(ev.objectives[o.name]) for o in objectives),
                f"{ev.success_rate:.6g}",
                "" if front.required is None else 1,
            ]
        )
    atomic_write(path / "pareto.csv", buffer.getvalue().encode("utf-8"))


def best_values(evaluations: list[Evaluation], objectives: list[Objective]) -> dict[str, float]:
    """The best value of each objective over the evaluations (in its declared sense)."""
    best = {}
    for o in objectives:
        vals = [e.objectives[o.name] for e in evaluations if math.isfinite(e.objectives[o.name])]
        if vals:
            best[o.name] = max(vals) if o.direction == "maximize" else min(vals)
    return best


def summary_dict(
    evaluations: list[Evaluation],
    objectives: list[Objective],
    front: Front,
    settings: dict[str, Any],
    timing: dict[str, float],
) -> dict[str, Any]:
    best = best_values(evaluations, objectives)
    return {
        "settings": settings,
        "evaluations": len(evaluations),
        "failed_evaluations": sum(1 for e in evaluations if e.error),
        "objectives": [{"name": o.name, "direction": o.direction} for o in objectives],
        "best": best,
        "front": [
            {
                "rank": k,
                "id": e.id,
                "params": e.params,
                "objectives": {n: _clean(v) for n, v in e.objectives.items()},
                "success_rate": e.success_rate,
                **success_record(e),
            }
            for k, e in enumerate(front.evaluations)
        ],
        "requirement": _requirement(front),
        "closest": [
            {
                "id": e.id,
                "params": e.params,
                "success_rate": e.success_rate,
                **success_record(e),
            }
            for e in front.closest
        ],
        "hypervolume": front.hypervolume,
        "hypervolume_reference_losses": [float(x) for x in front.reference],
        "hypervolume_note": "losses (maximised objectives negated); reference = per objective "
        "the worst loss observed plus 10 % of the observed range",
        "timing": timing,
    }


def _requirement(front: Front) -> dict[str, Any] | None:
    rate = required_rate(front.required)
    if rate is None:
        return None
    out: dict[str, Any] = {"success_at_least": rate, "feasible_evaluations": front.feasible}
    if isinstance(front.required, Requirement) and front.required.worlds > 1:
        out["raced_worlds"] = front.required.worlds
    return out


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    atomic_write(path / "summary.json", json.dumps(summary, indent=2).encode("utf-8"), durable=True)
