"""Watch runs: one evaluation's parameters run in one chosen world, filmed close to the tool,
with the episode's time series (`skilang run --video ... --series ...` as a child process).

Each watch lives in `RUN/watch/e<id>-s<seed>-<start>/` (video.webm, series.json, result.json,
console.json and console.log), so the page finds it again after a reload or a restart.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from skilang.console import processes
from skilang.console.paths import Root
from skilang.console.runs import RunRecords, read_records
from skilang.jsonio import read_json_bounded
from skilang.runtime import cli_values
from skilang.runtime.learning.validation import run_task
from skilang.runtime.learning.validation_file import ValidateError
from skilang.runtime.world import start_names

WATCH = "watch"
VIDEO = "video.webm"
SERIES = "series.json"
#: the watch run's result.json (one episode's figures); anything larger is not one.
_RESULT_MAX_BYTES = 1 << 20
RESULT = "result.json"


def _folder(run: Path, eid: int, seed: int, start: str | None) -> Path:
    return run / WATCH / f"e{eid}-s{seed}-{start or 'drawn'}"


def start(root: Root, run: Path, form: dict[str, Any]) -> Path:
    """Starts the watch run the form asks for: `id` (an evaluation of the run), `seed` (of
    the world), `start` (a start configuration, or none: drawn from the known ones), `camera`
    (tool or overview). ValueError with the field and reason for a bad form."""
    records: RunRecords = read_records(run)
    try:  # the task as the run learned it: an edited task would show something else
        run_task(records.settings, run, None)
    except ValidateError as exc:
        raise ValueError(f"run: {exc}") from None
    try:
        eid = int(str(form.get("id")))
    except ValueError:
        raise ValueError("id: an evaluation id of the run") from None
    ev = next((e for e in records.evaluations if e.id == eid), None)
    if ev is None:
        raise ValueError(f"id: the run has no evaluation {eid}")
    try:
        seed = cli_values.seed(str(form.get("seed", 0)))
    except argparse.ArgumentTypeError as exc:
        raise ValueError(f"seed: {exc}") from None
    start_name = form.get("start") or None
    if start_name is not None:
        task = records.scenario.task
        choices = start_names(task, "known") + start_names(task, "unknown")
        if start_name not in choices:
            raise ValueError(f"start: one of {', '.join(sorted(choices)) or '(none declared)'}")
    camera = form.get("camera") or "tool"
    if camera not in ("tool", "overview"):
        raise ValueError("camera: tool or overview")
    folder = _folder(run, eid, seed, start_name)
    if processes.starting_pid(folder) is not None:
        return folder  # the same watch is being made: the page waits for it
    folder.mkdir(parents=True, exist_ok=True)
    for name in (VIDEO, SERIES, RESULT):
        (folder / name).unlink(missing_ok=True)
    sets = [
        f"--set={name}={value!r}" if isinstance(value, float) else f"--set={name}={value}"
        for name, value in ev.params.items()
    ]
    args = [
        "run",
        records.settings.task_file,
        *sets,
        "--seed",
        str(seed),
        "--episode",
        repr(records.settings.episode_s),
        "--video",
        str(folder / VIDEO),
        "--camera",
        camera,
        "--series",
        str(folder / SERIES),
        "--json",
    ]
    if start_name is not None:
        args += ["--start", start_name]
    processes.spawn(folder, args, root.path, stdout=folder / RESULT)
    return folder


def state(root: Root, folder: Path) -> dict[str, Any]:
    """A watch's state: running, done (with its files' names under the root), or failed (the
    end of its log)."""
    out: dict[str, Any] = {"path": root.name_of(folder), "name": folder.name}
    if processes.starting_pid(folder) is not None:
        out["state"] = "running"
        return out
    video, series = folder / VIDEO, folder / SERIES
    if video.is_file() and series.is_file():
        out.update(state="done", video=root.name_of(video), series=root.name_of(series))
        try:
            out["result"] = read_json_bounded(folder / RESULT, max_bytes=_RESULT_MAX_BYTES)
        except (OSError, ValueError):  # JSONInputError is a ValueError
            out["result"] = None
        return out
    out.update(state="failed", log=processes.log_tail(folder))
    return out


def list_watches(root: Root, run: Path) -> list[dict[str, Any]]:
    base = run / WATCH
    if not base.is_dir():
        return []
    return [state(root, f) for f in sorted(base.iterdir()) if f.is_dir() and not f.is_symlink()]
