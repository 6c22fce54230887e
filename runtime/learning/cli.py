"""`skilang learn` and `skilang pareto` (registered through the `skilang.commands` group)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from skilang.runtime import cli_values as values

from skilang.cli import long_running
from skilang.schema import OPTIMIZERS


def register_learn(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "learn",
        help="learn a task's parameters in simulation (multi-objective BO, Pareto front)",
        description="Compile FILE and tune its learnable parameters over randomised simulated "
        "worlds with multi-objective Bayesian optimisation; writes a run directory with every "
        "evaluation, the Pareto front, a summary and plots. Defaults come from the task's learn "
        "block.",
    )
    p.add_argument("file", metavar="FILE", nargs="?", help="the task (not with --resume)")
    p.add_argument(
        "--evaluations", type=values.evaluations, metavar="N", help="evaluation budget (total)"
    )
    p.add_argument(
        "--worlds", type=values.worlds, metavar="W", help="randomised worlds per evaluation"
    )
    p.add_argument(
        "--workers",
        type=values.workers,
        metavar="K",
        help=f"parallel evaluations, 1 to {values.MAX_WORKERS} (default: the cores)",
    )
    p.add_argument(
        "--seed", type=values.seed, metavar="S", help="seed of worlds and optimiser (0 to 2^32-1)"
    )
    p.add_argument(
        "--optimizer",
        choices=tuple(OPTIMIZERS),
        help="optimiser back end (default: the task's learn block)",
    )
    p.add_argument(
        "--options",
        type=values.optimizer_options,
        metavar="KEY=VALUE,...",
        help="optimiser options over the learn block's, e.g. initial_samples=20,sampler=nsga2",
    )
    values.add_episode_option(p)
    add_executor_options(p)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--out", type=values.out_dir, metavar="DIR", help="run directory to create")
    where.add_argument(
        "--resume", type=values.run_dir, metavar="DIR", help="continue the run in DIR"
    )
    shown = p.add_mutually_exclusive_group()
    shown.add_argument("--quiet", action="store_true", help="no progress display")
    shown.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_cmd_learn)
    long_running(p)


def add_executor_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        help="where evaluations run: processes here (default) or a Ray cluster "
        "(pip install 'skilang[ray]'); a resumed run keeps its own",
    )
    p.add_argument(
        "--address",
        metavar="ADDR",
        help="Ray cluster to use: auto, HOST:6379 or ray://HOST:10001 (default: start a "
        "local Ray instance)",
    )


def register_pareto(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pareto",
        help="list the Pareto front of a learning run",
        description="List the Pareto front of the run in DIR: for each solution its rank K "
        "(what `skilang run FILE --policy DIR#K` runs), parameter values and objectives.",
    )
    p.add_argument("dir", metavar="DIR", type=values.run_dir)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    p.set_defaults(func=_cmd_pareto)


def _cmd_learn(args: argparse.Namespace) -> int:
    from skilang.runtime.learning.display import ProgressDisplay
    from skilang.runtime.learning.loop import LearnError, learn
    from skilang.runtime.learning.optimizers import OptimizerError

    if args.resume is None and args.file is None:
        print("error: give a task FILE, or --resume DIR", file=sys.stderr)
        return 2
    if args.resume is not None and args.file is not None:
        print("error: --resume continues the run's own task: drop FILE", file=sys.stderr)
        return 2
    display = None if (args.quiet or args.json) else ProgressDisplay()
    try:
        if display is not None:
            display.start()
        result = learn(
            args.file,
            out=args.out,
            resume=args.resume,
            evaluations=args.evaluations,
            worlds=args.worlds,
            workers=args.workers,
            seed=args.seed,
            optimizer=args.optimizer,
            options=args.options,
            episode_s=args.episode,
            executor=args.executor,
            address=args.address,
            on_progress=display.update if display is not None else None,
        )
    except (LearnError, OptimizerError, OSError) as exc:
        # an optimiser that cannot run, a directory that cannot be written: the run stops
        # with the reason (an OptimizerError names its log), never a fallback
        if display is not None:
            display.stop()
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if display is not None:
            display.stop()
        print("interrupted: continue with --resume", file=sys.stderr)
        return 130
    if display is not None:
        display.stop()
    if args.json:
        print(json.dumps({"run": str(result.path), **result.summary}, indent=2))
    elif not args.quiet:
        _print_front(result.summary, sys.stdout)
        print(f"run directory: {result.path}")
    return 0


def _print_front(summary: dict[str, Any], out: Any) -> None:
    objectives = [o["name"] for o in summary["objectives"]]
    front = summary["front"]
    print(f"Pareto front: {len(front)} of {summary['evaluations']} evaluations", file=out)
    for item in front:
        params = ", ".join(
            f"{k}={v}" if isinstance(v, str) else f"{k}={v:.4g}" for k, v in item["params"].items()
        )
        values = ", ".join(
            f"{n}={item['objectives'][n]:.4g}" if item["objectives"][n] is not None else f"{n}=nan"
            for n in objectives
        )
        print(
            f"  #{item['rank']:<3} eval {item['id']:<4} {values}  "
            f"success {item['success_rate'] * 100:.0f} %  {params}",
            file=out,
        )


def _cmd_pareto(args: argparse.Namespace) -> int:
    from skilang.runtime.learning.assessment import SummaryError, read_summary

    try:
        summary = read_summary(args.dir)
    except SummaryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({"front": summary["front"], "objectives": summary["objectives"]}))
    else:
        _print_front(summary, sys.stdout)
    return 0


def policy_parameters(spec: str) -> dict[str, Any]:
    """`DIR#K` -> the parameters (SI) of Pareto solution K of the run in DIR. Raises
    ValueError with one line naming the file for a bad spec, a K out of range, or a missing,
    empty or malformed summary.json (`skilang run --policy`)."""
    from skilang.runtime.learning.assessment import policy_sets

    if spec.endswith("#all"):
        raise ValueError(f"--policy {spec!r}: run one solution (DIR#K); evaluate runs them all")
    return dict(policy_sets(spec)[0].params)


def register_evaluate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="score learned or baseline parameters per start configuration",
        description="Run parameter sets -- Pareto solutions of a learning run, the planner's "
        "defaults, or random sets -- from every start configuration, with the task's "
        "randomisation, and report success rates and objective values per start. Writes "
        "evaluation-*.json next to the run (or into --out).",
    )
    p.add_argument("file", metavar="FILE")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument(
        "--policy",
        type=values.policy,
        metavar="DIR#K",
        help="Pareto solution K of DIR, or DIR#all",
    )
    what.add_argument("--baseline", choices=("planner", "random"), help="a baseline")
    p.add_argument("--sets", type=values.count, default=10, help="random baseline: how many sets")
    p.add_argument(
        "--starts",
        choices=("known", "unknown", "all"),
        default=None,
        help="start configurations (default: all the task draws from; a task without any "
        "starts from its arm's one start)",
    )
    p.add_argument(
        "--episodes", type=values.worlds, default=3, metavar="N", help="worlds per start"
    )
    p.add_argument("--seed", type=values.seed, default=1, help="seed of the worlds (default 1)")
    p.add_argument("--workers", type=values.workers, default=None, metavar="K")
    values.add_episode_option(p)
    add_executor_options(p)
    p.add_argument("--out", type=values.out_dir, default=None, metavar="DIR", help="where to write")
    p.add_argument("--json", action="store_true", help="the report as JSON on stdout")
    p.set_defaults(func=_cmd_evaluate)
    long_running(p)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from skilang.runtime.learning.assessment import (
        assess,
        planner_baseline,
        policy_sets,
        random_sets,
        write_report,
    )
    from skilang.runtime.runner import RunError

    from skilang.compiler import compile_file
    from skilang.diagnostics import render_text

    compiled = compile_file(args.file)
    if not compiled.ok or compiled.scenario is None or compiled.task is None:
        for d in compiled.diagnostics:
            print(render_text(d, compiled.sources), file=sys.stderr)
        return 1
    try:
        if args.policy is not None:
            sets = policy_sets(args.policy)
            known = {p.name for p in compiled.scenario.parameters}
            for pset in sets:
                if set(pset.params) - known:
                    raise ValueError(
                        f"--policy {args.policy!r}: the run learned "
                        f"{', '.join(sorted(set(pset.params) - known))}, which {args.file} "
                        "does not have (a run of another task?)"
                    )
            folder = args.out or Path(args.policy.rsplit("#", 1)[0])
            what = "policy-" + args.policy.rsplit("#", 1)[1]
        elif args.baseline == "planner":
            sets, what = [planner_baseline(compiled)], "planner"
            folder = args.out or Path("runs") / f"{compiled.scenario.task_name}-baselines"
        else:
            sets, what = random_sets(compiled, args.sets, args.seed), "random"
            folder = args.out or Path("runs") / f"{compiled.scenario.task_name}-baselines"
        folder.mkdir(parents=True, exist_ok=True)
        report = assess(
            compiled,
            sets,
            starts=args.starts or ("all" if compiled.task.randomization.starts else "known"),
            episodes=args.episodes,
            seed=args.seed,
            workers=args.workers,
            episode_s=args.episode,
            log=folder / "workers.log",
            executor=args.executor or "local",
            address=args.address,
        )
        path = write_report(report, folder, what)
    except (OSError, ValueError, KeyError, RuntimeError, RunError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({"file": str(path), **report}, indent=2, default=float))
        return 0
    names = report["start_names"]
    print(f"{report['task']}: {len(sets)} set(s) x {len(names)} starts x {args.episodes} worlds")
    for s in report["sets"]:
        per = "  ".join(f"{n} {v['successes']}/{v['episodes']}" for n, v in s["per_start"].items())
        print(f"  {s['label']:<22} success {s['success_rate'] * 100:5.1f} %   {per}")
    print(f"wrote {path}")
    return 0
