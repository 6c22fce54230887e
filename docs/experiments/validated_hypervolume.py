"""Two paper experiments' fronts compared as validated: per learning run, the hypervolume of the
front solutions that met the success requirement on their validation's fresh worlds, at their
validated objective means.

    python docs/experiments/validated_hypervolume.py A B [--names a b]

A and B are experiment folders of docs/experiments/paper.py (e.g. docs/results/paper-unraced/
peg_in_hole, learned before racing was the default, and docs/results/paper/peg_in_hole), each
holding run-R/validation-known.json. One reference point for both (per objective the worst
validated value of either plus 10 % of the range), so the two are measured alike; the runs are
paired by seed (run r is seeded r in both). Prints per run the front, how many solutions met
the requirement and the hypervolume, then per experiment the median and the share of solutions
that met it.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from skilang.runtime.learning.pareto import hypervolume


def _runs(folder: Path) -> dict[str, dict[str, Any]]:
    return {
        r.name: json.loads((r / "validation-known.json").read_text())
        for r in sorted(folder.glob("run-*"))
        if (r / "validation-known.json").is_file()
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs=2, type=Path, metavar="FOLDER")
    ap.add_argument("--names", nargs=2, default=None, metavar="NAME")
    args = ap.parse_args()
    names = args.names or [str(f) for f in args.folders]
    runs = {name: _runs(folder) for name, folder in zip(names, args.folders, strict=True)}
    some = next(v for r in runs.values() for v in r.values())
    sense = {o["name"]: o["direction"] for o in some["objectives"]}

    def losses(solution: dict[str, Any]) -> list[float]:
        o = solution["objectives"]
        return [-o[k] if d == "maximize" else o[k] for k, d in sense.items()]

    def met(v: dict[str, Any]) -> list[dict[str, Any]]:
        return [s for s in v["solutions"] if s["success_rate"] >= v["required_success"]]

    every = np.array([losses(s) for r in runs.values() for v in r.values() for s in met(v)])
    low, high = every.min(axis=0), every.max(axis=0)
    reference = high + 0.1 * (high - low)
    print(f"objectives {', '.join(f'{k} ({d})' for k, d in sense.items())}; reference {reference}")
    for name, per_run in runs.items():
        volumes, good, total = [], 0, 0
        for run, v in per_run.items():
            kept = met(v)
            hv = hypervolume(np.array([losses(s) for s in kept]), reference) if kept else 0.0
            volumes.append(hv)
            good, total = good + len(kept), total + len(v["solutions"])
            print(f"  {name} {run}: front {len(v['solutions'])}, met {len(kept)}, HV {hv:.4g}")
        if volumes:
            print(
                f"{name}: {len(volumes)} runs, validated HV median {statistics.median(volumes):.4g}"
                f", {good} of {total} solutions met the requirement"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
