"""`random`: uniform sampling of the ranges, the baseline (after the prior initial design).

It learns nothing from results, the constraint (a result's `violation`) included: its draws
are the same with or without a requirement, which makes it the baseline a constrained back end
is measured against."""

from __future__ import annotations

import numpy as np

from skilang.runtime.learning.optimizers.base import (
    Backend,
    Losses,
    Optimizer,
    OptimizerRun,
    Suggestion,
    Violation,
)
from skilang.runtime.learning.space import Params, SearchSpace, Value
from skilang.schema import BUILTIN_OPTIMIZERS

#: How far past the observed results a resumed run looks for the index of an observed draw:
#: results that were in flight when the run stopped leave gaps at most this wide.
_LOOKAHEAD = 4096


class RandomOptimizer(Optimizer):
    """Draw i (i = 0, 1, ... after the initial design) comes from a generator seeded by
    (seed, initial_samples + i): a resumed run recognises the draws it has results for and asks
    exactly the others, in order, as the uninterrupted run would have."""

    name = "random"

    def __init__(
        self, space: SearchSpace, n_objectives: int, seed: int, initial_samples: int
    ) -> None:
        super().__init__(space, n_objectives, seed, initial_samples)
        self._next = self.initial_samples  # the next index to draw
        self._done: set[int] = set()  # observed indices at or past _next
        self._draws: dict[tuple[Value, ...], list[int]] = {}  # key -> indices, for resuming
        self._drawn = self.initial_samples  # _draws holds the indices below this

    def _draw(self, index: int) -> Params:
        return self.space.sample_uniform(np.random.default_rng([self.seed, index, 2]))

    def _observe(
        self, params: Params, losses: Losses, design: int | None, violation: Violation
    ) -> None:
        if design is not None:
            return
        key = self.space.key(params)
        limit = self.initial_samples + len(self.history) + _LOOKAHEAD
        while key not in self._draws and self._drawn < limit:
            self._draws.setdefault(self.space.key(self._draw(self._drawn)), []).append(self._drawn)
            self._drawn += 1
        same = self._draws.get(key)
        if same:
            self._done.add(same.pop(0))
            if not same:
                del self._draws[key]

    def _ask(self, n: int) -> list[Suggestion]:
        out = []
        for _ in range(n):
            while self._next in self._done:
                self._done.discard(self._next)
                self._next += 1
            out.append(self._register(self._draw(self._next)))
            self._next += 1
        return out


def _create(run: OptimizerRun) -> RandomOptimizer:
    return RandomOptimizer(run.space, run.n_objectives, run.seed, run.initial_samples)


#: The entry point `random` of the group `skilang.optimizers` (its options: skilang.schema).
BACKEND = Backend(BUILTIN_OPTIMIZERS["random"], _create)
