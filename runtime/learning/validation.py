"""`skilang validate`: a run's front solutions re-evaluated on fresh worlds, with intervals.

A learning evaluation's success rate comes from a few randomised worlds, and the front is
selected on those very numbers: the best-looking solutions are partly the luckiest. Validation
runs the front's solutions (pareto.csv, in rank order; `top` the first K ranks) again through
`skilang evaluate`'s machinery (assessment.assess), on worlds the run never drew: the worlds
of a seed other than the run's (by default `derived_seed(run seed)`), `worlds` of them from
every start configuration of the chosen start set, the same worlds for every solution (a paired
comparison). Each solution gets its success rate with a 95 % Wilson score interval, its mean
objectives and per-start figures.

The report is stored as `validation-<starts>.json` in the run directory (atomically:
validation_file.write_validation); a later validation on the same start set replaces it.
Nothing the learner writes is touched: the episodes' native output goes to
`validation-workers.log`, not the run's `workers.log`. Reading the stored validations, the
Wilson interval and `chosen`, the pick rule the experiment script uses, are in
validation_file.py: `skilang pareto` shows the validated rates of the solutions still on the
front from there (matched by evaluation id, so a front that grew since keeps them).
"""

from __future__ import annotations

import csv
import math
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from skilang.compiler import CompileResult, compile_file
from skilang.diagnostics import printable, render_text
from skilang.fileio import check_output, error_text
from skilang.runtime.learning.assessment import assess
from skilang.runtime.learning.parameter_sets import policy_sets
from skilang.runtime.learning.policy_file import changed_task
from skilang.runtime.learning.records import RunDirectory, RunDirectoryError, RunSettings
from skilang.runtime.learning.summary_file import SummaryError, read_summary
from skilang.runtime.learning.validation_file import FORMAT, ValidateError, chosen, path_of
from skilang.runtime.learning.wilson import Z95, wilson_interval
from skilang.runtime.runner import RunError
from skilang.runtime.world import StartSet

#: Added to a run's seed (mod 2^32) for the default validation seed: never the run's own, and
#: far from the small seeds runs and evaluations are usually given (0, 1, 1000, ...).
SEED_OFFSET = 0x9E3779B9
LOG = "validation-workers.log"


def derived_seed(run_seed: int) -> int:
    """The default validation seed of a run seeded `run_seed` (never equal to it)."""
    return (run_seed + SEED_OFFSET) % 2**32


def front_ids(folder: Path) -> list[int]:
    """The evaluation ids of pareto.csv's rows, by rank (rank k on row k, checked)."""
    path = Path(folder) / "pareto.csv"
    where = printable(str(path))
    if not path.is_file():
        what = "no such file" if not path.exists() else "not a regular file"
        raise ValidateError(f"{where}: {what} (is {printable(str(folder))} a learning run?)")
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ValidateError(f"{where}: cannot be read ({exc})") from None
    ids: list[int] = []
    for k, row in enumerate(rows):
        rank, eid = (row.get("rank") or "").strip(), (row.get("id") or "").strip()
        if not (rank.isascii() and rank.isdigit() and eid.isascii() and eid.isdigit()):
            raise ValidateError(f"{where}:{k + 2}: expected whole numbers in 'rank' and 'id'")
        if int(rank) != k:
            raise ValidateError(f"{where}:{k + 2}: rank {rank}, expected {k}")
        ids.append(int(eid))
    return ids


def run_task(settings: RunSettings, folder: Path, task_file: str | None) -> CompileResult:
    """The run's task compiled from run.json's task file (`task_file` where it moved).
    ValidateError when it is gone, does not compile, or is not the task the run learned on
    (its content hash, for runs that recorded one)."""
    given = task_file is not None
    path = task_file if task_file is not None else settings.task_file
    shown = printable(path)
    if not Path(path).is_file():
        if given:
            raise ValidateError(f"--task {shown}: no such file")
        raise ValidateError(
            f"{printable(str(Path(folder) / 'run.json'))}: the run's task file {shown} no longer "
            "exists (moved or deleted?): give its new place with --task FILE"
        )
    compiled = compile_file(path)
    if not compiled.ok or compiled.scenario is None or compiled.task is None:
        first = next((d for d in compiled.diagnostics if d.severity == "error"), None)
        line = render_text(first, compiled.sources).splitlines()[0] if first else shown
        raise ValidateError(f"the run's task does not compile: {line}")
    have = None if settings.task_hash is None else changed_task(settings.task_hash, compiled.check)
    if have is not None:
        raise ValidateError(
            f"{shown} changed since the run (content hash {have}, the run's "
            f"{settings.task_hash}): its solutions were learned on another task; give the "
            "run's own version with --task FILE"
        )
    return compiled


def check_same_task(
    compiled: CompileResult, where: str, summary: dict[str, Any], sets: list[Any]
) -> None:
    """The run's parameters and objectives are the task's (`where`): a solution runs as
    learned."""
    assert compiled.scenario is not None
    have = {p.name for p in compiled.scenario.parameters}
    learned = set().union(*(set(s.params) for s in sets))
    if learned != have:
        raise ValidateError(
            f"the run learned {', '.join(sorted(learned)) or 'nothing'}, but {where} has "
            f"{', '.join(sorted(have)) or 'no learnable parameter'}: the task changed since "
            "the run (or --task names another)"
        )
    ran = [o["name"] for o in summary["objectives"]]
    declared = [o.name for o in compiled.scenario.objectives]
    if ran != declared:
        raise ValidateError(
            f"the run's objectives are {', '.join(ran)}, but {where} declares "
            f"{', '.join(declared)}: the task changed since the run"
        )


def validate(
    folder: Path,
    *,
    top: int | None = None,
    ranks: list[int] | None = None,
    worlds: int = 10,
    starts: StartSet = "known",
    workers: int | None = None,
    seed: int | None = None,
    task_file: str | None = None,
) -> dict[str, Any]:
    """The validation report of the run in `folder` (not yet written: `write_validation`):
    its first `top` front solutions (all: None) or those of `ranks`, on `worlds` fresh worlds
    from every start of `starts`, seeded `seed` (None: derived_seed of the run's). `task_file`
    replaces the run's (a task file that moved). Raises ValidateError for a run that cannot
    be validated."""
    folder = Path(folder)
    if top is not None and top < 1:
        raise ValidateError(f"--top {top}: validate at least one solution (K >= 1)")
    try:
        settings = RunDirectory.read_settings(folder)
        summary = read_summary(folder)
    except (RunDirectoryError, SummaryError) as exc:
        raise ValidateError(str(exc)) from None
    ids = front_ids(folder)
    if [item["id"] for item in summary["front"]] != ids:
        raise ValidateError(
            f"{printable(str(folder))}: pareto.csv and summary.json list different fronts (a "
            "run still learning rewrote one of them: try again; else --resume the run to "
            "rebuild them)"
        )
    if not ids:
        raise ValidateError(
            f"{printable(str(folder / 'pareto.csv'))}: the Pareto front is empty (no "
            "evaluation met the task's requirement?): nothing to validate"
        )
    if seed is not None and seed == settings.seed:
        raise ValidateError(
            f"--seed {seed} is the run's own seed: its worlds are the ones it learned on; give "
            "another (default: one derived from it)"
        )
    try:  # a FIFO where the report goes is refused before the solutions run
        check_output(path_of(folder, starts))
        check_output(folder / LOG)
    except OSError as exc:
        raise ValidateError(error_text(exc)) from None
    compiled = run_task(settings, folder, task_file)
    assert compiled.scenario is not None and compiled.task is not None
    try:
        sets = policy_sets(f"{folder}#all")
    except ValueError as exc:
        raise ValidateError(str(exc)) from None
    check_same_task(compiled, printable(task_file or settings.task_file), summary, sets)
    if ranks is not None:
        beyond = [k for k in ranks if k >= len(sets)]
        if beyond or not ranks:
            raise ValidateError(
                f"--ranks: the front has solutions 0..{len(sets) - 1}, not {beyond or ranks}"
            )
        chosen_sets = [sets[k] for k in ranks]
    else:
        chosen_sets = sets[:top] if top is not None else sets
    used_seed = derived_seed(settings.seed) if seed is None else seed
    t0 = time.perf_counter()
    try:
        report = assess(
            compiled,
            chosen_sets,
            starts=starts,
            episodes=worlds,
            seed=used_seed,
            workers=workers,
            episode_s=settings.episode_s,
            log=folder / LOG,
        )
    except OSError as exc:
        raise ValidateError(error_text(exc)) from None
    except (ValueError, KeyError, RuntimeError, RunError) as exc:
        raise ValidateError(str(exc)) from None
    wall = time.perf_counter() - t0
    required = settings.require_success  # as the run was started (run.json)
    solutions = [_solution(s, required) for s in report["sets"]]
    document: dict[str, Any] = {
        "format": FORMAT,
        "run": str(folder),
        "task": report["task"],
        "task_file": str(Path(task_file or settings.task_file).resolve()),
        "starts": starts,
        "start_names": report["start_names"],
        "worlds_per_start": worlds,
        "episodes_per_solution": worlds * len(report["start_names"]),
        "seed": used_seed,
        "seed_source": (
            f"derived from the run's seed {settings.seed}: ({settings.seed} + {SEED_OFFSET:#x}) "
            "mod 2^32"
            if seed is None
            else "given with --seed"
        ),
        "run_seed": settings.seed,
        "episode_s": report["episode_s"],
        "interval": "95 % Wilson score interval",
        "z": Z95,
        "objectives": summary["objectives"],
        "required_success": required,
        # the run's limits (run.json): a validation episode over one failed as in learning
        "limits": [limit.model_dump() for limit in settings.limits],
        "front_evaluations": summary["evaluations"],
        "front_size": len(ids),
        "validated": len(solutions),
        "solutions": solutions,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "wall_s": round(wall, 3),
    }
    document["chosen"] = chosen(document)["rank"]
    return document


def _finite(x: Any) -> Any:
    return x if not isinstance(x, float) or math.isfinite(x) else None


def _solution(s: dict[str, Any], required: float | None) -> dict[str, Any]:
    source = s["source"]
    per_start = {
        name: {
            "successes": v["successes"],
            "episodes": v["episodes"],
            "success_rate": v["success_rate"],
            "interval": list(wilson_interval(v["successes"], v["episodes"])),
            "objectives": {k: _finite(x) for k, x in v["objectives"].items()},
            "statuses": v["statuses"],
        }
        for name, v in s["per_start"].items()
    }
    return {
        "rank": source["rank"],
        "id": source["evaluation"],
        "label": s["label"],
        "params": s["params"],
        "learning": {
            "success_rate": source["learning_success_rate"],
            "objectives": source["learning_objectives"],
        },
        "successes": s["successes"],
        "episodes": s["episodes"],
        "success_rate": s["success_rate"],
        "interval": list(wilson_interval(s["successes"], s["episodes"])),
        "meets_requirement": None if required is None else s["success_rate"] >= required,
        "objectives": {k: _finite(x) for k, x in s["objectives"].items()},
        "per_start": per_start,
    }
