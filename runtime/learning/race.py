"""Racing an evaluation over worlds: spend worlds where they decide something.

At an operator's budget (a few worlds per evaluation) a success rate is luck: 3 of 3 worlds
is a 95 % Wilson interval of [44, 100] %. A raced run (`race N` in the learn block) gives an
evaluation its worlds in stages, as intensification does in SMAC3 and racing in irace: one
world first, then `worlds` (W) at a time, up to N. After each stage the race stops

- when the requirement can no longer be met: even if every one of the N worlds left
  succeeded, the N worlds would not meet it (`evaluation.Requirement.met`: the lower end of
  the rate's Wilson interval at RACE_Z at the rate; under a 90 % requirement and N < 25, a
  single failure);
- when it is unlikely to be met: the upper end of the success rate's Wilson interval at
  `RACE_Z` is below the required rate (one failure in the first world stops a 90 % race);
- when the evaluation could not enter the front anyway: its objectives, as measured so far,
  are dominated by the front of the evaluations before it;

and otherwise goes on until N. Only an evaluation whose N worlds meet the requirement counts
as meeting it: the front holds only those. Every decision reads the evaluation's own worlds
and the evaluations recorded before it, so a race is as deterministic as the loop that runs
it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skilang.runtime.learning.evaluation import Evaluation, Requirement
from skilang.runtime.learning.wilson import RACE_Z, wilson_interval


@dataclass(frozen=True)
class Race:
    """The race of a run requiring success `rate` (a fraction) over up to `most` worlds (N),
    adding `stage` worlds (W) at a time after the first."""

    rate: float
    most: int
    stage: int

    #: the worlds an evaluation's race starts with
    first: int = 1

    def more(self, ev: Evaluation, losses: list[float] | None, front: np.ndarray) -> int:
        """How many more worlds `ev` gets (0: its race is over). `losses`: its objectives as
        losses (None: it has none, no usable world); `front`: the losses of the front of the
        evaluations before it (rows)."""
        n, successes = len(ev.worlds), ev.successes
        if ev.error or losses is None or n >= self.most:
            return 0
        if not Requirement(self.rate, self.most).met(successes + self.most - n, self.most):
            return 0  # cannot meet it any more
        if wilson_interval(successes, n, RACE_Z)[1] < self.rate:  # unlikely to meet it
            return 0
        if dominated(np.asarray(losses, dtype=float), front):
            return 0
        return min(self.stage, self.most - n)


def dominated(point: np.ndarray, front: np.ndarray) -> bool:
    """Whether a row of `front` (losses) is no worse than `point` everywhere and better
    somewhere; a point with a non-finite loss is dominated by any front."""
    if len(front) == 0:
        return False
    if not np.isfinite(point).all():
        return True
    return bool(((front <= point).all(axis=1) & (front < point).any(axis=1)).any())
