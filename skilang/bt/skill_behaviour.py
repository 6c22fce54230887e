"""The base class of skill implementations, and symbolic execution.

A skill implementation is a py_trees behaviour that drives an execution backend (a simulator or
a robot) for one planned step. It is found by skill name in the registry
(`skilang.registry`) and built by `skilang.bt.pytrees_builder` as
`cls(step, parameters, task, name=..., namespace=...)`.

The contract (py_trees' life cycle, as the tree drives it):

- `__init__(step, parameters, task)`: configuration only, no middleware. `self.step` is the
  `PlanStep` (`self.args` its bound objects), `self.parameters` the resolved parameter values
  (name -> SI number or choice string: fixed values, learned values or defaults), `self.skill`
  the `SkillDef` and `self.task` the `TaskModel`. Do not tick the backend here.
- `initialise()`: called on the first tick of each run (whenever the behaviour is not
  RUNNING). The base refreshes the learnable values in `self.parameters` from the blackboard
  (`<ns>/params/<skill>/<param>`); an override calls `super().initialise()` first, then starts
  the motion on `self.backend`.
- `update() -> Status`: called on every tick; returns RUNNING while the skill is executing,
  SUCCESS when it has finished, FAILURE when it cannot. It must not block: the tree is ticked
  at a fixed rate (0.1 s in SkiREIL) while the backend steps the physics.
- `terminate(new_status)`: called when the skill finishes (SUCCESS / FAILURE) or is
  interrupted (INVALID); release or stop what `initialise` started.
- `observe(condition) -> bool | None`: called by the step's post-check node AFTER the skill has
  terminated with SUCCESS, once per ground postcondition. Return True / False when the skill
  can tell from the backend whether the condition holds, None when it cannot (the check then
  trusts the effect). Implementations must keep what they need to answer after `terminate`.

The world model is never written by a skill: the step's `ApplyEffects` node does that.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import py_trees

from skilang.bt.keys import DEFAULT_NAMESPACE, backend_key, parameter_blackboard_key, world_key
from skilang.bt.spec import ground_condition, parameter_key
from skilang.model import Condition, SkillDef, TaskModel
from skilang.plan import PlanStep

if TYPE_CHECKING:
    from skilang.world_graph import WorldGraph

ParameterValue = int | float | str
"""A parameter value: an SI number (int for `int` parameters) or a choice."""


class SkillBehaviour(py_trees.behaviour.Behaviour):
    """A skill implementation: one planned step, executed on a backend read from the blackboard.

    Subclasses implement `update` and usually `initialise`, `terminate` and `observe`; see the
    module docstring for the contract. An implementation written for one declaration states it:
    `ARGUMENTS`, the skill's parameters in order, and `PARAMETERS`, the `param`/`learn` values
    it reads; `skilang run` refuses a task whose skill of that name is declared otherwise
    (a task may declare its own `pick(b: Ball, ...)`; skills are found by name).
    """

    ARGUMENTS: ClassVar[tuple[str, ...] | None] = None
    PARAMETERS: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        step: PlanStep,
        parameters: Mapping[str, ParameterValue],
        task: TaskModel,
        *,
        name: str | None = None,
        namespace: str = DEFAULT_NAMESPACE,
    ) -> None:
        skill = task.skill(step.skill)
        if skill is None:
            raise ValueError(f"task '{task.name}' has no skill '{step.skill}'")
        super().__init__(name or step.skill)
        self.step: PlanStep = step
        self.task: TaskModel = task
        self.skill: SkillDef = skill
        self.args: dict[str, str] = dict(step.args)
        self.parameters: dict[str, ParameterValue] = _resolve(skill, parameters)
        self._backend_key = backend_key(namespace)
        self._world_key = world_key(namespace)
        self._learnable_keys = {
            p.name: parameter_blackboard_key(parameter_key(skill.name, p.name), namespace)
            for p in skill.parameters
            if p.learnable
        }
        self.blackboard = self.attach_blackboard_client(name=self.name)
        for key in (self._backend_key, self._world_key, *self._learnable_keys.values()):
            self.blackboard.register_key(key=key, access=py_trees.common.Access.READ)

    # ---- what a skill reads -------------------------------------------------------------
    @property
    def backend(self) -> Any | None:
        """The execution backend on the blackboard (`<ns>/backend`), None when there is none."""
        return self._read(self._backend_key)

    @property
    def world(self) -> WorldGraph | None:
        """The symbolic world model (`<ns>/world`; read only for skills), None when absent."""
        return self._read(self._world_key)

    @property
    def preconditions(self) -> list[Condition]:
        """The skill's preconditions, ground with this step's objects."""
        return [ground_condition(c, self.args) for c in self.skill.pre]

    @property
    def postconditions(self) -> list[Condition]:
        """The skill's postconditions, ground with this step's objects."""
        return [ground_condition(c, self.args) for c in self.skill.post]

    def _read(self, key: str) -> Any | None:
        return self.blackboard.get(key) if self.blackboard.exists(key) else None

    # ---- life cycle -----------------------------------------------------------------------
    def initialise(self) -> None:
        """Refreshes the learnable parameter values from the blackboard (where set)."""
        for name, key in self._learnable_keys.items():
            if self.blackboard.exists(key):
                self.parameters[name] = self.blackboard.get(key)

    @abc.abstractmethod
    def update(self) -> py_trees.common.Status:
        """One tick of the skill: RUNNING, SUCCESS or FAILURE (must not block)."""

    def observe(self, condition: Condition) -> bool | None:
        """Whether the ground `condition` holds as the backend sees it; None: cannot tell."""
        return None


class SymbolicSkill(SkillBehaviour):
    """Symbolic execution: succeeds on its first tick and observes nothing.

    A dry run of the plan against the world model (the post-checks trust the effects), for
    planning-only tasks and for checking the tree's logic. Chosen explicitly (`mode="symbolic"`),
    never substituted for a missing implementation.
    """

    def update(self) -> py_trees.common.Status:
        self.feedback_message = f"symbolic {self.step.text()}"
        return py_trees.common.Status.SUCCESS


def _resolve(
    skill: SkillDef, parameters: Mapping[str, ParameterValue]
) -> dict[str, ParameterValue]:
    """Declared defaults, overridden by `parameters`; unknown names are an error."""
    unknown = sorted(set(parameters) - {p.name for p in skill.parameters})
    if unknown:
        raise ValueError(f"skill '{skill.name}' has no parameter {', '.join(unknown)}")
    values: dict[str, ParameterValue] = {
        p.name: p.default for p in skill.parameters if p.default is not None
    }
    values.update(parameters)
    return values


def declaration_mismatch(implementation: type, skill: SkillDef) -> str | None:
    """Why `implementation` cannot run `skill` as the task declares it (None: it can)."""
    arguments = getattr(implementation, "ARGUMENTS", None)
    declared = tuple(p.name for p in skill.params)
    if arguments is not None and tuple(arguments) != declared:
        return (
            f"{skill.name}({', '.join(declared)}) is declared, but the installed implementation "
            f"takes ({', '.join(arguments)})"
        )
    have = {p.name for p in skill.parameters}
    missing = [p for p in getattr(implementation, "PARAMETERS", ()) if p not in have]
    if missing:
        return f"{skill.name} declares no {', '.join(missing)}, which its implementation reads"
    return None
