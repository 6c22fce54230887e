"""Which optimiser back end learns best on our real tasks: the measurement behind the default.

    python benchmarks/optimizer_bench.py [--tasks peg_in_hole push] [--seeds 0 1 2 3 4]
        [--optimizers random optuna gp hypermapper] [--evaluations 400] [--worlds 0]

Runs every back end on every task with the same budget, worlds and seeds, unraced (`race off`:
every evaluation W worlds; real episodes, the
real optimisers; `optuna:SAMPLER` picks an optuna sampler, `NAME:KEY=VALUE[,KEY=VALUE]` sets a
back end's options, e.g. `gp:acquisition=parego`), then reports per task the
*feasible* hypervolume after 50, 100, 200 and 400 evaluations: only evaluations that meet the
task's success requirement (`require success >= X` in its learn block) count (all of them for
a task without one). Medians over the seeds, against one reference point per task, stated in
the output and results.json: the worst loss of every run of that task plus 10 % of the range,
so all back ends are measured alike. Also the optimiser's seconds per evaluation. Every back
end starts from the same prior initial design of `--initial` evaluations. Results go to
`--out` (runs and results.json); an interrupted benchmark resumes its runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

from skilang.compiler import compile_file
from skilang.model import Objective
from skilang.runtime.learning.loop import learn
from skilang.runtime.learning.pareto import hypervolume, reference_point
from skilang.runtime.learning.records import RunDirectory
from skilang.runtime.learning.space import SearchSpace
from skilang.runtime.learning.summary import as_losses, front_of, hypervolume_curve, loss_matrix
from skilang.runtime.learning.validation_file import path_of, read_validation

ROOT = Path(__file__).resolve().parent.parent
CHECKPOINTS = (50, 100, 200, 400)


def _backend(spec: str, initial: int) -> tuple[str, dict[str, object]]:
    """`NAME`, `optuna:SAMPLER` or `NAME:KEY=VALUE,...` -> the back end and its options."""
    backend, _, rest = spec.partition(":")
    options: dict[str, object] = {"initial_samples": initial}
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            key, value = "sampler", key
        options[key] = int(value) if value.isdigit() else value
    return backend, options


def _validated_counts(
    validation: dict, objectives: list[Objective], reference: np.ndarray
) -> dict[str, float]:
    """How many of a validated front's solutions met the task's requirement, and the
    hypervolume of those, at their objectives' means over the fresh worlds: what the operator
    gets, where the learning figure also rewards an evaluation's lucky worlds."""
    solutions = validation["solutions"]
    met = [s for s in solutions if s["meets_requirement"]]
    losses = np.array([as_losses(s["objectives"], objectives) for s in met], dtype=float)
    return {
        "episodes": validation["episodes_per_solution"],
        "solutions": len(solutions),
        "meet_requirement": len(met),
        "hypervolume": hypervolume(losses.reshape(len(met), len(objectives)), reference),
    }


def _keep_validation(out: Path, evaluations: int) -> None:
    """Before a run grows, move the validation of its present front (`skilang validate`
    writes one file per start set, which a later validation would replace) to
    `at-<evaluations>/`, where the report still finds it for that budget."""
    v = read_validation(out, "known")
    if v is not None and v["front_evaluations"] == evaluations:
        (out / f"at-{evaluations}").mkdir(exist_ok=True)
        path_of(out, "known").rename(path_of(out / f"at-{evaluations}", "known"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=["peg_in_hole", "push"])
    ap.add_argument("--optimizers", nargs="+", default=["random", "optuna", "hypermapper"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--evaluations", nargs="+", type=int, default=[400], help="budget per task")
    ap.add_argument(
        "--worlds", type=int, default=0, help="worlds per evaluation (0: the task's learn block)"
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--initial", type=int, default=10, help="prior initial design, all back ends")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "optimizers")
    ap.add_argument(
        "--report", action="store_true", help="run nothing: report on the evaluations recorded"
    )
    ap.add_argument(
        "--reference",
        nargs="+",
        default=[],
        metavar="TASK=L1,L2",
        help="a fixed reference point (losses) for a task instead of its runs' own",
    )
    args = ap.parse_args()
    fixed = {
        task: np.array([float(x) for x in losses.split(",")])
        for task, _, losses in (r.partition("=") for r in args.reference)
    }
    budgets = dict(zip(args.tasks, args.evaluations + args.evaluations[-1:] * 9, strict=False))
    results: dict[str, dict[str, object]] = {}
    for task in args.tasks:
        compiled = compile_file(str(ROOT / "tasks" / f"{task}.sk"))
        assert compiled.scenario is not None
        objectives = compiled.scenario.objectives
        space = SearchSpace(compiled.scenario.parameters)
        names = [o.name for o in objectives]
        required = compiled.scenario.require_success
        runs: dict[tuple[str, int], list] = {}
        validated: dict[tuple[str, int], dict] = {}
        timing: dict[tuple[str, int], float] = {}
        for optimizer in args.optimizers:
            for seed in args.seeds:
                out = args.out / task / f"{optimizer.replace(':', '-').replace('=', '-')}-{seed}"
                directory = RunDirectory(out, space, names, required)
                backend, options = _backend(optimizer, args.initial)
                done = len(directory.read()) if directory.evaluations_path.exists() else 0
                if done < budgets[task] and not args.report:
                    print(f"{task} {optimizer} seed {seed}: running", file=sys.stderr)
                    _keep_validation(out, done)
                    learn(
                        str(ROOT / "tasks" / f"{task}.sk"),
                        out=None if done else out,
                        resume=out if done else None,
                        evaluations=budgets[task],
                        worlds=args.worlds or None,
                        workers=args.workers,
                        seed=seed,
                        optimizer=backend,
                        options=options,
                        race="off",  # back ends compared at equal evaluations of W worlds
                    )
                if not directory.evaluations_path.exists():
                    continue
                rows = directory.read()[: budgets[task]]
                runs[optimizer, seed] = [ev for ev, _ in rows]
                # `skilang validate` of this front (one of a shorter run's front is stale);
                # the validation of an earlier front is kept in `at-<evaluations>/`
                for folder in (out, out / f"at-{len(rows)}"):
                    v = read_validation(folder, "known")
                    if v is not None and v["front_evaluations"] == len(rows):
                        validated[optimizer, seed] = v
                        break
                timing[optimizer, seed] = sum(t for _, t in rows) / max(len(rows), 1)
        if not runs:
            continue
        every = np.vstack([loss_matrix(evs, objectives) for evs in runs.values()])
        ref = fixed.get(task, reference_point(every))
        table: dict[str, object] = {
            "reference_losses": ref.tolist(),
            "budget": budgets[task],
            "require_success": required,
        }
        for optimizer in args.optimizers:
            seeds = [s for s in args.seeds if (optimizer, s) in runs]
            if not seeds:
                continue
            curves = [
                hypervolume_curve(runs[optimizer, s], objectives, ref, required) for s in seeds
            ]
            row: dict[str, object] = {"seeds": seeds, "evaluations": [len(c) for c in curves]}
            for k in CHECKPOINTS:
                reached = [c[k - 1] for c in curves if len(c) >= k]
                if k <= budgets[task] and reached:
                    row[f"hv@{k}"] = statistics.median(reached)
            row["per_seed_final"] = [c[-1] for c in curves]
            row["optimizer_s_per_eval"] = statistics.median(timing[optimizer, s] for s in seeds)
            row["front_has_full_success"] = [
                any(
                    e.success_rate == 1.0
                    for e in front_of(runs[optimizer, s], objectives, required=required).evaluations
                )
                for s in seeds
            ]
            row["front_sizes"] = [
                len(front_of(runs[optimizer, s], objectives, required=required).evaluations)
                for s in seeds
            ]
            row["feasible_share"] = [
                sum(e.feasible(required) for e in runs[optimizer, s]) / len(runs[optimizer, s])
                for s in seeds
            ]
            row["validated"] = {
                s: _validated_counts(validated[optimizer, s], objectives, ref)
                for s in seeds
                if (optimizer, s) in validated
            }
            table[optimizer] = row
        results[task] = table
        need = "none" if required is None else f"success >= {required:g}"
        assert compiled.task is not None
        worlds = args.worlds or compiled.task.learn_settings.worlds
        print(f"\n{task} (budget {budgets[task]}, {worlds} worlds, seeds {args.seeds})")
        print(f"  requirement {need}; reference point (losses) {[round(float(x), 4) for x in ref]}")
        cols = [f"hv@{k}" for k in CHECKPOINTS if k <= budgets[task]]
        print(f"  {'optimizer':<12}" + "".join(f"{c:>12}" for c in cols) + f"{'opt s/eval':>12}")
        for optimizer in (o for o in args.optimizers if o in table):
            row = table[optimizer]  # type: ignore[assignment]
            print(
                f"  {optimizer:<12}"
                + "".join(f"{row.get(c, float('nan')):>12.4g}" for c in cols)  # type: ignore[attr-defined]
                + f"{row['optimizer_s_per_eval']:>12.4f}"  # type: ignore[index]
            )
        for optimizer in (o for o in args.optimizers if o in table):
            checked = list(table[optimizer]["validated"].values())  # type: ignore[index]
            if checked:
                volumes = [c["hypervolume"] for c in checked]
                print(
                    f"  {optimizer}: validated fronts of {len(checked)} seeds"
                    f" ({sorted({c['episodes'] for c in checked})} fresh episodes per solution):"
                    f" {sum(c['meet_requirement'] for c in checked)} of"
                    f" {sum(c['solutions'] for c in checked)} solutions meet {need};"
                    " their hypervolume at the validated means: median"
                    f" {statistics.median(volumes):.4g} (per seed"
                    f" {', '.join(f'{v:.4g}' for v in volumes)})"
                )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
