"""The run directory: settings, every evaluation as it completes, the front and a summary.

Layout (`runs/<task>-<time>/` or `--out DIR`):

- `run.json`: the settings (task file, optimiser and options, seed, budget, worlds, episode
  length, workers, executor) and `recorded`, the number of evaluations recorded so far: what
  `--resume` continues with (validated: `RunSettings`);
- `run.lock`: held (fcntl) by the one learner that writes the directory, for its whole life;
- `scenario.json` and the compiled artefacts (`domain.pddl`, `problem.pddl`, `plan.txt`,
  `bt.xml`, `bt.txt`);
- `evaluations.csv`: one row per completed evaluation, in id order, appended and fsynced the
  moment it is recorded (parameters in SI units, objective values, per-world statuses and
  success, per-world contact-force peaks: `max_contact_N` and `touchdown_N`, N);
- `pareto.csv`, `summary.json`, `pareto.png`, `progress.png`: rewritten (atomically) as the run
  goes; all of them can be rebuilt from evaluations.csv (`--resume` of a finished run does);
- `workers.log`: what the evaluations' native code printed, tracebacks of failed episodes.

Durability: a row is one `os.write` of its encoded bytes followed by fsync; a write that fails
(a full disk: ENOSPC) is truncated back to the previous size, so a reader sees the whole row or
none of it. Only then is `recorded` raised in run.json (atomic replace), so the file always
holds at least `recorded` complete rows: rows lost afterwards (a deleted or cut file) are
detected, never silently re-run. A run killed mid-write (kill -9, power loss) can leave a torn
last line (no newline): `recover` reports it, cuts it away and that evaluation runs again. Any
other damage is refused with the file and line.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import json
import math
import os
import signal
import stat
import sys
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    ValidationError,
    ValidationInfo,
    field_validator,
)

from skilang import fileio
from skilang.diagnostics import shortened
from skilang.jsonio import JSONInputError, kind_of, loads_bounded, read_json_bounded
from skilang.model import Limit
from skilang.runtime.learning.evaluation import (
    Evaluation,
    Requirement,
    WorldOutcome,
    required_rate,
)
from skilang.runtime.learning.executor import EXECUTORS
from skilang.runtime.learning.optimizers import BACKENDS, OptimizerError, check_options, resolve
from skilang.runtime.learning.race import Race
from skilang.runtime.learning.space import Params, SearchSpace
from skilang.schema import MAX_COUNT, MAX_EPISODE_S, MAX_SEED, MAX_WORKERS

EVALUATIONS = "evaluations.csv"
SETTINGS = "run.json"
LOCK = "run.lock"
#: Test hook: the writer of the row with this id writes half of it and kills itself (SIGKILL),
#: what a kill -9 or a power cut in mid-write leaves (tests/test_rundir.py).
TORN_ROW_ENV = "SKILANG_TEST_TORN_ROW"
_SETTINGS_MAX_BYTES = 1 << 20
#: Per-world contact-force peaks (N, `world:value;...` like `statuses`; `nan`: no episode ran),
#: after `statuses`. Run directories written before them lack these columns.
FORCE_COLUMNS = ("max_contact_N", "touchdown_N")
#: Why each world that did not succeed failed, after the force columns: a JSON object
#: `{"WORLD": [STEP, MESSAGE]}` (the plan step, empty where none ran, and the message).
REASONS = "reasons"
_REASONS_MAX_BYTES = 1 << 20
#: Columns newer than the rest: a file without some of them was written by an older skilang.
LATER_COLUMNS = ("feasible", *FORCE_COLUMNS, REASONS)


class RunDirectoryError(ValueError):
    """A run directory that cannot be used as it is: busy, damaged, unreadable or unwritable.
    The message names the file (and line) and says what to do."""


OptionValue = StrictBool | StrictInt | StrictFloat | StrictStr


class RunSettings(BaseModel):
    """run.json. The bounds are the learn block's (skilang.schema) and the command line's
    (`--workers`); options are checked by the optimiser's own rules (`check_options`). Older run
    directories (without `executor`, `address`, `recorded`) stay readable; unknown fields are
    refused (a typo would otherwise be ignored)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    # run.json holds it relative to the run directory (a clone or a copy of the tree follows
    # it; older runs hold an absolute path); read_settings gives it as the path found
    # (`task_path`), write_settings stores it relative again
    task_file: Annotated[StrictStr, Field(min_length=1)]
    optimizer: StrictStr
    options: dict[StrictStr, OptionValue]
    seed: Annotated[StrictInt, Field(ge=0, le=MAX_SEED)]
    evaluations: Annotated[StrictInt, Field(ge=1, le=MAX_COUNT)]
    worlds: Annotated[StrictInt, Field(ge=1, le=MAX_COUNT)]
    episode_s: Annotated[float, Field(gt=0.0, le=MAX_EPISODE_S, allow_inf_nan=False, strict=True)]
    workers: Annotated[StrictInt, Field(ge=0, le=MAX_WORKERS)]
    created: StrictStr
    # where evaluations run (`--executor`, `--address`); a resumed run may change them
    executor: StrictStr = "local"
    address: StrictStr | None = None
    # evaluations recorded in evaluations.csv so far (raised after each row is durable), and
    # the episodes they ran (older runs: 0)
    recorded: Annotated[StrictInt, Field(ge=0)] = 0
    spent: Annotated[StrictInt, Field(ge=0)] = 0
    # the learn block's `require success >= X` (a fraction) the run was started with
    require_success: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] | None = None
    # `race N` and `episodes N` the run started with (learn block or command line; older
    # runs: neither): N worlds per evaluation at most, and the run's budget in episodes
    race: Annotated[StrictInt, Field(ge=2, le=MAX_COUNT)] | None = None
    episodes: Annotated[StrictInt, Field(ge=1, le=MAX_COUNT)] | None = None
    # the learn block's limits (`require touchdown <= 30 N`, bounds in SI) the run started
    # with: an episode over one failed (older runs: none recorded)
    limits: list[Limit] = []
    # the task's content hash when the run started (skilang.frontend.task_hash): a task edited
    # since is refused by validate, export and the console's watch (older runs: None)
    task_hash: Annotated[StrictStr, Field(pattern=r"^sha256:[0-9a-f]{64}$")] | None = None
    # where the task file was, absolute, when run.json was last written: followed when the
    # relative path is not (a run directory copied away from its tree; older runs: None)
    task_file_absolute: StrictStr | None = None

    @field_validator("optimizer")
    @classmethod
    def _known_optimizer(cls, name: str) -> str:
        if resolve(name) not in BACKENDS:
            raise ValueError(f"unknown optimiser {name!r} (one of {', '.join(BACKENDS)})")
        return resolve(name)

    @field_validator("options")
    @classmethod
    def _valid_options(cls, options: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        if "optimizer" in info.data:  # else the optimiser's own error is the one reported
            try:
                check_options(info.data["optimizer"], options)
            except OptimizerError as exc:
                raise ValueError(str(exc)) from None
        return options

    @field_validator("executor")
    @classmethod
    def _known_executor(cls, kind: str) -> str:
        if kind not in EXECUTORS:
            raise ValueError(f"unknown executor {kind!r} (one of {', '.join(EXECUTORS)})")
        return kind

    def to_json(self) -> str:
        return self.model_dump_json(indent=2)

    @property
    def first_stage(self) -> int:
        """The worlds an evaluation starts with: a race's first stage, else all `worlds`."""
        return Race.first if self.race is not None else self.worlds

    def episodes_left(self, inflight: int = 0) -> int:
        """Episodes the budget allows beyond the `spent` ones and the first stages of
        `inflight` evaluations (unbounded without an episode budget)."""
        if self.episodes is None:
            return sys.maxsize
        return self.episodes - self.spent - inflight * self.first_stage

    def budget_spent(self, recorded: int) -> bool:
        """Whether `recorded` evaluations (and the `spent` episodes) leave nothing of the
        budget: the evaluations, or an episode budget too small for another first stage."""
        return recorded >= self.evaluations or self.episodes_left() < self.first_stage

    @property
    def requirement(self) -> Requirement | None:
        """The success requirement evaluations are judged by: the rate, and a raced run's N."""
        if self.require_success is None:
            return None
        return Requirement(self.require_success, self.race or 1)


def stored_task_file(task_file: str | Path, run_dir: Path) -> str:
    """`task_file` as run.json stores it: relative to the run directory `run_dir`."""
    return os.path.relpath(Path(task_file).resolve(), Path(run_dir).resolve())


def task_candidates(settings: RunSettings, run_dir: Path) -> list[Path]:
    """Where run.json's task file may be, most likely first: as stored (a relative path is
    relative to the run directory), where it was when run.json was written (for a relative
    one: a run directory copied elsewhere on that machine), then the stored path's trailing
    parts (longest first) under each folder above the run (nearest first): an absolute path
    from the machine that made the run (`/home/a/skilang/tasks/x.sk`) is found in a clone
    elsewhere (`tasks/x.sk` above the run), and so is a relative one after the run moved
    within the tree. The task's content hash (`task_hash`) still says whether a file found so
    is the run's task."""
    stored = Path(settings.task_file)
    run = Path(os.path.abspath(run_dir))
    out = [stored if stored.is_absolute() else run / stored]
    if settings.task_file_absolute is not None and not stored.is_absolute():
        out.append(Path(settings.task_file_absolute))  # the pair one write_settings made
    parts = [p for p in stored.parts if p not in ("/", "..", ".")]
    for k in range(len(parts)):
        tail = Path(*parts[k:])
        out.extend(folder / tail for folder in run.parents)
    return out


def task_path(settings: RunSettings, run_dir: Path) -> Path:
    """run.json's task file, followed as `task_candidates` says: the first that is a file
    (resolved), else the stored path itself (for the caller's "no longer exists")."""
    candidates = task_candidates(settings, run_dir)
    found = next((c for c in candidates if c.is_file()), None)
    return found.resolve() if found is not None else Path(os.path.normpath(candidates[0]))


def settings_error(where: str, exc: ValidationError) -> str:
    """The first problem of a failed validation, as `WHERE: field 'F': what (got V)`."""
    first = exc.errors()[0]
    field = ".".join(str(x) for x in first["loc"]) or "(document)"
    message = str(first["msg"]).removeprefix("Value error, ")
    shown = "" if first["type"] == "missing" else f" (got {_shown(first.get('input'))})"
    return f"{where}: field '{field}': {message}{shown}"


def _shown(value: Any) -> str:
    return shortened(json.dumps(value, default=repr), 60)


class RunLock:
    """The exclusive right to write a run directory: an fcntl lock on `run.lock`, held until
    `release` (or the process's death: the kernel drops it, so a killed run never leaves a
    stale lock). The lock file holds the writer's pid, for the error a second writer gets.
    Take it only once the directory is known to be a run (or to become one): it creates the
    file."""

    def __init__(self, fd: int, path: Path) -> None:
        self._fd: int | None = fd
        self.path = path

    @classmethod
    def acquire(cls, directory: Path) -> RunLock:
        path = Path(directory) / LOCK
        for _ in range(10):
            fd = cls._locked(path, directory)
            # a lock whose file was removed meanwhile (a failed new run cleans up after
            # itself) guards nothing: lock the file that is there now
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(path))
            except OSError:
                same = False
            if same:
                break
            os.close(fd)
        else:
            raise RunDirectoryError(f"{path}: cannot lock: the file keeps being replaced")
        with contextlib.suppress(OSError):  # informative only: a full disk must not stop it
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        return cls(fd, path)

    @staticmethod
    def _locked(path: Path, directory: Path) -> int:
        """`path` opened (created if need be) and locked: its descriptor."""
        try:
            # O_NONBLOCK: a FIFO put there is not waited on (and refused below)
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NONBLOCK, 0o644)
        except OSError as exc:
            raise RunDirectoryError(f"{path}: cannot create the lock: {_reason(exc)}") from exc
        try:
            mode = os.fstat(fd).st_mode
            if not stat.S_ISREG(mode):
                raise RunDirectoryError(f"{path}: not a regular file ({kind_of(mode)})")
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
            os.close(fd)
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise RunDirectoryError(
                f"{directory} is being written by another skilang learn{who}: one learner per "
                "run directory; wait for it to end (or stop it), then --resume"
            ) from None
        except OSError as exc:
            os.close(fd)
            raise RunDirectoryError(f"{path}: cannot lock: {_reason(exc)}") from exc
        except RunDirectoryError:
            os.close(fd)
            raise
        return fd

    def release(self, *, remove: bool = False) -> None:
        """Drops the lock; `remove` also deletes the lock file first (a directory that did not
        become a run keeps no trace of the attempt)."""
        if self._fd is not None:
            if remove:
                with contextlib.suppress(OSError):
                    self.path.unlink()
            os.close(self._fd)  # closing the last descriptor drops the flock
            self._fd = None


def read_json_file(
    file: Path, limit: int, error: type[ValueError], what: str, shown: str | None = None
) -> Any:
    """The JSON document in `file`, read whole (at most `limit` bytes, nested at most
    jsonio.MAX_DEPTH levels: skilang.jsonio.read_json_bounded). Raises `error` with one line
    naming the file (`shown`, else its path) for one that is not a regular file (a FIFO is
    not opened in a way that blocks), cannot be read, is larger (then it is not `what`), is
    not UTF-8, not JSON or nested too deeply."""
    where = shown or str(file)
    try:
        return read_json_bounded(file, max_bytes=limit, what=where)
    except JSONInputError as exc:
        message = str(exc)
        if message.startswith(f"{where}: larger than"):
            message += f": not {what}"
        raise error(message) from None


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


class RunDirectory:
    def __init__(
        self,
        path: Path,
        space: SearchSpace,
        objectives: list[str],
        required: Requirement | float | None = None,
    ) -> None:
        """`required`: the run's success requirement (a fraction, or a raced run's
        `Requirement`: RunSettings.requirement), or None; the `feasible` column is 1 or 0
        against it, empty without one."""
        self.path = Path(path)
        self.space = space
        self.objectives = objectives
        self.required = required
        self.columns = [
            "id",
            *space.names,
            *objectives,
            "success_rate",
            "feasible",
            "successes",
            "worlds",
            "statuses",
            *FORCE_COLUMNS,
            REASONS,
            "sim_s",
            "wall_s",
            "optimizer_s",
            "error",
        ]

    @property
    def evaluations_path(self) -> Path:
        return self.path / EVALUATIONS

    # ---- run.json --------------------------------------------------------------------------
    @staticmethod
    def read_settings(path: Path) -> RunSettings:
        """run.json of the run in `path`, validated (RunDirectoryError naming file and field)."""
        file = Path(path) / SETTINGS
        if not file.exists():
            raise RunDirectoryError(f"{path}: not a learning run directory (no {SETTINGS})")
        document = read_json_file(file, _SETTINGS_MAX_BYTES, RunDirectoryError, "a run's settings")
        if not isinstance(document, dict):
            raise RunDirectoryError(f"{file}: not a JSON object")
        try:
            settings = RunSettings.model_validate(document)
        except ValidationError as exc:
            raise RunDirectoryError(settings_error(str(file), exc)) from exc
        # in memory the task file is a path from here: run.json's, followed (`task_path`)
        settings.task_file = str(task_path(settings, Path(path)))
        return settings

    def write_settings(self, settings: RunSettings) -> None:
        """run.json, durably and atomically (OSError on failure; the old file is kept), its
        task file relative to the run directory (`stored_task_file`) and, as a fallback,
        absolute."""
        self.path.mkdir(parents=True, exist_ok=True)
        task = Path(settings.task_file).resolve()
        stored = settings.model_copy(
            update={"task_file": stored_task_file(task, self.path), "task_file_absolute": str(task)}
        )
        fileio.atomic_write(self.path / SETTINGS, (stored.to_json() + "\n").encode(), durable=True)

    # ---- evaluations.csv: writing ------------------------------------------------------------
    def _encode(self, rows: list[list[Any]]) -> bytes:
        buffer = io.StringIO()
        csv.writer(buffer).writerows(rows)
        return buffer.getvalue().encode("utf-8")

    def row(self, ev: Evaluation, optimizer_s: float) -> list[Any]:
        return [
            ev.id,
            *(_one_line(ev.params[n]) for n in self.space.names),
            *(repr(ev.objectives.get(o, float("nan"))) for o in self.objectives),
            f"{ev.success_rate:.6g}",
            "" if self.required is None else int(ev.feasible(self.required)),
            ev.successes,
            len(ev.worlds),
            ";".join(f"{o.index}:{_one_line(o.status)}" for o in ev.worlds),
            *(";".join(f"{o.index}:{getattr(o, c):.6g}" for o in ev.worlds) for c in FORCE_COLUMNS),
            _reasons(ev),
            f"{ev.sim_s:.3f}",
            f"{ev.wall_s:.3f}",
            f"{optimizer_s:.4f}",
            _one_line(ev.error),
        ]

    def append(self, ev: Evaluation, optimizer_s: float) -> None:
        """One completed evaluation, all or nothing: one write of the row's bytes (with the
        header if the file is empty), then fsync. On failure (ENOSPC, EIO) the file is cut
        back to its previous size and RunDirectoryError raised: nothing half-written stays."""
        path = self.evaluations_path
        data = self._encode([self.row(ev, optimizer_s)])
        try:
            fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise RunDirectoryError(f"{path}: cannot open: {_reason(exc)}") from exc
        try:
            size = os.fstat(fd).st_size
            if size == 0:
                data = self._encode([self.columns]) + data
            elif os.pread(fd, 1, size - 1) != b"\n":  # recover() was not run first
                raise RunDirectoryError(f"{path}: ends in a torn row: resume the run to repair")
            if os.environ.get(TORN_ROW_ENV) == str(ev.id):
                os.write(fd, data[: len(data) // 2])
                os.fsync(fd)
                os.kill(os.getpid(), signal.SIGKILL)
            try:
                fileio.write_all(fd, data)
                os.fsync(fd)
            except OSError as exc:
                with contextlib.suppress(OSError):  # a full disk still lets a file shrink
                    os.ftruncate(fd, size)
                    os.fsync(fd)
                raise RunDirectoryError(
                    f"{path}: evaluation {ev.id} not recorded: {_reason(exc)}"
                ) from exc
        finally:
            os.close(fd)

    # ---- evaluations.csv: reading ------------------------------------------------------------
    def read(self) -> list[tuple[Evaluation, float]]:
        """Completed evaluations (and each one's optimiser seconds), in file order; a torn last
        line is left out (and left in the file: see `recover`). RunDirectoryError on damage.
        A file of an older skilang, without some of the LATER_COLUMNS, is read as far as it
        goes: its worlds' force peaks unknown (NaN), their reasons not recorded, `feasible`
        taken from the success rate; only continuing it is refused (`inspect`)."""
        return self._scan(older_readable=True)[0]

    def recover(self) -> tuple[list[tuple[Evaluation, float]], str | None]:
        """As `read`, and cuts a torn last line away (the writer must hold the lock); returns
        the evaluations and a warning saying what was cut, or None."""
        rows, torn = self.inspect()
        return rows, self.repair(torn, len(rows))

    def inspect(self) -> tuple[list[tuple[Evaluation, float]], tuple[int, int] | None]:
        """As `read`, changing nothing: the evaluations, and where a torn last line is to be
        cut (`repair`): (the size to cut back to, its line number), or None. A resume that is
        refused after this leaves the file byte for byte as it was (docs/learning.md)."""
        rows, keep, line = self._scan()
        return rows, None if keep is None else (keep, line)

    def repair(self, torn: tuple[int, int] | None, complete: int) -> str | None:
        """Cuts the torn last line `inspect` found (None: nothing to do) away, the writer
        holding the lock; returns the warning saying what was cut (`complete`: the rows
        before it)."""
        if torn is None:
            return None
        keep, line = torn
        path = self.evaluations_path
        try:
            with path.open("r+b") as f:
                f.truncate(keep)
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            raise RunDirectoryError(
                f"{path}: cannot cut the torn last row: {_reason(exc)}"
            ) from exc
        what = "the header" if line == 1 else f"evaluation {complete}"
        return (
            f"{path}:{line}: the last row was torn (the run stopped while writing it): "
            f"removed; {what} is written again"
        )

    def _scan(
        self, *, older_readable: bool = False
    ) -> tuple[list[tuple[Evaluation, float]], int | None, int]:
        """(evaluations, the size to cut a torn last line back to or None, its line number).
        `older_readable`: a file without some of the LATER_COLUMNS (an older skilang's) is
        read, those columns taken as unknown; otherwise it is refused."""
        path = self.evaluations_path
        if not path.exists():
            return [], None, 0
        if not path.is_file():
            raise RunDirectoryError(f"{path}: not a regular file")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise RunDirectoryError(f"{path}: cannot read: {_reason(exc)}") from exc
        complete = data.rfind(b"\n") + 1  # every row ends with a newline; a torn one does not
        lines = data[:complete].split(b"\n")[:-1]
        cut, line = (complete, len(lines) + 1) if complete < len(data) else (None, 0)
        if not lines:
            return [], cut, line
        header = self._fields(lines[0], 1)
        missing = [c for c in self.columns if c not in header]
        older = header == [c for c in self.columns if c in header]
        unknown: dict[str, str] = {}
        if missing and older and set(missing) <= set(LATER_COLUMNS):
            if not older_readable:
                raise RunDirectoryError(
                    f"{path}:1: not this run's columns: written by an older skilang, before "
                    f"the columns {', '.join(missing)}; this version cannot continue it: "
                    "start a new run (skilang pareto, validate and the console still read it)"
                )
            unknown = dict.fromkeys(missing, "")
        elif header != self.columns:
            raise RunDirectoryError(
                f"{path}:1: not this run's columns (the task's parameters or objectives changed?)"
                f": expected {','.join(self.columns)}; found {','.join(header)}"
            )
        out: list[tuple[Evaluation, float]] = []
        seen: dict[int, int] = {}
        for number, raw in enumerate(lines[1:], start=2):
            fields = self._fields(raw, number)
            if len(fields) != len(header):
                raise RunDirectoryError(
                    f"{path}:{number}: a damaged row ({len(fields)} fields, expected "
                    f"{len(header)}): repair or remove it, then --resume"
                )
            rec = unknown | dict(zip(header, fields, strict=True))
            ev, optimizer_s = self._evaluation(rec, number, set(unknown))
            if ev.id in seen:
                raise RunDirectoryError(
                    f"{path}:{number}: id {ev.id} repeats line {seen[ev.id]}: remove one of them"
                )
            seen[ev.id] = number
            out.append((ev, optimizer_s))
        return out, cut, line

    def _fields(self, raw: bytes, number: int) -> list[str]:
        path = self.evaluations_path
        try:
            text = raw.decode("utf-8").removesuffix("\r")
            return next(csv.reader([text], strict=True), [])
        except UnicodeDecodeError as exc:
            raise RunDirectoryError(f"{path}:{number}: not UTF-8 text ({exc.reason})") from exc
        except csv.Error as exc:
            raise RunDirectoryError(f"{path}:{number}: not a CSV row ({exc})") from exc

    def _evaluation(
        self, rec: dict[str, str], number: int, unknown: Collection[str] = ()
    ) -> tuple[Evaluation, float]:
        """Row `number` (`rec`: column -> text); the columns in `unknown` were not recorded
        (an older skilang's file): their defaults kept, their checks skipped."""
        where = f"{self.evaluations_path}:{number}"

        def bad(column: str, what: str) -> RunDirectoryError:
            return RunDirectoryError(f"{where}: {column} {rec[column]!r}: {what}")

        def number_of(column: str, *, finite: bool = True, low: float | None = None) -> float:
            try:
                x = float(rec[column])
            except ValueError:
                raise bad(column, "not a number") from None
            if finite and not math.isfinite(x):
                raise bad(column, "not a finite number")
            if low is not None and x < low:
                raise bad(column, f"below {low:g}")
            return x

        def integer(column: str) -> int:
            text = rec[column].strip()
            if not (text.isascii() and text.isdigit()):
                raise bad(column, "not a non-negative integer")
            return int(text)

        eid = integer("id")
        params: Params = {}
        for p in self.space.parameters:
            if p.type == "choice":
                if rec[p.name] not in p.choices:
                    raise bad(p.name, f"not one of the choices {', '.join(map(str, p.choices))}")
                params[p.name] = rec[p.name]
                continue
            assert p.low is not None and p.high is not None
            x = number_of(p.name)
            if not p.low <= x <= p.high:
                raise bad(p.name, f"outside the parameter's range [{p.low:g}, {p.high:g}]")
            if p.type == "int":
                if x != int(x):
                    raise bad(p.name, "not an integer")
                params[p.name] = int(x)
            else:
                params[p.name] = x
        objectives = {o: number_of(o, finite=False) for o in self.objectives}
        success_rate = number_of("success_rate", low=0.0)
        successes, worlds = integer("successes"), integer("worlds")
        outcomes = []
        for item in (s for s in rec["statuses"].split(";") if s):
            index, sep, status = item.partition(":")
            try:
                i = int(index)
            except ValueError:
                i, sep = 0, ""
            if not sep or not status:
                raise bad("statuses", "not world:status;... pairs")
            outcomes.append(WorldOutcome(i, status, status == "success", {}, 0.0))
        if len(outcomes) != worlds:
            raise bad("statuses", f"{len(outcomes)} worlds, but the row says {worlds}")
        for column in (c for c in FORCE_COLUMNS if c not in unknown):
            forces = self._forces(rec[column], [o.index for o in outcomes])
            if forces is None:
                raise bad(
                    column, "not world:force;... pairs (N >= 0 or nan) of the statuses' worlds"
                )
            for o, force in zip(outcomes, forces, strict=True):
                setattr(o, column, force)
        if REASONS not in unknown:
            self._read_reasons(rec[REASONS], outcomes, bad)
        if sum(o.success for o in outcomes) != successes or success_rate > 1.0:
            raise bad("successes", "does not match the statuses")
        feasible = rec["feasible"].strip()
        if "feasible" in unknown:
            pass  # Evaluation.feasible judges the success rate
        elif feasible not in ("", "0", "1") or (feasible == "") != (self.required is None):
            expected = "empty (the run has no requirement)" if self.required is None else "1 or 0"
            raise bad("feasible", f"expected {expected}")
        ev = Evaluation(
            id=eid,
            params=params,
            objectives=objectives,
            worlds=outcomes,
            wall_s=number_of("wall_s", low=0.0),
            sim_s=number_of("sim_s", low=0.0),
            error=rec["error"],
        )
        if feasible and int(feasible) != ev.feasible(self.required):
            raise bad(
                "feasible",
                "does not match the success rate and the requirement "
                f"{required_rate(self.required):g}",
            )
        return ev, number_of("optimizer_s", low=0.0)

    def _read_reasons(
        self,
        text: str,
        outcomes: list[WorldOutcome],
        bad: Callable[[str, str], RunDirectoryError],
    ) -> None:
        """The `reasons` column into the outcomes of the worlds that did not succeed."""
        try:
            document = loads_bounded(
                text, max_bytes=_REASONS_MAX_BYTES, what=str(self.evaluations_path)
            )
        except JSONInputError as exc:
            raise bad(REASONS, f"not JSON: {exc}") from None
        by_index = {str(o.index): o for o in outcomes if not o.success}
        if not isinstance(document, dict) or not set(document) <= set(by_index):
            raise bad(REASONS, "not an object keyed by the failed worlds of the statuses")
        for index, entry in document.items():
            if not (
                isinstance(entry, list)
                and len(entry) == 2
                and all(isinstance(x, str) for x in entry)
            ):
                raise bad(REASONS, f"world {index}: not [step, message]")
            outcome = by_index[index]
            outcome.failed_step, outcome.message = entry

    @staticmethod
    def _forces(text: str, indices: list[int]) -> list[float] | None:
        """The values of `world:force;...` for exactly the worlds `indices`, in order (each a
        number >= 0 or nan), or None."""
        items = [s for s in text.split(";") if s]
        if len(items) != len(indices):
            return None
        out: list[float] = []
        for item, expected in zip(items, indices, strict=True):
            index, _, value = item.partition(":")
            try:
                i, x = int(index), float(value)
            except ValueError:
                return None
            if i != expected or not (math.isnan(x) or 0.0 <= x < math.inf):
                return None
            out.append(x)
        return out


def _reasons(ev: Evaluation) -> str:
    """The `reasons` field of `ev`: the failed worlds' steps and messages, one line of JSON."""
    reasons = {
        str(o.index): [o.failed_step, o.message]
        for o in ev.worlds
        if not o.success and (o.failed_step or o.message)
    }
    return json.dumps(reasons, ensure_ascii=False, separators=(",", ":"))


def _one_line(value: Any) -> Any:
    """Text fields without line breaks or NULs: a row is exactly one line of the file."""
    if not isinstance(value, str):
        return value
    return value.replace("\r", " ").replace("\n", " ").replace("\x00", " ")
