"""A backend-neutral description of the behaviour tree that executes a plan.

The tree is plain data (frozen pydantic models): the BehaviorTree.CPP exporter, the text
renderer and the py_trees builder all read the same `TreeSpec`. `build_tree` makes the tree for
a plan: a root sequence with memory over one subtree per planned step, each a sequence with
memory of

1. `CheckConditions(role="pre")`: the step's ground preconditions hold in the world model;
2. `RunSkill`: the skill's implementation runs with its bound arguments and parameter values;
3. `CheckConditions(role="post")`: the postconditions hold, as far as the implementation can
   observe them (`observer` names the `RunSkill` node to ask; unobservable ones are trusted);
4. `ApplyEffects`: the postconditions are written to the world model (deletes, then adds, as
   in PDDL).

Node names are stable: `step<N>_<skill>` for the subtree of the N-th step (1-based position in
the plan) and `step<N>_pre`, `step<N>_run`, `step<N>_post`, `step<N>_effects` for its leaves.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from skilang.model import Atom, Condition, SkillDef, SkillParameter, TaskModel
from skilang.plan import Plan, PlanStep

ParallelPolicy = Literal["success_on_all", "success_on_one"]
"""`success_on_all`: succeed when every child has succeeded (SkiROS2 ParallelFf);
`success_on_one`: succeed as soon as one child succeeds (SkiROS2 ParallelFs). Both fail as soon
as one child fails; children that have succeeded are not ticked again."""


class TreeBuildError(ValueError):
    """The plan does not fit the task model (unknown skill, wrong arguments, unknown object)."""


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, defer_build=True, extra="forbid")


class _Node(_Spec):
    name: str = Field(description="unique within the tree, stable across builds")


# ---- composites ---------------------------------------------------------------------------


class SequenceNode(_Node):
    """Ticks its children in order and fails at the first failure.

    `memory=True`: a running child is resumed on the next tick, earlier children are not
    re-ticked (BT.CPP `Sequence`, SkiROS2 SerialStar). `memory=False`: every tick starts again
    from the first child (reactive: BT.CPP `ReactiveSequence`, SkiROS2 Serial).
    """

    kind: Literal["sequence"] = "sequence"
    memory: bool
    children: list[Node] = []


class SelectorNode(_Node):
    """Ticks its children in order until one does not fail (a fallback).

    `memory=True`: resume the running child (BT.CPP `Fallback`, SkiROS2 SelectorStar);
    `memory=False`: reactive (BT.CPP `ReactiveFallback`, SkiROS2 Selector).
    """

    kind: Literal["selector"] = "selector"
    memory: bool
    children: list[Node] = []


class ParallelNode(_Node):
    """Ticks every child on every tick; `policy` decides when it succeeds."""

    kind: Literal["parallel"] = "parallel"
    policy: ParallelPolicy
    children: list[Node] = []


# ---- leaves -------------------------------------------------------------------------------


class CheckConditionsNode(_Node):
    """Succeeds when all `conditions` (ground) hold.

    `role="pre"`: checked against the world model. `role="post"`: each condition is asked of
    the implementation run by the `observer` node; one it cannot observe is trusted.
    """

    kind: Literal["check_conditions"] = "check_conditions"
    role: Literal["pre", "post"]
    step: int = Field(description="index of the plan step (PlanStep.index)")
    conditions: list[Condition] = []
    observer: str | None = Field(
        default=None, description="name of the RunSkill node asked to observe (role='post')"
    )


class ParameterBinding(_Spec):
    """The value a skill parameter gets in one step.

    A fixed parameter carries its literal `value` (None when the task gives it none); a
    learnable one is read from the blackboard entry `key` (the qualified `skill.param` name),
    with `value` its default.
    """

    name: str
    type: Literal["real", "int", "choice"]
    unit: str = "1"
    learnable: bool
    value: int | float | str | None = None
    key: str | None = None


class RunSkillNode(_Node):
    """Runs the implementation of `skill` with `args` bound to world objects."""

    kind: Literal["run_skill"] = "run_skill"
    step: int = Field(description="index of the plan step (PlanStep.index)")
    skill: str
    args: dict[str, str] = Field(description="typed parameter -> object, declaration order")
    parameters: list[ParameterBinding] = []

    @property
    def fixed(self) -> dict[str, int | float | str]:
        """Fixed parameters that have a value: name -> value (SI units)."""
        return {p.name: p.value for p in self.parameters if not p.learnable and p.value is not None}

    @property
    def learnable(self) -> dict[str, str]:
        """Learnable parameters: name -> blackboard key."""
        return {p.name: p.key for p in self.parameters if p.learnable and p.key is not None}


class ApplyEffectsNode(_Node):
    """Writes a step's effects to the world model: removes `delete`, then adds `add`."""

    kind: Literal["apply_effects"] = "apply_effects"
    step: int = Field(description="index of the plan step (PlanStep.index)")
    add: list[Atom] = []
    delete: list[Atom] = []


Node = Annotated[
    SequenceNode
    | SelectorNode
    | ParallelNode
    | CheckConditionsNode
    | RunSkillNode
    | ApplyEffectsNode,
    Field(discriminator="kind"),
]
CompositeNode = SequenceNode | SelectorNode | ParallelNode
LeafNode = CheckConditionsNode | RunSkillNode | ApplyEffectsNode


class TreeSpec(_Spec):
    """A whole tree: `name` is its ID (the task name), `planner` who made the plan."""

    name: str
    planner: str
    root: Node

    def nodes(self) -> Iterator[SequenceNode | SelectorNode | ParallelNode | LeafNode]:
        """Every node, depth first, parents before children."""
        return walk(self.root)

    def leaves(self) -> Iterator[LeafNode]:
        """Every leaf, in tick order."""
        for node in walk(self.root):
            if not isinstance(node, CompositeNode):
                yield node

    def run_nodes(self) -> list[RunSkillNode]:
        """The RunSkill leaves, in plan order."""
        return [n for n in self.leaves() if isinstance(n, RunSkillNode)]

    def with_fixed(self, values: Mapping[str, int | float | str]) -> TreeSpec:
        """This tree with the fixed parameters `values` names (qualified `skill.param`, SI
        units) bound to those values in every step that runs the skill (`skilang run --set`
        of a `param`); the rest unchanged.

        Raises:
            ValueError: a name that is no fixed parameter of a planned skill."""
        fixed = {
            parameter_key(n.skill, p.name)
            for n in self.run_nodes()
            for p in n.parameters
            if not p.learnable
        }
        unknown = sorted(set(values) - fixed)
        if unknown:
            raise ValueError(f"not fixed parameters of the planned skills: {', '.join(unknown)}")
        return self.model_copy(update={"root": _with_fixed(self.root, values)})


def walk(
    node: SequenceNode | SelectorNode | ParallelNode | LeafNode,
) -> Iterator[SequenceNode | SelectorNode | ParallelNode | LeafNode]:
    """`node` and its descendants, depth first, parents before children."""
    yield node
    if isinstance(node, CompositeNode):
        for child in node.children:
            yield from walk(child)


def _with_fixed(
    node: SequenceNode | SelectorNode | ParallelNode | LeafNode,
    values: Mapping[str, int | float | str],
) -> SequenceNode | SelectorNode | ParallelNode | LeafNode:
    if isinstance(node, RunSkillNode):
        bindings = [
            p.model_copy(update={"value": values[key]})
            if not p.learnable and (key := parameter_key(node.skill, p.name)) in values
            else p
            for p in node.parameters
        ]
        return node.model_copy(update={"parameters": bindings})
    if isinstance(node, CompositeNode):
        children = [_with_fixed(child, values) for child in node.children]
        return node.model_copy(update={"children": children})
    return node


# ---- building the tree for a plan -----------------------------------------------------------


def parameter_key(skill: str, parameter: str) -> str:
    """The qualified name of a skill parameter, also its blackboard key: `skill.param`."""
    return f"{skill}.{parameter}"


def build_tree(task: TaskModel, plan: Plan) -> TreeSpec:
    """The tree that executes `plan` on `task`. Deterministic.

    Raises:
        TreeBuildError: a step names an unknown skill, does not bind exactly the skill's typed
            parameters, or binds one to an unknown object or an object of the wrong type.
    """
    subtrees: list[Node] = [
        _step_subtree(task, position, step) for position, step in enumerate(plan.steps, start=1)
    ]
    root = SequenceNode(name=task.name, memory=True, children=subtrees)
    return TreeSpec(name=task.name, planner=plan.planner, root=root)


def _step_subtree(task: TaskModel, position: int, step: PlanStep) -> SequenceNode:
    skill = task.skill(step.skill)
    if skill is None:
        raise TreeBuildError(f"plan step {position} runs unknown skill '{step.skill}'")
    args = _bind(task, skill, position, step)
    prefix = f"step{position}"
    run_name = f"{prefix}_run"
    post = [ground_condition(c, args) for c in skill.post]
    children: list[Node] = [
        CheckConditionsNode(
            name=f"{prefix}_pre",
            role="pre",
            step=step.index,
            conditions=[ground_condition(c, args) for c in skill.pre],
        ),
        RunSkillNode(
            name=run_name,
            step=step.index,
            skill=skill.name,
            args=args,
            parameters=[_binding(skill.name, p) for p in skill.parameters],
        ),
        CheckConditionsNode(
            name=f"{prefix}_post",
            role="post",
            step=step.index,
            conditions=post,
            observer=run_name,
        ),
        ApplyEffectsNode(
            name=f"{prefix}_effects",
            step=step.index,
            add=[Atom(predicate=c.predicate, args=c.args) for c in post if not c.negated],
            delete=[Atom(predicate=c.predicate, args=c.args) for c in post if c.negated],
        ),
    ]
    return SequenceNode(name=f"{prefix}_{skill.name}", memory=True, children=children)


def _bind(task: TaskModel, skill: SkillDef, position: int, step: PlanStep) -> dict[str, str]:
    """The step's arguments in the skill's declaration order, checked against the task."""
    where = f"plan step {position} ({step.text()})"
    declared = [p.name for p in skill.params]
    missing = [n for n in declared if n not in step.args]
    extra = sorted(set(step.args) - set(declared))
    if missing or extra:
        problems = []
        if missing:
            problems.append(f"missing {', '.join(missing)}")
        if extra:
            problems.append(f"unknown {', '.join(extra)}")
        raise TreeBuildError(
            f"{where} does not bind the parameters of '{skill.name}' "
            f"({', '.join(declared)}): {'; '.join(problems)}"
        )
    for p in skill.params:
        obj = task.object(step.args[p.name])
        if obj is None:
            raise TreeBuildError(f"{where}: '{step.args[p.name]}' is not an object of the world")
        if not task.is_subtype(obj.type, p.type):
            raise TreeBuildError(
                f"{where}: '{obj.name}' is a {obj.type}, but '{p.name}' needs a {p.type}"
            )
    return {n: step.args[n] for n in declared}


def ground_condition(condition: Condition, args: Mapping[str, str]) -> Condition:
    """`condition` with the skill's typed parameters replaced by the bound objects."""
    return Condition(
        predicate=condition.predicate,
        args=[args.get(a, a) for a in condition.args],
        negated=condition.negated,
    )


def _binding(skill: str, p: SkillParameter) -> ParameterBinding:
    return ParameterBinding(
        name=p.name,
        type=p.type,
        unit=p.unit,
        learnable=p.learnable,
        value=p.default,
        key=parameter_key(skill, p.name) if p.learnable else None,
    )
