"""The plan steps of a running behaviour tree: which one runs, which one failed, and when each
began (what an episode's messages name: `step 4 peg_insertion(arm, peg, box, above_box)`)."""

from __future__ import annotations

import py_trees

Status = py_trees.common.Status


def step_name(leaf: py_trees.behaviour.Behaviour) -> str:
    """A node's name with the plan step it belongs to, where it has one
    (`step 2 pick(arm, peg1, slot1, above_slot1)`)."""
    step = getattr(leaf, "step", None)
    if step is None:
        return str(leaf.name)
    return f"step {step.index} {step.text()}"


def running_step(bt: py_trees.trees.BehaviourTree) -> py_trees.behaviour.Behaviour | None:
    """The plan step's behaviour that is RUNNING (None between steps or after the tree)."""
    for node in bt.root.iterate():
        if node.status == Status.RUNNING and getattr(node, "step", None) is not None:
            return node
    return None


def failed_leaf(bt: py_trees.trees.BehaviourTree) -> py_trees.behaviour.Behaviour | None:
    """The leaf whose FAILURE failed the tree."""
    for node in bt.root.iterate():
        if node.status == Status.FAILURE and not node.children:
            return node
    return None


class StepTimeline:
    """When each plan step began to run, noted after every tick: `steps` holds (s, step name)
    pairs in order; `at(t)` is the step running at time t (s)."""

    def __init__(self) -> None:
        self.steps: list[tuple[float, str]] = []
        self.current: str | None = None

    def note(self, t: float, bt: py_trees.trees.BehaviourTree) -> None:
        node = running_step(bt)
        name = None if node is None else step_name(node)
        if name is not None and name != self.current:
            self.steps.append((t, name))
        self.current = name if name is not None else self.current

    def at(self, t: float) -> str | None:
        """The step that ran at time `t` (s): the last one begun at or before it."""
        found = None
        for began, name in self.steps:
            if began > t + 1e-9:
                break
            found = name
        return found
