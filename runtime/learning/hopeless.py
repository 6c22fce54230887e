"""When a learning run cannot succeed: every world of its first evaluations failed before the
plan reached a step that runs a skill with a learnable parameter.

The parameters a run learns act only from the first such step on (the tree's RunSkill nodes
know which parameters are learnable: skilang/bt/spec.py). A world that fails before it (a move
stopped short of a pose out of reach, the protective stop) fails whatever the optimiser
suggests, and so will the next world drawn the same way. When that happens in every world of
the first evaluations (from id 0: the start of every back end's initial design, at least
FIRST_EVALUATIONS of them and at least FIRST_WORLDS worlds: a raced run's evaluations start
with one world each, and where half of the worlds could reach the learnable step, 3 of 3
failing by chance would stop 1 run in 8, 9 of 9 1 in 512), the rest of the budget would be
spent on the same failure: the run stops with the reason (runtime/learning/loop.py).

What counts as failing before the learnable step: a world whose episode ended in `failure`
(a step failed) or `guard` (the protective stop) during an earlier plan step (its recorded
`failed_step`, `step K skill(args)`). A world that ran out of time there (`timeout`) does not
count: a longer episode would reach the learnable step, and the episode's length is the
operator's to choose (a tiny-budget run of a few seconds per episode is legitimate). Neither
do worlds without a step (a randomised world the robot could not start from, an episode
that raised): they say nothing of the plan. One success anywhere, or one world that reached
the learnable step, and the run goes on.

A pure function of the recorded evaluations and the tree: a resumed run (its evaluations read
back from evaluations.csv, their failed steps with them) decides the same, at the same point.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from skilang.bt.spec import TreeSpec
    from skilang.runtime.learning.evaluation import Evaluation

#: How many evaluations (the first, by id), and at least how many worlds of them, must all
#: have failed before the learnable step.
FIRST_EVALUATIONS = 3
FIRST_WORLDS = 9
#: Episode ends that a step caused (runtime/episode.py statuses): a step failed, or the arm's
#: protective stop ended the episode during it.
STEP_FAILURES = ("failure", "guard")

_STEP = re.compile(r"step (\d+) ")


def step_index(failed_step: str) -> int | None:
    """The plan step index of a recorded `failed_step` (`step 1 go_to_linear(...)` -> 1), None
    for none."""
    found = _STEP.match(failed_step)
    return int(found.group(1)) if found else None


def first_learnable_step(tree: TreeSpec) -> tuple[int, str] | None:
    """The first plan step that runs a skill with a learnable parameter: its index and its
    text (`step 2 peg_insertion(arm, peg, box, above_box)`); None when no step has one."""
    steps = [n for n in tree.run_nodes() if n.learnable]
    if not steps:
        return None
    node = min(steps, key=lambda n: n.step)
    return node.step, f"step {node.step} {node.skill}({', '.join(node.args.values())})"


def hopeless(
    evaluations: Sequence[Evaluation],
    tree: TreeSpec,
    first: int = FIRST_EVALUATIONS,
    least_worlds: int = FIRST_WORLDS,
) -> str | None:
    """Why the run cannot succeed, or None: every world of evaluations 0, 1, ... (all of them
    recorded, at least `first` of them holding at least `least_worlds` worlds) failed in a plan
    step before the first one with a learnable parameter (see the module docstring). The
    reason names that step, the steps the worlds failed in and one world's message for each."""
    learnable = first_learnable_step(tree)
    if learnable is None or first < 1:
        return None
    index, text = learnable
    by_id = {ev.id: ev for ev in evaluations}
    failed: Counter[str] = Counter()
    example: dict[str, str] = {}
    worlds = 0
    count = 0
    while count < first or worlds < least_worlds:
        ev = by_id.get(count)
        if ev is None or ev.error or not ev.worlds:  # not recorded yet, or says nothing
            return None
        count += 1
        for world in ev.worlds:
            step = step_index(world.failed_step)
            if world.success or world.status not in STEP_FAILURES or step is None:
                return None
            if step >= index:
                return None
            failed[world.failed_step] += 1
            # the message names the step first (`step 1 go_to_linear(...): move: ...`)
            message = world.message.removeprefix(f"{world.failed_step}: ")
            example.setdefault(world.failed_step, message)
            worlds += 1
    where = "; ".join(
        f"{step} in {n} (e.g. {example[step] or 'no message'})" for step, n in failed.most_common()
    )
    return (
        f"every world of the first {count} evaluation{'s' if count != 1 else ''} ({worlds} "
        f"world{'s' if worlds != 1 else ''}) failed before {text}, the first step with a "
        f"learnable parameter, so no value the run could learn changes the outcome: {where}"
    )
