"""Starting, resuming and stopping learning runs from the console's forms.

Every field is checked with the same functions the command line uses (runtime/cli_values.py),
so a form accepts exactly what `skilang learn` accepts, and says why it refuses. One request
at a time starts or resumes anything (`_starting`); the learners' own lock keeps two consoles,
or a console and a terminal, from writing one run directory.
"""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path
from typing import Any

from skilang.console import processes
from skilang.console.paths import Root
from skilang.console.runs import RunUnreadable, is_run, read_records, status_of
from skilang.runtime import cli_values
from skilang.runtime.learning.executor import EXECUTORS
from skilang.schema import OPTIMIZERS

#: The form's fields with their command-line option and checking function.
FIELDS: dict[str, tuple[str, Any]] = {
    "evaluations": ("--evaluations", cli_values.evaluations),
    "worlds": ("--worlds", cli_values.worlds),
    "workers": ("--workers", cli_values.workers),
    "seed": ("--seed", cli_values.seed),
    "episode": ("--episode", cli_values.episode),
}
RUNS_FOLDER = "runs"
_starting = threading.Lock()


class FormError(ValueError):
    """A form field the console refuses: `field` names it, the message says why."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


class Busy(RuntimeError):
    """The run is being written by a learner already (or is being started)."""


def _arguments(form: dict[str, Any], resume: bool) -> list[str]:
    args: list[str] = []
    for name, (option, check) in FIELDS.items():
        value = form.get(name)
        if value is None or value == "":
            continue
        text = str(value).strip()
        try:
            check(text)
        except argparse.ArgumentTypeError as exc:
            raise FormError(name, f"{name}: {exc}") from None
        args += [option, text]
    optimizer = form.get("optimizer") or None
    if optimizer is not None:
        if resume:
            raise FormError("optimizer", "optimizer: a resumed run keeps its own")
        if optimizer not in OPTIMIZERS:
            raise FormError("optimizer", f"optimizer: one of {', '.join(OPTIMIZERS)}")
        args += ["--optimizer", optimizer]
    executor = form.get("executor") or None
    if executor is not None:
        if executor not in EXECUTORS:
            raise FormError("executor", f"executor: one of {', '.join(EXECUTORS)}")
        args += ["--executor", executor]
    unknown = set(form) - {*FIELDS, "optimizer", "executor", "task", "run"}
    if unknown:
        raise FormError(sorted(unknown)[0], f"{sorted(unknown)[0]}: not a field of this form")
    return args


def _new_folder(root: Root, task: Path) -> Path:
    """A fresh `runs/<task>-<UTC time>[-k]` under the root, created here so that two requests
    in the same second get two folders."""
    base = root.path / RUNS_FOLDER
    base.mkdir(exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    for k in range(1000):
        folder = base / (f"{task.stem}-{stamp}" + (f"-{k}" if k else ""))
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        return folder
    raise Busy("too many runs started this second")


def start(root: Root, form: dict[str, Any]) -> Path:
    """Starts `skilang learn TASK --out runs/...` with the form's settings; returns the run
    folder. FormError for a bad field; RuntimeError with the learner's words when it ends at
    once (a task that does not compile, an optimiser that cannot run)."""
    name = form.get("task")
    if not isinstance(name, str) or not name.endswith(".sk"):
        raise FormError("task", "task: name a .sk task file in the served folder")
    try:
        task = root.resolve(name)
    except (ValueError, FileNotFoundError) as exc:
        raise FormError("task", f"task: {exc}") from None
    args = _arguments(form, resume=False)
    with _starting:
        folder = _new_folder(root, task)
        pid = processes.spawn(
            folder, ["learn", str(task), "--out", str(folder), "--quiet", *args], root.path
        )
        failed = processes.wait_started(folder, pid)
    if failed is not None:
        raise RuntimeError(failed)
    return folder


def resume(root: Root, folder: Path, form: dict[str, Any]) -> Path:
    """Resumes the run in `folder` (`evaluations` may raise its budget). Busy when a learner
    writes it or the console is starting one there."""
    if not is_run(folder):
        raise FormError("run", "run: not a learning run directory")
    args = _arguments({k: v for k, v in form.items() if k != "run"}, resume=True)
    with _starting:
        try:
            records = read_records(folder)
        except RunUnreadable as exc:
            raise RuntimeError(str(exc)) from None
        state = status_of(folder, records.settings, len(records.evaluations))
        if state["state"] in ("running", "starting"):
            raise Busy(f"the run is {state['state']} (pid {state['pid']}): one learner per run")
        pid = processes.spawn(
            folder, ["learn", "--resume", str(folder), "--quiet", *args], root.path
        )
        failed = processes.wait_started(folder, pid)
    if failed is not None:
        raise RuntimeError(failed)
    return folder


VALIDATION = "validate"
STARTS = ("known", "unknown", "all")


def validate(root: Root, run: Path, form: dict[str, Any]) -> Path:
    """Starts `skilang validate RUN --worlds N --starts S [--top K | --ranks K,...]`: the run's
    front solutions on fresh worlds; the child writes validation-<starts>.json into the run
    (the page sees it appear); its own output goes to RUN/validate/console.log. Busy while
    one runs."""
    worlds = str(form.get("worlds") or 50).strip()
    try:
        cli_values.count(worlds)
    except argparse.ArgumentTypeError as exc:
        raise FormError("worlds", f"worlds: {exc}") from None
    starts = form.get("starts") or "known"
    if starts not in STARTS:
        raise FormError("starts", f"starts: one of {', '.join(STARTS)}")
    args = ["validate", str(run), "--worlds", worlds, "--starts", str(starts)]
    top, ranks = form.get("top"), form.get("ranks")
    if top not in (None, "") and ranks not in (None, ""):
        raise FormError("ranks", "ranks: give the solutions or the first K, not both")
    for name, check, option in (
        ("top", cli_values.count, "--top"),
        ("ranks", cli_values.ranks, "--ranks"),
    ):
        value = form.get(name)
        if value in (None, ""):
            continue
        text = ",".join(str(v) for v in value) if isinstance(value, list) else str(value)
        try:
            check(text)
        except argparse.ArgumentTypeError as exc:
            raise FormError(name, f"{name}: {exc}") from None
        args += [option, text]
    unknown = set(form) - {"run", "worlds", "starts", "top", "ranks"}
    if unknown:
        raise FormError(sorted(unknown)[0], f"{sorted(unknown)[0]}: not a field of this form")
    folder = run / VALIDATION
    with _starting:
        if processes.starting_pid(folder) is not None:
            raise Busy("a validation of this run is running")
        folder.mkdir(exist_ok=True)
        processes.spawn(folder, args, root.path)
    return folder


def stop(folder: Path) -> int:
    """Interrupts the learner writing `folder` (it records what is done; resume continues);
    returns its pid. LookupError when none runs."""
    pid = processes.lock_holder(folder) or processes.starting_pid(folder)
    if pid is None or pid < 0:
        raise LookupError("no learner is writing this run")
    if not processes.alive(pid):
        raise LookupError(f"the run's lock is held by pid {pid}, which is not a skilang learner")
    processes.interrupt(pid)
    return pid
