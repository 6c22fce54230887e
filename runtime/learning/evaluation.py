"""One evaluation: the same parameters in W randomised worlds, each an episode in simulation.

Worlds are drawn from the task's randomize block with the run's seed: evaluation k uses world
indices k*M ... k*M + M-1, M the most worlds one evaluation can get (W, or a race's N: fresh
worlds every evaluation, reproducible from the seed), and the known start configurations (the
unknown ones are kept for `skilang evaluate`). An episode that raises is recorded as an
"error" world, a randomised world the robot cannot start from (joint limits, collision) as an
"invalid" one, never lost; an evaluation with no usable world has NaN objectives and its error
text.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass

from skilang.bt.spec import TreeSpec
from skilang.model import TaskModel
from skilang.runtime.control_adapter import make_controller
from skilang.runtime.episode import Rates, run_episode
from skilang.runtime.learning.objectives import episode_objectives, mean_objectives
from skilang.runtime.learning.space import Params
from skilang.runtime.learning.wilson import shown_rate
from skilang.runtime.world import StartSet, WorldError, sample_world
from skilang.scenario import Scenario


@dataclass(frozen=True)
class Problem:
    """Everything a worker needs, picklable: the compiled task and the run's settings."""

    task: TaskModel
    tree: TreeSpec
    scenario: Scenario
    seed: int
    worlds: int
    horizon_s: float
    starts: StartSet = "known"
    #: the most worlds one evaluation can get (a race's N); None: `worlds`
    max_worlds: int | None = None

    @property
    def objective_names(self) -> list[str]:
        return [o.name for o in self.scenario.objectives]

    def world_index(self, request: Request, w: int) -> int:
        """The seeded world index of world `w` of `request` (fresh worlds every evaluation)."""
        return request.id * (self.max_worlds or self.worlds) + w

    def world_numbers(self, request: Request) -> range:
        """The worlds `w` that `request` runs: its `first` and `count`, all W by default."""
        count = self.worlds if request.count is None else request.count
        return range(request.first, request.first + count)


@dataclass(frozen=True)
class Request:
    """Evaluation `id` of `params`; `start` fixes the start configuration of its worlds.
    `first` and `count`: which of its worlds to run (a race's next stage), all W by default."""

    id: int
    params: Params
    start: str | None = None
    first: int = 0
    count: int | None = None


#: World statuses without objective values: a world the robot could not start from, an
#: episode that raised.
UNUSABLE = ("invalid", "error")


@dataclass
class WorldOutcome:
    """One world's episode. `max_contact_N` and `touchdown_N`: its contact-force peaks (N,
    runtime/trace.py `contact_peaks`), NaN where no episode ran (an invalid or error world).
    `message`: why a world did not succeed (`step 4 peg_insertion(...): ...`, `limit touchdown
    41.2 N > 30 N in step 4 ...`, the world or exception error); `failed_step` the plan step
    it failed, timed out or broke a limit in (`step 1 go_to_linear(arm, home, approach)`;
    empty where none was running)."""

    index: int
    status: str  # success | failure | timeout | unstable | guard | limit | invalid | error
    success: bool
    objectives: dict[str, float]
    sim_s: float
    message: str = ""
    wall_s: float = 0.0  # compute seconds of this world's episode (not recorded)
    max_contact_N: float = math.nan
    touchdown_N: float = math.nan
    failed_step: str = ""


@dataclass
class Evaluation:
    """A completed evaluation (what evaluations.csv records)."""

    id: int
    params: Params
    objectives: dict[str, float]
    worlds: list[WorldOutcome]
    wall_s: float
    sim_s: float
    error: str = ""

    @property
    def successes(self) -> int:
        return sum(1 for w in self.worlds if w.success)

    @property
    def success_rate(self) -> float:
        return self.successes / len(self.worlds) if self.worlds else 0.0

    def violation(self, required: Requirement | float | None) -> float | None:
        """How far the success rate falls short of `required` (a fraction; <= 0: met), None
        without a requirement. A failed evaluation (no usable world) never meets one."""
        if required is None:
            return None
        rate = required_rate(required)
        assert rate is not None
        return 1.0 if self.error else rate - self.success_rate

    def feasible(self, required: Requirement | float | None) -> bool:
        """Whether the evaluation meets the run's success requirement (always, without one):
        its success rate, or under a race the confidence its N worlds give (`Requirement`)."""
        if required is None:
            return True
        if self.error:
            return False
        if isinstance(required, Requirement):
            return required.met(self.successes, len(self.worlds))
        return self.success_rate >= required


@dataclass(frozen=True)
class Requirement:
    """A run's success requirement: the least success `rate` (a fraction in (0, 1]) and, for
    a raced run (`race N`), the `worlds` an evaluation must have run to count as meeting it
    (N: a race stops the ones that cannot meet it, or cannot enter the front, earlier);
    1 for an unraced run, whose evaluations all run the same worlds."""

    rate: float
    worlds: int = 1

    def met(self, successes: int, n: int) -> bool:
        """Whether `successes` of `n` worlds meet it. Unraced: the success rate is at `rate`.
        Raced: all N worlds ran and the lower end of the rate's Wilson interval at RACE_Z
        (84 %, one-sided) is at `rate`, or, where N worlds cannot show that much (N of N
        has a lower end of N / (N + 1): below 90 % up to N = 8), at what N of N shows. A
        rate of N worlds alone lets luck in: 14 of 15 is 93 %, and the 14-of-15 fronts of
        tasks/tight_peg.sk validated at 71-87 % (docs/learning.md)."""
        if self.worlds <= 1:
            return n > 0 and successes / n >= self.rate
        if n < self.worlds:
            return False
        bar = min(self.rate, shown_rate(self.worlds, self.worlds))
        return shown_rate(successes, n) >= bar - 1e-12


def required_rate(required: Requirement | float | None) -> float | None:
    """The least success rate of a requirement (None: none)."""
    return required.rate if isinstance(required, Requirement) else required


def run_world(problem: Problem, request: Request, w: int) -> WorldOutcome:
    """World `w` (0 <= w < M) of evaluation `request.id`: one episode, never raising."""
    t0 = time.perf_counter()
    rates = Rates()
    index = problem.world_index(request, w)
    try:
        world = sample_world(problem.task, problem.seed, index, problem.starts, request.start)
        result = run_episode(
            problem.task,
            problem.tree,
            world,
            make_controller,
            request.params,
            problem.horizon_s,
            rates,
        )
        values = episode_objectives(
            problem.task,
            problem.scenario.objectives,
            result,
            problem.horizon_s,
            rates.control_dt,
        )
        peaks = result.peaks
        outcome = WorldOutcome(
            index,
            result.status,
            result.success,
            values,
            result.duration_s,
            "" if result.success else result.message,
            max_contact_N=peaks.max_N,
            touchdown_N=peaks.touchdown_N,
            failed_step=result.failed_step or "",
        )
    except WorldError as exc:  # a randomised world the robot cannot start from
        outcome = WorldOutcome(index, "invalid", False, {}, 0.0, str(exc))
    except Exception as exc:  # a failing episode is recorded, not raised
        outcome = WorldOutcome(index, "error", False, {}, 0.0, f"{type(exc).__name__}: {exc}")
        traceback.print_exc()
    outcome.wall_s = time.perf_counter() - t0
    return outcome


def combine(problem: Problem, request: Request, outcomes: list[WorldOutcome]) -> Evaluation:
    """The evaluation of `request` from its worlds' outcomes (mean objectives over the usable
    ones; wall_s is the worlds' compute time, wherever they ran)."""
    objectives = mean_objectives([o.objectives for o in outcomes], problem.objective_names)
    errors = [o.message for o in outcomes if o.status in UNUSABLE]
    return Evaluation(
        id=request.id,
        params=dict(request.params),
        objectives=objectives,
        worlds=outcomes,
        wall_s=sum(o.wall_s for o in outcomes),
        sim_s=sum(o.sim_s for o in outcomes),
        error="; ".join(errors) if len(errors) == len(outcomes) else "",
    )


def evaluate(problem: Problem, request: Request) -> Evaluation:
    """Runs `request.params` in its worlds (`Problem.world_numbers`) for evaluation
    `request.id`, in turn."""
    outcomes = [run_world(problem, request, w) for w in problem.world_numbers(request)]
    return combine(problem, request, outcomes)
