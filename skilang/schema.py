"""Argument schemas the checker validates against: reward terms, optimisers, learn settings;
and the plug-in families whose names a task may use (tools, robot models).

Reward terms and optimisers are plug-in families (skilang/plugins.py): `REWARD_TERMS` and
`OPTIMIZERS` are the built-in schemas declared here followed by the installed plug-ins', whose
names come from package metadata and whose schema (`spec`) is read from the plug-in only when
that name is looked up.

The compiler only knows names, argument kinds, dimensions and bounds; the runtime implements
them. A bare number given for a dimensional argument is read in SI units. Every numeric
argument has bounds that keep what the runtime computes from it finite: a kernel width of 0 (or
one whose square underflows) makes every objective NaN, so widths are at least 1e-6 (1 um, or
1e-6 rad for an angle); weights and per-step values are at most 1e6 in magnitude, so that a sum
over an episode of at most `episode`'s maximum stays far from overflowing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from skilang.model import DEFAULT_RACE, Bounds, LearnSpec
from skilang.plugins import (
    OPTIMIZER_PLUGINS,
    REWARD_PLUGINS,
    ROBOT_PLUGINS,
    TOOL_PLUGINS,
    PluginFamily,
)
from skilang.plugins import names as _names
from skilang.units import NAMED_DIMS, si_unit


@dataclass(frozen=True)
class ArgSpec:
    """`kind` is a dimension name (`length`, `scalar`, ...), `int`, `object` or `enum`.

    `minimum`/`maximum` bound a numeric value (SI); `exclusive_minimum`/`exclusive_maximum`
    exclude the bound itself (`episode` > 0 s)."""

    kind: str
    default: float | str | None = None
    required: bool = False
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    exclusive_maximum: bool = False
    doc: str = ""

    @property
    def bounds(self) -> Bounds:
        return Bounds(
            low=self.minimum,
            high=self.maximum,
            low_open=self.exclusive_minimum,
            high_open=self.exclusive_maximum,
        )

    def violation(self, value: float) -> str | None:
        """Why `value` (SI) is not allowed, or None: what command-line options and run files
        that carry the same setting check too (one source for the bounds)."""
        if not math.isfinite(value):
            return f"must be a finite number, got {value}"
        if self.kind == "int" and not float(value).is_integer():
            return f"must be a whole number, got {value:.12g}"
        if not self.bounds.contains(value):
            dim = NAMED_DIMS.get(self.kind)
            return f"must be {self.bounds.text(si_unit(dim) if dim else '')}, got {value:.12g}"
        return None


@dataclass(frozen=True)
class TermSpec:
    """A reward term's or an optimiser's schema: its name, what it is, its arguments."""

    name: str
    doc: str
    args: dict[str, ArgSpec] = field(default_factory=dict)


_F = TypeVar("_F", bound=Callable[..., Any])


def specified(spec: TermSpec) -> Callable[[_F], _F]:
    """Gives a function its schema as its `spec` attribute: what a reward-term plug-in carries
    (`@specified(TermSpec("my_term", "what it rewards", {...}))`)."""

    def attach(fn: _F) -> _F:
        fn.spec = spec  # type: ignore[attr-defined]  # the attribute is the interface
        return fn

    return attach


class SpecTable(Mapping[str, TermSpec]):
    """The schemas of a plug-in family whose arguments the checker validates: the built-in
    ones declared in this module (in their order), then the other installed or registered
    plug-ins (sorted), then the aliases. Names and `in` read package metadata only; looking a
    plug-in's schema up imports it (its `spec`; skilang/plugins.py checks it is a TermSpec of
    that name). A plug-in that cannot be loaded raises skilang.plugins.PluginError."""

    def __init__(
        self,
        family: PluginFamily[Any],
        builtin: dict[str, TermSpec],
        aliases: dict[str, TermSpec] | None = None,
    ) -> None:
        self.family = family
        self.builtin = builtin
        self.aliases = aliases or {}

    def _plugins(self) -> list[str]:
        return [n for n in self.family.names() if n not in self.builtin and n not in self.aliases]

    def __iter__(self) -> Iterator[str]:
        yield from self.builtin
        yield from self._plugins()
        yield from self.aliases

    def __len__(self) -> int:
        return len(self.builtin) + len(self._plugins()) + len(self.aliases)

    def __contains__(self, name: object) -> bool:
        return name in self.builtin or name in self.aliases or name in self.family

    def __getitem__(self, name: str) -> TermSpec:
        spec = self.builtin.get(name) or self.aliases.get(name)
        if spec is not None:
            return spec
        if name not in self.family:
            raise KeyError(name)
        plugin_spec: TermSpec = self.family.load(name).spec
        return plugin_spec

    def __repr__(self) -> str:
        return f"SpecTable({self.family.group!r}: {', '.join(self)})"


#: The smallest kernel width (SI): 0.5 / width^2 stays finite, and so does the kernel.
MIN_WIDTH = 1e-6
#: The largest magnitude of a weight and of a per-step value (objectives stay finite).
MAX_MAGNITUDE = 1e6

#: The weight of a reward term (`task_completion weight 8`).
WEIGHT = ArgSpec("scalar", 1.0, minimum=-MAX_MAGNITUDE, maximum=MAX_MAGNITUDE, doc="weight")


#: The built-in reward terms (runtime/learning/rewards.py implements them).
BUILTIN_REWARD_TERMS: dict[str, TermSpec] = {
    t.name: t
    for t in (
        TermSpec(
            "task_completion",
            "a fixed value per step once the behaviour tree has succeeded",
            {
                "value": ArgSpec(
                    "scalar",
                    1.0,
                    minimum=-MAX_MAGNITUDE,
                    maximum=MAX_MAGNITUDE,
                    doc="reward per step after success",
                )
            },
        ),
        TermSpec(
            "ee_distance_to_goal",
            "exp(-0.5 / width^2 * (|p - g|^2 + min_dist)): end effector p to the goal pose g",
            {
                "width": ArgSpec("length", 0.4, minimum=MIN_WIDTH, doc="kernel width (m)"),
                "min_dist": ArgSpec("area", 0.0, minimum=0.0, doc="offset added to |p-g|^2 (m^2)"),
                "target": ArgSpec("object", None, doc="object whose pose is the goal"),
            },
        ),
        TermSpec(
            "ee_distance_to_box",
            "1 / (width * (d + min_dist)), d = end-effector distance to the box; infeasible "
            "when d < min_dist",
            {
                "width": ArgSpec("scalar", 1.0, minimum=MIN_WIDTH, doc="scale (1/m)"),
                # 0 would make the reward 1/0 on the box's axis: required and positive.
                "min_dist": ArgSpec(
                    "length", None, required=True, minimum=MIN_WIDTH, doc="distance offset (m)"
                ),
                "target": ArgSpec("object", None, doc="the box (default: from the goal)"),
            },
        ),
        TermSpec(
            "applied_wrench",
            "|Fx| + |Fy| + |Fz| of the commanded wrench (N)",
            {},
        ),
        TermSpec(
            "ee_distance_to_reference",
            "exp(-0.5 / width^2 * (|p - r|^2 + min_dist)): end effector to the controller's "
            "reference position",
            {
                "width": ArgSpec("length", 0.1, minimum=MIN_WIDTH, doc="kernel width (m)"),
                "min_dist": ArgSpec("area", 0.0, minimum=0.0, doc="offset (m^2)"),
            },
        ),
        TermSpec(
            "object_pose_divergence",
            "exp(-0.5 / width^2 * (d + min_dist)): d = distance of an object's position (m) or "
            "orientation (quaternion angle, rad) from its goal",
            {
                "object": ArgSpec("object", None, required=True, doc="the object"),
                "component": ArgSpec(
                    "enum", "position", choices=("position", "orientation"), doc="what to compare"
                ),
                "width": ArgSpec("scalar", 0.1, minimum=MIN_WIDTH, doc="kernel width (m or rad)"),
                "min_dist": ArgSpec("scalar", 0.0, minimum=0.0, doc="offset"),
            },
        ),
    )
}

#: Every reward term, the plug-ins' after the built-in ones.
REWARD_TERMS: Mapping[str, TermSpec] = SpecTable(REWARD_PLUGINS, BUILTIN_REWARD_TERMS)

assert OPTIMIZER_PLUGINS.default is not None
#: What `optimizer default` (and a learn block without an optimizer) means: the family's default
#: (skilang/plugins.py), the back end that benchmarks/optimizer_bench.py chose (docs/learning.md).
DEFAULT_OPTIMIZER = OPTIMIZER_PLUGINS.default

#: The built-in optimiser back ends and their options (the runtime's back ends, registered in
#: the entry-point group `skilang.optimizers`, take their options from here).
BUILTIN_OPTIMIZERS: dict[str, TermSpec] = {
    t.name: t
    for t in (
        TermSpec(
            "hypermapper",
            "HyperMapper multi-objective Bayesian optimisation (the paper's optimiser)",
            {
                "model": ArgSpec(
                    "enum", "gaussian_process", choices=("gaussian_process", "random_forest")
                ),
                "initial_samples": ArgSpec("int", 10, minimum=1),
                "local_search_starting_points": ArgSpec("int", 10, minimum=1),
                "local_search_random_points": ArgSpec("int", 1000, minimum=1),
            },
        ),
        TermSpec(
            "optuna",
            "Optuna multi-objective samplers",
            {
                "sampler": ArgSpec("enum", "tpe", choices=("tpe", "gp", "nsga2")),
                "initial_samples": ArgSpec("int", 10, minimum=1),
            },
        ),
        TermSpec(
            "gp",
            "noise-aware Gaussian-process Bayesian optimisation (scikit-learn): expected "
            "hypervolume improvement (or ParEGO's scalarisations) times the probability of "
            "meeting the success requirement",
            {
                "initial_samples": ArgSpec("int", 10, minimum=1),
                "candidates": ArgSpec("int", 2000, minimum=10, maximum=1_000_000),
                "acquisition": ArgSpec("enum", "ehvi", choices=("ehvi", "parego")),
            },
        ),
        TermSpec(
            "random",
            "uniform sampling of the learnable ranges (baseline)",
            {},
        ),
    )
}

#: `default`: an alias of DEFAULT_OPTIMIZER; its options (the initial design's size) are those
#: every back end has.
DEFAULT_OPTIMIZER_SPEC = TermSpec(
    "default",
    "the project's default optimiser, chosen by measurement",
    {"initial_samples": ArgSpec("int", 10, minimum=1)},
)

#: Every optimiser name a task or a command line may give, with its options: the built-in back
#: ends, the installed plug-ins, and `default`.
OPTIMIZERS: Mapping[str, TermSpec] = SpecTable(
    OPTIMIZER_PLUGINS, BUILTIN_OPTIMIZERS, {"default": DEFAULT_OPTIMIZER_SPEC}
)

#: The longest episode (s): one simulated hour.
MAX_EPISODE_S = 3600.0
#: Seeds are unsigned 32-bit integers (what every optimiser back end accepts).
MAX_SEED = 2**32 - 1
#: The largest evaluation budget and number of worlds: far beyond any run, low enough that a
#: typo (`evaluations 1e300`) is caught.
MAX_COUNT = 10**9
#: The most parallel evaluations one machine runs (`--workers`, run.json's `workers`): far above
#: any core count, low enough that a typo does not start a million processes.
MAX_WORKERS = 1024

_DEFAULTS = LearnSpec()

#: The learn block's settings (`episode` is LearnSpec's `episode_s`).
LEARN_SETTINGS: dict[str, ArgSpec] = {
    "evaluations": ArgSpec(
        "int", _DEFAULTS.evaluations, minimum=1, maximum=MAX_COUNT, doc="parameter sets to evaluate"
    ),
    "worlds": ArgSpec(
        "int",
        _DEFAULTS.worlds,
        minimum=1,
        maximum=MAX_COUNT,
        doc="randomised worlds per evaluation",
    ),
    "episode": ArgSpec(
        "time",
        _DEFAULTS.episode_s,
        minimum=0.0,
        exclusive_minimum=True,
        maximum=MAX_EPISODE_S,
        doc="episode length (s)",
    ),
    "seed": ArgSpec("int", _DEFAULTS.seed, minimum=0, maximum=MAX_SEED, doc="seed of the run"),
    "race": ArgSpec(
        "int",
        _DEFAULTS.race,
        choices=("off",),
        minimum=2,
        maximum=MAX_COUNT,
        doc="race each evaluation over up to N worlds until the success requirement is decided "
        f"(unset: {DEFAULT_RACE} under a success requirement; `off`: not raced)",
    ),
    "episodes": ArgSpec(
        "int",
        _DEFAULTS.episodes,
        minimum=1,
        maximum=MAX_COUNT,
        doc="the run's budget in episodes",
    ),
}


# ---- plug-in families --------------------------------------------------------------------

#: The property kinds whose values name installed plug-ins (`Arm { tool "NAME" }`): the runtime
#: owns the family, the compiler knows only the names (`what` and `group` of the family word
#: its diagnostics).
PLUGIN_FAMILIES: dict[str, PluginFamily[Any]] = {"tool": TOOL_PLUGINS, "robot": ROBOT_PLUGINS}


def plugin_names(group: str) -> tuple[str, ...]:
    """The names registered in an entry-point group, sorted (metadata and registrations in
    code: imports nothing)."""
    return _names(group)
