"""Optimiser back ends behind one interface (base.py), chosen by name: the plug-in family
`skilang.optimizers` (skilang/plugins.py).

Each entry point names an `OptimizerBackend`: its options' schema (`spec`) and `create`.
skilang's own (`gp`, `optuna`, `hypermapper`, `random`) are registered in pyproject.toml and
take their options from skilang.schema.BUILTIN_OPTIMIZERS; another installed package adds one
the same way (docs/plugins.md). `default` is an alias of the family's default, the back end
docs/learning.md's measurement chose. skilang.schema.OPTIMIZERS is every name with its
options, what the compiler checks a learn block against: `check_options` holds run.json and
the command line to the same rules.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from skilang.plugins import OPTIMIZER_PLUGINS, NameList, PluginError, PluginFamily
from skilang.runtime.learning.optimizers.base import (
    Backend,
    Losses,
    Optimizer,
    OptimizerBackend,
    OptimizerError,
    OptimizerRun,
    Suggestion,
    Violation,
)
from skilang.runtime.learning.space import SearchSpace
from skilang.schema import DEFAULT_OPTIMIZER, OPTIMIZERS

#: The optimiser back ends, by name.
FAMILY: PluginFamily[OptimizerBackend] = OPTIMIZER_PLUGINS

#: The back ends' names: the schema's optimiser names (one source), without the `default`
#: alias; installed plug-ins included (computed on use).
BACKENDS = NameList(lambda: tuple(name for name in OPTIMIZERS if name != "default"))


def resolve(name: str) -> str:
    return DEFAULT_OPTIMIZER if name == "default" else name


def _known_options(name: str) -> set[str]:
    """Every back end's options (an option of another back end is ignored, not refused). A
    plug-in that cannot be loaded is left out here: it is not the one chosen, and choosing it
    reports why."""
    known: set[str] = set()
    for other in OPTIMIZERS:
        try:
            known.update(OPTIMIZERS[other].args)
        except PluginError:
            if other == name:
                raise
    return known


def check_options(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """The options of back end `name` (after `resolve`) with the schema's defaults filled in.
    An option another back end has is ignored (so that `--optimizer` can override the task's
    choice); one no back end has, or a value of the wrong kind or out of bounds, raises
    OptimizerError naming it (and so does a plug-in whose schema cannot be read)."""
    name = resolve(name)
    if name not in BACKENDS:
        raise OptimizerError(f"unknown optimizer '{name}' (choose from {', '.join(BACKENDS)})")
    try:
        # `initial_samples` (the shared prior design) applies to every back end, random included
        own = {**OPTIMIZERS["default"].args, **OPTIMIZERS[name].args}
        known = _known_options(name)
    except PluginError as exc:
        raise OptimizerError(str(exc)) from exc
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
    Raises OptimizerError when it cannot run (bad options, a missing optional package, a
    plug-in that cannot be loaded or makes no Optimizer)."""
    name = resolve(name)
    opts = check_options(name, options)
    try:
        backend = FAMILY.load(name)
    except PluginError as exc:
        raise OptimizerError(str(exc)) from exc
    optimizer = backend.create(
        OptimizerRun(space, n_objectives, seed, opts, budget, workers, workdir)
    )
    if not isinstance(optimizer, Optimizer):
        raise OptimizerError(
            f"optimizer '{name}' ({FAMILY.registered().get(name, '?')}) made {optimizer!r}, "
            "not a skilang.runtime.learning.optimizers.Optimizer"
        )
    optimizer.name = name  # messages and records name it as it was chosen
    return optimizer


__all__ = [
    "BACKENDS",
    "DEFAULT_OPTIMIZER",
    "FAMILY",
    "Backend",
    "Losses",
    "Optimizer",
    "OptimizerBackend",
    "OptimizerError",
    "OptimizerRun",
    "Suggestion",
    "Violation",
    "check_options",
    "make_optimizer",
    "resolve",
]
