"""The Ray executor on a local Ray instance started here (2 CPUs): the same results as the
local executor, a killed worker's episodes re-run rather than lost, and a learning run driven
through `--address`, killed and resumed."""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import ray
from helpers import (
    SEARCH,
    assert_same_evaluation,
    cmdline,
    kill_and_resume,
    peg_without_requirement,
    skilang,
)

from skilang.compiler import CompileResult, compile_file
from skilang.runtime.learning.evaluation import Problem, Request, evaluate
from skilang.runtime.learning.ray_executor import RayExecutor

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """A local Ray instance of 2 CPUs for this module; yields its address."""
    context = ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield context.address_info["gcs_address"]
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def peg() -> CompileResult:
    result = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert result.ok
    return result


def _problem(peg: CompileResult, worlds: int, horizon_s: float) -> Problem:
    assert peg.task and peg.tree and peg.scenario
    return Problem(peg.task, peg.tree, peg.scenario, seed=3, worlds=worlds, horizon_s=horizon_s)


def _running_world_tasks() -> list[int]:
    """PIDs of Ray workers executing a world episode now (Ray titles them ray::<function>)."""
    pids = [int(e.name) for e in Path("/proc").iterdir() if e.name.isdigit()]
    return [pid for pid in pids if cmdline(pid).startswith(b"ray::_world_task")]


def test_ray_evaluations_equal_the_local_ones(cluster: str, peg: CompileResult) -> None:
    """Each world a Ray task; the evaluation put together equals the in-process one."""
    problem = _problem(peg, worlds=3, horizon_s=3.0)
    requests = [Request(0, dict(SEARCH)), Request(5, {**SEARCH, "peg_insertion.force": -6.0})]
    executor = RayExecutor(problem)
    try:
        assert executor.cpus == 2 and executor.workers == 2  # ceil(2 CPUs / 3 worlds) + 1
        futures = [executor.submit(r) for r in requests]
        remote = [f.result(timeout=300) for f in futures]
    finally:
        executor.shutdown()
    assert ray.is_initialized()  # the executor leaves a cluster it did not start alone
    for request, got in zip(requests, remote, strict=True):
        assert_same_evaluation(got, evaluate(problem, request))


def test_a_killed_worker_is_retried_not_lost(cluster: str, peg: CompileResult) -> None:
    """kill -9 of a worker in mid-episode: Ray re-runs that world elsewhere and the evaluation
    is complete and equal to the in-process one."""
    problem = _problem(peg, worlds=2, horizon_s=8.0)  # ~1 s per world
    request = Request(1, dict(SEARCH))
    executor = RayExecutor(problem)
    try:
        future = executor.submit(request)
        deadline = time.time() + 120
        while not (running := _running_world_tasks()) and time.time() < deadline:
            time.sleep(0.02)
        assert running, "no world episode started"
        time.sleep(0.2)  # inside the episode
        os.kill(running[0], signal.SIGKILL)
        got = future.result(timeout=300)
    finally:
        executor.shutdown()
    assert all(w.status != "error" for w in got.worlds), [w.message for w in got.worlds]
    assert_same_evaluation(got, evaluate(problem, request))


def test_learning_on_ray_is_killed_and_resumes(cluster: str, tmp_path: Path) -> None:
    """`skilang learn --executor ray --address` on the cluster, kill -9 mid-run, `--resume`
    (which reconnects to the recorded address): nothing lost or repeated, as locally."""
    out = tmp_path / "run"
    task = str(peg_without_requirement(tmp_path))
    kill_and_resume(out, 16, "--executor", "ray", "--address", cluster, task=task)
    settings = json.loads((out / "run.json").read_text())
    assert settings["executor"] == "ray" and settings["address"] == cluster
    summary = json.loads((out / "summary.json").read_text())
    assert summary["evaluations"] == 16 and summary["front"]
    assert summary["settings"]["executor"] == "ray"
    listed = skilang("pareto", str(out), "--json")
    assert listed.returncode == 0 and json.loads(listed.stdout)["front"]


def test_ray_errors_are_reported_not_raised(tmp_path: Path) -> None:
    """An unreachable cluster is a one-line error of the command, not a traceback."""
    r = skilang(
        "learn", "tasks/peg_in_hole.sk", "--evaluations", "2", "--executor", "ray",
        "--address", "127.0.0.1:1", "--out", str(tmp_path / "run"), "--quiet", timeout=120,
    )  # fmt: skip
    assert r.returncode == 1
    assert "error:" in r.stderr and "Traceback" not in r.stderr
