"""The tables of docs/results.md for one finished paper experiment, in Markdown.

    python docs/experiments/results_tables.py FOLDER

FOLDER is an experiment folder of docs/experiments/paper.py (e.g. docs/results/paper/peg_in_hole)
holding results.json and each run's validation-known.json. Prints the success table (median
[interquartile range] per set, from the known and the unknown starts), the front sizes, one row
per run (its front, how many solutions met the requirement on their validation's fresh worlds
and their range, every front solution's known / unknown success) and the chosen solutions with
their parameters in the units the task (tasks/TASK.sk) declares, so that the page is rebuilt
from the records alone.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

from paper import success_table  # beside this script: the experiment's own table

from skilang.compiler import compile_file
from skilang.units import display_unit, shown_value


def _percent(rate: float) -> str:
    return f"{100 * rate:.0f}"


def _run_rows(folder: Path, results: dict[str, Any]) -> list[str]:
    rows = [
        "| run | front | validated on fresh known-start worlds: solutions >= the requirement "
        "| every front solution, known / unknown success (%) |",
        "|---|---|---|---|",
    ]
    for r, solutions in enumerate(results["front_solutions"]):
        path = folder / f"run-{r}" / "validation-known.json"
        validation = json.loads(path.read_text()) if path.is_file() else None
        cells = ", ".join(f"{_percent(s['known'])}/{_percent(s['unknown'])}" for s in solutions)
        if validation is None or not validation["solutions"]:
            checked = "not validated"
        else:
            rates = [s["success_rate"] for s in validation["solutions"]]
            met = sum(s["meets_requirement"] for s in validation["solutions"])
            low, high = _percent(min(rates)), _percent(max(rates))
            checked = f"{met} of {len(rates)} ({low}-{high} %)"
        rows.append(f"| {r} | {len(solutions)} | {checked} | {cells} |")
    return rows


def _chosen_rows(results: dict[str, Any], task_file: Path) -> list[str]:
    compiled = compile_file(str(task_file))
    assert compiled.scenario is not None, f"{task_file} has nothing to learn"
    parameters = compiled.scenario.parameters
    heads = [f"{p.name} ({display_unit(p.unit, p.declared_unit)})" for p in parameters]
    rows = [
        "| run | chosen | " + " | ".join(heads) + " | validated (known) | known | unknown |",
        "|" + "---|" * (len(heads) + 5),
    ]
    for r, chosen in enumerate(results["chosen"]):
        values = [
            shown_value(chosen["params"][p.name], p.unit, p.type, p.declared_unit, digits=3).split(
                " "
            )[0]
            for p in parameters
        ]
        checked = chosen.get("validated_known")
        if checked:
            low, high = checked["interval_95"]
            validated = (
                f"{_percent(checked['success_rate'])} % [{_percent(low)}-{_percent(high)}] "
                f"of {checked['episodes']}"
            )
        else:
            validated = "-"
        rows.append(
            f"| run-{r} | {chosen['label']} | "
            + " | ".join(values)
            + f" | {validated} | {_percent(chosen['known'])} % | {_percent(chosen['unknown'])} % |"
        )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    args = ap.parse_args()
    folder: Path = args.folder
    results = json.loads((folder / "results.json").read_text())
    # paper.py runs the task of that name in tasks/
    task_file = Path(__file__).resolve().parents[2] / "tasks" / f"{results['task']}.sk"
    sizes = results["front_sizes"]
    lines = [
        *success_table(results),
        "",
        f"Front sizes {', '.join(map(str, sizes))}: {statistics.mean(sizes):.1f} on average.",
        "",
        *_run_rows(folder, results),
        "",
        *_chosen_rows(results, task_file),
    ]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
