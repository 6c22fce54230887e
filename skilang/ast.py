"""The syntax tree of one `.sk` file, exactly as written (units not yet converted).

Every node carries a `Span` (1-based line and column of its first and last character) so that
diagnostics can point at the offending text. The semantic checker turns these nodes into the
resolved task model (`skilang.model`); nothing downstream reads the AST.
"""

from __future__ import annotations

from typing import Any, TypeVar
from typing import Literal as TypingLiteral

from pydantic import BaseModel, ConfigDict, Field


class Span(BaseModel):
    """A region of a source file: 1-based, end inclusive (the last character's column)."""

    model_config = ConfigDict(frozen=True, defer_build=True)

    line: int = 1
    column: int = 1
    end_line: int = 1
    end_column: int = 1


class Node(BaseModel):
    model_config = ConfigDict(frozen=True, defer_build=True)

    span: Span = Field(default_factory=Span)


N = TypeVar("N", bound=BaseModel)
_new = object.__new__
_set = object.__setattr__
#: The fields set of the parser's nodes: one set per class, shared by all its nodes (each
#: names every field). A set costs more memory than a small node's values, and pydantic never
#: changes it on a frozen model (`model_copy` gives the copy a set of its own).
_ALL_FIELDS: dict[type[BaseModel], set[str]] = {}


def trusted(cls: type[N], fields: dict[str, Any]) -> N:
    """`cls.model_construct(**fields)` for the parser's own output, at a third of its cost
    (the parser builds a few million nodes for a large task): the same instance state
    (`__dict__`, the fields set, no extra or private values), nothing validated. `fields` names
    every field of `cls`, in declaration order (`span` first), defaults included; the tests
    check the nodes the parser builds against `model_validate`."""
    names = _ALL_FIELDS.get(cls)
    if names is None:
        names = _ALL_FIELDS[cls] = set(cls.model_fields)
    return _fill(_new(cls), fields, names)


def _fill(node: N, values: dict[str, Any], names: set[str]) -> N:
    """The instance state `model_construct` gives a node: its values, the (shared) fields set,
    no extra or private values."""
    _set(node, "__dict__", values)
    _set(node, "__pydantic_fields_set__", names)
    _set(node, "__pydantic_extra__", None)
    _set(node, "__pydantic_private__", None)
    return node


_SPAN_FIELDS = {"line", "column", "end_line", "end_column"}


def span(line: int, column: int, end_line: int, end_column: int) -> Span:
    """A `Span` built like `trusted` (the most frequent node)."""
    values = {"line": line, "column": column, "end_line": end_line, "end_column": end_column}
    return _fill(_new(Span), values, _SPAN_FIELDS)


class Name(Node):
    """An identifier with its own position (used for every reference)."""

    text: str


_NAME_FIELDS = {"span", "text"}


def name(text: str, line: int, column: int, end_line: int, end_column: int) -> Name:
    """A `Name` and its `Span` built like `trusted` (the most frequent node)."""
    where = span(line, column, end_line, end_column)
    return _fill(_new(Name), {"span": where, "text": text}, _NAME_FIELDS)


class Number(Node):
    """A number as written, with its unit text (`None`: no unit written)."""

    value: float
    text: str
    unit: str | None = None
    unit_span: Span | None = None


class Vector(Node):
    """`(a, b, c) unit`: elements may carry their own units; a trailing unit applies to the rest."""

    items: list[Number]
    unit: str | None = None
    unit_span: Span | None = None


class PoseValue(Node):
    """`(x, y, z) m rpy (r, p, y) deg`: a position and roll-pitch-yaw angles."""

    position: Vector
    rpy: Vector


class StringValue(Node):
    text: str


class NameValue(Node):
    """A bare identifier used as a value: an object reference or an enumeration member."""

    name: Name


Value = Number | Vector | PoseValue | StringValue | NameValue


class UseStmt(Node):
    """`use stdlib.manipulation` (module path) or `use "relative/file.sk"` (file path)."""

    module: str
    is_file: bool


class PropertyKind(Node):
    """`length`, `length[3]`, `angle[]`, `pose`, `string`, or a type name (a reference).

    `size`: None for a scalar, the length for `[n]`, -1 for `[]` (any length), -2 when the
    written size is not a non-negative integer."""

    name: Name
    size: int | None = None
    is_vector: bool = False


class PropertyBound(Node):
    """One end of a property's allowed values: `> 0`, `<= 5 mm`, or an end of
    `in [low, high] unit` (then `unit` is the range's trailing unit)."""

    op: TypingLiteral[">", ">=", "<", "<="]
    value: Number
    unit: str | None = None
    unit_span: Span | None = None


class PropertyDecl(Node):
    name: Name
    kind: PropertyKind
    bounds: list[PropertyBound] = []
    default: Value | None = None


class TypeDecl(Node):
    name: Name
    parent: Name | None = None
    properties: list[PropertyDecl] = []


class TypedParam(Node):
    name: Name
    type: Name


class PredicateDecl(Node):
    name: Name
    params: list[TypedParam] = []


class Atom(Node):
    """`p(a, b)`; `bare`: a 0-ary atom written without parentheses (`handempty`)."""

    predicate: Name
    args: list[Name] = []
    bare: bool = False


class LiteralNode(Node):
    """`atom`, `not atom`, or a comparison `a == b` / `a != b`: then `atom.predicate` is the
    built-in `=` (`skilang.model.EQUALITY`, spanning the operator) and `negated` means `!=`."""

    atom: Atom
    negated: bool = False


class Distribution(Node):
    kind: TypingLiteral["normal", "uniform"]
    a: Number
    b: Number
    unit: str | None = None
    unit_span: Span | None = None


class CategoricalPrior(Node):
    weights: list[tuple[Name, Number]]


class ParamRange(Node):
    low: Number
    high: Number
    unit: str | None = None
    unit_span: Span | None = None


class ParamDecl(Node):
    """`param` (fixed unless a task frees it) or `learn` (learnable wherever planned)."""

    learnable: bool
    name: Name
    kind: TypingLiteral["real", "int", "choice"]
    range: ParamRange | None = None
    choices: list[Name] = []
    default: Value | None = None
    prior: Distribution | CategoricalPrior | None = None


class SkillDecl(Node):
    name: Name
    params: list[TypedParam] = []
    pre: list[LiteralNode] = []
    post: list[LiteralNode] = []
    parameters: list[ParamDecl] = []


class PropAssign(Node):
    name: Name
    value: Value


class ObjectDecl(Node):
    name: Name
    type: Name
    properties: list[PropAssign] = []


class WorldBlock(Node):
    objects: list[ObjectDecl] = []
    facts: list[Atom] = []


class GoalDecl(Node):
    literals: list[LiteralNode]


class Clip(Node):
    """`clip 8 mm` (symmetric about the nominal value) or `clip [lo, hi] unit` (absolute)."""

    symmetric: Number | None = None
    low: Number | None = None
    high: Number | None = None
    unit: str | None = None
    unit_span: Span | None = None


class Path(Node):
    parts: list[Name]


class Perturbation(Node):
    path: Path
    additive: bool
    distribution: Distribution
    clip: Clip | None = None


class StartChoice(Node):
    path: Path
    known: list[Name]
    unknown: list[Name] = []


class RandomizeBlock(Node):
    perturbations: list[Perturbation] = []
    starts: list[StartChoice] = []


class KeyValue(Node):
    key: Name
    value: Value


class Setting(Node):
    key: Name
    value: Value


class OptimizerDecl(Node):
    name: Name
    options: list[KeyValue] = []


class RewardTermDecl(Node):
    name: Name
    weight: Number | None = None
    args: list[KeyValue] = []


class ObjectiveDecl(Node):
    name: Name
    direction: TypingLiteral["maximize", "minimize"]
    terms: list[RewardTermDecl] = []


class FixParam(Node):
    target: Path
    value: Value


class FreeParam(Node):
    target: Path
    range: ParamRange | None = None


class Requirement(Node):
    """`require success >= 90 %`: a bound on a rate the learned parameters must reach.
    `value` is the number as written: a percentage when `percent` (the `%` was written), a
    fraction otherwise; the checker converts it and validates `quantity` and `op`."""

    quantity: Name
    op: str
    op_span: Span
    value: Number
    percent: bool = False


class LearnBlock(Node):
    settings: list[Setting] = []
    optimizers: list[OptimizerDecl] = []
    objectives: list[ObjectiveDecl] = []
    fixes: list[FixParam] = []
    frees: list[FreeParam] = []
    requirements: list[Requirement] = []


class Module(Node):
    """One parsed file."""

    path: str
    uses: list[UseStmt] = []
    types: list[TypeDecl] = []
    predicates: list[PredicateDecl] = []
    skills: list[SkillDecl] = []
    worlds: list[WorldBlock] = []
    goals: list[GoalDecl] = []
    randomize: list[RandomizeBlock] = []
    learn: list[LearnBlock] = []
