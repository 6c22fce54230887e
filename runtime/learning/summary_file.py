"""summary.json, read: what `skilang pareto`, `--policy DIR#K`, `evaluate`, `validate` and
`export` take from a learning run (summary.summary_dict writes it), checked field by field.

Light at import: pydantic and the JSON readers (the run directory's records.py, which loads
the simulator, only where a malformed file is reported).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, Field, StrictInt, StrictStr, ValidationError

from skilang.diagnostics import printable
from skilang.jsonio import JSONInputError, loads_bounded, read_bounded

SUMMARY = "summary.json"
_SUMMARY_MAX_BYTES = 64 << 20


class SummaryError(ValueError):
    """A summary.json that cannot be read: the message names the file and the problem."""


Finite = Annotated[float, Field(allow_inf_nan=False, strict=True)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0, strict=True)]


class _Objective(BaseModel):
    name: StrictStr
    direction: StrictStr


class _Counted(BaseModel):
    """An evaluation as summary.json names it: its success rate, and its successes of worlds
    and the rate's 95 % Wilson interval (summary.success_record; older summaries: none)."""

    id: Annotated[StrictInt, Field(ge=0)]
    params: dict[StrictStr, StrictInt | Finite | StrictStr]
    success_rate: Annotated[float, Field(ge=0.0, le=1.0, strict=True)]
    successes: Annotated[StrictInt, Field(ge=0)] | None = None
    worlds: Annotated[StrictInt, Field(ge=0)] | None = None
    interval: tuple[Fraction, Fraction] | None = None


class _Solution(_Counted):
    rank: Annotated[StrictInt, Field(ge=0)]
    objectives: dict[StrictStr, Finite | None]


class _Requirement(BaseModel):
    success_at_least: Annotated[float, Field(gt=0.0, le=1.0, strict=True)]
    feasible_evaluations: Annotated[StrictInt, Field(ge=0)]
    # a raced run's N: the worlds an evaluation ran to meet the requirement
    raced_worlds: Annotated[StrictInt, Field(ge=2)] | None = None


class _Summary(BaseModel):
    """What `pareto` and `--policy` read of summary.json (summary.summary_dict writes it)."""

    evaluations: Annotated[StrictInt, Field(ge=0)]
    objectives: list[_Objective]
    front: list[_Solution]
    requirement: _Requirement | None = None
    closest: list[_Counted] = []


def read_summary(folder: Path) -> dict[str, Any]:
    """The summary of the run in `folder`, checked: a missing, empty, non-regular, oversized,
    non-JSON or malformed file raises SummaryError naming it (and the field)."""
    from skilang.runtime.learning.records import settings_error

    path = Path(folder) / SUMMARY
    where = printable(str(path))
    try:
        if not path.exists():
            raise SummaryError(
                f"{where}: no such file (is {printable(str(folder))} a finished learning run?)"
            )
        raw = read_bounded(path, max_bytes=_SUMMARY_MAX_BYTES, what=where)
        if not raw.strip():
            raise SummaryError(f"{where}: empty file")
        data = loads_bounded(raw, max_bytes=_SUMMARY_MAX_BYTES, what=where)
    except JSONInputError as exc:  # too large, too deep, not UTF-8, not JSON: one line
        raise SummaryError(str(exc)) from None
    try:
        summary = _Summary.model_validate(data)
    except ValidationError as exc:
        raise SummaryError(settings_error(where, exc)) from None
    names = [o.name for o in summary.objectives]
    for k, item in enumerate(summary.front):
        if item.rank != k:
            raise SummaryError(f"{where}: front solution {k} has rank {item.rank}")
        if sorted(item.objectives) != sorted(names):
            raise SummaryError(f"{where}: front solution {k} lacks the objectives {names}")
    assert isinstance(data, dict)
    return data
