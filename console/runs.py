"""The run directories under the served folder: their status, records and front, read from
the directories themselves (run.json, scenario.json, evaluations.csv, validation-*.json).

A run's own scenario.json says what it learned (parameters with units, objectives, the success
requirement), so a run stays readable after its task file changed or moved. A record without
it (the project commits its runs' records without what the task rebuilds: docs/results,
benchmarks/results) has it recomputed from the run's task file, followed as run.json says
(records.task_path: relative to the run, or an old absolute path found again above it), and
says so; where the task is gone or no longer fits the records, the scenario is shown absent.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skilang.compiler import compile_file
from skilang.console import processes
from skilang.console.paths import Root
from skilang.diagnostics import render_text
from skilang.frontend import task_hash
from skilang.jsonio import read_json_bounded
from skilang.runtime.learning.evaluation import Evaluation, Requirement
from skilang.runtime.learning.records import (
    EVALUATIONS,
    SETTINGS,
    RunDirectory,
    RunDirectoryError,
    RunSettings,
)
from skilang.runtime.learning.space import SearchSpace
from skilang.runtime.learning.summary import front_of, hypervolume_curve
from skilang.runtime.learning.validation_file import ValidateError, by_evaluation, read_validation
from skilang.scenario import Scenario

SCENARIO = "scenario.json"
SUMMARY = "summary.json"
_SCENARIO_MAX_BYTES = 16 << 20
_SUMMARY_MAX_BYTES = 16 << 20
#: The files of a run directory the console reads (a symbolic link among them that leaves the
#: served folder makes the run refused: its target's content would show in the messages).
RECORD_FILES = (
    SETTINGS, SCENARIO, EVALUATIONS, SUMMARY, "pareto.csv", processes.LAUNCH, processes.LOG,
    "validation-known.json", "validation-unknown.json", "validation-all.json",
)  # fmt: skip


class RunUnreadable(ValueError):
    """A run directory whose records cannot be read as they are (the message says why)."""


class ScenarioAbsent(RunUnreadable):
    """A record without scenario.json whose scenario cannot be recomputed from its task (gone,
    not compiling, or changed so that it no longer fits the records): the run is shown without
    it."""


def status_of(folder: Path, settings: RunSettings | None, recorded: int) -> dict[str, Any]:
    """`running` (a learner holds the lock), `starting` (a child the console started that has
    not taken it yet), `done` (the budget is recorded), `stopped` (fewer, no learner),
    `failed` (the console started it and it ended without recording anything)."""
    holder = processes.lock_holder(folder)
    if holder is not None:
        return {"state": "running", "pid": holder}
    pid = processes.starting_pid(folder)
    if pid is not None:
        return {"state": "starting", "pid": pid}
    if settings is not None and settings.budget_spent(recorded):
        return {"state": "done", "pid": None}
    if settings is None and processes.launch_record(folder) is not None:
        return {"state": "failed", "pid": None, "log": processes.log_tail(folder)}
    return {"state": "stopped", "pid": None}


def _count_rows(folder: Path) -> int:
    try:
        with open(folder / EVALUATIONS, "rb") as f:
            return max(
                sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b"")) - 1, 0
            )
    except OSError:
        return 0


def is_run(folder: Path) -> bool:
    """A learning run's folder: run.json, or a learner the console started that has not
    written it yet (or never did)."""
    if (folder / SETTINGS).is_file():
        return True
    record = processes.launch_record(folder)
    arguments = record.get("arguments") if record else None
    return isinstance(arguments, list) and bool(arguments) and arguments[0] == "learn"


def leaving_links(root: Root, folder: Path) -> list[str]:
    """The record files of `folder` that are symbolic links out of the served folder (or
    dangling), by name (never their targets)."""
    out = []
    for name in RECORD_FILES:
        path = folder / name
        if path.is_symlink():
            real = Path(os.path.realpath(path))
            if not real.is_relative_to(root.path) or not real.exists():
                out.append(name)
    return out


def list_runs(root: Root) -> list[dict[str, Any]]:
    """Every run directory under the root, newest first: name, folder (the run's parent, as a
    name under the root: the page groups by it), task, status, counts."""
    out = []
    for folder, dirs, _files in root.walk():
        if not is_run(folder):
            continue
        dirs[:] = []  # a run's folder holds no runs
        out.append(run_entry(root, folder))
    out.sort(key=lambda r: r.get("created") or "", reverse=True)
    return out


def run_entry(root: Root, folder: Path) -> dict[str, Any]:
    """One line of the runs view (cheap: counts rows, parses nothing else)."""
    path = root.name_of(folder)
    parent = path.rpartition("/")[0]
    entry: dict[str, Any] = {"path": path, "name": folder.name, "folder": parent}
    links = leaving_links(root, folder)
    if links:
        entry.update(
            error=f"{', '.join(links)}: a symbolic link out of the served folder (refused)",
            recorded=0,
            status={"state": "stopped", "pid": None},
        )
        return entry
    settings: RunSettings | None = None
    try:
        settings = RunDirectory.read_settings(folder)
    except RunDirectoryError as exc:
        if (folder / SETTINGS).exists():
            entry["error"] = str(exc)
    recorded = _count_rows(folder)
    entry["recorded"] = recorded
    entry["status"] = status_of(folder, settings, recorded)
    if settings is not None:
        entry.update(
            task_file=settings.task_file,
            task=_task_name(root, Path(settings.task_file)),
            optimizer=settings.optimizer,
            evaluations=settings.evaluations,
            worlds=settings.worlds,
            # a raced run's budget is its episodes (skilang.model.raced_budget)
            episodes=settings.episodes,
            spent=settings.spent,
            executor=settings.executor,
            created=settings.created,
            require_success=settings.require_success,
        )
    else:
        record = processes.launch_record(folder) or {}
        entry["created"] = record.get("started")
    return entry


def _task_name(root: Root, task_file: Path) -> str:
    """The task file as a name under the root where it is one, else as a path."""
    try:
        return root.name_of(task_file)
    except ValueError:
        return str(task_file)


def read_scenario(folder: Path) -> Scenario:
    """The run's scenario.json as recorded (RunUnreadable when it cannot be read)."""
    path = folder / SCENARIO
    try:
        if path.stat().st_size > _SCENARIO_MAX_BYTES:
            raise RunUnreadable(f"{SCENARIO}: larger than 16 MiB")
        return Scenario.model_validate_json(path.read_bytes())
    except OSError as exc:
        raise RunUnreadable(f"{SCENARIO}: cannot be read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise RunUnreadable(f"{SCENARIO}: not a scenario this skilang wrote ({exc})") from None


def _compile(path: Path) -> tuple[Scenario | None, str, str]:
    """(scenario or None, the first error, content hash) of the task file as it is now."""
    st = path.stat()
    return _compile_version(str(path.resolve()), st.st_size, st.st_mtime_ns)


#: Keyed by (file, size, mtime): many committed records share one task; a cache of what the
#: file says, never state.
@functools.lru_cache(maxsize=16)
def _compile_version(path: str, size: int, mtime_ns: int) -> tuple[Scenario | None, str, str]:
    result = compile_file(path)
    error = ""
    if not result.ok or result.scenario is None:
        first = next((d for d in result.diagnostics if d.severity == "error"), None)
        error = render_text(first, result.sources).splitlines()[0] if first else "no scenario"
    return (result.scenario if not error else None, error, task_hash(result.check))


def recompute_scenario(folder: Path, settings: RunSettings) -> tuple[Scenario, str]:
    """The scenario of a record without scenario.json, compiled from its task file (followed
    as run.json says), with a note saying so. ScenarioAbsent when the task is not found, does
    not compile, or changed since the run so that its objectives differ from the records'
    (summary.json); a changed task whose objectives agree is used, and the note says it
    changed (its parameters must then also fit evaluations.csv: `read_records` checks)."""
    absent = f"{SCENARIO}: absent from the record"
    task = Path(settings.task_file)  # run.json's, followed (RunDirectory.read_settings)
    if not task.is_file():
        raise ScenarioAbsent(
            f"{absent}, and the run's task file {settings.task_file} is not found (relative "
            "to the run, or its trailing parts above it) to recompute it from"
        )
    try:
        scenario, error, digest = _compile(task)
    except OSError as exc:
        raise ScenarioAbsent(
            f"{absent}; the run's task file cannot be read: {exc.strerror}"
        ) from None
    if scenario is None:
        raise ScenarioAbsent(f"{absent}, and the run's task does not compile: {error}")
    note = f"{SCENARIO} is absent from the record: recomputed from the task file {task}"
    if settings.task_hash is not None and digest != settings.task_hash:
        ran = _summary_objectives(folder)
        declared = [(o.name, o.direction) for o in scenario.objectives]
        if ran is not None and ran != declared:
            raise ScenarioAbsent(
                f"{absent}, and the run's task changed since the run (content hash {digest}, "
                f"the run's {settings.task_hash}): its objectives are not the run's"
            )
        note += (
            f", which changed since the run (content hash {digest}, the run's "
            f"{settings.task_hash}): its objectives and parameters agree with the records, "
            "but what else changed (the randomisation, the starts) is the task's of today"
        )
    return scenario, note


def _summary_objectives(folder: Path) -> list[tuple[str, str]] | None:
    """The objectives (name, direction) summary.json says the run had, None without one."""
    path = folder / SUMMARY
    with contextlib.suppress(OSError, ValueError, TypeError, KeyError, AttributeError):
        data = read_json_bounded(path, max_bytes=_SUMMARY_MAX_BYTES)
        return [(str(o["name"]), str(o["direction"])) for o in data["objectives"]]
    return None


@dataclass
class RunRecords:
    """A run's settings, scenario and evaluations (in id order), as recorded; `notes` say what
    was not recorded and was recomputed."""

    folder: Path
    settings: RunSettings
    scenario: Scenario
    evaluations: list[Evaluation]
    optimizer_s: list[float]
    notes: list[str] = field(default_factory=list)


def read_records(folder: Path) -> RunRecords:
    """Reads the run in `folder` (RunUnreadable with the file and reason otherwise;
    ScenarioAbsent when its scenario is neither recorded nor to be recomputed)."""
    try:
        settings = RunDirectory.read_settings(folder)
    except RunDirectoryError as exc:
        raise RunUnreadable(str(exc)) from None
    notes: list[str] = []
    recorded = (folder / SCENARIO).exists() or (folder / SCENARIO).is_symlink()
    if recorded:
        scenario = read_scenario(folder)
    else:
        scenario, note = recompute_scenario(folder, settings)
        notes.append(note)
    directory = RunDirectory(
        folder,
        SearchSpace(scenario.parameters),
        [o.name for o in scenario.objectives],
        settings.requirement,  # a raced run's feasible column says what its N worlds show
    )
    rows: list[tuple[Evaluation, float]] = []
    if directory.evaluations_path.exists():
        try:
            rows = directory.read()
        except RunDirectoryError as exc:
            if not recorded:  # the recomputed scenario does not fit: the task changed
                raise ScenarioAbsent(
                    f"{SCENARIO}: absent from the record, and the run's task as it is now does "
                    f"not fit its evaluations ({exc})"
                ) from None
            raise RunUnreadable(str(exc)) from None
    rows.sort(key=lambda r: r[0].id)
    return RunRecords(folder, settings, scenario, [e for e, _ in rows], [t for _, t in rows], notes)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def evaluation_row(ev: Evaluation, required: Requirement | None) -> dict[str, Any]:
    return {
        "id": ev.id,
        "params": ev.params,
        "objectives": {k: _finite(v) for k, v in ev.objectives.items()},
        "success_rate": ev.success_rate,
        "feasible": ev.feasible(required),
        "worlds": len(ev.worlds),
        "failed": bool(ev.error),
        "error": ev.error,
        "wall_s": ev.wall_s,
        # why each world that did not succeed failed: a limit, the guard, a step's failure
        "failures": [
            {"world": o.index, "status": o.status, "message": o.message}
            for o in ev.worlds
            if not o.success
        ],
    }


def eta_s(records: RunRecords) -> float | None:
    """Seconds left at the run's pace: the remaining evaluations times the mean compute time of
    one (its worlds' episodes) over the workers; None before the first or after the last."""
    done = len(records.evaluations)
    left = records.settings.evaluations - done
    if done == 0 or left <= 0:
        return None
    workers = records.settings.workers or os.cpu_count() or 1
    mean = sum(e.wall_s for e in records.evaluations) / done
    return left * mean / workers


def run_document(root: Root, folder: Path, *, since: int = -1) -> dict[str, Any]:
    """The run view: settings, status, parameters (units, ranges), objectives, evaluations with
    an id above `since` (all by default), the front (ids), the feasible hypervolume curve and the
    validations. Reads everything from the directory."""
    if not (folder / SETTINGS).exists():  # a learner the console started, still compiling
        return {**run_entry(root, folder), "settings": None, "evaluations_list": []}
    try:
        records = read_records(folder)
    except ScenarioAbsent as exc:
        return absent_document(root, folder, str(exc))
    s = records.settings
    # judged as the learner judged it: the rate and, for a raced run, its N worlds
    required = s.requirement
    objectives = records.scenario.objectives
    evs = records.evaluations
    front = front_of(evs, objectives, required=required) if evs else None
    curve: list[float] = []
    if evs and front is not None:
        curve = hypervolume_curve(evs, objectives, front.reference, required)
    entry = run_entry(root, folder)
    return {
        **entry,
        "settings": s.model_dump(),
        "parameters": [p.model_dump() for p in records.scenario.parameters],
        "objectives": [{"name": o.name, "direction": o.direction} for o in objectives],
        "requirement": s.require_success,
        "limits": [limit.text() for limit in s.limits],
        "evaluations_list": [evaluation_row(e, required) for e in evs if e.id > since],
        "failed_evaluations": sum(1 for e in evs if e.error),
        "front": [e.id for e in front.evaluations] if front else [],
        "feasible": front.feasible if front else 0,
        "closest": [e.id for e in front.closest] if front else [],
        "hypervolume": front.hypervolume if front else 0.0,
        "hypervolume_curve": curve,
        "eta_s": eta_s(records),
        "validations": validations(folder),
        "validating": processes.starting_pid(folder / "validate") is not None,
        "validate_log": processes.log_tail(folder / "validate", 3),
        "notes": records.notes,
        "absent": {},
    }


def absent_document(root: Root, folder: Path, why: str) -> dict[str, Any]:
    """The run view of a record whose scenario is absent: its settings, status and
    validations, no evaluations (they cannot be read without the parameters and objectives),
    and `absent` saying why."""
    settings = RunDirectory.read_settings(folder)
    return {
        **run_entry(root, folder),
        "settings": settings.model_dump(),
        "parameters": [],
        "objectives": [],
        "requirement": settings.require_success,
        "limits": [limit.text() for limit in settings.limits],
        "evaluations_list": [],
        "failed_evaluations": 0,
        "front": [],
        "feasible": 0,
        "closest": [],
        "hypervolume": 0.0,
        "hypervolume_curve": [],
        "eta_s": None,
        "validations": validations(folder),
        "validating": False,
        "validate_log": "",
        "notes": [],
        "absent": {SCENARIO: why},
    }


def validations(folder: Path) -> dict[str, Any]:
    """The run's stored validations by start set: {starts: {evaluation id: solution}}."""
    out: dict[str, Any] = {}
    for starts in ("known", "unknown", "all"):
        try:
            document = read_validation(folder, starts)
        except ValidateError as exc:
            out[starts] = {"error": str(exc)}
            continue
        if document is not None:
            out[starts] = {
                "worlds_per_start": document.get("worlds_per_start"),
                "solutions": {str(k): v for k, v in by_evaluation(document).items()},
            }
    return out


def evaluation_detail(records: RunRecords, eid: int) -> dict[str, Any]:
    """One evaluation: parameters with units, objectives, and each world's start
    configuration, status and contact peaks, with the success per start."""
    from skilang.runtime.world import sample_world, start_names

    ev = next((e for e in records.evaluations if e.id == eid), None)
    if ev is None:
        raise KeyError(eid)
    units = {p.name: p.unit for p in records.scenario.parameters}
    task = records.scenario.task
    worlds = []
    per_start: dict[str, list[int]] = {}
    for w in ev.worlds:
        world = sample_world(task, records.settings.seed, w.index, "known")
        start = ", ".join(world.starts.values()) or "(fixed)"
        worlds.append(
            {
                "index": w.index,
                "start": start,
                "status": w.status,
                "success": w.success,
                "max_contact_N": _finite(w.max_contact_N),
                "touchdown_N": _finite(w.touchdown_N),
            }
        )
        tally = per_start.setdefault(start, [0, 0])
        tally[0] += int(w.success)
        tally[1] += 1
    row = evaluation_row(ev, records.settings.requirement)
    return {
        **row,
        "units": units,
        # what a watch may start from: the learning's known starts and the held-out ones
        "start_choices": {s: start_names(task, s) for s in ("known", "unknown")},
        "worlds_detail": worlds,
        "per_start": {k: {"successes": a, "worlds": n} for k, (a, n) in per_start.items()},
    }
