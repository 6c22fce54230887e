"""Our episode loop against plain MuJoCo stepping of the same scene, measured in one run.

    python benchmarks/episode_bench.py [--task tasks/peg_in_hole.sk] [--set ...] [--seconds S]

Runs one episode of the task (behaviour tree, skills, QP impedance controller, physics), then
replays the controls it applied with bare `mj_step` calls in a fresh copy of the same scene
for the same simulated duration; `--repeat` times, interleaved. The replay applies the FULL
control vector of every control step (the arm's torques and any gripper actuator's position
command) and the gripper's grasp-force limits where a skill changed them, captured once from an
untimed run of the same (deterministic) episode. Prints the best wall time of each, their
ratio (target: 2.0 or better), the spread of the per-run ratios, the real-time factor, and our
overhead per control step. `--task` takes any runnable task (peg_in_hole, push, peg_sorting,
...). `--dynamics pinocchio` runs the controller on pinocchio's state (as on a real arm)
instead of MuJoCo's forward pass.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from skilang.compiler import compile_file
from skilang.model import TaskModel
from skilang.runtime.cli_values import parse_setting
from skilang.runtime.control_adapter import make_controller
from skilang.runtime.episode import EpisodeResult, Rates, run_episode
from skilang.runtime.runner import resolve_settings
from skilang.runtime.scene import build_scene, place_start
from skilang.runtime.world import WorldInstance, sample_world

StepHook = Callable[[mujoco.MjModel, mujoco.MjData, int], None]


@dataclass
class Controls:
    """What an episode applied, per control step: `ctrl` (steps, nu), MuJoCo's full control
    vector (Nm for the arm's motors, m for a gripper's position actuators), and `forcerange`,
    control step -> the actuators' force limits (nu, 2; N) from that step on, where they
    changed (a skill setting the grasp force)."""

    ctrl: np.ndarray
    forcerange: dict[int, np.ndarray]


def capture(run: Callable[..., EpisodeResult], seconds: float) -> tuple[EpisodeResult, Controls]:
    """Runs the episode once with a per-step hook recording what it applied (untimed)."""
    rows: list[np.ndarray] = []
    changes: dict[int, np.ndarray] = {}
    last: list[np.ndarray] = []

    def on_step(model: mujoco.MjModel, data: mujoco.MjData, n: int) -> None:
        rows.append(data.ctrl.copy())
        if not last or not np.array_equal(last[0], model.actuator_forcerange):
            changes[n] = model.actuator_forcerange.copy()
            last[:] = [changes[n]]

    result = run(seconds, on_step)
    return result, Controls(np.array(rows), changes)


def replay(
    task: TaskModel, world: WorldInstance, controls: Controls, k: int
) -> tuple[float, np.ndarray]:
    """Wall time (s) of plain mj_step over the same controls in a fresh copy of the scene,
    `k` physics steps per control step, and the joint positions (rad) it ends at."""
    scene = build_scene(task, world)
    model, data = scene.model, scene.data
    place_start(scene, world)  # the start the episode took, and mj_forward
    ctrl, forcerange, changes = data.ctrl, model.actuator_forcerange, controls.forcerange
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for n, u in enumerate(controls.ctrl):
        ctrl[:] = u
        if n in changes:
            forcerange[:] = changes[n]
        for _ in range(k):
            step(model, data)
    assert scene.robot is not None
    return time.perf_counter() - t0, data.qpos[: scene.robot.arm.n].copy()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="tasks/peg_in_hole.sk")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--seconds", type=float, default=None, help="episode length (default: task)")
    ap.add_argument("--world", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=5, help="interleaved runs of each (best counts)")
    ap.add_argument(
        "--dynamics", choices=["mujoco", "pinocchio"], default="mujoco", help="state source"
    )
    args = ap.parse_args()
    compiled = compile_file(args.task)
    assert compiled.ok and compiled.task and compiled.tree and compiled.scenario
    task = compiled.task
    params = resolve_settings(compiled.scenario, [parse_setting(s) for s in args.set])
    horizon = args.seconds or task.learn_settings.episode_s
    world = sample_world(task, 0, args.world)
    rates = Rates()

    def episode(seconds: float, on_step: StepHook | None = None) -> EpisodeResult:
        return run_episode(
            task, compiled.tree, world, make_controller, params, seconds, rates,
            on_step=on_step, dynamics=args.dynamics,
        )  # fmt: skip

    # Warm-up: one-time costs (imports of py_trees and networkx, the pinocchio model, loading
    # the compiled kernels) are paid once per process, not per episode; a learning run
    # amortises them over thousands.
    episode(0.2)
    captured, controls = capture(episode, horizon)
    ours, raw = [], []
    result = None
    for _ in range(args.repeat):  # interleaved, so that load from elsewhere hits both alike
        result = episode(horizon)
        # the replay is of this episode only if the timed run repeats the captured one
        if not np.array_equal(result.trace.tau, captured.trace.tau):
            print("error: the episode is not deterministic; its replay would differ")
            return 1
        ours.append(result.wall_s)
        wall, q_end = replay(task, world, controls, rates.physics_per_control)
        raw.append(wall)
    assert result is not None
    steps = len(result.trace.t)
    simulated = steps * rates.control_dt
    best_ours, best_raw = min(ours), min(raw)
    ratios = sorted(o / r for o, r in zip(ours, raw, strict=True))
    print(f"task {task.name}, world {args.world}: {result.status} after {result.duration_s:.2f} s")
    print(f"  simulated             {simulated:8.2f} s  ({steps} control steps)")
    print(f"  state source          {args.dynamics}")
    print(f"  replayed controls     {controls.ctrl.shape[1]} per step (model nu)")
    drift = float(np.abs(q_end - result.trace.q[-1]).max()) if steps else 0.0
    print(f"  replay's end vs ours  {drift:.2e} rad (largest joint difference)")
    print(
        f"  our episode loop      {best_ours:8.3f} s wall, best of {args.repeat}"
        f"  (real-time factor {simulated / best_ours:.1f})"
    )
    print(
        f"  plain mj_step replay  {best_raw:8.3f} s wall, best of {args.repeat}"
        f"  (real-time factor {simulated / best_raw:.1f})"
    )
    print(f"  ratio ours / mj_step  {best_ours / best_raw:8.2f}   (best / best; target <= 2.0)")
    print(
        f"  per-run ratios        {ratios[0]:.2f} .. {ratios[-1]:.2f}, "
        f"median {ratios[len(ratios) // 2]:.2f}"
    )
    per_step = (best_ours - best_raw) / max(steps, 1) * 1e6
    print(f"  our overhead per 2 ms control step: {per_step:.0f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
