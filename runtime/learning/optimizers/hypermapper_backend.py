"""`hypermapper`: HyperMapper 2.2 (the paper's optimiser), run in a child process.

- Isolation: see hypermapper_child.py (its own process, output to `hypermapper.log`). Every
  path handed to it is absolute: the child works in its own directory.
- Batches: `evaluations_per_optimization_iteration` = the number of workers, so a batch runs
  in parallel; HyperMapper is synchronous, so `ask` returns nothing while a batch is out. A
  batch's results go back in the batch's order, whatever order they completed in.
- Priors: with several objectives HyperMapper replaces declared priors by uniform ones; the
  initial design is therefore drawn from the priors here, evaluated, and handed to HyperMapper
  as resume data (those rows count as its design of experiment, so it adds no random ones).
- Names: parameter i is `p<i>_<name>` to HyperMapper (its names allow `[0-9a-zA-Z_-]` only;
  the index keeps two names that differ in other characters apart).
- Reproducible: the child runs with a fixed PYTHONHASHSEED (HyperMapper keeps configurations
  in sets of strings, whose order follows the hash seed) and seeds `random` and `numpy.random`
  from (seed, number of results) before each batch (it has no seed option of its own): its
  suggestions are a function of the seed and the results, so a run resumed after k whole
  batches continues as the uninterrupted one.
- Failure modes: its GP model crashes on a constant objective (every episode failing gives
  one), so each loss gets a deterministic jitter of 1e-9 relative; a failed evaluation is
  told as the worst loss seen so far. A child that cannot start or dies raises
  `OptimizerError` with the last line of its log and where the log is: never a fallback.
- Resuming: a fresh child starts from every result so far as its resume data.
- The constraint: with a requirement (results told with a violation) the scenario declares
  HyperMapper's feasibility output (`feasible_output`, the column `feasible`: violation <= 0)
  with its feasibility classifier, which weighs the acquisition by the predicted probability of
  being feasible. HyperMapper samples at random (its design of experiment goes on) while its
  data are all feasible or all infeasible, as the classifier needs both; so the output is
  declared only once the results contain both, the child being restarted from every result at
  the end of the batch that first makes them so (a child started from results, fresh or
  resumed, suggests the same: see Reproducible). Before that, and without a requirement, no
  feasibility output: HyperMapper optimises the objectives alone. A result without a
  violation counts as feasible, a failed evaluation as told (its violation).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from skilang.jsonio import JSONInputError, loads_bounded
from skilang.runtime.learning.optimizers import hypermapper_child
from skilang.runtime.learning.optimizers.base import (
    Backend,
    Losses,
    Optimizer,
    OptimizerError,
    OptimizerRun,
    Suggestion,
    Violation,
)
from skilang.runtime.learning.space import Params, SearchSpace
from skilang.schema import BUILTIN_OPTIMIZERS


def _jittered(index: int, losses: list[float]) -> list[float]:
    """The losses of result `index` moved by a deterministic 1e-9 relative: never two equal
    values of an objective, which would crash HyperMapper's GP (a constant objective)."""
    return [
        v + 1e-9 * (1 + abs(v)) * (((index * 7919 + j * 104729) % 997) / 997 - 0.5)
        for j, v in enumerate(losses)
    ]


def hypermapper_names(names: list[str]) -> list[str]:
    """The names HyperMapper knows the parameters by: injective (index-prefixed) and within
    its alphabet `[0-9a-zA-Z_-]`."""
    return [f"p{i}_{re.sub(r'[^0-9a-zA-Z_-]', '_', name)}" for i, name in enumerate(names)]


def _last_line(path: Path) -> str:
    """The last non-empty line of a log (its exception, when the child died of one)."""
    try:
        with path.open("rb") as f:
            f.seek(max(0, f.seek(0, os.SEEK_END) - 8192))
            lines = f.read().decode("utf-8", "replace").splitlines()
    except OSError:
        return ""
    return next((line.strip() for line in reversed(lines) if line.strip()), "")[:300]


class HyperMapperOptimizer(Optimizer):
    name = "hypermapper"

    def __init__(
        self,
        space: SearchSpace,
        n_objectives: int,
        seed: int,
        initial_samples: int,
        *,
        budget: int,
        batch: int = 1,
        model: str = "gaussian_process",
        local_search_starting_points: int = 10,
        local_search_random_points: int = 1000,
        workdir: str | Path | None = None,
    ) -> None:
        super().__init__(space, n_objectives, seed, max(initial_samples, 2))
        self.budget = budget
        self.batch = max(1, batch)
        self.model = model
        self.ls_start, self.ls_random = local_search_starting_points, local_search_random_points
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="skilang-hm-")
            workdir = self._tmp.name
        # absolute now: the child runs in this directory, and would read a relative name there
        self.workdir = Path(workdir).resolve()
        try:
            self.workdir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OptimizerError(f"hypermapper: cannot create {self.workdir}: {exc}") from exc
        self.log_path = self.workdir / "hypermapper.log"
        self._names = dict(zip(space.names, hypermapper_names(space.names), strict=True))
        self._objectives = [f"loss{j}" for j in range(n_objectives)]
        self._proc: subprocess.Popen[str] | None = None
        self._batch: list[tuple[int, Params]] = []  # (position, point) not yet handed out
        # the batch's results (losses, violation) by position ("": not yet)
        self._slots: list[tuple[Losses, Violation] | str] = []
        self._slot_of: dict[int, int] = {}  # key -> position in the batch
        self._next_key = 0
        # every result by its key (observed ones first): HyperMapper sees them in this order,
        # the order they were handed out in, whatever order they completed in
        self._results: dict[int, tuple[Params, Losses, Violation]] = {}
        self._feasibility = False  # whether the child's scenario has the feasibility output
        self._child_results = 0  # how many results the child has
        self._leftover: list[tuple[int, tuple[Params, Losses, Violation]]] = []  # see _start
        self._restarted = False

    # ---- child process ------------------------------------------------------------------
    def _first(self, done: int) -> list[tuple[Params, Losses, Violation]]:
        """The first `done` results in key order (the order HyperMapper sees them in)."""
        return [result for _, result in sorted(self._results.items())[:done]]

    @staticmethod
    def _feasible(violation: Violation) -> bool:
        return violation is None or violation <= 0.0

    def _needs_feasibility(self, results: list[tuple[Params, Losses, Violation]]) -> bool:
        """Whether a child started from `results` gets the feasibility output: the task has a
        requirement and they hold a feasible and an infeasible result (see the module)."""
        flags = {self._feasible(v) for _, _, v in results}
        return any(v is not None for _, _, v in results) and flags == {True, False}

    def _config(self, done: int) -> Path:
        self._feasibility = self._needs_feasibility(self._first(done))
        params: dict[str, Any] = {}
        for p in self.space.parameters:
            name = self._names[p.name]
            if p.type == "choice":
                params[name] = {"parameter_type": "categorical", "values": list(p.choices)}
                continue
            assert p.low is not None and p.high is not None
            if p.type == "int":  # HyperMapper builds range(low, high + 1) from these
                params[name] = {"parameter_type": "integer", "values": [int(p.low), int(p.high)]}
            else:
                params[name] = {"parameter_type": "real", "values": [p.low, p.high]}
        iterations = max(1, -(-(self.budget - done) // self.batch))
        data = self.workdir / "resume.csv"
        self._write_resume(data, done)
        config = {
            "application_name": "skilang",
            "optimization_objectives": self._objectives,
            "optimization_iterations": iterations,
            "evaluations_per_optimization_iteration": self.batch,
            "models": {"model": self.model},
            "design_of_experiment": {"doe_type": "random sampling", "number_of_samples": done},
            "resume_optimization": True,
            "resume_optimization_data": str(data),
            "output_data_file": str(self.workdir / "hypermapper_samples.csv"),
            "log_file": str(self.log_path),
            "print_best": False,
            "local_search_starting_points": self.ls_start,
            "local_search_random_points": self.ls_random,
            "number_of_cpus": 1,
            "input_parameters": params,
        }
        if self._feasibility:
            config["feasible_output"] = {
                "name": hypermapper_child.FEASIBLE,
                "true_value": "True",
                "false_value": "False",
                "enable_feasible_predictor": True,
            }
        path = self.workdir / "scenario.json"
        path.write_text(json.dumps(config, indent=2))
        return path

    def _worst(self) -> list[float]:
        """Per objective the worst finite loss so far: what a failed evaluation is told as."""
        finite = [
            loss for _, loss, _ in self.history if loss is not None and all(np.isfinite(loss))
        ]
        if not finite:
            return [0.0] * self.n_objectives
        return [max(row[j] for row in finite) for j in range(self.n_objectives)]

    def _seen(self, losses: Losses, worst: list[float]) -> list[float]:
        return list(losses) if losses is not None and all(np.isfinite(losses)) else worst

    def _write_resume(self, path: Path, done: int) -> None:
        """The first `done` results (in key order) as HyperMapper's resume data."""
        worst = self._worst()
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            feasible = [hypermapper_child.FEASIBLE] if self._feasibility else []
            w.writerow([*self._names.values(), *self._objectives, *feasible, "Timestamp"])
            for i, (params, losses, violation) in enumerate(self._first(done)):
                row = _jittered(i, self._seen(losses, worst))
                flag = [str(self._feasible(violation))] if self._feasibility else []
                w.writerow([*(params[n] for n in self._names), *row, *flag, i])

    def _start(self) -> None:
        """A child from the results so far. A resumed run whose last batch was cut short (its
        first results recorded, the others lost) starts from the whole batches before it: the
        child proposes that batch again (its suggestions are a function of the results), the
        recorded results go back for their points and only the others are handed out."""
        done = len(self.history)
        whole = self.initial_samples + (done - self.initial_samples) // self.batch * self.batch
        if not self._restarted and self.initial_samples <= whole < done:
            self._leftover = sorted(self._results.items())[whole:]
            done = whole
        self._child_results = done
        try:
            config = str(self._config(done))
            with self.log_path.open("a") as log:
                self._proc = subprocess.Popen(
                    [sys.executable, "-m", hypermapper_child.__name__, config,
                     str(self.log_path), str(self.workdir), str(self.seed), str(done),
                     str(os.getpid())],
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    stderr=log,
                    text=True,
                    cwd=self.workdir,
                    env={**os.environ, "PYTHONHASHSEED": "0"},
                )  # fmt: skip
        except OSError as exc:
            raise OptimizerError(f"hypermapper could not start: {exc}") from exc

    def _failed(self, what: str) -> OptimizerError:
        """The error of a child that stopped: its exit status, the last line of its log."""
        code = None
        if self._proc is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                code = self._proc.wait(timeout=10)
        self._stop()
        status = f" (exit status {code})" if code is not None else ""
        last = _last_line(self.log_path)
        reason = f": {last}" if last else ""
        return OptimizerError(f"hypermapper {what}{status}{reason}; its log: {self.log_path}")

    def _stop(self) -> None:
        if self._proc is not None:
            if self._proc.poll() is None:
                self._proc.kill()
            self._proc.wait()
            for stream in (self._proc.stdin, self._proc.stdout):
                if stream is not None:
                    with contextlib.suppress(OSError):  # a pipe its dead end left broken
                        stream.close()
            self._proc = None

    def _receive_batch(self) -> None:
        """Wait for the child's next batch."""
        if self._proc is None:
            self._start()
        assert self._proc is not None and self._proc.stdout is not None
        line = self._proc.stdout.readline(hypermapper_child.MAX_LINE + 1)
        if not line.strip():
            raise self._failed("stopped")
        try:
            message = loads_bounded(line, max_bytes=hypermapper_child.MAX_LINE, what="its message")
        except JSONInputError as exc:  # a line cut at the limit is no JSON either
            raise self._failed(f"sent no protocol message ({exc})") from None
        if not isinstance(message, dict):
            raise self._failed("sent no protocol message (not a JSON object)")
        if "ask" not in message:
            # its iterations cover the budget: ending early is a bug to report, not to hide
            raise self._failed(f"ended its iterations after {len(self.history)} evaluations")
        asked = message["ask"]
        if not isinstance(asked, list) or not all(
            isinstance(c, dict) and all(safe in c for safe in self._names.values()) for c in asked
        ):
            raise self._failed("sent no protocol message (an ask that is no list of points)")
        self._batch = list(enumerate(self._from_child(c) for c in asked))
        self._slots = [""] * len(self._batch)
        self._slot_of = {}
        if self._leftover:
            self._prefill()

    def _prefill(self) -> None:
        """The recorded results of a cut batch (see _start) told for the points they are."""
        left = {self.space.key(p): (losses, v) for _, (p, losses, v) in self._leftover}
        kept: list[tuple[int, Params]] = []
        for position, params in self._batch:
            key = self.space.key(params)
            if key in left:
                self._slots[position] = left.pop(key)
            else:
                kept.append((position, params))
        self._leftover = []
        if left:  # not the batch it had proposed: start again from every result instead
            self._stop()
            self._restarted = True
            self._receive_batch()
            return
        self._batch = kept

    def _from_child(self, config: dict[str, Any]) -> Params:
        return self.space.clip({name: config[safe] for name, safe in self._names.items()})

    # ---- the Optimizer interface ---------------------------------------------------------
    def _suggestion(self, params: Params) -> Suggestion:
        key = self._next_key
        self._next_key += 1
        return Suggestion(key, params)

    def _ask(self, n: int) -> list[Suggestion]:
        if not self._batch and self.asked > len(self.history):
            return []  # results outstanding: HyperMapper's next batch needs them all
        if not self._batch:
            self._receive_batch()
        out: list[Suggestion] = []
        while self._batch and len(out) < n:
            position, params = self._batch.pop(0)
            s = self._register(params)
            self._slot_of[s.key] = position
            out.append(s)
        return out

    def _observe(
        self, params: Params, losses: Losses, design: int | None, violation: Violation
    ) -> None:
        self._results[self._next_key] = (params, losses, violation)
        self._next_key += 1

    def _tell(self, key: int, params: Params, losses: Losses, violation: Violation) -> None:
        self._results[key] = (params, losses, violation)
        if key not in self._slot_of:
            return  # an initial-design point: it reaches HyperMapper as resume data
        self._slots[self._slot_of.pop(key)] = (losses, violation)
        if self._batch or any(isinstance(v, str) for v in self._slots):
            return
        slots = [slot for slot in self._slots if not isinstance(slot, str)]
        self._slots = []
        if not self._feasibility and self._needs_feasibility(list(self._results.values())):
            self._stop()  # the next ask starts a child with the feasibility output (see module)
            return
        worst = self._worst()
        first = self._child_results
        self._child_results += len(slots)
        message = {  # in the batch's order, not the order the results came back in
            "losses": [
                _jittered(first + k, self._seen(loss, worst)) for k, (loss, _) in enumerate(slots)
            ],
            "feasible": [self._feasible(v) for _, v in slots] if self._feasibility else None,
        }
        try:
            assert self._proc is not None and self._proc.stdin is not None
            self._proc.stdin.write(json.dumps(message) + "\n")
            self._proc.stdin.flush()
        except OSError:
            raise self._failed("stopped") from None

    def close(self) -> None:
        self._stop()
        if self._tmp is not None:
            self._tmp.cleanup()


def _create(run: OptimizerRun) -> HyperMapperOptimizer:
    return HyperMapperOptimizer(
        run.space,
        run.n_objectives,
        run.seed,
        run.initial_samples,
        budget=run.budget,
        batch=run.workers,
        model=str(run.options["model"]),
        local_search_starting_points=int(run.options["local_search_starting_points"]),
        local_search_random_points=int(run.options["local_search_random_points"]),
        workdir=run.workdir,
    )


#: The entry point `hypermapper` of the group `skilang.optimizers` (its options: skilang.schema).
BACKEND = Backend(BUILTIN_OPTIMIZERS["hypermapper"], _create)
