"""`optuna`: Optuna's multi-objective samplers through its ask-and-tell interface.

`sampler`: `tpe` (TPESampler(multivariate=True), the default), `gp` (GPSampler; needs the
optional `torch` package) or `nsga2`. The prior initial design is enqueued as fixed trials;
the sampler's own random start-up is set to the same size, so its model starts right after.
Resumed results are added as completed (or failed) trials.

The constraint: a result's violation is stored on its trial as the constraint `success`
(`Trial.set_constraint`; `create_trial(constraints=...)` for resumed results), which every one
of these samplers reads from the trials: TPE ranks infeasible trials below feasible ones (c-TPE),
NSGA-II uses constrained domination, GPSampler a constrained hypervolume improvement. That
is Optuna 5's documented way (the samplers' `constraints_func` is deprecated since 5.0): as the
value lives on the trial, not in a sampler, the fresh sampler of each trial (below) sees it.
A failed evaluation carries no constraint (Optuna ignores constraints of failed trials).

Reproducible and resumable: trial k is sampled by a fresh sampler seeded from (seed, k), so
what a sampler suggests is a function of the seed, the trial's number and the trials finished
before it, not of how much randomness earlier trials drew: a resumed study, rebuilt from the
results, suggests what the uninterrupted one would have from the same results.
"""

from __future__ import annotations

import math
from typing import Any

import optuna
from optuna.distributions import (
    BaseDistribution,
    CategoricalDistribution,
    FloatDistribution,
    IntDistribution,
)

from skilang.runtime.learning.optimizers.base import (
    Backend,
    Losses,
    Optimizer,
    OptimizerError,
    OptimizerRun,
    Suggestion,
    Violation,
    derived_seed,
)
from skilang.runtime.learning.space import Params, SearchSpace
from skilang.schema import BUILTIN_OPTIMIZERS

optuna.logging.set_verbosity(optuna.logging.WARNING)

#: The name of the one constraint, the success requirement, on Optuna's trials.
CONSTRAINT = "success"


def _distributions(space: SearchSpace) -> dict[str, BaseDistribution]:
    out: dict[str, BaseDistribution] = {}
    for p in space.parameters:
        if p.type == "choice":
            out[p.name] = CategoricalDistribution(list(p.choices))
        elif p.type == "int":
            assert p.low is not None and p.high is not None
            out[p.name] = IntDistribution(int(p.low), int(p.high))
        else:
            assert p.low is not None and p.high is not None
            out[p.name] = FloatDistribution(p.low, p.high)
    return out


def make_sampler(kind: str, seed: int, startup: int) -> optuna.samplers.BaseSampler:
    if kind == "tpe":
        return optuna.samplers.TPESampler(
            multivariate=True, seed=seed, n_startup_trials=max(startup, 1)
        )
    if kind == "gp":
        try:
            import torch  # noqa: F401  # GPSampler needs it; say so before a deep ImportError
        except ImportError as exc:
            raise OptimizerError(
                "optuna's sampler gp (GPSampler) needs PyTorch, which is not installed: "
                "pip install torch, or use sampler tpe"
            ) from exc
        return optuna.samplers.GPSampler(seed=seed, n_startup_trials=max(startup, 1))
    if kind == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    raise OptimizerError(f"unknown optuna sampler '{kind}' (tpe, gp, nsga2)")


class OptunaOptimizer(Optimizer):
    name = "optuna"

    def __init__(
        self,
        space: SearchSpace,
        n_objectives: int,
        seed: int,
        initial_samples: int,
        sampler: str = "tpe",
    ) -> None:
        super().__init__(space, n_objectives, seed, initial_samples)
        self.sampler_kind = sampler
        self.distributions = _distributions(space)
        self.study = optuna.create_study(
            directions=["minimize"] * n_objectives, sampler=self._sampler(0)
        )
        self._trials: dict[int, optuna.trial.Trial] = {}

    def _suggestion(self, params: Params) -> Suggestion:
        self.study.enqueue_trial(dict(params), skip_if_exists=False)
        return self._ask_one()

    def _sampler(self, number: int) -> optuna.samplers.BaseSampler:
        """The sampler of trial `number` (see the module's docstring)."""
        return make_sampler(
            self.sampler_kind, derived_seed(self.seed, number, 3), self.initial_samples
        )

    def _ask_one(self) -> Suggestion:
        self.study.sampler = self._sampler(len(self.study.trials))
        trial = self.study.ask(self.distributions)
        self._trials[trial.number] = trial
        params: dict[str, Any] = {name: trial.params[name] for name in self.space.names}
        return Suggestion(trial.number, self.space.clip(params))

    def _ask(self, n: int) -> list[Suggestion]:
        out = []
        for _ in range(n):
            out.append(self._ask_one())
            self.asked += 1
        return out

    def _tell(self, key: int, params: Params, losses: Losses, violation: Violation) -> None:
        trial = self._trials.pop(key)
        if losses is None or not all(math.isfinite(v) for v in losses):
            self.study.tell(trial, state=optuna.trial.TrialState.FAIL)
            return
        if violation is not None:
            trial.set_constraint(CONSTRAINT, violation)
        self.study.tell(trial, list(losses))

    def _observe(
        self, params: Params, losses: Losses, design: int | None, violation: Violation
    ) -> None:
        ok = losses is not None and all(math.isfinite(v) for v in losses)
        self.study.add_trial(
            optuna.trial.create_trial(
                params=dict(params),
                distributions=self.distributions,
                values=list(losses) if ok and losses is not None else None,
                state=optuna.trial.TrialState.COMPLETE if ok else optuna.trial.TrialState.FAIL,
                constraints={CONSTRAINT: violation} if ok and violation is not None else None,
            )
        )


def _create(run: OptimizerRun) -> OptunaOptimizer:
    return OptunaOptimizer(
        run.space,
        run.n_objectives,
        run.seed,
        run.initial_samples,
        sampler=str(run.options["sampler"]),
    )


#: The entry point `optuna` of the group `skilang.optimizers` (its options: skilang.schema).
BACKEND = Backend(BUILTIN_OPTIMIZERS["optuna"], _create)
