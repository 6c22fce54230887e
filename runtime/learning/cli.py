"""`skilang learn` and `skilang pareto` (registered through the `skilang.commands` group)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from skilang.cli import long_running
from skilang.model import DEFAULT_RACE
from skilang.runtime import cli_values as values
from skilang.schema import MAX_WORKERS, OPTIMIZERS

if TYPE_CHECKING:
    from skilang.model import ParameterDomain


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
        "--race",
        type=values.race,
        metavar="N|off",
        help="race every evaluation over up to N worlds (one, then W at a time) until the "
        f"success requirement is decided (default {DEFAULT_RACE} under a success requirement; "
        "off: every evaluation gets W; docs/learning.md#racing)",
    )
    p.add_argument(
        "--episodes",
        type=values.episodes,
        metavar="E",
        help="episode budget (total): the run stops at it or at --evaluations, the first",
    )
    p.add_argument(
        "--workers",
        type=values.workers,
        metavar="K",
        help=f"parallel evaluations, 1 to {MAX_WORKERS} (default: the cores)",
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
            race=args.race,
            episodes=args.episodes,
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
        print(f"error: {_reason(exc)}", file=sys.stderr)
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
        _print_front(result.summary, sys.stdout, domains=_declared(result.summary))
        print(f"run directory: {result.path}")
    return 0


def _declared(summary: dict[str, Any]) -> dict[str, ParameterDomain]:
    """The parameters the run's task declares (`skill.param` -> its domain: SI unit, type and
    the unit the task wrote it in), to show the run's SI values in the task's units; empty
    when the task file is gone or no longer checks (the values are then shown as numbers)."""
    from skilang.frontend import check_file

    settings = summary.get("settings")
    task_file = settings.get("task_file") if isinstance(settings, dict) else None
    if not isinstance(task_file, str) or not task_file or "\0" in task_file:
        return {}
    try:
        task = check_file(task_file).task
    except (OSError, ValueError):  # a path the system refuses: shown without units
        return {}
    if task is None:
        return {}
    return {f"{s.name}.{p.name}": p for s in task.skills for p in s.parameters}


def _parameters_text(params: dict[str, Any], domains: dict[str, ParameterDomain]) -> str:
    """`name=value, ...`, each value in the unit its task declared (mm in, mm out)."""
    from skilang.units import shown_value

    def one(name: str, value: Any) -> str:
        d = domains.get(name)
        if isinstance(value, str):
            return f"{name}={value}"
        if d is None:
            return f"{name}={value:.4g}"
        return f"{name}={shown_value(value, d.unit, d.type, d.declared_unit, digits=4)}"

    return ", ".join(one(k, v) for k, v in params.items())


def _print_front(
    summary: dict[str, Any],
    out: Any,
    validations: list[dict[str, Any]] | None = None,
    domains: dict[str, ParameterDomain] | None = None,
) -> None:
    """The front as text; `validations` (validation_file.front_validations) add each solution's
    validated success rate and 95 % interval, per start set validated; `domains` (`_declared`)
    give the parameters' units."""
    from skilang.runtime.learning.validation_file import percent_interval

    domains = domains or {}
    objectives = [o["name"] for o in summary["objectives"]]
    front = summary["front"]
    requirement = summary.get("requirement")
    if requirement is None:
        print(f"Pareto front: {len(front)} of {summary['evaluations']} evaluations", file=out)
    else:
        need = f"success >= {requirement['success_at_least'] * 100:g} %"
        feasible = requirement["feasible_evaluations"]
        print(
            f"Pareto front of the feasible evaluations ({need}): {len(front)} of {feasible} "
            f"feasible, {summary['evaluations']} evaluations",
            file=out,
        )
        if not feasible:
            print(f"  no evaluation met {need}; the closest:", file=out)
            for item in summary.get("closest", []):
                params = _parameters_text(item["params"], domains)
                # older summaries hold the rate alone
                counted = (
                    f" ({item['successes']} of {item['worlds']})"
                    if item.get("worlds") is not None
                    else ""
                )
                print(
                    f"    eval {item['id']:<4} success {item['success_rate'] * 100:.0f} %"
                    f"{counted}  {params}",
                    file=out,
                )
            if requirement.get("raced_worlds") is not None:
                print(
                    f"  (raced: an evaluation's {requirement['raced_worlds']} worlds must show "
                    "it; a larger `episodes` budget races more of them to the end)",
                    file=out,
                )
    limits = _limits_text(summary.get("settings", {}).get("limits", []))
    if limits:
        print(f"  limits: {limits} (an episode over one failed)", file=out)
    for item in front:
        params = _parameters_text(item["params"], domains)
        values = ", ".join(
            f"{n}={item['objectives'][n]:.4g}" if item["objectives"][n] is not None else f"{n}=nan"
            for n in objectives
        )
        validated = "".join(
            f"validated {v['starts']} {percent_interval(v['solutions'][item['id']])}  "
            for v in validations or []
            if item["id"] in v["solutions"]
        )
        print(
            f"  #{item['rank']:<3} eval {item['id']:<4} {values}  "
            f"success {item['success_rate'] * 100:.0f} %  {validated}{params}",
            file=out,
        )
    if front and requirement is not None and not validations:
        _luck_note(front, requirement, out)


def _luck_note(front: list[dict[str, Any]], requirement: dict[str, Any], out: Any) -> None:
    """Says so when no front member's worlds show the required rate (the Wilson lower end at
    z = 1 below it: 3 of 3 is 75 %), which at an operator's budget is luck: such fronts
    validated at 18-87 % (docs/learning.md, "Measured at an operator's budget")."""
    from skilang.runtime.learning.wilson import shown_rate

    rate = requirement["success_at_least"]
    if not all(m.get("worlds") for m in front):  # an older summary: no counts to judge by
        return
    low, k, n = max(
        (shown_rate(m["successes"], m["worlds"]), m["successes"], m["worlds"]) for m in front
    )
    if low >= rate:
        return
    print(
        f"  note: {k} of {n} worlds cannot show {rate * 100:g} % (Wilson lower end "
        f"{low * 100:.0f} %): check the front on fresh worlds (`skilang validate`), or race "
        "the evaluations over more worlds (`race 15`, the default: docs/learning.md#racing)",
        file=out,
    )


def baseline_ranges(scenario: Any, specs: list[str]) -> dict[str, tuple[float, float]]:
    """`--range SKILL.PARAM=LOW..HIGH[unit]` -> {name: (low, high)} in SI units, each a range
    within the parameter's learnable one. Raises ValueError (or RunError) naming the option."""
    from skilang.runtime.runner import RunError, resolve_settings

    out: dict[str, tuple[float, float]] = {}
    for spec in specs:
        name, sep, bounds = spec.partition("=")
        low, dots, high = bounds.partition("..")
        if not sep or not dots:
            raise ValueError(
                f"--range {spec!r}: expected SKILL.PARAM=LOW..HIGH[unit], e.g. "
                "peg_insertion.force=-7.5..-2.5N"
            )
        try:
            a = values.parse_setting(f"{name}={low}")
            b = values.parse_setting(f"{name}={high}")
        except ValueError:
            raise ValueError(
                f"--range {spec!r}: expected SKILL.PARAM=LOW..HIGH[unit], e.g. "
                "peg_insertion.force=-7.5..-2.5N"
            ) from None
        try:
            lo = resolve_settings(scenario, [(a[0], a[1], a[2] or b[2])])[a[0]]
            hi = resolve_settings(scenario, [(b[0], b[1], b[2])])[b[0]]
        except (ValueError, RunError) as exc:  # their messages name `--set NAME`
            reason = str(exc).split(": ", 1)[-1]
            raise ValueError(f"--range {spec!r}: {reason}") from None
        if not float(lo) < float(hi):
            raise ValueError(f"--range {spec!r}: LOW must be below HIGH")
        out[a[0]] = (float(lo), float(hi))
    return out


def _reason(exc: BaseException) -> str:
    """An error's one line: an OSError as `FILE: reason` (skilang.fileio.error_text)."""
    from skilang.fileio import error_text

    return error_text(exc) if isinstance(exc, OSError) else str(exc)


def _cmd_pareto(args: argparse.Namespace) -> int:
    from skilang.runtime.learning.summary_file import SummaryError, read_summary
    from skilang.runtime.learning.validation_file import front_validations

    try:
        summary = read_summary(args.dir)
    except SummaryError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    validations, warnings = front_validations(args.dir, summary["front"])
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if args.json:
        print(
            json.dumps(
                {
                    "front": summary["front"],
                    "objectives": summary["objectives"],
                    "validations": validations,
                }
            )
        )
    else:
        _print_front(summary, sys.stdout, validations, _declared(summary))
    return 0


def policy_parameters(
    spec: str, task_file: str | None = None, warn: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """`DIR#K` -> the parameters (SI) of Pareto solution K of the run in DIR; a policy file
    -> its parameters, checked against the task `task_file` (policy_file.check_policy).
    With `task_file`, DIR#K is checked as a policy file is: the task's content hash must be
    the one the run's run.json recorded when it learned (policy_file.changed_task); a run made
    before run.json recorded it is run with a warning (`warn`) that it cannot be checked.
    Raises ValueError with one line naming the file for a bad spec, a K out of range, a
    missing, empty or malformed summary.json or run.json, a task edited since the run, or a
    policy that does not fit the task (`skilang run --policy`)."""
    from skilang.runtime.learning.parameter_sets import policy_sets

    if spec.endswith("#all"):
        raise ValueError(f"--policy {spec!r}: run one solution (DIR#K); evaluate runs them all")
    if values.is_policy_file(spec):
        from skilang.compiler import compile_file

        if task_file is None:
            raise ValueError(f"--policy {spec!r}: a policy file needs the task it runs")
        compiled = compile_file(task_file)
        if not compiled.ok:
            return {}  # the run compiles the task again and refuses it with its diagnostics
        return dict(policy_sets(spec, compiled)[0].params)
    params = dict(policy_sets(spec)[0].params)
    if task_file is not None:
        _check_run_task(spec, task_file, warn)
    return params


def _check_run_task(spec: str, task_file: str, warn: Callable[[str], None] | None) -> None:
    """Refuses (ValueError) to run a solution of the run `spec` names (DIR#K) on `task_file`
    when that task changed since the run learned on it; a run without a recorded hash gets a
    warning. A task that does not check is left to the run, which reports its diagnostics."""
    from skilang.diagnostics import printable
    from skilang.frontend import check_file
    from skilang.runtime.learning.policy_file import changed_task
    from skilang.runtime.learning.records import SETTINGS, RunDirectory

    folder = Path(spec.rpartition("#")[0])
    settings = RunDirectory.read_settings(folder)  # RunDirectoryError: a ValueError
    shown, where = printable(task_file), printable(str(folder / SETTINGS))
    check = check_file(task_file)
    if any(d.severity == "error" for d in check.diagnostics):
        return
    if settings.task_hash is None:
        if warn is not None:
            warn(
                f"{where} records no task hash (a run made before skilang recorded one): "
                f"cannot check that {shown} is the task it learned on"
            )
        return
    have = changed_task(settings.task_hash, check)
    if have is not None:
        raise ValueError(
            f"--policy {printable(spec)!r}: {shown} changed since the run learned on it "
            f"(content hash {have}; {where} records {settings.task_hash}): its solutions "
            "were learned on another task; run the version it learned on, or learn again "
            f"(to try the values on this version anyway, give them with --set: skilang pareto "
            f"{printable(str(folder))} lists them)"
        )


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
        help="Pareto solution K of DIR, DIR#all, or a policy file (skilang export)",
    )
    what.add_argument("--baseline", choices=("planner", "random"), help="a baseline")
    p.add_argument("--sets", type=values.count, default=10, help="random baseline: how many sets")
    p.add_argument(
        "--range",
        action="append",
        default=[],
        metavar="SKILL.PARAM=LOW..HIGH",
        help="random baseline: draw this parameter from [LOW, HIGH] (a unit after HIGH, e.g. "
        "peg_insertion.force=-7.5..-2.5N) instead of its learnable range; repeatable",
    )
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
    from skilang.compiler import compile_file
    from skilang.diagnostics import render_text
    from skilang.runtime.learning.assessment import (
        assess,
        planner_baseline,
        random_sets,
        write_report,
    )
    from skilang.runtime.learning.parameter_sets import policy_sets
    from skilang.runtime.runner import RunError

    compiled = compile_file(args.file)
    if not compiled.ok or compiled.scenario is None or compiled.task is None:
        for d in compiled.diagnostics:
            print(render_text(d, compiled.sources), file=sys.stderr)
        return 1
    try:
        if args.policy is not None:
            sets = policy_sets(args.policy, compiled)
            known = {p.name for p in compiled.scenario.parameters}
            for pset in sets:
                if set(pset.params) - known:
                    raise ValueError(
                        f"--policy {args.policy!r}: the run learned "
                        f"{', '.join(sorted(set(pset.params) - known))}, which {args.file} "
                        "does not have (a run of another task?)"
                    )
            if "policy_file" in sets[0].source:  # the report goes beside the file
                folder = args.out or Path(args.policy).parent
                what = "policy-" + Path(args.policy).stem
            else:
                folder = args.out or Path(args.policy.rsplit("#", 1)[0])
                what = "policy-" + args.policy.rsplit("#", 1)[1]
        elif args.baseline == "planner":
            sets, what = [planner_baseline(compiled)], "planner"
            folder = args.out or Path("runs") / f"{compiled.scenario.task_name}-baselines"
        else:
            ranges = baseline_ranges(compiled.scenario, args.range)
            sets = random_sets(compiled, args.sets, args.seed, ranges)
            what = "random-ranges" if ranges else "random"  # its own report file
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
        print(f"error: {_reason(exc)}", file=sys.stderr)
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


def register_validate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="re-evaluate a run's front solutions on fresh worlds (95 %% intervals)",
        description="Run the Pareto solutions of the learning run in DIR (pareto.csv, in rank "
        "order) again on worlds the run never drew -- the same worlds for every solution -- "
        "and report each one's success rate with a 95 % Wilson score interval, its mean "
        "objectives and per-start figures. Writes DIR/validation-STARTS.json (replacing an "
        "earlier validation on the same start set; the learning records are never touched); "
        "`skilang pareto DIR` shows the validated rates.",
    )
    p.add_argument("dir", metavar="DIR", type=values.run_dir)
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--top",
        type=values.count,
        default=None,
        metavar="K",
        help="validate the first K solutions by rank (default: the whole front)",
    )
    which.add_argument(
        "--ranks",
        type=values.ranks,
        default=None,
        metavar="K,K,...",
        help="validate these solutions (ranks, as skilang pareto lists them)",
    )
    p.add_argument(
        "--worlds",
        type=values.worlds,
        default=10,
        metavar="N",
        help="fresh worlds per start configuration (default 10)",
    )
    p.add_argument(
        "--starts",
        choices=("known", "unknown", "all"),
        default="known",
        help="start configurations (default: known, the ones the run learned from)",
    )
    p.add_argument("--workers", type=values.workers, default=None, metavar="K")
    p.add_argument(
        "--seed",
        type=values.seed,
        default=None,
        metavar="S",
        help="seed of the fresh worlds, not the run's (default: derived from the run's, stated)",
    )
    p.add_argument(
        "--task",
        metavar="FILE",
        default=None,
        help="the run's task file, where it moved (default: the one run.json names)",
    )
    p.add_argument("--json", action="store_true", help="the report as JSON on stdout")
    p.set_defaults(func=_cmd_validate)
    long_running(p)


def _cmd_validate(args: argparse.Namespace) -> int:
    from skilang.runtime.learning.validation import validate
    from skilang.runtime.learning.validation_file import (
        ValidateError,
        path_of,
        percent_interval,
        write_validation,
    )

    replaces = path_of(args.dir, args.starts).exists()
    try:
        report = validate(
            args.dir,
            top=args.top,
            ranks=args.ranks,
            worlds=args.worlds,
            starts=args.starts,
            workers=args.workers,
            seed=args.seed,
            task_file=args.task,
        )
        path = write_validation(args.dir, report)
    except (ValidateError, ValueError, OSError) as exc:
        print(f"error: {_reason(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted: no validation written", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps({"file": str(path), **report}, indent=2))
        return 0
    names = report["start_names"]
    print(
        f"{report['task']}: {report['validated']} of {report['front_size']} front solutions, "
        f"{len(names)} {args.starts} start(s) x {args.worlds} fresh worlds, seed "
        f"{report['seed']}, {report['seed_source']}"
    )
    limits = _limits_text(report.get("limits", []))
    if limits:
        print(f"limits: {limits} (an episode over one failed)")
    objectives = [o["name"] for o in report["objectives"]]
    for s in report["solutions"]:
        means = ", ".join(
            f"{n}={s['objectives'][n]:.4g}" if s["objectives"].get(n) is not None else f"{n}=nan"
            for n in objectives
        )
        print(
            f"  #{s['rank']:<3} eval {s['id']:<4} success {percent_interval(s)}  {means}  "
            f"(learning {s['learning']['success_rate'] * 100:.0f} %)"
            + _requirement_mark(s, report["required_success"])
        )
        per = "  ".join(f"{n} {v['successes']}/{v['episodes']}" for n, v in s["per_start"].items())
        print(f"        {per}")
    print(
        f"chosen: #{report['chosen']} (the highest lower bound of the 95 % Wilson interval; "
        f"run it with --policy {args.dir}#{report['chosen']})"
    )
    print(f"wrote {path}" + (" (replacing the earlier validation)" if replaces else ""))
    return 0


def _limits_text(limits: list[Any]) -> str:
    """`touchdown <= 30 N, max_contact <= 50 N` of a record's limits (Limit fields); a damaged
    entry is left out."""
    from pydantic import ValidationError

    from skilang.model import Limit

    shown = []
    for entry in limits if isinstance(limits, list) else []:
        try:
            shown.append(Limit.model_validate(entry).text())
        except ValidationError:
            continue
    return ", ".join(shown)


def _requirement_mark(solution: dict[str, Any], required: float | None) -> str:
    if required is None:
        return ""
    verdict = "meets" if solution["meets_requirement"] else "below"
    return f"  {verdict} success >= {required * 100:g} %"
