"""Argument schemas the checker validates against: reward terms, optimisers, learn settings.

The compiler only knows names, argument kinds and dimensions; the runtime implements them.
A bare number given for a dimensional argument is read in SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class ArgSpec:
    """`kind` is a dimension name (`length`, `scalar`, ...), `int`, `object` or `enum`."""

    kind: str
    default: float | str | None = None
    required: bool = False
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    doc: str = ""


@dataclass(frozen=True)
class TermSpec:
    name: str
    doc: str
    args: dict[str, ArgSpec] = field(default_factory=dict)


REWARD_TERMS: dict[str, TermSpec] = {
    t.name: t
    for t in (
        TermSpec(
            "task_completion",
            "a fixed value per step once the behaviour tree has succeeded",
            {"value": ArgSpec("scalar", 1.0, doc="reward per step after success")},
        ),
        TermSpec(
            "ee_distance_to_goal",
            "exp(-0.5 / width^2 * (|p - g|^2 + min_dist)): end effector p to the goal pose g",
            {
                "width": ArgSpec("length", 0.4, minimum=0.0, doc="kernel width (m)"),
                "min_dist": ArgSpec("area", 0.0, minimum=0.0, doc="offset added to |p-g|^2 (m^2)"),
                "target": ArgSpec("object", None, doc="object whose pose is the goal"),
            },
        ),
        TermSpec(
            "ee_distance_to_box",
            "1 / (width * (d + min_dist)), d = end-effector distance to the box; infeasible "
            "when d < min_dist",
            {
                "width": ArgSpec("scalar", 1.0, minimum=0.0, doc="scale (1/m)"),
                "min_dist": ArgSpec("length", 0.0, minimum=0.0, doc="distance offset (m)"),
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
                "width": ArgSpec("length", 0.1, minimum=0.0, doc="kernel width (m)"),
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
                "width": ArgSpec("scalar", 0.1, minimum=0.0, doc="kernel width"),
                "min_dist": ArgSpec("scalar", 0.0, minimum=0.0, doc="offset"),
            },
        ),
    )
}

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

LEARN_SETTINGS: dict[str, ArgSpec] = {
    "evaluations": ArgSpec("int", 100, minimum=1, doc="parameter sets to evaluate"),
    "worlds": ArgSpec("int", 1, minimum=1, doc="randomised worlds per evaluation"),
    "episode": ArgSpec("time", 10.0, minimum=0.0, doc="episode length (s)"),
    "seed": ArgSpec("int", 0, minimum=0, doc="seed of the run"),
}
