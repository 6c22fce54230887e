"""The live progress display of `skilang learn` (rich, on stderr)."""

from __future__ import annotations

import sys

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Column

from skilang.runtime.learning.loop import Progress as LoopProgress


def _eta(seconds: float | None) -> str:
    if seconds is None:
        return "eta -"
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"eta {h:d}:{m:02d}:{s:02d}"


def _fixed() -> Column:
    return Column(no_wrap=True, overflow="ignore")


class ProgressDisplay:
    def __init__(self) -> None:
        self.console = Console(file=sys.stderr)
        # on a narrow terminal the long info column gives way, not the counts (its front comes
        # first: it shows)
        self.progress = Progress(
            TextColumn("learning", table_column=_fixed()),
            BarColumn(bar_width=20),
            MofNCompleteColumn(table_column=_fixed()),
            TextColumn("{task.fields[unit]}", table_column=_fixed()),
            TimeElapsedColumn(table_column=_fixed()),
            TextColumn("{task.fields[eta]}", table_column=_fixed()),
            TextColumn(
                "{task.fields[info]}",
                table_column=Column(no_wrap=True, overflow="ellipsis", ratio=1),
            ),
            console=self.console,
            transient=False,
            expand=True,  # the info column (ratio 1) takes what is left of the width
        )
        self.task = self.progress.add_task("learn", total=None, unit="", eta="", info="starting")

    def start(self) -> None:
        self.progress.start()

    def stop(self) -> None:
        self.progress.stop()

    def update(self, p: LoopProgress) -> None:
        best = "  ".join(f"{k} {v:.4g}" for k, v in p.best.items())
        last = ""
        if p.last is not None:
            last = f"  last: {p.last.successes}/{len(p.last.worlds)} ok"
        feasible = "" if p.feasible is None else f" of {p.feasible} feasible"
        self.progress.update(
            self.task,
            total=p.budget,
            completed=p.done,
            unit=p.unit,
            eta=_eta(p.eta_s),
            info=f"front {p.front_size}{feasible}{last}  best {best}",
        )
