"""Policy files: one chosen solution of a learning run, self-contained, for `skilang run
--policy FILE`, `skilang evaluate --policy FILE` and the operator console.

A policy file is a JSON document (`skilang export RUN_DIR#K --out FILE`):

    {"format": "skilang-policy", "version": 1,
     "task": "peg_in_hole", "task_file": "/abs/tasks/peg_in_hole.sk",
     "task_hash": "sha256:<64 hex digits>",          # task_hash: the task's sources
     "run": "/abs/runs/quick", "evaluation": 17, "rank": 0, "selected_by": "rank",
     "parameters": {"peg_insertion.radius": {"value": 0.012, "unit": "m", "shown": "12 mm"}},
     "limits": [{"measure": "touchdown", "bound": 30.0, "unit": "N"}],   # the run's
     "learning": {"success_rate": 1.0, "objectives": {...}, "feasible": true},
     "validation": {"known": {...}},                 # only where the run validated it
     "created": "2025-01-01T00:00:00+00:00"}

Values are SI numbers (`value`); `unit` is the parameter's SI unit (what the task model
states: `m`, `N`, `m/s`, `1` for none) and `shown` the value in a readable unit (`12 mm`,
`45 deg`); both are checked on reading, so a hand edit of one without the other is refused.
Reading is strict: unknown fields, a wrong format or version, a task whose content hash
differs from the file's, a parameter the task lacks (or lacks a value for), a value outside its
range or of the wrong type are refused with one line naming the file (PolicyError).

This module is the document: its format, writing it, reading and checking it against a task.
Making one from a run's solution is export.py; a policy file as a parameter set to run or
evaluate is parameter_sets.policy_set.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    StrictStr,
    ValidationError,
)

from skilang.diagnostics import printable
from skilang.fileio import atomic_write
from skilang.frontend import task_hash
from skilang.model import Limit
from skilang.runtime.learning.records import read_json_file, settings_error
from skilang.units import DIMENSIONLESS, UnitError, dim_name, parse_unit, shown_value, si_dim

if TYPE_CHECKING:
    from skilang.compiler import CompileResult
    from skilang.frontend import CheckResult
    from skilang.scenario import LearnableParameter

FORMAT = "skilang-policy"
VERSION = 1
_MAX_BYTES = 1 << 20
#: `shown` carries 6 significant digits: it agrees with `value` within this relative tolerance.
_SHOWN_RTOL = 1e-5


class PolicyError(ValueError):
    """A policy that cannot be exported, read or run: one line naming the file and why."""


# ---- values with units ----------------------------------------------------------------------
# `shown` is written by skilang.units.shown_value, the one formatter of parameter values.


def _shown_si(shown: str) -> tuple[float, tuple[int, int, int, int]] | None:
    """`NUMBER [UNIT]` -> (the number in SI, the unit's dimension), or None."""
    number, _, unit = shown.strip().partition(" ")
    try:
        x = float(number)
        u = parse_unit(unit.strip()) if unit.strip() else None
    except (ValueError, UnitError):
        return None
    if not math.isfinite(x):
        return None
    return (x, DIMENSIONLESS) if u is None else (u.to_si(x), u.dim)


# ---- the document ---------------------------------------------------------------------------

Finite = Annotated[float, Field(allow_inf_nan=False, strict=True)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False, strict=True)]
Count = Annotated[StrictInt, Field(ge=0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PolicyParameter(_Strict):
    value: StrictInt | Finite | StrictStr
    unit: Annotated[StrictStr, Field(min_length=1)]
    shown: StrictStr


class PolicyLearning(_Strict):
    """What the run measured of the solution while learning (its evaluation's worlds)."""

    success_rate: Fraction
    objectives: dict[StrictStr, Finite | None]
    # against the run's `require success` (null: the run had none)
    feasible: StrictBool | None


class PolicyValidation(_Strict):
    """The solution in the run's validation on one start set (`skilang validate`)."""

    seed: Count
    worlds_per_start: Annotated[StrictInt, Field(ge=1)]
    successes: Count
    episodes: Annotated[StrictInt, Field(ge=1)]
    success_rate: Fraction
    interval: tuple[Fraction, Fraction]
    objectives: dict[StrictStr, Finite | None]
    meets_requirement: StrictBool | None


class PolicyDocument(_Strict):
    format: Literal["skilang-policy"]
    version: Literal[1]
    task: StrictStr
    task_file: StrictStr
    task_hash: Annotated[StrictStr, Field(pattern=r"^sha256:[0-9a-f]{64}$")]
    run: StrictStr
    evaluation: Count
    rank: Count
    # how the solution was picked: its rank (RUN_DIR#K) or the validation's choice (#chosen)
    selected_by: Literal["rank", "validation"]
    parameters: dict[StrictStr, PolicyParameter]
    # the run's limits (`require touchdown <= 30 N`, SI): the task enforces them when the
    # policy runs; older files hold none
    limits: list[Limit] = []
    learning: PolicyLearning
    validation: dict[Literal["known", "unknown", "all"], PolicyValidation] | None = None
    created: StrictStr

    def values(self) -> dict[str, int | float | str]:
        """The parameters' values (SI), by qualified name."""
        return {name: p.value for name, p in self.parameters.items()}


# ---- writing --------------------------------------------------------------------------------


def policy_xml(document: dict[str, Any] | PolicyDocument, compiled: CompileResult) -> str:
    """The BT.CPP v4 XML of `compiled`'s tree with the policy's values (SI) in the learnable
    ports."""
    from skilang.bt.btcpp import to_btcpp_xml

    assert compiled.tree is not None
    doc = (
        document if isinstance(document, PolicyDocument) else document_model(document, "the policy")
    )
    return to_btcpp_xml(compiled.tree, doc.values())


def write_policy(path: Path | str, document: dict[str, Any]) -> Path:
    """The policy file at `path`, replaced all at once (skilang.fileio.atomic_write; OSError on
    failure, the old file kept)."""
    document_model(document, printable(str(path)))
    target = Path(path)
    atomic_write(target, (json.dumps(document, indent=2, allow_nan=False) + "\n").encode())
    return target


# ---- reading and checking -------------------------------------------------------------------


def read_policy(path: Path | str) -> PolicyDocument:
    """The policy file at `path`, checked as a document (not yet against a task). Raises
    PolicyError naming the file for one that is missing, unreadable, oversized, not JSON, of
    another format or version, or with a missing, unknown or malformed field."""
    where = printable(str(path))
    document = read_json_file(Path(path), _MAX_BYTES, PolicyError, "a policy file", where)
    return document_model(document, where)


def document_model(document: Any, where: str) -> PolicyDocument:
    """`document` (read from `where`) checked as a policy document: PolicyError naming `where`
    for another format or version, or a missing, unknown or malformed field."""
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise PolicyError(f'{where}: not a policy file (no "format": "{FORMAT}")')
    version = document.get("version")
    if version != VERSION:
        shown = printable(json.dumps(version))[:20]
        raise PolicyError(
            f"{where}: policy file version {shown}; this skilang reads version {VERSION}"
        )
    try:
        return PolicyDocument.model_validate(document)
    except ValidationError as exc:
        raise PolicyError(settings_error(where, exc)) from None


def changed_task(recorded: str, check: CheckResult) -> str | None:
    """The content hash (skilang.frontend.task_hash) of the checked task `check` where it is
    not `recorded` (what a policy file or a run's run.json holds: the task the values were
    learned on), else None. The one comparison behind every refusal of an edited task: a
    policy file, `validate`, `export`, `run --policy DIR#K`."""
    have = task_hash(check)
    return None if have == recorded else have


def check_policy(
    policy: PolicyDocument, compiled: CompileResult, where: str, task: str
) -> dict[str, int | float | str]:
    """The values (SI) of `policy` (read from `where`) for the compiled task (its file
    `task`), after checking that the policy was made for this very task (content hash), names
    exactly the task's learnable parameters, each in its SI unit, of its type, inside its range
    and agreeing with its `shown` text. Raises PolicyError with one line otherwise."""
    assert compiled.scenario is not None
    have = changed_task(policy.task_hash, compiled.check)
    if have is not None:
        raise PolicyError(
            f"{where}: made for the task with content hash {policy.task_hash} "
            f"({printable(policy.task_file)}), but {task} has {have}: the task changed since the "
            "export, or it is another task; export the solution again"
        )
    declared = {p.name: p for p in compiled.scenario.parameters}
    unknown = sorted(set(policy.parameters) - set(declared))
    if unknown:
        raise PolicyError(
            f"{where}: parameter '{printable(unknown[0])}': {task} has no such learnable "
            f"parameter (learnable: {', '.join(declared) or 'none'})"
        )
    missing = [name for name in declared if name not in policy.parameters]
    if missing:
        raise PolicyError(f"{where}: gives no value for {', '.join(missing)} of {task}")
    return {name: _checked(name, policy.parameters[name], p, where) for name, p in declared.items()}


def _checked(
    name: str, given: PolicyParameter, p: LearnableParameter, where: str
) -> int | float | str:
    what = f"{where}: parameter '{name}'"
    try:
        dim = DIMENSIONLESS if given.unit == "1" else parse_unit(given.unit).dim
    except UnitError as exc:
        raise PolicyError(f"{what}: {exc}") from None
    if dim != si_dim(p.unit):
        raise PolicyError(
            f"{what}: '{printable(given.unit)}' is not a unit of {dim_name(si_dim(p.unit))} "
            f"(the parameter is in {p.unit})"
        )
    if given.unit != p.unit:
        raise PolicyError(
            f"{what}: unit '{printable(given.unit)}': a policy file holds SI values; this "
            f"parameter's unit is '{p.unit}'"
        )
    value = given.value
    if p.type == "choice":
        if not isinstance(value, str) or value not in p.choices:
            raise PolicyError(f"{what}: expected one of {', '.join(p.choices)}, got {value!r}")
        if given.shown != value:
            raise PolicyError(f"{what}: shown {given.shown!r} disagrees with the value {value!r}")
        return value
    if isinstance(value, str) or (p.type == "int" and not isinstance(value, int)):
        raise PolicyError(f"{what}: expected {'a whole' if p.type == 'int' else 'a'} number, "
                          f"got {json.dumps(value)}")  # fmt: skip
    assert p.low is not None and p.high is not None
    if not p.low <= value <= p.high:
        raise PolicyError(
            f"{what}: {value:g} {p.unit} is outside its range [{p.low:g}, {p.high:g}] {p.unit}"
        )
    shown = _shown_si(given.shown)
    if (
        shown is None
        or shown[1] != dim
        or not math.isclose(shown[0], value, rel_tol=_SHOWN_RTOL, abs_tol=1e-15)
    ):
        raise PolicyError(
            f"{what}: shown {printable(given.shown)!r} disagrees with the value {value:g} "
            f"{p.unit} (expected {shown_value(value, p.unit, p.type)!r})"
        )
    return value if p.type == "int" else float(value)
