"""The learning loop: ask the optimiser, evaluate in parallel, record, tell, until the budget.

Deterministic: with K evaluations in flight (K = the executor's workers), results are told
to the optimiser and recorded in id order, and the suggestion for id i is asked once exactly
the results of ids < i - K + 1 have been told (for HyperMapper, whose batches wait for all
their results: once its previous batch is told). Which worker finishes first changes when
things happen, never what: the same seed gives the same evaluations.csv (timing columns
aside) for every back end and any number of workers. The cost: a finished evaluation waits
for the older ones still running before its worker gets the next suggestion (docs/learning.md).

Each evaluation is appended to evaluations.csv (durably) before it is told, and the front and
summary are rewritten. One learner per directory (run.lock). `--resume` reads the directory's
settings and evaluations (a torn last row is cut away and run again; other damage is
refused), feeds them in id order to a fresh optimiser (`observe`) and continues at the next
id: the file's ids are 0..n-1, so the optimiser's initial-design index and the next id agree
and nothing completed is lost or repeated.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import ValidationError

from skilang.compiler import OUTPUT_FILES, CompileResult, compile_file, write_outputs
from skilang.fileio import error_text
from skilang.frontend import task_hash
from skilang.model import raced_budget, raced_over
from skilang.plugins import PluginError
from skilang.runtime.learning.evaluation import (
    Evaluation,
    Problem,
    Request,
    WorldOutcome,
    combine,
)
from skilang.runtime.learning.executor import Executor, make_executor
from skilang.runtime.learning.hopeless import hopeless
from skilang.runtime.learning.optimizers import make_optimizer, resolve
from skilang.runtime.learning.optimizers.base import Optimizer, Suggestion
from skilang.runtime.learning.plots import write_plots
from skilang.runtime.learning.race import Race
from skilang.runtime.learning.records import (
    EVALUATIONS,
    LOCK,
    SETTINGS,
    RunDirectory,
    RunDirectoryError,
    RunLock,
    RunSettings,
    settings_error,
)
from skilang.runtime.learning.space import SearchSpace
from skilang.runtime.learning.summary import (
    Front,
    best_values,
    front_of,
    hypervolume_curve,
    losses_of,
    summary_dict,
    write_front,
    write_summary,
)
from skilang.runtime.runner import RunError, check_runnable
from skilang.scenario import Scenario
from skilang.schema import OPTIMIZERS, ArgSpec


class LearnError(Exception):
    """A run that cannot start or continue (bad task, bad resume directory)."""


class HopelessRun(LearnError):
    """The run stopped before its budget because it cannot succeed (runtime/learning/
    hopeless.py); `result` holds what it recorded (its summary says why it stopped)."""

    def __init__(self, message: str, result: LearnResult) -> None:
        super().__init__(message)
        self.result = result


@dataclass
class Progress:
    """What a progress display shows after each evaluation."""

    #: what is done of the budget, counted in `unit` ("evaluations", or "episodes" for a run
    #: with an episode budget)
    done: int
    budget: int
    best: dict[str, float]
    front_size: int
    elapsed_s: float
    eta_s: float | None
    last: Evaluation | None = None
    #: evaluations that met the success requirement so far (None: the run has none)
    feasible: int | None = None
    unit: str = "evaluations"


@dataclass
class LearnResult:
    path: Path
    evaluations: list[Evaluation]
    summary: dict[str, Any]
    timing: dict[str, float] = field(default_factory=dict)


def _compile(task_file: str) -> CompileResult:
    compiled = compile_file(task_file)
    if not compiled.ok or compiled.scenario is None or compiled.task is None:
        from skilang.diagnostics import render_text

        errors = [render_text(d, compiled.sources) for d in compiled.diagnostics]
        raise LearnError("the task does not compile:\n" + "\n".join(errors))
    if not compiled.scenario.parameters:
        raise LearnError("the plan has no learnable parameters: nothing to learn")
    if not compiled.scenario.objectives:
        raise LearnError("the task's learn block declares no objective")
    assert compiled.tree is not None
    try:
        check_runnable(compiled.task, compiled.tree)  # before the run directory is touched
    except RunError as exc:
        raise LearnError(str(exc)) from exc
    return compiled


def default_run_dir(task_name: str) -> Path:
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{task_name}-{stamp}"


@dataclass
class _Attempt:
    """What a run that is starting has made so far: a new run's folders and files are removed
    again when it stops before its run.json is written (then it never became a run)."""

    path: Path
    new: bool
    #: folders this call created, deepest first
    folders: list[Path] = field(default_factory=list)
    #: names in the folder before this call (never removed)
    before: frozenset[str] = frozenset()
    #: run.json written: the folder is a run from here on
    accepted: bool = False

    def clean_up(self) -> None:
        """A new run that did not start leaves nothing behind: the files it wrote (the
        compiled artefacts, workers.log, the lock), its empty optimizer/ and the folders it
        created. What was there before is kept."""
        if not self.new or self.accepted:
            return
        for name in (*OUTPUT_FILES, "workers.log"):
            if name not in self.before:
                with contextlib.suppress(OSError):
                    (self.path / name).unlink()
        for folder in ([] if "optimizer" in self.before else [self.path / "optimizer"]) + [
            *self.folders
        ]:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only an empty one


def _listing(path: Path) -> frozenset[str]:
    try:
        return frozenset(os.listdir(path))
    except OSError:
        return frozenset()


def _missing_folders(path: Path) -> list[Path]:
    """The folders of `path` (itself included) that do not exist yet, deepest first."""
    missing: list[Path] = []
    for folder in (path, *path.parents):
        if folder.exists():
            break
        missing.append(folder)
    return missing


def _holds_run(path: Path) -> bool:
    return (path / EVALUATIONS).exists() or (path / SETTINGS).exists()


def accepted_options(name: str) -> dict[str, ArgSpec]:
    """The options back end `name` (or `default`) takes, by key: its own, as
    skilang.schema.OPTIMIZERS declares them (each back end's one declaration, which the
    compiler checks a learn block against too), and the `initial_samples` of the prior design
    every back end shares. LearnError for an unknown back end."""
    try:
        return {**OPTIMIZERS["default"].args, **OPTIMIZERS[resolve(name)].args}
    except PluginError as exc:  # installed, but it cannot be loaded: the message names it
        raise LearnError(str(exc)) from None
    except KeyError:
        known = ", ".join(n for n in OPTIMIZERS if n != "default")
        raise LearnError(f"unknown optimiser '{name}' (one of {known})") from None


def run_options(
    name: str, block: dict[str, Any], given: dict[str, Any] | None, overridden: bool
) -> dict[str, Any]:
    """The options a new run of back end `name` stores: the learn block's (`block`, those the
    back end takes: an option of the block's own optimiser means nothing to another that
    `--optimizer` picked instead, and is dropped with a warning) with the command line's
    (`given`) over them. Raises LearnError for a given option the back end does not take,
    listing the ones it does (`accepted_options`)."""
    accepted = accepted_options(name)
    listed = ", ".join(sorted(accepted)) or "none"
    for key in given or {}:
        if key not in accepted:
            raise LearnError(
                f"--options {key}: not an option of the {name} optimiser (its options: {listed})"
            )
    dropped = sorted(set(block) - set(accepted))
    if dropped and overridden:
        print(
            f"warning: the learn block's option{'s' if len(dropped) > 1 else ''} "
            f"{', '.join(dropped)} of its own optimiser: not used by {name} (--optimizer)",
            file=sys.stderr,
        )
    return {**{k: v for k, v in block.items() if k in accepted}, **(given or {})}


def learn(
    task_file: str | None = None,
    *,
    out: Path | None = None,
    resume: Path | None = None,
    evaluations: int | None = None,
    worlds: int | None = None,
    race: int | Literal["off"] | None = None,
    episodes: int | None = None,
    workers: int | None = None,
    seed: int | None = None,
    optimizer: str | None = None,
    episode_s: float | None = None,
    options: dict[str, Any] | None = None,
    executor: str | None = None,
    address: str | None = None,
    on_progress: Callable[[Progress], None] | None = None,
    plots_every: int = 25,
) -> LearnResult:
    """Runs (or resumes) a learning run; returns its directory, evaluations and summary.

    Values not given come from the task's learn block (a resumed run: from its run.json;
    `evaluations` and `episodes` may raise a resumed run's budget). `race` N races every
    evaluation over up to N worlds (runtime/learning/race.py; "off": none; unset: the
    learn block's, by default skilang.model.DEFAULT_RACE under a success requirement);
    `episodes` is a budget in episodes: the run stops at whichever of it and `evaluations`
    comes first. A raced run without one gets `evaluations` evaluations' worth
    (skilang.model.raced_budget). `options`
    override the optimiser's; each must be one the back end takes. `executor` "local"
    (default) or "ray" with the cluster's `address` (runtime/learning/executor.py); a resumed
    run keeps its own unless told otherwise.

    Nothing is written before the input is accepted: a resumed folder must hold a readable
    run.json before its lock is taken, and a new run that stops before its run.json is
    written (a task that does not run, a full disk) removes what it had made."""
    lock: RunLock | None = None
    attempt: _Attempt | None = None
    try:
        if resume is not None:
            if optimizer is not None or options:
                raise LearnError(
                    "--resume continues the run with the optimiser and options its run.json "
                    "records: drop --optimizer and --options"
                )
            run_path = Path(resume)
            if not run_path.is_dir():
                raise LearnError(f"{run_path}: not a learning run directory (no such directory)")
            RunDirectory.read_settings(run_path)  # a folder that is no run gets no lock file
            lock = RunLock.acquire(run_path)
            settings = RunDirectory.read_settings(run_path)  # again: it must not move under us
            attempt = _Attempt(run_path, new=False)
            if race is not None and (None if race == "off" else race) != settings.race:
                raise LearnError(
                    f"--resume continues the run as it was raced ({settings.race or 'not raced'}"
                    "): drop --race"
                )
            if evaluations is not None:
                # raced without --episodes: E evaluations' worth of episodes, as a new run
                settings.evaluations, worth = raced_budget(
                    evaluations, settings.worlds, settings.race, episodes
                )
                if worth is not None:
                    settings.episodes = worth
            elif episodes is not None:
                settings.episodes = episodes
            if executor is not None and executor != settings.executor:
                settings.executor, settings.address = executor, None
            if address is not None:
                settings.address = address
            compiled = _compile(settings.task_file)
        else:
            if task_file is None:
                raise LearnError("a task file is required")
            compiled = _compile(task_file)
            assert compiled.scenario is not None
            spec = compiled.scenario
            budget = spec.budget
            name = resolve(optimizer or spec.optimizer.name)
            overridden = optimizer is not None and name != resolve(spec.optimizer.name)
            chosen = run_options(name, dict(spec.optimizer.options), options, overridden)
            chosen_worlds = budget.worlds if worlds is None else worlds
            raced = raced_over(
                budget.race if race is None else race,
                getattr(spec, "require_success", None),
                chosen_worlds,
            )
            runs_for, episode_budget = raced_budget(
                budget.evaluations if evaluations is None else evaluations,
                chosen_worlds,
                raced,
                budget.episodes if episodes is None else episodes,
            )
            try:
                settings = RunSettings(
                    task_file=str(Path(task_file).resolve()),
                    optimizer=name,
                    options=chosen,
                    seed=budget.seed if seed is None else seed,
                    evaluations=runs_for,
                    worlds=chosen_worlds,
                    episode_s=budget.episode_s if episode_s is None else episode_s,
                    workers=workers or 0,  # 0 until the executor says how many it runs
                    created=datetime.now(UTC).isoformat(timespec="seconds"),
                    executor=executor or "local",
                    address=address,
                    require_success=getattr(spec, "require_success", None),
                    race=raced,
                    episodes=episode_budget,
                    limits=list(spec.limits),
                    task_hash=task_hash(compiled.check),
                )
            except ValidationError as exc:
                raise LearnError(settings_error("the run's settings", exc)) from exc
            _check_race(settings)
            run_path = Path(out) if out is not None else default_run_dir(spec.task_name)
            if _holds_run(run_path):  # a run: its lock may be taken, to say that it is busy
                lock = RunLock.acquire(run_path)
                raise LearnError(f"{run_path} already holds a run: use --resume {run_path}")
            attempt = _Attempt(
                run_path, new=True, folders=_missing_folders(run_path), before=_listing(run_path)
            )
            try:
                run_path.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise LearnError(
                    f"{run_path}: cannot create the run directory: {exc.strerror or exc}"
                ) from exc
            lock = RunLock.acquire(run_path)
            if _holds_run(run_path):  # a learner that started there meanwhile
                attempt.before = _listing(run_path)
                raise LearnError(f"{run_path} already holds a run: use --resume {run_path}")
        return _start(
            compiled, settings, attempt, resume is not None, workers, on_progress, plots_every
        )
    except (RunDirectoryError, ValidationError) as exc:
        message = exc if isinstance(exc, RunDirectoryError) else settings_error(SETTINGS, exc)
        raise LearnError(str(message)) from exc
    finally:
        # a new run that did not become one leaves nothing behind (its lock file included)
        undone = attempt if attempt is not None and attempt.new and not attempt.accepted else None
        if lock is not None:
            lock.release(remove=undone is not None and LOCK not in undone.before)
        if undone is not None:
            undone.clean_up()


def _chunks(first: int, count: int, parts: int) -> list[tuple[int, int]]:
    """Worlds `first` .. `first + count - 1` as at most `parts` contiguous (first, count)
    runs of nearly equal length, in order."""
    k = max(1, min(parts, count))
    sizes = [count // k + (i < count % k) for i in range(k)]
    starts = [first + sum(sizes[:i]) for i in range(k)]
    return list(zip(starts, sizes, strict=True))


def _check_race(settings: RunSettings) -> None:
    """A race needs a success requirement to decide and more worlds than `worlds`."""
    if settings.race is None:
        return
    if settings.require_success is None:
        raise LearnError(
            f"--race {settings.race}: a race decides a success requirement, and the task has "
            "none (`require success >= 90 %` in its learn block)"
        )
    if settings.race <= settings.worlds:
        raise LearnError(
            f"--race {settings.race}: must be above the worlds per evaluation "
            f"({settings.worlds}): a race starts with one world and adds that many at a time"
        )


def _start(
    compiled: CompileResult,
    settings: RunSettings,
    attempt: _Attempt,
    resumed: bool,
    workers: int | None,
    on_progress: Callable[[Progress], None] | None,
    plots_every: int,
) -> LearnResult:
    """The run in `attempt.path` (locked by the caller) from its settings and records. Every
    check comes before the first write: a refused resume leaves the directory byte for byte
    as it was (a torn last row is cut only once the run goes ahead)."""
    assert compiled.scenario is not None and compiled.task is not None
    assert compiled.tree is not None
    run_path = attempt.path
    scenario: Scenario = compiled.scenario
    space = SearchSpace(scenario.parameters)
    names = [o.name for o in scenario.objectives]
    run = RunDirectory(run_path, space, names, settings.requirement)
    problem = Problem(
        task=compiled.task,
        tree=compiled.tree,
        scenario=scenario,
        seed=settings.seed,
        worlds=settings.worlds,
        horizon_s=settings.episode_s,
        max_worlds=settings.race,
    )
    previous, torn = run.inspect()
    if len(previous) < settings.recorded:
        where = run.evaluations_path
        found = f"holds {len(previous)}" if where.exists() else "is missing"
        raise LearnError(
            f"{where} {found}, but {run_path / SETTINGS} records {settings.recorded} "
            "evaluations: rows were lost; restore the file (or set 'recorded' in run.json to "
            f"{len(previous)} to continue without them)"
        )
    previous.sort(key=lambda item: item[0].id)  # older runs recorded in completion order
    # a resumed run keeps its pool size unless told otherwise; Ray sizes itself to its cluster
    keep = settings.workers if resumed and settings.executor == "local" else None
    try:
        pool = make_executor(
            problem, workers or keep, run_path / "workers.log", settings.executor, settings.address
        )
    except (RuntimeError, ValueError) as exc:  # Ray missing or unreachable, unknown kind
        raise LearnError(str(exc)) from exc
    opt: Optimizer | None = None
    try:
        settings.workers = pool.workers
        try:
            opt = make_optimizer(
                settings.optimizer,
                settings.options,
                space,
                len(names),
                settings.seed,
                budget=settings.evaluations,
                workers=settings.workers,
                workdir=run_path / "optimizer",
            )
        except (ValueError, TypeError, RuntimeError, OSError) as exc:
            prefix = f"{run_path / SETTINGS}: " if resumed else ""
            raise LearnError(
                f"{prefix}the {settings.optimizer} optimiser cannot start: {exc}"
            ) from exc
        # accepted: from here on the directory changes
        warning = run.repair(torn, len(previous))
        if warning is not None:
            print(f"warning: {warning}", file=sys.stderr)
        settings.recorded = len(previous)
        settings.spent = sum(len(ev.worlds) for ev, _ in previous)
        try:
            if not resumed:
                write_outputs(compiled, run_path)
            run.write_settings(settings)
        except OSError as exc:
            raise LearnError(
                f"cannot write the run's files: {error_text(exc)}"
                + ("" if resumed else f" (nothing kept in {run_path})")
            ) from exc
        attempt.accepted = True
    except BaseException:
        if opt is not None:
            opt.close()
        pool.shutdown()
        raise
    return _Loop(run, problem, opt, pool, settings, previous, on_progress, plots_every).run()


class _Loop:
    def __init__(
        self,
        run: RunDirectory,
        problem: Problem,
        optimizer: Optimizer,
        executor: Executor,
        settings: RunSettings,
        previous: list[tuple[Evaluation, float]],
        on_progress: Callable[[Progress], None] | None,
        plots_every: int,
    ) -> None:
        self.run_dir, self.problem, self.opt, self.settings = run, problem, optimizer, settings
        self.executor = executor
        self.objectives = problem.scenario.objectives
        self.on_progress = on_progress
        self.plots_every = max(1, plots_every)
        self.evaluations = [ev for ev, _ in previous]
        self.optimizer_s = sum(t for _, t in previous)
        self.started = time.perf_counter()
        self.resumed = len(self.evaluations)
        self.next_id = max((ev.id for ev in self.evaluations), default=-1) + 1
        self._warned: set[str] = set()
        #: why the run stopped before its budget (runtime/learning/hopeless.py), else None
        self.stopped: str | None = None
        required = settings.require_success
        self.race = (
            None
            if settings.race is None or required is None
            else Race(required, settings.race, settings.worlds)
        )
        self.resumed_episodes = settings.spent  # episodes recorded before this session
        with self._optimizer_step("observe"):
            for ev in self.evaluations:  # the optimiser learns what was done before, in id order
                self.opt.observe(ev.params, self._losses(ev), self._violation(ev))

    def _losses(self, ev: Evaluation) -> list[float] | None:
        return None if ev.error else losses_of(ev, self.objectives)

    def _violation(self, ev: Evaluation) -> float | None:
        """How far `ev` falls short of the success requirement (<= 0: met; None: none)."""
        return ev.violation(self.settings.require_success)

    def _front(self) -> Front:
        return front_of(self.evaluations, self.objectives, required=self.settings.requirement)

    @contextlib.contextmanager
    def _optimizer_step(self, what: str) -> Iterator[None]:
        """An optimiser that fails stops the run with its reason (what is recorded stays)."""
        try:
            yield
        except LearnError:
            raise
        except Exception as exc:
            raise LearnError(
                f"the {self.opt.name} optimiser failed ({what}): {type(exc).__name__}: {exc}; "
                f"the recorded evaluations are kept: --resume {self.run_dir.path}"
            ) from exc

    def run(self) -> LearnResult:
        """Evaluations until the budget, deterministically (see the module's docstring):
        at most K = the executor's workers in flight; the oldest is always the next told. A
        raced evaluation gets its next stage when it is the oldest, so that what its race
        reads (its worlds, the evaluations before it) is the same whoever finished first."""
        budget = self.settings.evaluations
        window = max(1, self.executor.workers)
        first = None if self.race is None else self.race.first  # worlds of a first stage
        inflight: dict[int, tuple[Future[Evaluation], Suggestion, float]] = {}
        sim_wall = 0.0
        try:
            # a run whose first evaluations cannot succeed stops (a resumed one at once)
            while len(self.evaluations) < budget and not self._hopeless():
                while (
                    len(inflight) < window
                    and len(self.evaluations) + len(inflight) < budget
                    and self.settings.episodes_left(len(inflight)) >= self.settings.first_stage
                ):
                    t0 = time.perf_counter()
                    with self._optimizer_step("ask"):
                        suggestions = self.opt.ask(1)
                    asked = time.perf_counter() - t0
                    self.optimizer_s += asked
                    if not suggestions:  # it waits for results (HyperMapper's batches)
                        break
                    request = Request(self.next_id, suggestions[0].params, count=first)
                    inflight[request.id] = (self.executor.submit(request), suggestions[0], asked)
                    self.next_id += 1
                if not inflight:
                    if self.settings.episodes_left(0) < self.settings.first_stage:
                        break  # the episode budget is spent
                    raise LearnError(f"the {self.opt.name} optimiser suggested nothing")
                eid = min(inflight)
                future, suggestion, asked = inflight.pop(eid)
                ev = self._raced(self._result(future, eid, suggestion), suggestion, len(inflight))
                sim_wall += ev.wall_s
                t0 = time.perf_counter()
                failed: Exception | None = None
                try:
                    self.opt.tell(
                        suggestion.key, suggestion.params, self._losses(ev), self._violation(ev)
                    )
                except Exception as exc:  # recorded first: the evaluation is not lost
                    failed = exc
                told = time.perf_counter() - t0
                self.optimizer_s += told
                self._record(ev, asked + told)
                if failed is not None:
                    with self._optimizer_step("tell"):
                        raise failed
                self._report(ev)
        finally:
            self.executor.shutdown()
            self.opt.close()
        result = self._finish(sim_wall)
        if self.stopped is not None:
            raise HopelessRun(
                f"{self.stopped}; the run stopped after {len(self.evaluations)} evaluations "
                f"(its summary records why): {self.run_dir.path}",
                result,
            )
        return result

    def _hopeless(self) -> bool:
        """Whether the recorded evaluations say the run cannot succeed (the reason kept)."""
        self.stopped = hopeless(self.evaluations, self.problem.tree)
        return self.stopped is not None

    def _raced(self, ev: Evaluation, suggestion: Suggestion, inflight: int) -> Evaluation:
        """`ev` with the further stages of its race (runtime/learning/race.py), as many as
        it earns and the episode budget allows; `ev` itself when the run is not raced."""
        if self.race is None:
            return ev
        front = self._front()
        losses = np.array([losses_of(e, self.objectives) for e in front.evaluations])
        while not ev.error:
            more = min(
                self.race.more(ev, self._losses(ev), losses.reshape(-1, len(self.objectives))),
                self.settings.episodes_left(inflight) - len(ev.worlds),
            )
            if more <= 0:
                break
            # the stage's worlds split over the workers: the loop waits for it, and a stage on
            # one worker would leave the others idle (each world's outcome is its own: the
            # split changes nothing but the wall time)
            parts = [
                self.executor.submit(Request(ev.id, suggestion.params, first=a, count=n))
                for a, n in _chunks(len(ev.worlds), more, self.executor.workers)
            ]
            stage = [self._result(part, ev.id, suggestion) for part in parts]
            if any(s.error and s.worlds[0].index < 0 for s in stage):  # a worker died: stop
                break
            worlds = [w for s in stage for w in s.worlds]
            ev = combine(self.problem, Request(ev.id, suggestion.params), ev.worlds + worlds)
        return ev

    def _result(
        self,
        future: Future[Evaluation],
        eid: int,
        suggestion: Suggestion,
    ) -> Evaluation:
        """The evaluation, or a recorded failure if its worker raised or died."""
        try:
            return future.result()
        except BrokenProcessPool as exc:  # the executor already retried it on a fresh pool
            message = f"worker died: {exc}"
        except Exception as exc:
            message = f"{type(exc).__name__}: {exc}"
        nan = {o.name: float("nan") for o in self.objectives}
        failed = [WorldOutcome(-1, "error", False, {}, 0.0, message)]
        return Evaluation(eid, dict(suggestion.params), nan, failed, 0.0, 0.0, message)

    def _record(self, ev: Evaluation, optimizer_s: float) -> None:
        """The row, then run.json's count, both durable; a failure (a full disk) stops the run
        with what to do: the file holds every row reported before, and nothing half-written."""
        try:
            self.run_dir.append(ev, optimizer_s)
            self.settings.recorded += 1
            self.settings.spent += len(ev.worlds)
            try:
                self.run_dir.write_settings(self.settings)
            except OSError as exc:
                raise RunDirectoryError(
                    f"{self.run_dir.path / SETTINGS}: cannot update: {exc.strerror or exc}"
                ) from exc
        except RunDirectoryError as exc:
            raise LearnError(
                f"{exc}; the run stopped with {self.settings.recorded} evaluations recorded: "
                f"make room, then continue with --resume {self.run_dir.path}"
            ) from exc
        self.evaluations.append(ev)

    def _report(self, ev: Evaluation) -> None:
        front = self._front()
        self._derived(
            "pareto.csv",
            lambda: write_front(
                self.run_dir.path, front, self.objectives, self.run_dir.space.names
            ),
        )
        if len(self.evaluations) % self.plots_every == 0:
            self._plots(front)
        if self.on_progress is not None:
            elapsed = time.perf_counter() - self.started
            # an episode budget (a raced run's) is counted in episodes, else in evaluations
            if self.settings.episodes is not None:
                done, budget, unit = self.settings.spent, self.settings.episodes, "episodes"
                new = self.settings.spent - self.resumed_episodes
            else:
                done, budget, unit = len(self.evaluations), self.settings.evaluations, "evaluations"
                new = len(self.evaluations) - self.resumed
            left = budget - done
            self.on_progress(
                Progress(
                    done=done,
                    budget=budget,
                    unit=unit,
                    best=best_values(self.evaluations, self.objectives),
                    front_size=len(front.evaluations),
                    feasible=None if front.required is None else front.feasible,
                    elapsed_s=elapsed,
                    eta_s=elapsed / new * left if new else None,
                    last=ev,
                )
            )

    def _derived(self, name: str, write: Callable[[], None]) -> None:
        """A file rebuilt from evaluations.csv: during the run, its failure is a warning (once
        per file); the run goes on and writes it again after the next evaluation."""
        try:
            write()
        except OSError as exc:
            if name not in self._warned:
                self._warned.add(name)
                where = exc.filename or self.run_dir.path / name
                print(f"warning: {where} not written: {exc.strerror or exc}", file=sys.stderr)

    def _plots(self, front: Any) -> None:
        try:
            curve = hypervolume_curve(
                self.evaluations, self.objectives, front.reference, front.required
            )
            write_plots(self.run_dir.path, self.evaluations, self.objectives, front, curve)
        except Exception as exc:  # a plot is never worth the run
            print(f"warning: plots not written: {exc}", file=sys.stderr)

    def _finish(self, sim_wall: float) -> LearnResult:
        front = self._front()
        self._plots(front)
        wall = time.perf_counter() - self.started
        timing = {
            "wall_s": round(wall, 3),
            "optimizer_s": round(self.optimizer_s, 3),
            "optimizer_share": round(self.optimizer_s / wall, 4) if wall > 0 else 0.0,
            "evaluation_s_total": round(sim_wall, 3),
            "evaluations_this_session": len(self.evaluations) - self.resumed,
        }
        settings = {
            "task_file": self.settings.task_file,
            "optimizer": self.settings.optimizer,
            "options": self.settings.options,
            "seed": self.settings.seed,
            "budget": self.settings.evaluations,
            "worlds": self.settings.worlds,
            "episode_s": self.settings.episode_s,
            "workers": self.settings.workers,
            "executor": self.settings.executor,
            "require_success": self.settings.require_success,
            "limits": [limit.model_dump() for limit in self.settings.limits],
        }
        summary = summary_dict(self.evaluations, self.objectives, front, settings, timing)
        if self.stopped is not None:
            summary["stopped"] = self.stopped
        try:
            write_front(self.run_dir.path, front, self.objectives, self.run_dir.space.names)
            write_summary(self.run_dir.path, summary)
        except OSError as exc:
            raise LearnError(
                f"the {len(self.evaluations)} evaluations are recorded, but the summary could "
                f"not be written ({error_text(exc)}): make room, then --resume "
                f"{self.run_dir.path} writes it"
            ) from exc
        return LearnResult(self.run_dir.path, self.evaluations, summary, timing)
