"""Safety in an episode: the arm's protective stop and the task's per-episode limits.

The guard is what a real arm's protective stop is: its threshold is the arm's
`contact_guard` (N; skilang.measures.DEFAULT_CONTACT_GUARD_N without one), compared every
control step with the contact force on the robot side (the force the arm's joint-torque
sensing resolves; runtime/trace.py records it). Over it, the running skill is stopped, the arm
holds compliantly where it is, and the episode ends as `guard`.

Limits (`require touchdown <= 30 N`, skilang.measures.MEASURES) are judged on the finished
episode: the first one over its bound makes the episode a failure whose message names the
measure, its value, the bound and the plan step it happened in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import py_trees

from skilang.measures import DEFAULT_CONTACT_GUARD_N, MEASURES
from skilang.model import TaskModel
from skilang.runtime.backend import SimulationBackend
from skilang.runtime.plan_steps import StepTimeline
from skilang.runtime.trace import Trace, contact_peaks
from skilang.runtime.world import WorldInstance
from skilang.units import parse_unit

#: N/m and Nm/rad of the compliant hold after a protective stop: the arm gives way to what it
#: touches instead of pressing on.
STOP_STIFFNESS = 50.0
STOP_ROT_STIFFNESS = 5.0


def contact_guard(task: TaskModel, world: WorldInstance, arm: str) -> float:
    """The arm's protective-stop threshold (N)."""
    return world.scalar(arm, "contact_guard", DEFAULT_CONTACT_GUARD_N)


def protective_stop(
    bt: py_trees.trees.BehaviourTree,
    backend: SimulationBackend,
    force_N: float,
    guard_N: float,
    step: str | None,
) -> str:
    """Stops the running skill (the tree is interrupted: its behaviours terminate), holds the
    arm compliantly where its tool is, and says why."""
    bt.interrupt()
    backend.hold(here=True)
    backend.set_compliance(
        stiffness=np.full(3, STOP_STIFFNESS),
        rot_stiffness=np.full(3, STOP_ROT_STIFFNESS),
        wrench=np.zeros(6),
    )
    where = f" in {step}" if step else ""
    return f"protective stop: contact force {force_N:.1f} N > guard {guard_N:g} N{where}"


@dataclass(frozen=True)
class Breach:
    """A limit an episode went over: `message` says which, by how much and where; `step` is
    the plan step it happened in (None: before the first)."""

    measure: str
    value: float
    message: str
    step: str | None


def judge_limits(
    task: TaskModel, trace: Trace, duration_s: float, timeline: StepTimeline
) -> Breach | None:
    """The first of the task's limits the episode went over (in declaration order), or None.
    Values: the contact peaks of `trace` (N) and the duration (s) of the episode."""
    limits = task.learning.limits if task.learning is not None else []
    if not limits:
        return None
    peaks = contact_peaks(trace)
    values = {
        "max_contact_N": (peaks.max_N, peaks.max_s),
        "touchdown_N": (peaks.touchdown_N, peaks.touchdown_s),
        "sim_s": (duration_s, duration_s),
    }
    for limit in limits:
        measure = MEASURES[limit.measure]
        value, when = values[measure.field]
        if value > limit.bound:
            step = None if when is None else timeline.at(when)
            scale = parse_unit(limit.unit).scale
            where = f" in {step}" if step else ""
            message = (
                f"limit {limit.measure} {value / scale:.1f} {limit.unit} > "
                f"{limit.bound / scale:g} {limit.unit}{where}"
            )
            return Breach(limit.measure, value, message, step)
    return None
