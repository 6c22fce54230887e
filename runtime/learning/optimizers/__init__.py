"""Optimiser back ends behind one interface (base.py), chosen by name.

`default` is the back end docs/learning.md's measurement chose (optuna's TPE). The options of
each back end, their kinds, defaults and bounds are skilang.schema.OPTIMIZERS (what the
compiler checks a learn block against): `check_options` holds run.json and the command line
to the same rules.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from skilang.runtime.learning.optimizers.base import (
    Losses,
    Optimizer,
    OptimizerError,
    Suggestion,
    Violation,
)
from skilang.runtime.learning.space import SearchSpace

from skilang.schema import DEFAULT_OPTIMIZER, OPTIMIZERS

#: The back ends: the schema's optimiser names (one source), `default` being an alias.
BACKENDS = tuple(name for name in OPTIMIZERS if name != "default")


def resolve(name: str) -> str:
    return DEFAULT_OPTIMIZER if name == "default" else name


def check_options(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """The options of back end `name` (after `resolve`) with the schema's defaults filled in.
    An option another back end has is ignored (so that `--optimizer` can override the task's
    choice); one no back end has, or a value of the wrong kind or out of bounds, raises
    OptimizerError naming it."""
    name = resolve(name)
    if name not in BACKENDS:
        raise OptimizerError(f"unknown optimizer '{name}' (choose from {', '.join(BACKENDS)})")
    # `initial_samples` (the shared prior design) applies to every back end, random included
    own = {**OPTIMIZERS["default"].args, **OPTIMIZERS[name].args}
    known = {key for t in OPTIMIZERS.values() for key in t.args}
    out: dict[str, Any] = {key: spec.default for key, spec in own.items()}
    for key, value in options.items():
        if key not in known:
            raise OptimizerError(
                f"unknown optimizer option '{key}' (options of {name}: "
                f"{', '.join(sorted(own)) or 'none'})"
            )
        if key not in own:
            continue
        spec = own[key]
        if spec.kind == "int":
            if not isinstance(value, int) or isinstance(value, bool):
                raise OptimizerError(
                    f"{name} option '{key}': expected a whole number, got {value!r}"
                )
            if not spec.bounds.contains(value):
                raise OptimizerError(
                    f"{name} option '{key}': must be {spec.bounds.text()}, got {value}"
                )
        elif spec.kind == "enum" and value not in spec.choices:
            raise OptimizerError(
                f"{name} option '{key}': expected one of {', '.join(spec.choices)}, got {value!r}"
            )
        out[key] = value
    return out


def make_optimizer(
    name: str,
    options: dict[str, Any],
    space: SearchSpace,
    n_objectives: int,
    seed: int,
    *,
    budget: int,
    workers: int,
    workdir: Path | None = None,
) -> Optimizer:
    """The back end `name` with the learn block's `options` (checked: `check_options`).
    Raises OptimizerError when it cannot run (bad options, a missing optional package)."""
    name = resolve(name)
    opts = check_options(name, options)
    initial = int(opts["initial_samples"])
    if name == "random":
        from skilang.runtime.learning.optimizers.random_search import RandomOptimizer

        return RandomOptimizer(space, n_objectives, seed, initial)
    if name == "gp":
        from skilang.runtime.learning.optimizers.gp_backend import GaussianProcessOptimizer

        return GaussianProcessOptimizer(
            space,
            n_objectives,
            seed,
            initial,
            candidates=int(opts["candidates"]),
            acquisition=str(opts["acquisition"]),
        )
    if name == "optuna":
        from skilang.runtime.learning.optimizers.optuna_backend import OptunaOptimizer

        return OptunaOptimizer(space, n_objectives, seed, initial, sampler=str(opts["sampler"]))
    assert name == "hypermapper", f"optimizer '{name}' has no constructor"
    from skilang.runtime.learning.optimizers.hypermapper_backend import HyperMapperOptimizer

    return HyperMapperOptimizer(
        space,
        n_objectives,
        seed,
        initial,
        budget=budget,
        batch=workers,
        model=str(opts["model"]),
        local_search_starting_points=int(opts["local_search_starting_points"]),
        local_search_random_points=int(opts["local_search_random_points"]),
        workdir=workdir,
    )


__all__ = [
    "BACKENDS",
    "DEFAULT_OPTIMIZER",
    "Losses",
    "Optimizer",
    "OptimizerError",
    "Suggestion",
    "Violation",
    "check_options",
    "make_optimizer",
    "resolve",
]
