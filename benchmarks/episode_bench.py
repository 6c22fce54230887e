"""Our episode loop against plain MuJoCo stepping of the same scene, measured in one run.

    python benchmarks/episode_bench.py [--task tasks/peg_in_hole.sk] [--set ...] [--seconds S]

Runs one episode of the task (behaviour tree, skills, QP impedance controller, physics), then
replays the torques it commanded with bare `mj_step` calls in a fresh copy of the same scene
for the same simulated duration. Prints both wall times, their ratio (target: 2.0 or better)
and the real-time factor, and where the time went per control step.
"""

from __future__ import annotations

import argparse
import sys
import time

import mujoco

from runtime.cli import parse_setting
from runtime.control_adapter import make_controller
from runtime.episode import Rates, run_episode
from runtime.runner import resolve_settings
from runtime.scene import build_scene
from runtime.world import sample_world
from skilang.compiler import compile_file


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="tasks/peg_in_hole.sk")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--seconds", type=float, default=None, help="episode length (default: task)")
    ap.add_argument("--world", type=int, default=0)
    args = ap.parse_args()
    compiled = compile_file(args.task)
    assert compiled.ok and compiled.task and compiled.tree and compiled.scenario
    task = compiled.task
    params = resolve_settings(compiled.scenario, [parse_setting(s) for s in args.set])
    horizon = args.seconds or (task.learning.episode_s if task.learning else 10.0)
    world = sample_world(task, 0, args.world)
    rates = Rates()
    # Warm-up: one-time costs (imports of py_trees and networkx, the pinocchio model) are paid
    # once per process, not per episode; a learning run amortises them over thousands.
    run_episode(task, compiled.tree, world, make_controller, params, 0.2, rates)
    result = run_episode(task, compiled.tree, world, make_controller, params, horizon, rates)
    simulated = len(result.trace.t) * rates.control_dt
    # Baseline: the same scene, the same torques, plain mj_step.
    scene = build_scene(task, world)
    model, data = scene.model, scene.data
    start = world.ref("arm", "start")
    if start is not None:
        data.qpos[:7] = world.joints(start)
    mujoco.mj_forward(model, data)
    k = rates.physics_per_control
    t0 = time.perf_counter()
    for tau in result.trace.tau:
        data.ctrl[:7] = tau
        for _ in range(k):
            mujoco.mj_step(model, data)
    raw = time.perf_counter() - t0
    ours = result.wall_s
    print(f"task {task.name}, world {args.world}: {result.status} after {result.duration_s:.2f} s")
    print(f"  simulated             {simulated:8.2f} s  ({len(result.trace.t)} control steps)")
    print(f"  our episode loop      {ours:8.3f} s wall  (real-time factor {simulated / ours:.1f})")
    print(f"  plain mj_step replay  {raw:8.3f} s wall  (real-time factor {simulated / raw:.1f})")
    print(f"  ratio ours / mj_step  {ours / raw:8.2f}   (target <= 2.0)")
    per_step = (ours - raw) / max(len(result.trace.t), 1) * 1e6
    print(f"  our overhead per 2 ms control step: {per_step:.0f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
