"""Evaluations on a Ray cluster: every world episode of an evaluation is one Ray task.

`RayExecutor(problem, address=...)` connects to a running cluster (`address`: "auto", a head
node's "HOST:6379", or a Ray Client "ray://HOST:10001"; default: `RAY_ADDRESS` if set) or,
without one, starts a private Ray instance on this machine's cores. Inside a process that has
already called `ray.init` it uses that connection and leaves it open. The compiled problem is
put in the object store once; each task gets its reference, runs one world
(`evaluation.run_world`) and returns the outcome with what the episode printed, which the
driver appends to the run's `workers.log` (the workers may be on other machines). The
evaluation's future completes when all its worlds are back.

A worker or node that dies mid-episode is not an error of the evaluation: Ray re-runs the task
elsewhere (`max_retries`, system failures only; an episode's own exception is already recorded
as an "error" world by `run_world`). Only a world still lost after those retries is recorded
as an "error" world, with Ray's reason, and the run goes on.

A private Ray instance (no `address`) ends with the driver, however the driver ends: Ray's own
fate-sharing stops its GCS and raylet, but not their agents (still there 30 s after a kill -9
of the driver), so a small reaper process watches the driver and kills every process that
descended from it once it is gone.

Ray is an optional extra (`pip install 'skilang[ray]'`); importing this module does not import
it. Every node needs skilang installed in the same version (the skill registry is found
through its entry points): docs/learning.md#ray.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import os
import socket
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from skilang.runtime.learning.evaluation import (
    Evaluation,
    Problem,
    Request,
    WorldOutcome,
    combine,
    run_world,
)
from skilang.runtime.learning.worker_io import redirect, restore

DEFAULT_RETRIES = 3
_WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


class RayUnavailable(RuntimeError):
    """Ray is not installed, or the cluster cannot be reached."""


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise RayUnavailable(
            "the Ray executor needs Ray: pip install 'skilang[ray]' (or pip install ray)"
        ) from exc
    return ray


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fails fast on a HOST:PORT (or ray://HOST:PORT) nobody listens on: Ray itself retries a
    missing head node for minutes."""
    if address == "auto" or ":" not in address:
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except (OSError, ValueError) as exc:
        raise RayUnavailable(f"cannot reach a Ray cluster at {address}: {exc}") from exc


# Runs as `python -c` (standard library only: it starts in milliseconds): every 0.5 s, note the
# processes descended from the driver (pid and start time, so a reused pid is never hit); once
# the driver is gone, SIGKILL the noted ones still alive.
_REAPER = r"""
import os, signal, sys, time
driver, me, known = int(sys.argv[1]), os.getpid(), {}
def stat(pid):
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return fields[0], int(fields[1]), fields[19]
while True:
    s = stat(driver)
    if s is None or s[0] == "Z":
        break
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and int(entry) != me:
            t = stat(int(entry))
            if t is not None:
                parents.setdefault(t[1], []).append((int(entry), t[2]))
    todo = [driver]
    while todo:
        for pid, start in parents.get(todo.pop(), []):
            known[pid] = start
            todo.append(pid)
    time.sleep(0.5)
for pid, start in known.items():
    t = stat(pid)
    if t is not None and t[2] == start:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
"""


def _start_reaper() -> subprocess.Popen[bytes] | None:
    """The reaper of a private Ray instance (Linux: it reads /proc; elsewhere none)."""
    if not sys.platform.startswith("linux"):
        return None
    return subprocess.Popen(
        [sys.executable, "-c", _REAPER, str(os.getpid())],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _world_task(problem: Problem, request: Request, w: int) -> tuple[WorldOutcome, str]:
    """Runs in a Ray worker: world `w` of `request`, and the text its native code printed."""
    fd, name = tempfile.mkstemp(prefix="skilang-world-", suffix=".log")
    os.close(fd)
    saved = redirect(Path(name))
    try:
        outcome = run_world(problem, request, w)
    finally:
        restore(saved)
        text = Path(name).read_text(errors="replace")
        os.unlink(name)
    return outcome, text


class RayExecutor:
    """Evaluations as Ray tasks, one per world; `workers` evaluations are kept in flight.

    The default keeps every CPU of the cluster busy with one evaluation to spare, so that the
    worlds of a new evaluation are queued while the last worlds of the others finish."""

    def __init__(
        self,
        problem: Problem,
        workers: int | None = None,
        address: str | None = None,
        log: Path | None = None,
        retries: int = DEFAULT_RETRIES,
    ) -> None:
        ray = _import_ray()
        self._ray = ray
        self.problem = problem
        self.log = log
        self._owned = False
        self._reaper: subprocess.Popen[bytes] | None = None
        address = address or os.environ.get("RAY_ADDRESS") or None
        if not ray.is_initialized():
            options: dict[str, Any] = {
                "log_to_driver": False,  # episodes' output goes to workers.log
                "runtime_env": {"env_vars": _WORKER_ENV},
            }
            if address is None:
                options |= {"num_cpus": os.cpu_count() or 1, "include_dashboard": False}
                options["logging_level"] = logging.ERROR  # no banner for a private instance
                self._reaper = _start_reaper()
            else:
                _check_reachable(address)
            try:
                ray.init(address=address, **options)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                self._stop_reaper()
                raise RayUnavailable(f"cannot connect to Ray at {address}: {exc}") from exc
            self._owned = True
        self.cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self.workers = workers or math.ceil(self.cpus / max(problem.worlds, 1)) + 1
        self._problem = ray.put(problem)
        self._task = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(
            _world_task
        )
        self._lock = threading.Lock()
        self._inflight: dict[int, list[Any]] = {}
        self._keys = itertools.count()

    def submit(self, request: Request) -> Future[Evaluation]:
        numbers = self.problem.world_numbers(request)
        n = len(numbers)
        refs = [self._task.remote(self._problem, request, w) for w in numbers]
        with self._lock:
            key = next(self._keys)  # request ids repeat in `skilang evaluate`
            self._inflight[key] = refs
        outcomes: list[WorldOutcome | None] = [None] * n
        result: Future[Evaluation] = Future()

        def collect(k: int) -> Callable[[Future[Any]], None]:
            def done(world: Future[Any]) -> None:
                try:
                    outcome, text = world.result()
                except Exception as exc:  # lost even after Ray's retries
                    index = self.problem.world_index(request, numbers[k])
                    message = f"lost: {type(exc).__name__}: {exc}".splitlines()[0]
                    outcome, text = WorldOutcome(index, "error", False, {}, 0.0, message), ""
                with self._lock:
                    outcomes[k] = outcome
                    if text:
                        self._append_log(text)
                    worlds = [o for o in outcomes if o is not None]
                    finished = len(worlds) == n
                    if finished:
                        self._inflight.pop(key, None)
                if finished:
                    result.set_result(combine(self.problem, request, worlds))

            return done

        for k, ref in enumerate(refs):
            ref.future().add_done_callback(collect(k))
        return result

    def _append_log(self, text: str) -> None:
        if self.log is not None:
            with self.log.open("a") as f:
                f.write(text)

    def shutdown(self) -> None:
        with self._lock:
            inflight, self._inflight = self._inflight, {}
        for ref in (r for refs in inflight.values() for r in refs):
            with contextlib.suppress(Exception):  # already finished, or gone with its node
                self._ray.cancel(ref, force=True)
        if self._owned:
            self._ray.shutdown()
        self._stop_reaper()

    def _stop_reaper(self) -> None:
        if self._reaper is not None:
            self._reaper.kill()
            self._reaper.wait()
            self._reaper = None
