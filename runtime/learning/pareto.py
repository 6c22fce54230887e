"""Pareto fronts and hypervolume for any number of objectives (all as losses: minimised).

`pareto_indices(losses)`: the non-dominated rows (duplicates kept once). `hypervolume(front,
reference)`: the Lebesgue measure of the region dominated by the front and bounded by the
reference point (points not strictly better than the reference in every objective add
nothing), by recursive slicing along the last objective, exact; fine for the fronts of a
learning run (tens of points, a few objectives).
"""

from __future__ import annotations

import numpy as np


def pareto_indices(losses: np.ndarray) -> list[int]:
    """Indices of the non-dominated rows of `losses` (n, m); NaN rows never qualify."""
    losses = np.asarray(losses, dtype=float)
    if losses.ndim != 2 or len(losses) == 0:
        return []
    rows = np.flatnonzero(np.isfinite(losses).all(axis=1))
    pts = losses[rows]
    # In lexicographic order a point can only be dominated by one before it, and never
    # dominates one before it (that one would equal it), so one pass against the front found
    # so far decides each point: O(n * front) instead of all pairs. A stable sort keeps the
    # first of equal rows, as the row order would.
    front = np.empty((0, pts.shape[1]))
    keep: list[int] = []
    for i in np.lexsort(pts.T[::-1]):
        p = pts[i]
        if len(front):
            le = (front <= p).all(axis=1)
            if (le & (front < p).any(axis=1)).any() or (le & (front >= p).all(axis=1)).any():
                continue  # dominated, or equal to a member
        front = np.vstack([front, p])
        keep.append(int(rows[i]))
    return sorted(keep)


def hypervolume(front: np.ndarray, reference: np.ndarray) -> float:
    """Hypervolume of `front` (k, m) w.r.t. `reference` (m,), both losses."""
    pts = np.asarray(front, dtype=float).reshape(-1, len(reference))
    ref = np.asarray(reference, dtype=float)
    pts = pts[np.all(pts < ref, axis=1)]
    if len(pts) == 0:
        return 0.0
    return _slice(pts, ref)


def _slice(pts: np.ndarray, ref: np.ndarray) -> float:
    m = pts.shape[1]
    if m == 1:
        return float(ref[0] - pts[:, 0].min())
    if m == 2:  # sweep: sort by the first objective, add rectangles
        order = pts[np.argsort(pts[:, 0])]
        volume, best = 0.0, ref[1]
        for x, y in order:
            if y < best:
                volume += (ref[0] - x) * (best - y)
                best = y
        return float(volume)
    order = pts[np.argsort(pts[:, -1])]
    volume = 0.0
    for i in range(len(order)):
        upper = order[i + 1, -1] if i + 1 < len(order) else ref[-1]
        depth = upper - order[i, -1]
        if depth > 0:
            volume += depth * _slice(order[: i + 1, :-1], ref[:-1])
    return float(volume)


def reference_point(losses: np.ndarray) -> np.ndarray:
    """The default reference: per objective the worst finite loss observed, plus 10 % of the
    observed range (so extreme points still count); stated wherever a hypervolume is shown."""
    losses = np.asarray(losses, dtype=float)
    finite = losses[np.isfinite(losses).all(axis=1)]
    if len(finite) == 0:
        return np.zeros(losses.shape[1])
    worst, best = finite.max(axis=0), finite.min(axis=0)
    span = np.where(worst > best, worst - best, np.maximum(np.abs(worst), 1.0))
    return worst + 0.1 * span


def hypervolume_improvements_2d(
    front: np.ndarray, reference: np.ndarray, points: np.ndarray
) -> np.ndarray:
    """The hypervolume each of `points` (n, 2) would add to `front` (k, 2), w.r.t. `reference`
    (2,), all losses; exact and vectorised (for Monte-Carlo expected improvements over many
    posterior draws). The region no front point dominates, within the reference, is a
    staircase of cells: with the front sorted by the first loss (a_1 < ... < a_k, so b_1 > ...
    > b_k), cell i spans [a_i, a_{i+1}) x (-inf, b_i) with a_0 = -inf, a_{k+1} = reference[0],
    b_0 = reference[1]; a point adds its dominated part of each cell."""
    ref = np.asarray(reference, dtype=float)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    f = np.asarray(front, dtype=float).reshape(-1, 2)
    f = f[np.all(f < ref, axis=1)]
    if len(f):
        f = f[pareto_indices(f)]
        f = f[np.argsort(f[:, 0])]
    left = np.concatenate([[-np.inf], f[:, 0]])
    right = np.concatenate([f[:, 0], [ref[0]]])
    top = np.concatenate([[ref[1]], f[:, 1]])
    width = np.clip(right[None, :] - np.maximum(left[None, :], pts[:, :1]), 0.0, None)
    height = np.clip(top[None, :] - pts[:, 1:2], 0.0, None)
    return (width * height).sum(axis=1)
