"""Where evaluations run: a small interface, a local process pool, and an in-process executor.

`Executor.submit(request) -> Future[Evaluation]`; the learning loop waits on the futures as they
complete. The Ray executor (runtime/learning/ray_executor.py) plugs in by returning futures of
its own. The pool's workers receive the `Problem` once (initializer), not with every request.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path
from typing import Protocol

from runtime.learning.evaluation import Evaluation, Problem, Request, evaluate


class Executor(Protocol):
    workers: int

    def submit(self, request: Request) -> Future[Evaluation]: ...

    def shutdown(self) -> None: ...


_PROBLEM: Problem | None = None


def _redirect(log: Path) -> tuple[int, int]:
    """Point this process's stdout and stderr (fds 1 and 2) at `log`; returns the old fds.

    Evaluations print nothing themselves, but native code does (OSQP prints "Polishing not
    needed" whatever its verbosity) and a failing episode's traceback is logged: both belong in
    the run's `workers.log`, not in the CLI's output."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    return saved


def _restore(saved: tuple[int, int]) -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(saved[0], 1)
    os.dup2(saved[1], 2)
    os.close(saved[0])
    os.close(saved[1])


def _init_worker(problem: Problem, log: Path | None) -> None:
    global _PROBLEM
    _PROBLEM = problem
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if log is not None:
        _redirect(log)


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
        from runtime.learning.ray_executor import RayExecutor

        return RayExecutor(problem, workers, address, log)
    if kind != "local":
        raise ValueError(f"unknown executor {kind!r}: one of {', '.join(EXECUTORS)}")
    n = workers or os.cpu_count() or 1
    return InlineExecutor(problem, log) if n <= 1 else ProcessExecutor(problem, n, log)


class ProcessExecutor:
    """`workers` processes on this machine (forkserver: workers never inherit the parent's
    threads or open files, and start in ~0.1 s once the server is up)."""

    def __init__(self, problem: Problem, workers: int, log: Path | None = None) -> None:
        self.problem = problem
        self.workers = max(1, workers)
        self.log = log
        self._pool = self._start()

    def _start(self) -> ProcessPoolExecutor:
        method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else None
        context = multiprocessing.get_context(method)
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=context,
            initializer=_init_worker,
            initargs=(self.problem, self.log),
        )

    def submit(self, request: Request) -> Future[Evaluation]:
        return self._pool.submit(_run, request)

    def restart(self) -> None:
        """A fresh pool after a worker died (BrokenProcessPool)."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._start()

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class InlineExecutor:
    """Runs each evaluation in this process when submitted (one worker; tests, debugging)."""

    workers = 1

    def __init__(self, problem: Problem, log: Path | None = None) -> None:
        self.problem = problem
        self.log = log

    def submit(self, request: Request) -> Future[Evaluation]:
        future: Future[Evaluation] = Future()
        saved = _redirect(self.log) if self.log is not None else None
        try:
            future.set_result(evaluate(self.problem, request))
        except Exception as exc:  # recorded by the loop like a worker's failure
            future.set_exception(exc)
        finally:
            if saved is not None:
                _restore(saved)
        return future

    def shutdown(self) -> None:
        pass
