"""Fronts that survive validation at an operator's budget: today's learner against a raced one.

    python benchmarks/budget_bench.py [--tasks peg_in_hole pick_and_insert] [--seeds 0 1 2 3 4]
        [--evaluations 60] [--race 0] [--validate 50] [--optimizer default] [--report]

For every task and seed, two runs with the same episode budget, `--evaluations` x the task's
worlds W (its learn block's `worlds`, or `--worlds`):

- `plain`: `--evaluations` evaluations of W worlds each (`race off`: the learner as it was);
- `raced`: `race N` (runtime/learning/race.py; N = `--race`, 0: the default,
  skilang.model.DEFAULT_RACE) over a budget of `--evaluations` x W episodes;
- `random` (only when asked for in `--learners`): random search, `--random-factor` times
  `--evaluations` evaluations of W worlds (not raced), the yardstick the optimiser must beat
  with fewer.

Then every front solution of every run is validated on `--validate` fresh worlds from the
known starts (`skilang validate`, its seed derived from the run's: the same fresh worlds for
both learners), and the benchmark reports per task and learner, medians over the seeds: the
share of front solutions that succeed in at least the task's required rate of those worlds
(`require success >= 90 %`: >= 90 %), the *validated hypervolume* (the hypervolume, at
their validated objective means, of the solutions that meet it, against one reference point
per task: the worst loss of every run of the task plus 10 % of the range), the front size and
the episodes used. Results go to `--out` (runs, their validations and results.json); an
interrupted benchmark resumes: a finished run or validation is not repeated.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any

import numpy as np

from skilang.compiler import compile_file
from skilang.model import DEFAULT_RACE
from skilang.runtime.learning.loop import learn
from skilang.runtime.learning.pareto import hypervolume, reference_point
from skilang.runtime.learning.records import RunDirectory
from skilang.runtime.learning.summary import as_losses, loss_matrix
from skilang.runtime.learning.validation import validate
from skilang.runtime.learning.validation_file import read_validation, write_validation

ROOT = Path(__file__).resolve().parent.parent
LEARNERS = ("plain", "raced", "random")


def _task_file(task: str) -> str:
    path = Path(task)
    return str(path if path.suffix == ".sk" else ROOT / "tasks" / f"{task}.sk")


def _run(task: str, learner: str, seed: int, out: Path, args: argparse.Namespace, w: int) -> None:
    """The run of `learner` (learned unless its directory holds a finished one; an
    interrupted one is resumed, to the same evaluations it would have made at once)."""
    if (out / "summary.json").exists():
        return
    budget = args.evaluations * w
    if (out / "run.json").exists():
        learn(resume=out, workers=args.workers)
        return
    common: dict[str, Any] = {
        "worlds": w,
        "workers": args.workers,
        "seed": seed,
        "optimizer": args.optimizer,
        "episode_s": args.episode or None,
    }
    if learner == "plain":
        learn(_task_file(task), out=out, evaluations=args.evaluations, race="off", **common)
    elif learner == "random":
        common["optimizer"] = "random"
        evaluations = args.evaluations * args.random_factor
        learn(_task_file(task), out=out, evaluations=evaluations, race="off", **common)
    else:
        race = args.race or DEFAULT_RACE
        learn(_task_file(task), out=out, evaluations=budget, race=race, episodes=budget, **common)


def _validation(out: Path, args: argparse.Namespace) -> dict[str, Any] | None:
    """The validation of the run's whole front on `--validate` fresh worlds (None: no front)."""
    stored = read_validation(out, "known")
    if stored is not None and stored["worlds_per_start"] == args.validate:
        return stored
    summary = json.loads((out / "summary.json").read_text())
    if not summary["front"]:
        return None
    report = validate(out, worlds=args.validate, workers=args.workers)
    write_validation(out, report)
    return report


def _row(
    validation: dict[str, Any] | None,
    objectives: list[Any],
    reference: np.ndarray,
    required: float,
) -> dict[str, Any]:
    """One run's figures: front size, how many validated at the requirement, their validated
    hypervolume."""
    solutions = [] if validation is None else validation["solutions"]
    met = [s for s in solutions if s["success_rate"] >= required]
    losses = np.array([as_losses(s["objectives"], objectives) for s in met], dtype=float)
    return {
        "front": len(solutions),
        "validated": len(met),
        "share": len(met) / len(solutions) if solutions else None,
        "hypervolume": hypervolume(losses.reshape(len(met), len(objectives)), reference),
        "validated_rates": [s["success_rate"] for s in solutions],
    }


def _median(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return statistics.median(known) if known else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=["peg_in_hole", "pick_and_insert"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--evaluations", type=int, default=60, help="today's evaluations (budget)")
    ap.add_argument("--worlds", type=int, default=0, help="W (0: the task's learn block)")
    ap.add_argument("--race", type=int, default=0, help="the raced learner's N (0: 2W + 1)")
    ap.add_argument("--validate", type=int, default=50, help="fresh worlds per solution")
    ap.add_argument("--optimizer", default="default")
    ap.add_argument("--episode", type=float, default=0.0, help="episode s (0: the task's)")
    ap.add_argument("--learners", nargs="+", default=["plain", "raced"], choices=LEARNERS)
    ap.add_argument("--random-factor", type=int, default=4, help="random's evaluations / E")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "budget")
    ap.add_argument("--report", action="store_true", help="run nothing: report what is there")
    args = ap.parse_args()
    results: dict[str, Any] = {}
    for task in args.tasks:
        compiled = compile_file(_task_file(task))
        assert compiled.scenario is not None and compiled.task is not None
        objectives = compiled.scenario.objectives
        required = compiled.scenario.require_success
        if required is None:
            print(f"{task}: no success requirement: nothing to validate against", file=sys.stderr)
            continue
        w = args.worlds or compiled.task.learn_settings.worlds
        space_names = [o.name for o in objectives]
        runs: dict[tuple[str, int], Path] = {}
        for learner in args.learners:
            for seed in args.seeds:
                out = args.out / Path(task).stem / f"{learner}-{seed}"
                if not args.report:
                    print(f"{task} {learner} seed {seed}", file=sys.stderr)
                    _run(task, learner, seed, out, args, w)
                if (out / "summary.json").exists():
                    runs[learner, seed] = out
        if not runs:
            continue
        from skilang.runtime.learning.space import SearchSpace

        space = SearchSpace(compiled.scenario.parameters)
        evaluations = {
            key: [
                ev
                for ev, _ in RunDirectory(
                    out, space, space_names, RunDirectory.read_settings(out).requirement
                ).read()
            ]
            for key, out in runs.items()
        }
        every = np.vstack([loss_matrix(evs, objectives) for evs in evaluations.values()])
        reference = reference_point(every[np.isfinite(every).all(axis=1)])
        table: dict[str, Any] = {
            "worlds": w,
            "episode_budget": args.evaluations * w,
            "validate_worlds": args.validate,
            "require_success": required,
            "reference_losses": reference.tolist(),
        }
        for learner in args.learners:
            seeds = [s for s in args.seeds if (learner, s) in runs]
            rows = {}
            for s in seeds:
                validation = None if args.report else _validation(runs[learner, s], args)
                if validation is None:
                    validation = read_validation(runs[learner, s], "known")
                row = _row(validation, objectives, reference, required)
                row["episodes"] = sum(len(ev.worlds) for ev in evaluations[learner, s])
                row["evaluations"] = len(evaluations[learner, s])
                rows[s] = row
            fronts = sum(r["front"] for r in rows.values())
            table[learner] = {
                "per_seed": rows,
                "share_pooled": sum(r["validated"] for r in rows.values()) / fronts
                if fronts
                else None,
                "share_median": _median([r["share"] for r in rows.values()]),
                "hypervolume_median": _median([r["hypervolume"] for r in rows.values()]),
                "front_median": _median([r["front"] for r in rows.values()]),
                "episodes_median": _median([r["episodes"] for r in rows.values()]),
            }
        results[Path(task).stem] = table
        print(
            f"\n{Path(task).stem}: {args.evaluations} evaluations' worth of {w} worlds "
            f"({args.evaluations * w} episodes), seeds {args.seeds}, fronts validated on "
            f"{args.validate} fresh worlds, requirement {required:.0%}"
        )
        print(
            f"  {'learner':<8}{'share':>10}{'pooled':>10}{'valid. HV':>12}{'front':>8}"
            f"{'episodes':>10}"
        )
        for learner in (x for x in args.learners if x in table):
            t = table[learner]
            share = "n/a" if t["share_median"] is None else f"{t['share_median']:.0%}"
            pooled = "n/a" if t["share_pooled"] is None else f"{t['share_pooled']:.0%}"
            print(
                f"  {learner:<8}{share:>10}{pooled:>10}{t['hypervolume_median'] or 0:>12.4g}"
                f"{t['front_median'] or 0:>8g}{t['episodes_median'] or 0:>10g}"
            )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
