"""What every planner adapter shares: the error it raises and the interface it offers."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal, Protocol

if TYPE_CHECKING:
    from skilang.model import TaskModel
    from skilang.pddl import PddlTask
    from skilang.plan import Plan

DEFAULT_TIMEOUT_S = 30.0

#: `auto`: a quality search (optimal or near-optimal) within a budget, then a fast satisficing
#: search with the rest of the time limit; `quality`: only the first; `satisficing`: only the
#: second.
SearchMode = Literal["auto", "quality", "satisficing"]


class PlanningError(Exception):
    """The planner found no plan. `code` is E802 (it proved that none exists) or E803 (it
    failed, timed out or stopped without a proof); `message` says which, in words."""

    def __init__(self, code: Literal["E802", "E803"], message: str) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


class Planner(Protocol):
    """A planner adapter: solves a task and maps the plan back to skill instances."""

    name: str

    def prepare(self) -> Any:
        """Optional work started ahead of time (e.g. a planner process warming up while the
        compiler checks the task), handed back to `solve(..., prepared=...)`; None if none."""
        ...

    def solve(
        self,
        task: TaskModel,
        pddl: PddlTask | None = None,
        *,
        timeout_s: float = ...,
        prepared: Any = None,
    ) -> Plan:
        """A plan for `task` (`pddl`: its emitted PDDL, made here when None). Raises
        PlanningError. Releases `prepared` whatever happens."""
        ...


def goal_text(task: TaskModel) -> str:
    """The goal as the task file writes it, for messages."""
    return ", ".join(c.text() for c in task.goal) or "(empty goal)"


def unsolvable(task: TaskModel, planner: str) -> PlanningError:
    """The E802 error: the planner proved that no plan exists."""
    return PlanningError(
        "E802",
        f"goal unreachable from the world facts: {planner} proved that no sequence of skills "
        f"reaches `{goal_text(task)}`",
    )


def timed_out(planner: str, timeout_s: float) -> PlanningError:
    """The E803 error for a planner that ran out of time."""
    return PlanningError(
        "E803", f"{planner} found no plan within the time limit of {timeout_s:g} s"
    )
