"""The optimiser interface: ask for parameter sets, tell their losses (all minimised).

`ask(n)` returns up to n `Suggestion`s (fewer, even none, when the back end waits for results
it needs first, as HyperMapper's synchronous batches do); `tell(key, params, losses, violation)`
reports one, `losses=None` for a failed evaluation; `observe(params, losses, violation)` feeds an
earlier result before the first ask (resuming a run), in the order the run recorded them.

The constraint: `violation` is how far a result misses the task's requirement (the learning
loop passes `required - success_rate`, a fraction), <= 0 meaning feasible; None when the task
has no requirement. Back ends that can model a constraint use it (optuna's samplers, HyperMapper's
feasibility classifier); random search ignores it. Every back end draws
its first `initial_samples` suggestions from the parameters' priors (uniform where none is
declared): the initial design, the one way declared priors reach all of them.

Resuming: design point i is a function of (seed, i) only, so `observe` recognises which design
points an earlier result is (by its exact parameter values, `SearchSpace.key`) and `ask` hands
out the ones never completed, in order: a point that was in flight when the run stopped is
proposed again, a completed one never is, whatever the order the results came back in. Back
ends whose later suggestions are functions of an index too (random) do the same for those;
model-based ones start from the results (their state is a function of the results and the
seed, see each back end).

A back end that cannot run raises `OptimizerError` with its reason: nothing falls back to
another way of suggesting.

Back ends are plug-ins (the entry-point group `skilang.optimizers`, skilang/plugins.py): the
entry point names an `OptimizerBackend`, its options' schema (`spec`) and how to make the
`Optimizer` (`create`); `Backend` is one made of the two.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from skilang.runtime.learning.space import Params, SearchSpace, Value
from skilang.schema import TermSpec


class OptimizerError(RuntimeError):
    """A back end that cannot run (bad options, a missing package, a dead child process): the
    run stops with this message."""


@dataclass(frozen=True)
class Suggestion:
    key: int  # the back end's handle, passed back to `tell`
    params: Params


Losses = list[float] | None
#: How far a result misses the requirement (<= 0: feasible); None: the task has none.
Violation = float | None


def _checked(violation: Violation) -> Violation:
    """A finite float or None: NaN would make every back end's feasibility test false."""
    if violation is None:
        return None
    value = float(violation)
    if not math.isfinite(value):
        raise ValueError(f"a constraint violation must be finite, got {violation!r}")
    return value


def derived_seed(seed: int, *stream: int) -> int:
    """A 32-bit seed for the sub-stream `stream` of `seed` (what numpy's RandomState and the
    libraries built on it accept, whatever the size of the run's seed)."""
    return int(np.random.SeedSequence([seed, *stream]).generate_state(1)[0])


class Optimizer(abc.ABC):
    """Base: the initial design and the bookkeeping every back end shares."""

    name = "optimizer"

    def __init__(
        self, space: SearchSpace, n_objectives: int, seed: int, initial_samples: int
    ) -> None:
        self.space = space
        self.n_objectives = n_objectives
        self.seed = seed
        self.initial_samples = max(0, initial_samples)
        self.asked = 0  # suggestions handed out, observed ones included
        self.history: list[tuple[Params, Losses, Violation]] = []  # told and observed
        self._design_left = list(range(self.initial_samples))  # neither handed out nor observed
        self._design: dict[tuple[Value, ...], list[int]] | None = None  # key -> indices

    def _initial(self, index: int) -> Params:
        """Suggestion `index` of the initial design, reproducible from the seed."""
        return self.space.sample_prior(np.random.default_rng([self.seed, index, 1]))

    @property
    def constrained(self) -> bool:
        """Whether any result so far came with a violation (the task has a requirement)."""
        return any(v is not None for _, _, v in self.history)

    def observe(self, params: Params, losses: Losses, violation: Violation = None) -> None:
        """An earlier result (resume): a design point is marked done, the back end learns it."""
        violation = _checked(violation)
        self.history.append((params, losses, violation))
        self.asked += 1
        if self._design is None:
            self._design = {}
            for i in self._design_left:  # a small discrete space may repeat a point
                self._design.setdefault(self.space.key(self._initial(i)), []).append(i)
        same = self._design.get(self.space.key(params))
        index = same.pop(0) if same else None
        if index is not None:
            self._design_left.remove(index)
        self._observe(params, losses, index, violation)

    def ask(self, n: int) -> list[Suggestion]:
        out: list[Suggestion] = []
        while len(out) < n and self._design_left:
            out.append(self._register(self._initial(self._design_left.pop(0))))
        if len(out) < n:
            out.extend(self._ask(n - len(out)))
        return out

    def _register(self, params: Params) -> Suggestion:
        s = self._suggestion(params)
        self.asked += 1
        return s

    def tell(self, key: int, params: Params, losses: Losses, violation: Violation = None) -> None:
        violation = _checked(violation)
        self.history.append((params, losses, violation))
        self._tell(key, params, losses, violation)

    def close(self) -> None:  # noqa: B027  # most back ends hold nothing
        """Release processes or files the back end holds."""

    # back ends implement these
    def _suggestion(self, params: Params) -> Suggestion:
        """Register an initial-design point with the back end; return its handle."""
        return Suggestion(self.asked, params)

    @abc.abstractmethod
    def _ask(self, n: int) -> list[Suggestion]: ...

    def _tell(  # noqa: B027
        self, key: int, params: Params, losses: Losses, violation: Violation
    ) -> None:
        """Back ends that learn from results override this."""

    def _observe(  # noqa: B027
        self, params: Params, losses: Losses, design: int | None, violation: Violation
    ) -> None:
        """Back ends that learn from results override this (`design`: the design index the
        result is, or None)."""


@dataclass(frozen=True)
class OptimizerRun:
    """What a back end makes the optimiser of one learning run from.

    `space`: the learnable parameters; `n_objectives`: losses per result; `seed`: the run's
    seed (same seed, same suggestions); `options`: the checked options with their defaults
    filled in (`initial_samples` included); `budget`: the run's evaluations; `workers`: its
    parallel evaluations; `workdir`: a folder the back end may keep files in (None: none)."""

    space: SearchSpace
    n_objectives: int
    seed: int
    options: dict[str, Any]
    budget: int
    workers: int
    workdir: Path | None = None

    @property
    def initial_samples(self) -> int:
        return int(self.options["initial_samples"])


class OptimizerBackend(Protocol):
    """What an entry point of the group `skilang.optimizers` names.

    `spec`: the back end's name (the entry point's), what it is and its options (kinds,
    defaults, bounds: what the checker holds a learn block to, and `check_options` the command
    line and run.json). `create(run)` makes the optimiser of one run (`OptimizerRun`). The
    module the entry point names is imported by the checker to read `spec` (when a task names
    the back end), so it should import the runtime only inside `create`."""

    spec: TermSpec

    def create(self, run: OptimizerRun) -> Optimizer: ...


@dataclass(frozen=True)
class Backend:
    """An `OptimizerBackend` of a schema and a function of the run."""

    spec: TermSpec
    make: Callable[[OptimizerRun], Optimizer]

    def create(self, run: OptimizerRun) -> Optimizer:
        return self.make(run)
