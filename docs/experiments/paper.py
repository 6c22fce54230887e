"""The paper's experiment for one task: learning runs, their fronts and the baselines evaluated
from known and unknown start configurations, plots and a results table.

    python docs/experiments/paper.py --task peg_in_hole   # or push
        [--runs 10] [--evaluations 400] [--worlds W] [--episodes 2] [--validation-worlds 10]
        [--workers 2] [--out runs/experiments/<task>]

The defaults are the paper's budget (REFERENCE section 1): 10 learning runs of 400
evaluations' worth of the task's own worlds per evaluation (its learn block: 7 for the peg, 10
for the push), the task's success requirement, raced as the learner races by default (each
evaluation over up to 15 worlds until the requirement is decided, on 2800 or 4000 episodes:
docs/learning.md#racing; the paper's own protocol, 7 or 10 worlds every evaluation, is the
task with `race off`). Baselines: the planner's defaults, 10 random sets drawn
uniformly from the learnable ranges, and, where the paper states them (the peg), 10 drawn
from the paper's baseline ranges (`skilang evaluate --baseline random --range ...`).

Seeded throughout (learning run r uses seed r; the evaluations use seed 1000); every step
resumes from what `--out` already holds, so a stopped experiment continues where it stopped.
The solution chosen from each run's front is the one `skilang validate` rates best on the
known starts (runtime/learning/validation_file.py `chosen`: the highest lower bound of the 95 %
Wilson interval over `--validation-worlds` fresh worlds per known start, seeded from the
run's seed): the choice uses neither the unknown starts nor the evaluation's worlds it is
then scored on.
Writes `<out>/results.json`, `<out>/results.md`, `<out>/success.png` (success rates per method
and start set, box plot) and `<out>/fronts.png` (every run's front).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
EVAL_SEED = 1000
CHOSEN = "learned (chosen by validation)"
#: The random baseline's ranges the paper states (REFERENCE section 1), by task.
PAPER_RANGES = {
    "peg_in_hole": [
        "peg_insertion.force=-7.5..-2.5N",
        "peg_insertion.path_velocity=0..0.3",
        "peg_insertion.radius=0..60mm",
    ],
}
PAPER_RANDOM = "random (the paper's ranges)"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", required=True, choices=["peg_in_hole", "push"])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--evaluations", type=int, default=400)
    ap.add_argument(
        "--worlds", type=int, default=None, help="worlds per learning evaluation (the task's)"
    )
    ap.add_argument("--episodes", type=int, default=2, help="worlds per start when evaluating")
    ap.add_argument(
        "--validation-worlds",
        type=int,
        default=10,
        help="fresh worlds per known start when validating a front to choose from it",
    )
    ap.add_argument("--random-sets", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()

    from skilang.compiler import compile_file
    from skilang.runtime.learning.assessment import (
        assess,
        planner_baseline,
        random_sets,
        write_report,
    )
    from skilang.runtime.learning.cli import baseline_ranges
    from skilang.runtime.learning.loop import learn
    from skilang.runtime.learning.parameter_sets import policy_sets
    from skilang.runtime.learning.records import RunDirectory
    from skilang.runtime.learning.validation_file import chosen
    from skilang.runtime.world import start_names

    task_file = str(ROOT / "tasks" / f"{args.task}.sk")
    out = args.out or ROOT / "runs" / "experiments" / args.task
    compiled = compile_file(task_file)
    assert compiled.scenario is not None and compiled.task is not None
    objectives = compiled.scenario.objectives
    known, unknown = start_names(compiled.task, "known"), start_names(compiled.task, "unknown")

    def cached(path: Path, make: Any, fresh: Any = lambda report: True) -> dict[str, Any]:
        if path.exists():
            report = json.loads(path.read_text())
            if fresh(report):
                return report
        report = make()
        write_report(report, path.parent, path.name[len("evaluation-") : -len("-all.json")])
        return report

    wall: dict[str, float] = {}
    learned: list[dict[str, Any]] = []
    fronts: list[list[dict[str, Any]]] = []
    picks: list[tuple[dict[str, Any], dict[str, Any]]] = []  # (validated pick, evaluated set)
    for r in range(args.runs):
        run = out / f"run-{r}"
        space_names = [o.name for o in objectives]
        from skilang.runtime.learning.space import SearchSpace

        # the run's own requirement (run.json: its rate, and a raced run's N), which its
        # evaluations.csv is marked against; a new run has nothing recorded yet
        settings = RunDirectory.read_settings(run) if (run / "run.json").exists() else None
        done = 0
        if settings is not None:
            space = SearchSpace(compiled.scenario.parameters)
            directory = RunDirectory(run, space, space_names, settings.requirement)
            done = len(directory.read()) if directory.evaluations_path.exists() else 0
        if settings is None or not settings.budget_spent(done):
            print(f"learning run {r} ({done} evaluations done)", file=sys.stderr)
            result = learn(
                task_file,
                out=None if done else run,
                resume=run if done else None,
                evaluations=args.evaluations,
                worlds=args.worlds,
                workers=args.workers,
                seed=r,
            )
            wall[f"learn run-{r}"] = result.timing["wall_s"]
        summary = json.loads((run / "summary.json").read_text())
        fronts.append(summary["front"])
        if not summary["front"]:  # no evaluation met the task's success requirement
            print(f"run {r} has an empty front: nothing to evaluate or choose", file=sys.stderr)
            continue
        print(
            f"evaluating the front of run {r} ({len(summary['front'])} solutions)", file=sys.stderr
        )
        report = cached(
            run / "evaluation-policy-all-all.json",
            lambda run=run: assess(
                compiled, policy_sets(f"{run}#all"), starts="all", episodes=args.episodes,
                seed=EVAL_SEED, workers=args.workers, log=run / "workers.log",
            ),
            # a run resumed with a larger budget has a new front: evaluate it again
            lambda report, front=summary["front"]: sorted(
                s["source"]["evaluation"] for s in report["sets"]
            ) == sorted(item["id"] for item in front),
        )  # fmt: skip
        learned.append(report)
        validation = validated(run, summary, args.validation_worlds, args.workers)
        pick = chosen(validation)
        evaluated = next(s for s in report["sets"] if s["source"]["evaluation"] == pick["id"])
        picks.append((pick, evaluated))
    base = out / "baselines"
    print("evaluating the baselines", file=sys.stderr)
    planner = cached(
        base / "evaluation-planner-all.json",
        lambda: assess(
            compiled, [planner_baseline(compiled)], starts="all", episodes=args.episodes,
            seed=EVAL_SEED, workers=args.workers, log=base / "workers.log",
        ),
    )  # fmt: skip
    rand = cached(
        base / "evaluation-random-all.json",
        lambda: assess(
            compiled, random_sets(compiled, args.random_sets, EVAL_SEED),
            starts="all", episodes=args.episodes, seed=EVAL_SEED, workers=args.workers,
            log=base / "workers.log",
        ),
    )  # fmt: skip

    ranges = PAPER_RANGES.get(args.task)
    paper_rand = None
    if ranges:
        narrowed = baseline_ranges(compiled.scenario, ranges)
        paper_rand = cached(
            base / "evaluation-random-ranges-all.json",
            lambda: assess(
                compiled, random_sets(compiled, args.random_sets, EVAL_SEED, narrowed),
                starts="all", episodes=args.episodes, seed=EVAL_SEED, workers=args.workers,
                log=base / "workers.log",
            ),
        )  # fmt: skip

    methods = {
        "planner": planner["sets"],
        "random": rand["sets"],
        **({PAPER_RANDOM: paper_rand["sets"]} if paper_rand is not None else {}),
        CHOSEN: [s for _, s in picks],
        "learned (whole fronts)": [s for rep in learned for s in rep["sets"]],
    }
    table = {}
    for method, sets in methods.items():
        table[method] = {
            group: stats([rate(s, names) for s in sets])
            for group, names in (("known", known), ("unknown", unknown))
        }
    results = {
        "task": args.task,
        "settings": vars(args) | {"out": str(out), "evaluation_seed": EVAL_SEED},
        "starts": {"known": known, "unknown": unknown},
        "success": table,
        "chosen": [
            {
                "label": s["label"],
                "params": s["params"],
                "known": rate(s, known),
                "unknown": rate(s, unknown),
                "learning_success": s["source"]["learning_success_rate"],
                "validated_known": {
                    "success_rate": pick["success_rate"],
                    "interval_95": pick["interval"],
                    "episodes": pick["episodes"],
                },
            }
            for pick, s in picks
        ],
        "front_solutions": [
            [
                {
                    "label": s["label"],
                    "params": s["params"],
                    "known": rate(s, known),
                    "unknown": rate(s, unknown),
                    "learning_success": s["source"]["learning_success_rate"],
                }
                for s in rep["sets"]
            ]
            for rep in learned
        ],
        "random_ranges": ranges or None,
        "front_sizes": [len(f) for f in fronts],
        "average_front_size": statistics.mean(len(f) for f in fronts),
        "wall_s": wall,
    }
    (out / "results.json").write_text(json.dumps(results, indent=2, default=float))
    plot(out, methods, known, unknown, fronts, objectives)
    (out / "results.md").write_text(markdown(results))
    print(markdown(results))
    return 0


def rate(s: dict[str, Any], names: list[str]) -> float:
    """A set's success rate over the episodes from the starts `names`."""
    ok = sum(s["per_start"][n]["successes"] for n in names)
    total = sum(s["per_start"][n]["episodes"] for n in names)
    return ok / total if total else 0.0


def stats(values: list[float]) -> dict[str, float]:
    if not values:  # every run's front empty: no evaluation met the success requirement
        return {"median": math.nan, "q1": math.nan, "q3": math.nan, "n": 0}
    # inclusive: quartiles within the data (the exclusive method extrapolates past 0 and 100 %)
    q = (
        statistics.quantiles(values, n=4, method="inclusive")
        if len(values) > 1
        else [values[0]] * 3
    )
    return {"median": statistics.median(values), "q1": q[0], "q3": q[2], "n": len(values)}


def validated(run: Path, summary: dict[str, Any], worlds: int, workers: int) -> dict[str, Any]:
    """The run's validation on known starts (`skilang validate RUN --worlds W`): the stored
    one if it covers today's whole front with `worlds` worlds per start, else made and
    stored (validation-known.json)."""
    from skilang.runtime.learning.validation import validate
    from skilang.runtime.learning.validation_file import read_validation, write_validation

    stored = read_validation(run, "known")
    ids = sorted(item["id"] for item in summary["front"])
    if (
        stored is not None
        and stored["worlds_per_start"] == worlds
        and sorted(s["id"] for s in stored["solutions"]) == ids
    ):
        return stored
    print(f"validating the front of {run.name} on known starts", file=sys.stderr)
    document = validate(run, worlds=worlds, starts="known", workers=workers)
    write_validation(run, document)
    return document


def plot(
    out: Path,
    methods: dict[str, list[dict[str, Any]]],
    known: list[str],
    unknown: list[str],
    fronts: list[list[dict[str, Any]]],
    objectives: Any,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = ["planner", "random", *([PAPER_RANDOM] if PAPER_RANDOM in methods else []), CHOSEN]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, (group, names) in zip(axes, (("known", known), ("unknown", unknown)), strict=True):
        data = [[rate(s, names) * 100 for s in methods[m]] for m in shown]
        labels = {"planner": "planner", "random": "random", PAPER_RANDOM: "random (paper)"}
        ax.boxplot(data, tick_labels=[labels.get(m, "learned") for m in shown])
        ax.set_title(f"{group} start configurations ({len(names)})")
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(-5, 105)
    fig.tight_layout()
    fig.savefig(out / "success.png", dpi=100)
    plt.close(fig)
    a, b = objectives[0].name, objectives[1].name
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for r, front in enumerate(fronts):
        pts = sorted((f["objectives"][a], f["objectives"][b]) for f in front)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=f"run {r}")
    ax.set_xlabel(f"{a} ({objectives[0].direction})")
    ax.set_ylabel(f"{b} ({objectives[1].direction})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fronts.png", dpi=100)
    plt.close(fig)


def success_table(results: dict[str, Any]) -> list[str]:
    """The success table's Markdown rows: per set, median [IQR] from the known and the unknown
    starts, and the number of sets."""
    lines = [
        f"| {results['task']} | known: median [IQR] | unknown: median [IQR] | n |",
        "|---|---|---|---|",
    ]
    for method, groups in results["success"].items():
        k, u = groups["known"], groups["unknown"]
        lines.append(
            f"| {method} | {k['median'] * 100:.0f} % [{k['q1'] * 100:.0f}-{k['q3'] * 100:.0f}] "
            f"| {u['median'] * 100:.0f} % [{u['q1'] * 100:.0f}-{u['q3'] * 100:.0f}] | {k['n']} |"
        )
    return lines


def markdown(results: dict[str, Any]) -> str:
    lines = success_table(results)
    lines.append("")
    lines.append(
        f"Front sizes: {results['front_sizes']} (average {results['average_front_size']:.1f})"
    )
    if results.get("random_ranges"):
        lines.append(f"The paper's random ranges: {', '.join(results['random_ranges'])}.")
    lines += ["", "| front solution | learning | known | unknown |", "|---|---|---|---|"]
    for solutions in results.get("front_solutions", []):
        for s in solutions:
            lines.append(
                f"| {s['label']} | {s['learning_success'] * 100:.0f} % | {s['known'] * 100:.0f} % "
                f"| {s['unknown'] * 100:.0f} % |"
            )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
