"""The learning loop's cost: simulation vs optimiser time per evaluation, as the run grows.

    python benchmarks/learning_bench.py [--task tasks/peg_in_hole.sk] [--evaluations 400]
        [--worlds 1] [--optimizer default] [--workers 1]

Runs one real learning run, unraced (`race off`: W episodes per evaluation; in-process with
one worker, so the times add up to the wall time)
and reports, for the evaluations 1-25, 26-100 and 101-400, the mean seconds per evaluation
spent simulating (W episodes) and in the optimiser (ask + tell), the optimiser's share of
their sum, and the whole run's wall time and optimiser share (target: at most 15 % at 400).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from skilang.compiler import compile_file
from skilang.runtime.learning.loop import learn
from skilang.runtime.learning.records import RunDirectory
from skilang.runtime.learning.space import SearchSpace

WINDOWS = ((1, 25), (26, 100), (101, 400), (401, 10_000))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="tasks/peg_in_hole.sk")
    ap.add_argument("--evaluations", type=int, default=400)
    ap.add_argument("--worlds", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--optimizer", default="default")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="skilang-learnbench-")) / "run"
    result = learn(
        args.task,
        out=out,
        evaluations=args.evaluations,
        worlds=args.worlds,
        workers=args.workers,
        optimizer=args.optimizer,
        race="off",  # every evaluation W episodes: the windows compare like with like
    )
    compiled = compile_file(args.task)
    assert compiled.scenario is not None
    space = SearchSpace(compiled.scenario.parameters)
    names = [o.name for o in compiled.scenario.objectives]
    rows = RunDirectory(out, space, names, RunDirectory.read_settings(out).requirement).read()
    print(
        f"{args.task}: {len(rows)} evaluations x {args.worlds} worlds, "
        f"optimizer {result.summary['settings']['optimizer']}, {args.workers} worker(s)"
    )
    print(f"  {'evaluations':<14}{'sim s/eval':>12}{'opt s/eval':>12}{'opt share':>11}")
    for lo, hi in WINDOWS:
        window = rows[lo - 1 : hi]
        if not window:
            continue
        sim = sum(ev.wall_s for ev, _ in window) / len(window)
        opt = sum(t for _, t in window) / len(window)
        print(
            f"  {f'{lo}-{min(hi, len(rows))}':<14}{sim:>12.3f}{opt:>12.4f}"
            f"{opt / (sim + opt) * 100:>10.1f}%"
        )
    t = result.timing
    sim = sum(ev.wall_s for ev, _ in rows)
    rest = t["wall_s"] - sim - t["optimizer_s"]
    print(
        f"  whole run: {t['wall_s']:.1f} s wall: simulation {sim:.1f} s, optimizer "
        f"{t['optimizer_s']:.1f} s ({t['optimizer_share'] * 100:.1f} % of the wall time; "
        f"target <= 15 %), records/front/plots {rest:.1f} s"
    )
    print(f"  run directory: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
