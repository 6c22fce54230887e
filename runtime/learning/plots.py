"""`pareto.png` (every evaluation and the front) and `progress.png` (objectives and
hypervolume against evaluations), with matplotlib's non-interactive back end; each written to a
tmp file and moved into place (a failed or killed write leaves the previous plot)."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from skilang.model import Objective
from skilang.runtime.learning.evaluation import Evaluation
from skilang.runtime.learning.summary import Front


def write_plots(
    path: Path,
    evaluations: list[Evaluation],
    objectives: list[Objective],
    front: Front,
    hv_curve: list[float],
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ordered = sorted(evaluations, key=lambda e: e.id)
    names = [o.name for o in objectives]
    values = np.array([[e.objectives[n] for n in names] for e in ordered], dtype=float)
    front_values = np.array([[e.objectives[n] for n in names] for e in front.evaluations])
    m = len(names)
    pairs = [(i, j) for i in range(m) for j in range(i + 1, m)] or [(0, 0)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(5 * len(pairs), 4), squeeze=False)
    for ax, (i, j) in zip(axes[0], pairs, strict=True):
        if i == j:  # one objective: value against evaluation
            ax.plot(range(len(values)), values[:, 0], ".", color="0.6")
            ax.set_xlabel("evaluation")
            ax.set_ylabel(names[0])
            continue
        ax.plot(values[:, i], values[:, j], ".", color="0.6", label="evaluations")
        if len(front_values):
            order = np.argsort(front_values[:, i])
            ax.plot(front_values[order, i], front_values[order, j], "o-", color="C3", label="front")
        ax.set_xlabel(f"{names[i]} ({objectives[i].direction})")
        ax.set_ylabel(f"{names[j]} ({objectives[j].direction})")
        ax.legend()
    fig.tight_layout()
    _save(fig, path / "pareto.png")
    plt.close(fig)

    fig, axes = plt.subplots(1, m + 1, figsize=(4 * (m + 1), 3.5), squeeze=False)
    for k, name in enumerate(names):
        ax = axes[0][k]
        ax.plot(values[:, k], ".", color="0.6")
        col = values[:, k]
        sense = np.fmax if objectives[k].direction == "maximize" else np.fmin
        ax.plot(sense.accumulate(np.where(np.isfinite(col), col, np.nan)), color="C0")
        ax.set_title(f"{name} ({objectives[k].direction})")
        ax.set_xlabel("evaluation")
    ax = axes[0][m]
    ax.plot(range(1, len(hv_curve) + 1), hv_curve, color="C2")
    ax.set_title("hypervolume")
    ax.set_xlabel("evaluation")
    fig.tight_layout()
    _save(fig, path / "progress.png")
    plt.close(fig)


def _save(fig: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        fig.savefig(tmp, dpi=100, format="png")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
