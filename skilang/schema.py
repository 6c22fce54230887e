"""Argument schemas the checker validates against: reward terms, optimisers, learn settings;
and the plug-in families whose names a task may use (tools, robot models).

The compiler only knows names, argument kinds, dimensions and bounds; the runtime implements
them. A bare number given for a dimensional argument is read in SI units. Every numeric
argument has bounds that keep what the runtime computes from it finite: a kernel width of 0 (or
one whose square underflows) makes every objective NaN, so widths are at least 1e-6 (1 um, or
1e-6 rad for an angle); weights and per-step values are at most 1e6 in magnitude, so that a sum
over an episode of at most `episode`'s maximum stays far from overflowing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from importlib.metadata import entry_points

from skilang.model import Bounds, LearnSpec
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
    name: str
    doc: str
    args: dict[str, ArgSpec] = field(default_factory=dict)


#: The smallest kernel width (SI): 0.5 / width^2 stays finite, and so does the kernel.
MIN_WIDTH = 1e-6
#: The largest magnitude of a weight and of a per-step value (objectives stay finite).
MAX_MAGNITUDE = 1e6

#: The weight of a reward term (`task_completion weight 8`).
WEIGHT = ArgSpec("scalar", 1.0, minimum=-MAX_MAGNITUDE, maximum=MAX_MAGNITUDE, doc="weight")


REWARD_TERMS: dict[str, TermSpec] = {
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

#: What `optimizer default` (and a learn block without an optimizer) means: the back end that
#: benchmarks/optimizer_bench.py chose (docs/learning.md).
DEFAULT_OPTIMIZER = "gp"

#: The optimiser back ends and their options: the one source of their names (the runtime's
#: back ends are exactly these, `default` an alias of DEFAULT_OPTIMIZER).
OPTIMIZERS: dict[str, TermSpec] = {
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
        TermSpec(
            "default",
            "the project's default optimiser, chosen by measurement",
            {"initial_samples": ArgSpec("int", 10, minimum=1)},
        ),
    )
}

#: The longest episode (s): one simulated hour.
MAX_EPISODE_S = 3600.0
#: Seeds are unsigned 32-bit integers (what every optimiser back end accepts).
MAX_SEED = 2**32 - 1
#: The largest evaluation budget and number of worlds: far beyond any run, low enough that a
#: typo (`evaluations 1e300`) is caught.
MAX_COUNT = 10**9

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
}


# ---- plug-in families --------------------------------------------------------------------


@dataclass(frozen=True)
class PluginFamily:
    """A property kind whose values name installed plug-ins: the runtime owns the family, the
    compiler knows only the names, read from the entry points of `group` (never loaded)."""

    kind: str
    group: str
    what: str


PLUGIN_FAMILIES: dict[str, PluginFamily] = {
    f.kind: f
    for f in (
        PluginFamily("tool", "skilang.tools", "tool"),
        PluginFamily("robot", "skilang.robots", "robot model"),
    )
}


@cache
def plugin_names(group: str) -> tuple[str, ...]:
    """The names registered in an entry-point group, sorted (metadata only: imports nothing)."""
    return tuple(sorted({ep.name for ep in entry_points(group=group)}))
