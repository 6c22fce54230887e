"""A whole learning run against its lower bound: MuJoCo alone stepping the same episodes.

    python benchmarks/full_run_bench.py [--task tasks/peg_in_hole.sk] [--evaluations 400]
        [--worlds 7] [--episode 18] [--workers K] [--executor local|ray] [--replay 60]
        [--seed 0] [--out DIR] [--quick]

Runs one real `skilang learn` (the task's optimiser, the paper's budget by default; `--quick`
is 40 x 7) and times it from start to summary. Then the lower bound: the time plain `mj_step`
needs for all the run's episodes, split over the cores. Every episode's simulated length is in
evaluations.csv; the physics' cost per simulated second is measured here by re-running
`--replay` episodes drawn at random from the run (our episode loop, checked to reproduce the
recorded status) and replaying their torques with bare `mj_step` in a fresh copy of the scene
(benchmarks/episode_bench.py), one process, nothing else running. Prints

- bound = (simulated seconds of the run) x (mj_step seconds per simulated second) / cores,
- the run's wall time as a multiple of it (target: at most 3),
- where the rest goes: our episode loop vs mj_step on the same episodes (per-episode overhead),
  the workers' busy share of the wall time (parallel efficiency), the optimiser's share, and the
  driver's bookkeeping.
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from episode_bench import StepHook, capture, replay

from skilang.compiler import compile_file
from skilang.runtime.control_adapter import make_controller
from skilang.runtime.episode import EpisodeResult, Rates, run_episode
from skilang.runtime.learning.loop import learn
from skilang.runtime.world import sample_world


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="tasks/peg_in_hole.sk")
    ap.add_argument("--evaluations", type=int, default=400)
    ap.add_argument("--worlds", type=int, default=7)
    ap.add_argument("--episode", type=float, default=18.0, help="episode length (s)")
    ap.add_argument("--quick", action="store_true", help="40 evaluations x 7 worlds")
    ap.add_argument("--workers", type=int, default=None, help="default: the executor's")
    ap.add_argument("--executor", choices=("local", "ray"), default="local")
    ap.add_argument("--replay", type=int, default=60, help="episodes replayed for the bound")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    if args.quick:
        args.evaluations = 40
    cores = os.cpu_count() or 1
    out = args.out or Path(tempfile.mkdtemp(prefix="skilang-fullrun-")) / "run"

    t0 = time.perf_counter()
    result = learn(
        args.task,
        out=out,
        evaluations=args.evaluations,
        worlds=args.worlds,
        episode_s=args.episode,
        workers=args.workers,
        seed=args.seed,
        executor=args.executor,
    )
    wall = time.perf_counter() - t0

    compiled = compile_file(args.task)
    assert compiled.task and compiled.tree and compiled.scenario
    task = compiled.task
    records = result.evaluations
    simulated = sum(ev.sim_s for ev in records)
    busy = sum(ev.wall_s for ev in records)
    episodes = [(ev, w.index, w.status) for ev in records for w in ev.worlds]

    # the physics alone, on a random sample of the run's own episodes
    rates = Rates()
    sample = random.Random(args.seed).sample(episodes, min(args.replay, len(episodes)))
    ours_s, raw_s, sim_s, mismatches = [], [], [], 0
    for ev, index, status in sample:
        world = sample_world(task, args.seed, index, "known")

        def episode(
            seconds: float, on_step: StepHook | None = None, world=world, params=ev.params
        ) -> EpisodeResult:
            return run_episode(
                task, compiled.tree, world, make_controller, params, seconds, rates,
                on_step=on_step,
            )  # fmt: skip

        run = episode(args.episode)  # timed without the capturing hook
        mismatches += run.status != status
        ours_s.append(run.wall_s)
        # the full control vector (arm torques and gripper commands) as the replay needs it
        _, controls = capture(episode, args.episode)
        raw_s.append(replay(task, world, controls, rates.physics_per_control)[0])
        sim_s.append(len(run.trace.t) * rates.control_dt)
    ours, raw, sim = (np.array(x) for x in (ours_s, raw_s, sim_s))
    per_sim = raw.sum() / sim.sum()
    boot = np.random.default_rng(args.seed).integers(0, len(raw), (2000, len(raw)))
    low, high = np.percentile(raw[boot].sum(1) / sim[boot].sum(1), [2.5, 97.5])
    raw_total = simulated * per_sim
    bound = raw_total / cores
    timing = result.timing
    workers = result.summary["settings"]["workers"]

    print(
        f"{task.name}: {len(records)} evaluations x {args.worlds} worlds "
        f"({len(episodes)} episodes of up to {args.episode:g} s), optimizer "
        f"{result.summary['settings']['optimizer']}, executor {args.executor}, {workers} "
        f"workers, {cores} cores"
    )
    print(f"  simulated in all            {simulated:10.1f} s")
    print(
        f"  mj_step per simulated s     {per_sim * 1e3:10.2f} ms  (95 % CI {low * 1e3:.2f}-"
        f"{high * 1e3:.2f}; {len(sample)} replayed episodes, {mismatches} status mismatches)"
    )
    print(f"  MuJoCo alone, one core      {raw_total:10.1f} s")
    print(f"  bound = that / {cores} cores     {bound:10.1f} s")
    print(f"  our run, wall               {wall:10.1f} s")
    print(f"  ratio wall / bound          {wall / bound:10.2f}   (target <= 3)")
    print(f"    our episode / mj_step     {ours.sum() / raw.sum():10.2f}   (same episodes)")
    print(
        f"    cores busy with episodes  {busy / (wall * cores):10.1%}"
        f"   ({busy:.1f} s of episodes in {wall:.1f} s x {cores} cores)"
    )
    print(
        f"    optimizer                 {timing['optimizer_s']:10.1f} s  "
        f"({timing['optimizer_s'] / wall:.1%} of the wall time)"
    )
    print(f"  run directory: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
