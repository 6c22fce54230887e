"""Where evaluations run: a small interface, a local process pool, and an in-process executor.

`Executor.submit(request) -> Future[Evaluation]`; the learning loop waits on the futures as they
complete. The Ray executor (runtime/learning/ray_executor.py) plugs in by returning futures of
its own. The pool's workers receive the `Problem` once (initializer), not with every request.

Lifetime: a pool worker ends within a second of the learner's death, kill -9 included
(`exit_with`: a thread waiting on the learner's pidfd); then the forkserver and multiprocessing's
resource tracker, which live only as long as some process holds their pipes, end with it.
`die_with_parent` is the same for a direct child (runtime/lifetime.py).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Protocol

from skilang.runtime.learning.evaluation import Evaluation, Problem, Request, evaluate
from skilang.runtime.learning.worker_io import redirect, restore
from skilang.runtime.lifetime import die_with_parent, exit_with


class Executor(Protocol):
    workers: int

    def submit(self, request: Request) -> Future[Evaluation]: ...

    def shutdown(self) -> None: ...


_PROBLEM: Problem | None = None


def _init_worker(problem: Problem, log: Path | None, learner: int | None = None) -> None:
    global _PROBLEM
    _PROBLEM = problem
    die_with_parent()
    if learner is not None:
        exit_with(learner)
    if log is not None:
        redirect(log)


def _run(request: Request) -> Evaluation:
    assert _PROBLEM is not None, "worker not initialised"
    return evaluate(_PROBLEM, request)


EXECUTORS = ("local", "ray")


def make_executor(
    problem: Problem,
    workers: int | None,
    log: Path | None,
    kind: str = "local",
    address: str | None = None,
) -> Executor:
    """`kind` "local": `workers` processes here (default: the cores; 1 runs in this process);
    "ray": Ray tasks on the cluster at `address` (default: a local Ray instance), `workers`
    evaluations in flight (default: enough for all the cluster's CPUs)."""
    if kind == "ray":
        from skilang.runtime.learning.ray_executor import RayExecutor

        return RayExecutor(problem, workers, address, log)
    if kind != "local":
        raise ValueError(f"unknown executor {kind!r}: one of {', '.join(EXECUTORS)}")
    n = workers or os.cpu_count() or 1
    return InlineExecutor(problem, log) if n <= 1 else ProcessExecutor(problem, n, log)


class ProcessExecutor:
    """`workers` processes on this machine (forkserver: workers never inherit the parent's
    threads or open files, and start in ~0.1 s once the server is up).

    A worker that dies (a crash in native code, the OOM killer, kill -9) breaks the whole
    `ProcessPoolExecutor`: every evaluation in flight fails with it, the innocent ones too, and
    which one killed it cannot be told. So the first failure of a pool starts a fresh one and
    each broken evaluation is run again, up to `retries` times; one that keeps breaking its
    pool fails with BrokenProcessPool (recorded by the caller as a failed evaluation)."""

    def __init__(
        self, problem: Problem, workers: int, log: Path | None = None, retries: int = 1
    ) -> None:
        self.problem = problem
        self.workers = max(1, workers)
        self.log = log
        self.retries = retries
        self._lock = threading.Lock()
        self._generation = 0  # pools started so far, minus one
        self._closed = False
        self._pool = self._start()

    def _start(self) -> ProcessPoolExecutor:
        method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else None
        context = multiprocessing.get_context(method)
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=context,
            initializer=_init_worker,
            initargs=(self.problem, self.log, os.getpid()),
        )

    def submit(self, request: Request) -> Future[Evaluation]:
        result: Future[Evaluation] = Future()
        self._launch(request, result, 0)
        return result

    def _launch(self, request: Request, result: Future[Evaluation], attempt: int) -> None:
        with self._lock:
            generation, pool = self._generation, self._pool
        try:
            inner = pool.submit(_run, request)
        except BrokenProcessPool as exc:  # broke between the lock and the submit
            self._broken(request, result, attempt, generation, exc)
            return
        except RuntimeError as exc:  # shut down meanwhile
            result.set_exception(exc)
            return
        inner.add_done_callback(
            lambda done: self._settle(done, request, result, attempt, generation)
        )

    def _settle(
        self,
        done: Future[Evaluation],
        request: Request,
        result: Future[Evaluation],
        attempt: int,
        generation: int,
    ) -> None:
        try:
            result.set_result(done.result())
        except BrokenProcessPool as exc:
            self._broken(request, result, attempt, generation, exc)
        except BaseException as exc:  # the evaluation's own failure (or a cancel)
            result.set_exception(exc)

    def _broken(
        self,
        request: Request,
        result: Future[Evaluation],
        attempt: int,
        generation: int,
        exc: BrokenProcessPool,
    ) -> None:
        with self._lock:
            if self._closed or attempt >= self.retries:
                result.set_exception(exc)
                return
            if generation == self._generation:  # the first to see this pool broken
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._start()
                self._generation += 1
        self._launch(request, result, attempt + 1)

    def shutdown(self) -> None:
        with self._lock:
            self._closed = True
            pool = self._pool
        pool.shutdown(wait=True, cancel_futures=True)


class InlineExecutor:
    """Runs each evaluation in this process when submitted (one worker; tests, debugging)."""

    workers = 1

    def __init__(self, problem: Problem, log: Path | None = None) -> None:
        self.problem = problem
        self.log = log

    def submit(self, request: Request) -> Future[Evaluation]:
        future: Future[Evaluation] = Future()
        saved = redirect(self.log) if self.log is not None else None
        try:
            future.set_result(evaluate(self.problem, request))
        except Exception as exc:  # recorded by the loop like a worker's failure
            future.set_exception(exc)
        finally:
            if saved is not None:
                restore(saved)
        return future

    def shutdown(self) -> None:
        pass
