"""A plan: the planner's action sequence mapped back to skill instances with bound arguments."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class PlanStep(BaseModel):
    """One planned skill instance: `skill` with its typed parameters bound to world objects.
    `index` is the 1-based position in the plan."""

    model_config = ConfigDict(frozen=True, defer_build=True)

    index: int
    skill: str
    args: dict[str, str]

    def text(self) -> str:
        return f"{self.skill}({', '.join(self.args.values())})"


class Plan(BaseModel):
    model_config = ConfigDict(frozen=True, defer_build=True)

    planner: str
    steps: list[PlanStep] = []
