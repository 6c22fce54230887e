"""The resolved task model: the contract between the compiler and everything that runs.

Everything here is checked and in SI units (m, kg, s, rad, N, Nm). Back ends (PDDL, behaviour
tree, scenario) and the runtime only read it. Lists are kept in a deterministic order (declaration
order for skills and parameters, sorted by name elsewhere) so that the same file always gives
byte-identical outputs.
"""

from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from skilang.measures import MEASURES
from skilang.units import parse_unit

if TYPE_CHECKING:
    from skilang.world_graph import WorldGraph


class Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, defer_build=True, extra="forbid")


class SourceRef(Frozen):
    """Where a declaration came from (for editor tooling and messages)."""

    file: str
    line: int
    column: int


# ---- property values ------------------------------------------------------------------


class ScalarValue(Frozen):
    kind: Literal["scalar"] = "scalar"
    value: float
    unit: str = Field(description="SI unit of `value`, e.g. 'm', 'N', '1'")


class VectorValue(Frozen):
    kind: Literal["vector"] = "vector"
    values: list[float]
    unit: str


class PoseValue(Frozen):
    """A position (m) and roll-pitch-yaw angles (rad, extrinsic x-y-z), in the world frame
    unless the owning object says `relative_to`."""

    kind: Literal["pose"] = "pose"
    position: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


class StringValue(Frozen):
    kind: Literal["string"] = "string"
    value: str


class RefValue(Frozen):
    """A reference to another object of the world, by name."""

    kind: Literal["ref"] = "ref"
    object: str


PropertyValue = Annotated[
    ScalarValue | VectorValue | PoseValue | StringValue | RefValue, Field(discriminator="kind")
]


# ---- declarations ---------------------------------------------------------------------


class Bounds(Frozen):
    """The values a quantity may take (SI): `low`/`high` None for no bound; `*_open`: the
    bound itself is excluded (`> 0` is low=0, low_open=True)."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return self.high is None or (value < self.high if self.high_open else value <= self.high)

    def text(self, unit: str = "") -> str:
        """`> 0 m`, `>= 0, < 5 m`, `in [0, 5] m` (values in SI, `unit` appended)."""
        u = "" if unit in ("", "1") else f" {unit}"
        if self.low is not None and self.high is not None and not (self.low_open or self.high_open):
            return f"in [{self.low:.12g}, {self.high:.12g}]{u}"
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:.12g}{u}")
        if self.high is not None:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:.12g}{u}")
        return " and ".join(parts) or "any value"


class PropertySpec(Frozen):
    """A property a type declares. `kind` is a dimension name (`length`, `force`, ...),
    `string`, `pose`, `ref`, or a plug-in family (`tool`, `robot`: a string naming an
    installed plug-in); `size` is the vector length (None: scalar; -1: any length). `bounds`
    (quantities only) hold for the value and for each component of a vector."""

    name: str
    kind: str
    dimension: str | None = None
    size: int | None = None
    ref_type: str | None = None
    bounds: Bounds | None = None
    default: PropertyValue | None = None


class TypeDef(Frozen):
    name: str
    parent: str | None = None
    properties: list[PropertySpec] = []
    source: SourceRef


class TypedVar(Frozen):
    name: str
    type: str


class PredicateDef(Frozen):
    name: str
    params: list[TypedVar] = []
    fluent: bool = Field(description="True when some skill adds or deletes it")
    source: SourceRef


#: The built-in predicate of `a == b` (and, negated, `a != b`): PDDL's `=`. No declared
#: predicate can have this name (it is no NAME), and no world fact or effect uses it.
EQUALITY = "="


class Condition(Frozen):
    """A literal: `predicate(args)`, negated or not. With `predicate == EQUALITY` it is the
    comparison `args[0] == args[1]` (`!=` when negated). In a skill, an argument is one of the
    skill's parameters or an object of the world (a constant)."""

    predicate: str
    args: list[str] = []
    negated: bool = False

    @property
    def is_equality(self) -> bool:
        return self.predicate == EQUALITY

    def text(self) -> str:
        if self.is_equality:
            return f"{self.args[0]} {'!=' if self.negated else '=='} {self.args[1]}"
        atom = f"{self.predicate}({', '.join(self.args)})"
        return f"not {atom}" if self.negated else atom


class NormalPrior(Frozen):
    kind: Literal["normal"] = "normal"
    mean: float
    std: float


class UniformPrior(Frozen):
    kind: Literal["uniform"] = "uniform"
    low: float
    high: float


class CategoricalPrior(Frozen):
    kind: Literal["categorical"] = "categorical"
    weights: dict[str, float]


Prior = Annotated[NormalPrior | UniformPrior | CategoricalPrior, Field(discriminator="kind")]


class ParameterDomain(Frozen):
    """A parameter's type and values, SI `unit`: a real or integer range, or a set of choices.
    `declared_unit`: the unit the task wrote its range (or value) in (`mm` for `in [0, 70]
    mm`), in which its values are shown (skilang.units.shown_value); None where it wrote none."""

    type: Literal["real", "int", "choice"]
    low: float | None = None
    high: float | None = None
    unit: str = "1"
    declared_unit: str | None = None
    default: int | float | str | None = None
    choices: list[str] = []
    prior: Prior | None = None


class SkillParameter(ParameterDomain):
    """A tunable or fixed parameter of a skill, in SI units.

    `learnable` is the effective status for this task (the skill's `learn`/`param` declaration
    with the task's `fix`/`free` applied); `default` is the value the planner's baseline uses.
    """

    name: str
    learnable: bool
    declared_learnable: bool


class SkillDef(Frozen):
    name: str
    params: list[TypedVar] = []
    pre: list[Condition] = []
    post: list[Condition] = []
    parameters: list[SkillParameter] = []
    source: SourceRef

    @property
    def is_action(self) -> bool:
        """A skill with a precondition or a postcondition is a planning action (no `pre`:
        always applicable; no `post`: it changes nothing). One with neither only declares
        parameters."""
        return bool(self.pre) or bool(self.post)

    def parameter(self, name: str) -> SkillParameter | None:
        return next((p for p in self.parameters if p.name == name), None)

    def constants(self) -> list[str]:
        """The objects of the world the conditions name (arguments that are no parameter),
        in order of first use."""
        params = {p.name for p in self.params}
        return list(
            dict.fromkeys(a for c in (*self.pre, *self.post) for a in c.args if a not in params)
        )


class WorldObject(Frozen):
    name: str
    type: str
    properties: dict[str, PropertyValue] = {}
    source: SourceRef


class Atom(Frozen):
    predicate: str
    args: list[str] = []

    def text(self) -> str:
        return f"{self.predicate}({', '.join(self.args)})"


# ---- randomisation ----------------------------------------------------------------------


class Distribution(Frozen):
    """`normal(a=mean, b=std)` or `uniform(a=low, b=high)`, SI units."""

    kind: Literal["normal", "uniform"]
    a: float
    b: float


class Perturbation(Frozen):
    """Noise on one property (component) of one object. `mode='add'` adds the sample to the
    nominal value; `mode='set'` replaces it. The result is clipped to [clip_low, clip_high]
    (for `add`, relative to the nominal value)."""

    target: str
    object: str
    property: str
    component: int | None = None
    mode: Literal["add", "set"]
    distribution: Distribution
    clip_low: float | None = None
    clip_high: float | None = None
    unit: str


class StartChoice(Frozen):
    """The object property (e.g. `arm.start`) drawn from named joint configurations: the known
    ones are used for learning, the unknown ones only for evaluation."""

    target: str
    object: str
    property: str
    known: list[str]
    unknown: list[str] = []


class Randomization(Frozen):
    perturbations: list[Perturbation] = []
    starts: list[StartChoice] = []


# ---- learning ---------------------------------------------------------------------------


class RewardTerm(Frozen):
    name: str
    weight: float = 1.0
    args: dict[str, float | str] = {}


class Objective(Frozen):
    name: str
    direction: Literal["maximize", "minimize"]
    terms: list[RewardTerm]


class OptimizerSpec(Frozen):
    name: str
    options: dict[str, float | int | str] = {}


class Limit(Frozen):
    """`require MEASURE <= BOUND UNIT`: an upper bound on a per-episode measure
    (skilang.measures.MEASURES); an episode over it fails. `bound` in SI units, `unit` as the
    task wrote it (for display)."""

    measure: str
    bound: float = Field(gt=0.0, allow_inf_nan=False)
    unit: str

    @model_validator(mode="after")
    def _measured_in_its_dimension(self) -> Limit:
        # a limit read back from a run's records must be one the checker could have made
        measure = MEASURES.get(self.measure)
        if measure is None:
            raise ValueError(f"unknown measure {self.measure!r} (one of {', '.join(MEASURES)})")
        try:
            dim = parse_unit(self.unit).dim
        except (ValueError, ArithmeticError):
            raise ValueError(f"{self.measure}: not a unit: {self.unit!r}") from None
        if dim != measure.dim:
            raise ValueError(f"{self.measure}: {self.unit!r} is not a unit of {measure.dimension}")
        return self

    def text(self) -> str:
        """`touchdown <= 30 N`, in the task's unit."""
        shown = self.bound / parse_unit(self.unit).scale
        return f"{self.measure} <= {shown:.6g} {self.unit}"


#: The worlds a run with a success requirement races its evaluations over when its learn block
#: says nothing (`race N`, `race off`): chosen by measurement (docs/learning.md, "Measured at an
#: operator's budget": 15 worlds must all succeed to show 90 %, where 3 of 3 show 75 %).
DEFAULT_RACE = 15


class LearnSpec(Frozen):
    """The learn block's settings; these defaults are the one source of the defaults
    (skilang.schema's LEARN_SETTINGS and the runtime read them from here)."""

    evaluations: int = 100
    worlds: int = 1
    episode_s: float = 10.0
    seed: int = 0
    race: Annotated[int, Field(ge=2)] | Literal["off"] | None = Field(
        default=None,
        description="`race N`: race every evaluation over up to N worlds (one first, then "
        "`worlds` at a time) until the success requirement is decided; `race off`: every "
        "evaluation gets `worlds`; None (unset): `race DEFAULT_RACE` under a success "
        "requirement when `worlds` is below it (`raced_over`)",
    )
    episodes: int | None = Field(
        default=None,
        ge=1,
        description="`episodes N`: the run's budget in episodes (the run also stops at "
        "`evaluations`); None: `evaluations` alone, or, raced, `evaluations` x `worlds`",
    )
    optimizer: OptimizerSpec = OptimizerSpec(name="default")
    objectives: list[Objective] = []
    require_success: float | None = Field(
        default=None,
        gt=0.0,
        le=1.0,
        description="`require success >= x`: the least success rate (a fraction in (0, 1]) a "
        "parameter set must reach over its worlds to be feasible; None: no requirement",
    )
    limits: list[Limit] = Field(
        default=[],
        description="`require MEASURE <= BOUND`: per-episode upper bounds; an episode over one "
        "fails (and counts so for the success rate)",
    )


def raced_over(
    race: int | Literal["off"] | None, require_success: float | None, worlds: int
) -> int | None:
    """The most worlds a run's evaluations are raced over (None: not raced): `race N` as
    stated (the run refuses one that has nothing to decide), none for `race off`, and when
    unset DEFAULT_RACE under a success requirement with `worlds` below it."""
    if race == "off":
        return None
    if race is None:
        return DEFAULT_RACE if require_success is not None and worlds < DEFAULT_RACE else None
    return race


def raced_budget(
    evaluations: int, worlds: int, race: int | None, episodes: int | None
) -> tuple[int, int | None]:
    """The run's (evaluations, episodes) budget. A raced run without an episode budget gets
    `evaluations` evaluations' worth of episodes (`evaluations` x `worlds`), and as many
    evaluations as they pay for: an evaluation its race stops after one world costs one."""
    if race is None or episodes is not None:
        return evaluations, episodes
    return evaluations * worlds, evaluations * worlds


# ---- the task -----------------------------------------------------------------------------


class TaskModel(Frozen):
    name: str
    file: str
    modules: list[str] = Field(default=[], description="files loaded through `use`, in order")
    types: list[TypeDef] = []
    predicates: list[PredicateDef] = []
    skills: list[SkillDef] = []
    objects: list[WorldObject] = []
    facts: list[Atom] = []
    goal: list[Condition] = []
    randomization: Randomization = Randomization()
    learning: LearnSpec | None = None

    @property
    def learn_settings(self) -> LearnSpec:
        """The learn block's settings, the defaults where the task has no learn block."""
        return self.learning or LearnSpec()

    # Lookups are derived, never serialised.
    @cached_property
    def _types(self) -> dict[str, TypeDef]:
        return {t.name: t for t in self.types}

    @cached_property
    def _skills(self) -> dict[str, SkillDef]:
        return {s.name: s for s in self.skills}

    @cached_property
    def _objects(self) -> dict[str, WorldObject]:
        return {o.name: o for o in self.objects}

    @cached_property
    def _predicates(self) -> dict[str, PredicateDef]:
        return {p.name: p for p in self.predicates}

    def type(self, name: str) -> TypeDef | None:
        return self._types.get(name)

    def skill(self, name: str) -> SkillDef | None:
        return self._skills.get(name)

    def object(self, name: str) -> WorldObject | None:
        return self._objects.get(name)

    def predicate(self, name: str) -> PredicateDef | None:
        return self._predicates.get(name)

    def ancestors(self, type_name: str) -> list[str]:
        """The type itself, then its parent, grandparent, ... (root last)."""
        chain: list[str] = []
        seen: set[str] = set()  # a list scan here made a deep hierarchy quadratic
        current: str | None = type_name
        while current is not None and current not in seen:
            chain.append(current)
            seen.add(current)
            t = self._types.get(current)
            current = t.parent if t else None
        return chain

    def is_subtype(self, sub: str, sup: str) -> bool:
        return sup in self.ancestors(sub)

    def objects_of_type(self, type_name: str) -> list[WorldObject]:
        return [o for o in self.objects if self.is_subtype(o.type, type_name)]

    def world_graph(self) -> WorldGraph:
        """The world model as a networkx graph (imported lazily: the compiler does not need it)."""
        from skilang.world_graph import WorldGraph

        return WorldGraph.from_task(self)
