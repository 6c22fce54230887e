"""The validation files of a run, `validation-<starts>.json` (what `skilang validate` writes:
validation.py), read and written: their format, the pick rule (`chosen`), and how they bear on
a run's front today (`front_validations`: matched by evaluation id, so a front that grew since
keeps them). Their intervals are runtime/learning/wilson.py's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from skilang.diagnostics import printable
from skilang.fileio import atomic_write
from skilang.jsonio import JSONInputError, read_json_bounded
from skilang.runtime.world import StartSet

#: What `validation-<starts>.json` holds; raised when its layout changes.
FORMAT = 1
_MAX_BYTES = 64 << 20


class ValidateError(ValueError):
    """A run that cannot be validated (or a validation file that cannot be read): one line
    naming the file and what to do."""


def path_of(folder: Path, starts: StartSet) -> Path:
    return Path(folder) / f"validation-{starts}.json"


def chosen(validation: dict[str, Any]) -> dict[str, Any]:
    """The solution an operator who trusts the evidence picks: the highest lower bound of the
    95 % Wilson interval (success that is likely, not lucky), ties broken by the validated
    mean of the first objective in its direction (a missing value last), then by rank."""
    first = validation["objectives"][0]
    sign = 1.0 if first["direction"] == "maximize" else -1.0

    def key(s: dict[str, Any]) -> tuple[float, float, int]:
        value = s["objectives"].get(first["name"])
        return (s["interval"][0], -math.inf if value is None else sign * value, -s["rank"])

    return max(validation["solutions"], key=key)


def write_validation(folder: Path, document: dict[str, Any]) -> Path:
    """`validation-<starts>.json` in `folder`, replaced all at once (OSError on failure)."""
    path = path_of(folder, document["starts"])
    data = json.dumps(document, indent=2, allow_nan=False) + "\n"
    atomic_write(path, data.encode("utf-8"))
    return path


def read_validation(folder: Path, starts: StartSet) -> dict[str, Any] | None:
    """The stored validation of `folder` on `starts`, or None where there is none. Raises
    ValidateError for a file that is not a validation this version wrote."""
    path = path_of(folder, starts)
    where = printable(str(path))
    if not path.exists():
        return None
    try:
        document = read_json_bounded(path, max_bytes=_MAX_BYTES, what=where)
    except JSONInputError as exc:  # not a regular file, too large, too deep, not JSON
        reason = str(exc).removeprefix(where).removeprefix(":").strip()  # LINE:COL: ... too
        raise ValidateError(f"{where}: cannot be read ({reason})") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise ValidateError(f"{where}: not a validation of this skilang (format {FORMAT})")
    try:
        for s in document["solutions"]:
            int(s["id"]), int(s["successes"]), int(s["episodes"])
            if len([float(x) for x in s["interval"]]) != 2:
                raise ValueError
    except (KeyError, TypeError, ValueError):
        raise ValidateError(f"{where}: a solution lacks its id, counts or interval") from None
    return document


def by_evaluation(document: dict[str, Any]) -> dict[int, dict[str, Any]]:
    """A validation's solutions by evaluation id (what stays true when the front grows)."""
    return {int(s["id"]): s for s in document["solutions"]}


def percent_interval(s: dict[str, Any]) -> str:
    """`90 % [60-98] of 10`: a validated rate, its interval and the episodes behind it."""
    low, high = s["interval"]
    return f"{s['success_rate'] * 100:.0f} % [{low * 100:.0f}-{high * 100:.0f}] of {s['episodes']}"


def front_validations(
    folder: Path, front: list[dict[str, Any]]
) -> tuple[list[dict[str, Any]], list[str]]:
    """The stored validations of the run in `folder` (known, unknown, all: those that exist)
    as they bear on `front` (summary.json's): each `{starts, file, seed, worlds_per_start,
    solutions: {evaluation id: validated solution}}`, only the ids still on the front; and
    warnings (a file that cannot be read, a validation of none of today's front)."""
    out: list[dict[str, Any]] = []
    warnings: list[str] = []
    ids = {int(item["id"]) for item in front}
    every: tuple[StartSet, ...] = ("known", "unknown", "all")
    for starts in every:
        try:
            document = read_validation(folder, starts)
        except ValidateError as exc:
            warnings.append(f"{exc} (ignored)")
            continue
        if document is None:
            continue
        solutions = {k: s for k, s in by_evaluation(document).items() if k in ids}
        path = printable(str(path_of(folder, starts)))
        if not solutions:
            warnings.append(
                f"{path}: none of its solutions is on the front any more: validate again"
            )
            continue
        out.append(
            {
                "starts": starts,
                "file": path,
                "seed": document.get("seed"),
                "worlds_per_start": document.get("worlds_per_start"),
                "solutions": solutions,
            }
        )
    return out, warnings
