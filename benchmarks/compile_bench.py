"""Whole-process compile time of a task, against baselines measured in the same run.

    python benchmarks/compile_bench.py [TASK] [--runs N]

Runs `skilang compile TASK` as a fresh process N times and reports the median wall time,
next to (a) a bare Python start-up and (b) Fast Downward's own driver on the emitted PDDL
(what planning alone costs a user who already has PDDL), each also a fresh process. The
target for tasks/peg_in_hole.sk is under 0.5 s.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _time(cmd: list[str], runs: int, cwd: Path) -> list[float]:
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(
            cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        out.append(time.perf_counter() - t0)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task", nargs="?", default=str(ROOT / "tasks" / "peg_in_hole.sk"))
    ap.add_argument("--runs", type=int, default=15)
    args = ap.parse_args()
    exe = Path(sys.executable)
    skilang = [str(exe), "-m", "skilang.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        out = work / "out"
        compile_cmd = [*skilang, "compile", args.task, "-o", str(out)]
        subprocess.run(compile_cmd, check=True, stdout=subprocess.DEVNULL)
        _time(compile_cmd, 2, work)  # warm the file cache and lark's grammar cache
        from skilang.planners.fd_install import locate

        driver = locate().driver
        planner_cmd = [
            str(exe),
            str(driver),
            "--plan-file",
            str(work / "fd_plan"),
            "--alias",
            "lama-first",
            str(out / "domain.pddl"),
            str(out / "problem.pddl"),
        ]
        startup = _time([str(exe), "-c", "pass"], args.runs, work)
        planner = _time(planner_cmd, args.runs, work)
        whole = _time(compile_cmd, args.runs, work)
    med = statistics.median
    print(f"task: {args.task}  ({args.runs} runs each, fresh processes, median)")
    print(f"  python start-up          {med(startup) * 1000:7.1f} ms")
    print(
        f"  Fast Downward alone      {med(planner) * 1000:7.1f} ms   (its own driver, "
        "lama-first, on the emitted PDDL)"
    )
    print(
        f"  skilang compile          {med(whole) * 1000:7.1f} ms   (min "
        f"{min(whole) * 1000:.1f}, max {max(whole) * 1000:.1f})"
    )
    print(f"  ratio compile / Fast Downward alone: {med(whole) / med(planner):.2f}")
    print(f"  ratio compile / python start-up:     {med(whole) / med(startup):.2f}")
    verdict = "meets" if med(whole) < 0.5 else "MISSES"
    print(f"  target < 500 ms: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
