"""Learning: rewards and objectives, the search space, the optimiser back ends (real Optuna
and HyperMapper), Pareto fronts, and whole runs of the real pipeline on small budgets."""

from __future__ import annotations

import itertools
import json
import os
import signal
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    SEARCH,
    assert_same_evaluation,
    children,
    cmdline,
    kill_and_resume,
    peg_without_requirement,
    skilang,
)

from skilang.compiler import CompileResult, compile_file
from skilang.runtime.control_adapter import make_controller
from skilang.runtime.episode import Rates, run_episode
from skilang.runtime.learning.evaluation import Problem, Request, evaluate
from skilang.runtime.learning.executor import ProcessExecutor
from skilang.runtime.learning.objectives import REWARD_STEP_S, episode_objectives
from skilang.runtime.learning.optimizers import make_optimizer
from skilang.runtime.learning.pareto import (
    hypervolume,
    hypervolume_improvements_2d,
    pareto_indices,
)
from skilang.runtime.learning.rewards import EpisodeView, compute
from skilang.runtime.learning.space import SearchSpace
from skilang.runtime.trace import Trace
from skilang.runtime.world import sample_world

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def peg() -> CompileResult:
    result = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert result.ok
    return result


# ---- Pareto fronts ---------------------------------------------------------------------------


def test_pareto_front_and_hypervolume() -> None:
    pts = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [2.5, 2.5], [2.0, 2.0], [np.nan, 0.0]])
    assert pareto_indices(pts) == [0, 1, 2]
    # rectangles: (4-1)(4-3) + (4-2)(3-2) + (4-3)(2-1) = 3 + 2 + 1
    assert hypervolume(pts[[0, 1, 2]], np.array([4.0, 4.0])) == pytest.approx(6.0)
    assert hypervolume(np.array([[5.0, 0.0]]), np.array([4.0, 4.0])) == 0.0
    cube = np.array([[0.0, 0.0, 0.0]])
    assert hypervolume(cube, np.array([1.0, 2.0, 3.0])) == pytest.approx(6.0)
    two = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])  # union of two 1x1x... boxes
    assert hypervolume(two, np.ones(3) * 2) == pytest.approx(2 * 2 * 1 + 2 * 1 * 2 - 2 * 1 * 1)
    rng = np.random.default_rng(0)  # Monte Carlo check in 3-D
    front = rng.uniform(0, 1, (6, 3))
    samples = rng.uniform(0, 1, (200_000, 3))
    dominated = (samples[:, None, :] >= front[None]).all(axis=2).any(axis=1)
    assert hypervolume(front, np.ones(3)) == pytest.approx(dominated.mean(), abs=0.01)


def test_hypervolume_improvements_are_the_gain_of_adding_each_point() -> None:
    """Against the exact hypervolume of the front with and without the point: fronts with
    dominated members, points beyond the reference or dominated, an empty front."""
    rng = np.random.default_rng(3)
    ref = np.array([1.0, 1.2])
    for size in (0, 1, 2, 5, 9):
        front = rng.uniform(0, 1.1, (size, 2))
        points = rng.uniform(-0.2, 1.4, (40, 2))
        base = hypervolume(front[pareto_indices(front)], ref) if size else 0.0
        want = [hypervolume(np.vstack([front, p]), ref) - base for p in points]
        assert hypervolume_improvements_2d(front, ref, points) == pytest.approx(want)


def test_hypervolume_curve_is_the_front_of_each_prefix() -> None:
    from skilang.model import Objective
    from skilang.runtime.learning.evaluation import Evaluation
    from skilang.runtime.learning.summary import hypervolume_curve

    rng = np.random.default_rng(4)
    objectives = [
        Objective(name="a", direction="maximize", terms=[]),
        Objective(name="b", direction="minimize", terms=[]),
    ]
    values = rng.normal(size=(60, 2))
    values[7] = np.nan
    evs = [
        Evaluation(i, {}, {"a": float(v[0]), "b": float(v[1])}, [], 0.0, 0.0)
        for i, v in enumerate(values)
    ]
    ref = np.array([3.0, 3.0])
    curve = hypervolume_curve(evs, objectives, ref)
    losses = np.column_stack([-values[:, 0], values[:, 1]])
    for k in (1, 7, 8, 30, 60):
        idx = pareto_indices(losses[:k])
        assert curve[k - 1] == pytest.approx(hypervolume(losses[:k][idx], ref))
    assert all(b >= a for a, b in itertools.pairwise(curve))


# ---- the search space and priors ---------------------------------------------------------------


def test_initial_design_follows_the_priors(peg: CompileResult) -> None:
    assert peg.scenario is not None
    space = SearchSpace(peg.scenario.parameters)
    rng = np.random.default_rng(0)
    forces = np.array([space.sample_prior(rng)["peg_insertion.force"] for _ in range(3000)])
    assert forces.min() >= -10.0 and forces.max() <= 0.0
    from scipy.stats import truncnorm

    # normal(-3, 4) N truncated to [-10, 0] (mean -4.17), not uniform (mean -5)
    expected = truncnorm((-10 + 3) / 4, (0 + 3) / 4, loc=-3, scale=4)
    assert forces.mean() == pytest.approx(expected.mean(), abs=0.15)
    assert forces.std() == pytest.approx(expected.std(), abs=0.15)
    radii = np.array([space.sample_uniform(rng)["peg_insertion.radius"] for _ in range(3000)])
    assert radii.mean() == pytest.approx(0.035, abs=0.003)


@pytest.mark.parametrize("backend", ["random", "optuna", "hypermapper"])
@pytest.mark.slow
def test_backends_ask_and_tell_in_batches(peg: CompileResult, backend: str, tmp_path: Path) -> None:
    """Every back end suggests in-range points in batches, learns from results, survives a
    constant objective and failed evaluations, and starts from the same prior design."""
    assert peg.scenario is not None
    space = SearchSpace(peg.scenario.parameters)
    opt = make_optimizer(
        backend, {"initial_samples": 4}, space, 2, 7, budget=16, workers=2, workdir=tmp_path
    )
    reference = make_optimizer("random", {"initial_samples": 4}, space, 2, 7, budget=16, workers=2)
    first = [s.params for s in reference.ask(4)]
    seen = []
    try:
        while len(seen) < 16:
            batch = opt.ask(2)
            assert batch, f"{backend} suggested nothing after {len(seen)}"
            for s in batch:
                for p in space.parameters:
                    assert p.low is not None and p.high is not None
                    assert p.low <= s.params[p.name] <= p.high
                force = float(s.params["peg_insertion.force"])
                losses = None if len(seen) == 5 else [(force + 3.0) ** 2, 0.0]
                opt.tell(s.key, s.params, losses)
                seen.append(s.params)
    finally:
        opt.close()
    assert seen[:4] == first
    if backend == "hypermapper":
        # no fallback exists (a dead child raises): HyperMapper itself made the suggestions
        log = (tmp_path / "hypermapper.log").read_text()
        assert "optimization iteration" in log.lower(), log[-2000:]


# ---- rewards and objectives --------------------------------------------------------------------


def _padded(trace: Trace, n: int) -> Trace:
    """The trace held at its last row up to n rows (the arm holding still)."""

    def pad(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a, np.repeat(a[-1:], n - len(a), axis=0)])

    return Trace(
        pad(trace.t), pad(trace.tool), pad(trace.reference), pad(trace.wrench),
        pad(trace.contact), pad(trace.tau), pad(trace.q), pad(trace.dq),
        {k: pad(v) for k, v in trace.objects.items()},
        {k: pad(v) for k, v in trace.orientations.items()},
    )  # fmt: skip


@pytest.mark.slow
def test_ending_early_does_not_change_an_objective(peg: CompileResult) -> None:
    """A successful insertion ends the episode at ~12 s of 18; its objectives equal the sums
    over the whole horizon with the final state held (and the completion value paid)."""
    assert peg.task and peg.tree and peg.scenario
    world = sample_world(peg.task, 0, 1)
    horizon, rates = 18.0, Rates()
    result = run_episode(peg.task, peg.tree, world, make_controller, SEARCH, horizon, rates)
    assert result.success and result.duration_s < 14.0
    values = episode_objectives(
        peg.task, peg.scenario.objectives, result, horizon, rates.control_dt
    )
    n = round(horizon / rates.control_dt)
    full = replace(result, trace=_padded(result.trace, n))
    view = EpisodeView(peg.task, full)
    scale = rates.control_dt / REWARD_STEP_S
    for objective in peg.scenario.objectives:
        expected = 0.0
        for spec in objective.terms:
            if spec.name == "task_completion":
                paid = n - len(result.trace.t)
                expected += spec.weight * float(spec.args.get("value", 1.0)) * paid * scale
            else:
                expected += spec.weight * float(compute(view, spec).steps.sum()) * scale
        assert values[objective.name] == pytest.approx(expected, rel=1e-9)
    assert values["insertion"] > 0 and values["force"] > 0


# ---- whole runs --------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_killed_run_resumes_without_loss_or_repeats(tmp_path: Path) -> None:
    """kill -9 in the middle of a real run (2 workers); --resume completes the budget; the
    completed evaluations before the kill are kept unchanged and no id repeats."""
    BUDGET = 24  # ~0.4 s per evaluation: the kill lands mid-run
    out = tmp_path / "run"
    task = str(peg_without_requirement(tmp_path))
    kill_and_resume(out, BUDGET, "--workers", "2", task=task)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["evaluations"] == BUDGET and summary["front"]
    for name in ("pareto.csv", "pareto.png", "progress.png", "run.json", "plan.txt", "bt.xml"):
        assert (out / name).exists(), name
    # the operator's choice, listed and run
    listed = skilang("pareto", str(out), "--json")
    assert listed.returncode == 0
    front = json.loads(listed.stdout)["front"]
    assert front[0]["rank"] == 0
    run = skilang("run", task, "--policy", f"{out}#0", "--episode", "3", "--json")
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["parameters"] == pytest.approx(front[0]["params"])


@pytest.mark.slow
def test_a_dead_pool_worker_costs_no_evaluation(peg: CompileResult) -> None:
    """kill -9 of one of two pool workers in mid-evaluation breaks the whole pool: both
    evaluations in flight are run again on a fresh pool and come back complete, equal to the
    in-process ones."""
    assert peg.task and peg.tree and peg.scenario
    problem = Problem(peg.task, peg.tree, peg.scenario, seed=3, worlds=3, horizon_s=18.0)
    requests = [Request(0, {}), Request(1, dict(SEARCH))]
    executor = ProcessExecutor(problem, 2)
    try:
        futures = [executor.submit(r) for r in requests]
        deadline = time.time() + 120
        workers: list[int] = []
        while len(workers) < 2 and time.time() < deadline:
            servers = [c for c in children(os.getpid()) if b"forkserver" in cmdline(c)]
            workers = [w for s in servers for w in children(s)]
            time.sleep(0.02)
        assert len(workers) == 2, "the pool's workers did not start"
        time.sleep(1.0)  # both are inside their first episodes
        assert not any(f.done() for f in futures)
        os.kill(workers[0], signal.SIGKILL)
        results = [f.result(timeout=300) for f in futures]
    finally:
        executor.shutdown()
    for request, got in zip(requests, results, strict=True):
        assert_same_evaluation(got, evaluate(problem, request))


@pytest.mark.slow
def test_learning_with_hypermapper_in_the_loop(tmp_path: Path) -> None:
    """The real loop with HyperMapper's GP past its initial design: batches of 2, isolated
    (its output goes to the run's optimizer/hypermapper.log, not ours)."""
    from skilang.runtime.learning.loop import learn

    result = learn(
        str(peg_without_requirement(tmp_path)),
        out=tmp_path / "hm",
        evaluations=6,
        worlds=1,
        workers=1,
        optimizer="hypermapper",
        episode_s=2.0,
        options={"initial_samples": 2, "local_search_random_points": 200},
    )
    assert len(result.evaluations) == 6
    log = (tmp_path / "hm" / "optimizer" / "hypermapper.log").read_text()
    assert "optimization iteration" in log.lower()
    assert result.summary["front"]


def _synthetic(task_file: str, n: int, success: bool):  # type: ignore[no-untyped-def]
    """A compiled task, its world 0 and an episode result with an n-row zero trace."""
    from skilang.runtime.episode import EpisodeResult
    from skilang.runtime.trace import TraceRecorder

    compiled = compile_file(str(ROOT / "tasks" / task_file))
    assert compiled.task is not None
    world = sample_world(compiled.task, 0, 0)
    import mujoco

    from skilang.runtime.scene import build_scene

    scene = build_scene(compiled.task, world)
    assert scene.robot is not None
    recorder = TraceRecorder(
        mujoco.MjData(scene.model), n, scene.free_bodies, scene.robot_geoms, scene.robot.arm.n
    )
    result = EpisodeResult(
        success=success,
        status="success" if success else "timeout",
        duration_s=n * 0.002,
        horizon_s=n * 0.002,
        wall_s=0.0,
        failed_step=None,
        message="",
        trace=recorder.trace,
        world=world,
    )
    return compiled, world, result


def test_reward_terms_follow_their_formulas() -> None:
    from skilang.model import RewardTerm

    compiled, world, result = _synthetic("push.sk", 4, success=True)
    task, tr = compiled.task, result.trace
    view = EpisodeView(task, result)
    goal = world.obj("push_goal").position
    tr.tool[:] = goal + np.array([0.0, 0.0, 0.1])
    tr.reference[:] = tr.tool + np.array([0.03, 0.0, 0.04])  # 5 cm from the tool
    tr.wrench[:] = [3.0, -4.0, 5.0, 1.0, 1.0, 1.0]
    yaw = np.pi / 2
    tr.orientations["crate"][:] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    tr.objects["crate"][:] = goal + np.array([0.02, 0.0, 0.0])  # the body origin is its pose
    completion = compute(view, RewardTerm(name="task_completion", args={"value": 8.0}))
    assert completion.steps.sum() == 0.0 and completion.tail == 8.0
    to_goal = compute(view, RewardTerm(name="ee_distance_to_goal", args={"width": 0.4}))
    assert to_goal.steps == pytest.approx(np.exp(-0.5 / 0.16 * 0.01))
    ref = compute(view, RewardTerm(name="ee_distance_to_reference", args={"width": 0.05}))
    assert ref.tail == pytest.approx(np.exp(-0.5 / 0.0025 * 0.0025))
    assert compute(view, RewardTerm(name="applied_wrench")).tail == pytest.approx(12.0)
    position = compute(
        view,
        RewardTerm(name="object_pose_divergence", args={"object": "crate", "width": 0.1}),
    )
    assert position.tail == pytest.approx(np.exp(-0.5 / 0.01 * 0.02))
    angle = compute(
        view,
        RewardTerm(
            name="object_pose_divergence",
            args={"object": "crate", "component": "orientation", "width": 0.5},
        ),
    )
    assert angle.tail == pytest.approx(np.exp(-0.5 / 0.25 * (np.pi / 2)))
    # the box term on the peg task: zero distance on the hole's axis, inside the box
    compiled, world, result = _synthetic("peg_in_hole.sk", 2, success=False)
    top = world.obj("box").position
    result.trace.tool[0] = top - np.array([0.0, 0.0, 0.01])  # in the hole
    result.trace.tool[1] = top + np.array([0.03, 0.0, 0.04])  # 5 cm from the hole's top
    box = compute(
        EpisodeView(compiled.task, result),
        RewardTerm(name="ee_distance_to_box", args={"width": 2.0, "min_dist": 0.006}),
    )
    assert box.steps == pytest.approx([1 / (2 * 0.006), 1 / (2 * (0.05 + 0.006))])
    no = compute(EpisodeView(compiled.task, result), RewardTerm(name="task_completion"))
    assert no.tail == 0.0


def test_a_start_can_be_fixed_and_the_rest_stays_random(peg: CompileResult) -> None:
    assert peg.task is not None
    a = sample_world(peg.task, 3, 5, "all", start="u7")
    b = sample_world(peg.task, 3, 5, "all")
    assert a.starts == {"arm.start": "u7"}
    assert a.samples == b.samples  # the same noise: only the start is fixed


@pytest.mark.slow
def test_evaluate_reports_per_start(tmp_path: Path) -> None:
    r = skilang(
        "evaluate", "tasks/peg_in_hole.sk", "--baseline", "random", "--sets", "2",
        "--starts", "unknown", "--episodes", "1", "--episode", "2", "--workers", "1",
        "--out", str(tmp_path), "--json",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["start_names"] == [f"u{i}" for i in range(1, 11)]
    assert len(report["sets"]) == 2
    for s in report["sets"]:
        assert set(s["per_start"]) == set(report["start_names"])
        assert s["episodes"] == 10
        assert set(s["objectives"]) == {"insertion", "force"}
    assert Path(report["file"]).name == "evaluation-random-unknown.json"
    assert json.loads(Path(report["file"]).read_text())["sets"][0]["label"] == "random-0"
