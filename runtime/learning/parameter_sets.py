"""Parameter sets: labelled parameter assignments to run or evaluate, and the specs that name
them: `DIR#K` (the run's Pareto solution of rank K), `DIR#all` (every one), `DIR#chosen` (the
one the run's validation on known starts picks: validation_file.chosen) or a policy file
(policy_file.py, checked against the task it is to run). `skilang run --policy`,
`evaluate --policy`, `validate` and `export` read their solutions through `policy_sets`; the
planner's baseline and random sets are assessment.py's.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from skilang.diagnostics import printable
from skilang.runtime.cli_values import is_policy_file
from skilang.runtime.learning.policy_file import check_policy, read_policy
from skilang.runtime.learning.space import Params
from skilang.runtime.learning.summary_file import SUMMARY, SummaryError, read_summary
from skilang.runtime.learning.validation_file import ValidateError, chosen, read_validation

if TYPE_CHECKING:
    from skilang.compiler import CompileResult


@dataclass(frozen=True)
class ParameterSet:
    """A labelled parameter assignment (SI values by qualified name) and where it came from."""

    label: str
    params: Params
    source: dict[str, Any]  # where it came from (run, rank, learning success, ...)


def policy_set(path: Path | str, compiled: CompileResult, task: str) -> ParameterSet:
    """The policy file at `path`, checked against the compiled task (its file `task`), as a
    parameter set (of `skilang evaluate`, `run --policy FILE`)."""
    where = printable(str(path))
    policy = read_policy(path)
    params = check_policy(policy, compiled, where, task)
    return ParameterSet(
        Path(path).name,
        params,
        {
            "kind": "learned",
            "policy_file": str(Path(path).resolve()),
            "task_hash": policy.task_hash,
            "run": policy.run,
            "rank": policy.rank,
            "evaluation": policy.evaluation,
            "learning_success_rate": policy.learning.success_rate,
            "learning_objectives": policy.learning.objectives,
        },
    )


def policy_sets(
    spec: str, compiled: CompileResult | None = None, *, option: str = "--policy"
) -> list[ParameterSet]:
    """`DIR#K` or `DIR#all`: Pareto solutions of the run in DIR (K a rank: 0, 1, ...); or a
    policy file (policy_file.py), checked against `compiled`, the task it is to run (its
    content hash, parameters, units and ranges: policy_set). Raises ValueError (SummaryError,
    PolicyError) with the reason for a bad spec, summary or policy; messages start with
    `option`."""
    if is_policy_file(spec):
        if compiled is None or compiled.scenario is None or compiled.task is None:
            raise ValueError(f"{option} {printable(spec)!r}: a policy file needs its task")
        return [policy_set(spec, compiled, printable(compiled.task.file))]
    folder, sep, which = spec.rpartition("#")
    if not sep or not folder or "\0" in folder:
        raise ValueError(
            f"{option} {printable(spec)!r}: expected DIR#K or DIR#all (or a policy file)"
        )
    if which not in ("all", "chosen") and not re.fullmatch(r"[0-9]+", which):
        raise ValueError(
            f"{option} {printable(spec)!r}: K must be a solution's rank (0, 1, ...), chosen or all"
        )
    summary = read_summary(Path(folder))
    front = summary["front"]
    shown, where = repr(printable(spec)), printable(str(Path(folder) / SUMMARY))
    if which == "chosen":
        which = str(_validated_rank(Path(folder), front, f"{option} {shown}"))
    if which == "all":
        if not front:
            raise SummaryError(f"{option} {shown}: the Pareto front in {where} is empty")
        picked = front
    elif len(which) > 18 or int(which) >= len(front):
        have = f"solutions 0..{len(front) - 1}" if front else "no solution (an empty front)"
        raise SummaryError(f"{option} {shown}: {where} has {have}")
    else:
        picked = [front[int(which)]]
    return [
        ParameterSet(
            f"{Path(folder).name}#{item['rank']}",
            dict(item["params"]),
            {
                "kind": "learned",
                "run": str(folder),
                "rank": item["rank"],
                "evaluation": item["id"],
                "learning_success_rate": item["success_rate"],
                "learning_objectives": item["objectives"],
            },
        )
        for item in picked
    ]


def _validated_rank(folder: Path, front: list[dict[str, Any]], shown: str) -> int:
    """The rank of the front solution the run's validation on known starts chooses
    (validation_file.chosen). Raises SummaryError (its message starting with `shown`, the
    option and its value) when there is no such validation or the one there is no longer
    covers the front."""
    try:
        validation = read_validation(folder, "known")
    except ValidateError as exc:
        raise SummaryError(f"{shown}: {exc}") from None
    if validation is None:
        raise SummaryError(
            f"{shown}: the run has no validation on known starts: run "
            f"`skilang validate {printable(str(folder))} --starts known` first"
        )
    try:
        pick = chosen(validation)
    except (KeyError, TypeError, ValueError, IndexError):
        raise SummaryError(
            f"{shown}: the validation on known starts names no solution to choose"
        ) from None
    ranks = {int(item["id"]): int(item["rank"]) for item in front}
    if int(pick["id"]) not in ranks:
        raise SummaryError(
            f"{shown}: the validated choice (evaluation {pick['id']}) is no longer on "
            f"the front: validate {printable(str(folder))} again"
        )
    return ranks[int(pick["id"])]
