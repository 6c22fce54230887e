"""The learning scenario: everything `skilang learn` needs, as one JSON document.

It names the learnable parameters of the planned skill instances (one per `skill.parameter`,
shared by every planned instance of that skill), their SI ranges, defaults and priors; the
fixed parameter values; the objectives with their reward terms; the success rate a parameter
set must reach (`require success >= 90 %`); the randomisation; the budget; and, so that the
document is self-contained, the plan and the resolved task model.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from skilang.model import (
    Limit,
    Objective,
    OptimizerSpec,
    ParameterDomain,
    Randomization,
    TaskModel,
)
from skilang.plan import Plan

SCENARIO_VERSION = 1


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, defer_build=True, extra="forbid")


class LearnableParameter(ParameterDomain):
    """`name` is qualified (`skill.parameter`); values in SI `unit`; `steps` are the plan
    step indices (1-based) whose skill instance uses it."""

    name: str
    skill: str
    parameter: str
    steps: list[int]


class FixedParameter(_Model):
    name: str
    value: int | float | str | None
    unit: str = "1"
    steps: list[int]


class Budget(_Model):
    evaluations: int
    worlds: int
    episode_s: float
    seed: int
    #: `race N` (worlds per evaluation at most; "off": not raced) and `episodes N` (the run's
    #: episodes); None: unset (skilang.model.raced_over and raced_budget say what a run makes of it)
    race: int | Literal["off"] | None = None
    episodes: int | None = None


class Scenario(_Model):
    version: int = SCENARIO_VERSION
    task_name: str
    source: str
    budget: Budget
    optimizer: OptimizerSpec
    parameters: list[LearnableParameter]
    fixed: list[FixedParameter]
    objectives: list[Objective]
    #: `require success >= x`: the least success rate (a fraction in (0, 1]) for a parameter
    #: set to be feasible; None: every parameter set is feasible
    require_success: float | None = Field(default=None, gt=0.0, le=1.0)
    #: `require MEASURE <= BOUND`: per-episode upper bounds; an episode over one fails
    limits: list[Limit] = []
    randomization: Randomization
    plan: Plan
    task: TaskModel

    def parameter(self, name: str) -> LearnableParameter | None:
        return next((p for p in self.parameters if p.name == name), None)


def build_scenario(task: TaskModel, plan: Plan) -> Scenario:
    """Collects the parameters of the skills the plan uses, in order of first use."""
    steps_of: dict[str, list[int]] = {}
    for step in plan.steps:
        steps_of.setdefault(step.skill, []).append(step.index)
    learnable: list[LearnableParameter] = []
    fixed: list[FixedParameter] = []
    for skill_name, steps in steps_of.items():
        skill = task.skill(skill_name)
        assert skill is not None, f"plan names unknown skill {skill_name}"
        for p in skill.parameters:
            name = f"{skill.name}.{p.name}"
            if p.learnable:
                domain = p.model_dump(include=set(ParameterDomain.model_fields))
                learnable.append(
                    LearnableParameter(
                        name=name, skill=skill.name, parameter=p.name, steps=steps, **domain
                    )
                )
            else:
                fixed.append(FixedParameter(name=name, value=p.default, unit=p.unit, steps=steps))
    spec = task.learning
    settings = task.learn_settings
    budget = Budget(
        evaluations=settings.evaluations if spec else 0,  # no learn block: nothing to learn
        worlds=settings.worlds,
        episode_s=settings.episode_s,
        seed=settings.seed,
        race=settings.race,
        episodes=settings.episodes,
    )
    return Scenario(
        task_name=task.name,
        source=task.file,
        budget=budget,
        optimizer=settings.optimizer,
        parameters=learnable,
        fixed=fixed,
        objectives=settings.objectives,
        require_success=settings.require_success,
        limits=settings.limits,
        randomization=task.randomization,
        plan=plan,
        task=task,
    )
