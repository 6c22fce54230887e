"""Exporting a run's solution: the policy document (policy_file.py) of front solution K, or of
the one the run's validation on known starts chooses, made from the run directory (summary.json,
run.json, the stored validations) and checked against the run's task, compiled again; written
as a policy file and/or the task's BehaviorTree.CPP XML with the learned values in its ports
(`skilang export`: export_cli.py; the operator console's export).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from skilang.diagnostics import printable
from skilang.fileio import atomic_write
from skilang.frontend import task_hash
from skilang.runtime.learning.parameter_sets import policy_sets
from skilang.runtime.learning.policy_file import (
    FORMAT,
    VERSION,
    PolicyError,
    PolicyValidation,
    document_model,
    policy_xml,
    shown_value,
    write_policy,
)
from skilang.runtime.learning.records import RunDirectory, settings_error
from skilang.runtime.learning.summary_file import read_summary
from skilang.runtime.learning.validation import check_same_task, run_task
from skilang.runtime.learning.validation_file import front_validations

if TYPE_CHECKING:
    from skilang.compiler import CompileResult


@dataclass(frozen=True)
class Exported:
    """A run's solution ready to be written: the policy document and the compiled task it
    was checked against (for the BT.CPP XML); `warnings` about validation files that could
    not be read (they are left out of the document)."""

    document: dict[str, Any]
    compiled: CompileResult
    warnings: list[str] = field(default_factory=list)

    def xml(self) -> str:
        """The task's BehaviorTree.CPP v4 XML with the learned values in its ports."""
        return policy_xml(self.document, self.compiled)


def export_solution(
    run_dir: Path | str, which: int | str, task_file: str | None = None
) -> Exported:
    """Solution `which` (a rank K, or "chosen": the one the run's validation on known starts
    picks) of the run in `run_dir`, as a policy document. The run's task is compiled from
    run.json's task file (`task_file` where it moved) and must still have the run's
    parameters and objectives. Raises ValueError (PolicyError, SummaryError, ValidateError,
    RunDirectoryError) with one line for a missing or damaged run, a bad rank, an empty front,
    a task that no longer compiles or changed."""
    folder = Path(run_dir)
    which = str(which)
    if which == "all":
        raise PolicyError(f"{printable(str(folder))}#all: export one solution (#K or #chosen)")
    settings = RunDirectory.read_settings(folder)
    summary = read_summary(folder)
    (pset,) = policy_sets(f"{folder}#{which}", option="export")
    compiled = run_task(settings, folder, task_file)
    assert compiled.scenario is not None and compiled.task is not None
    check_same_task(compiled, printable(task_file or settings.task_file), summary, [pset])
    evaluation = int(pset.source["evaluation"])
    validations, warnings = front_validations(folder, summary["front"])
    validated: dict[str, Any] = {}
    for v in validations:
        if evaluation in v["solutions"]:
            entry = _validated(v["solutions"][evaluation], v)
            try:
                PolicyValidation.model_validate(entry)
            except ValidationError as exc:  # one damaged validation must not block the export
                warnings.append(settings_error(f"{v['file']} (left out)", exc))
                continue
            validated[v["starts"]] = entry
    required, success_rate = settings.require_success, pset.source["learning_success_rate"]
    document: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "task": compiled.task.name,
        "task_file": str(Path(task_file or settings.task_file).resolve()),
        "task_hash": task_hash(compiled.check),
        "run": str(folder.resolve()),
        "evaluation": evaluation,
        "rank": int(pset.source["rank"]),
        "selected_by": "validation" if which == "chosen" else "rank",
        "parameters": {
            p.name: {
                "value": pset.params[p.name],
                "unit": p.unit,
                "shown": shown_value(pset.params[p.name], p.unit, p.type),
            }
            for p in compiled.scenario.parameters
        },
        # the run's limits: a world over one failed, in learning and in validation
        "limits": [limit.model_dump() for limit in settings.limits],
        "learning": {
            "success_rate": success_rate,
            "objectives": pset.source["learning_objectives"],
            # as the run judged it (Evaluation.feasible) against its own requirement
            "feasible": None if required is None else required - success_rate <= 0.0,
        },
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    if validated:
        document["validation"] = validated
    document_model(document, printable(str(folder)))  # what is written can be read back
    return Exported(document, compiled, warnings)


def _validated(solution: dict[str, Any], stored: dict[str, Any]) -> dict[str, Any]:
    """The figures of `solution` in the stored validation `stored` (front_validations); a
    missing one is None, which PolicyValidation then refuses."""
    return {
        "seed": stored.get("seed"),
        "worlds_per_start": stored.get("worlds_per_start"),
        **{
            key: solution.get(key)
            for key in ("successes", "episodes", "success_rate", "interval", "objectives")
        },
        "meets_requirement": solution.get("meets_requirement"),
    }


def policy_document(
    run_dir: Path | str, which: int | str, task_file: str | None = None
) -> dict[str, Any]:
    """The policy document of solution `which` (rank K or "chosen") of the run in `run_dir`
    (export_solution)."""
    return export_solution(run_dir, which, task_file).document


def export_files(
    run_dir: Path | str, which: int | str, folder: Path | str, task_file: str | None = None
) -> tuple[Path, Path, dict[str, Any]]:
    """Solution `which` of the run in `run_dir` written into `folder` (an existing directory)
    as `policy-eval-<id>.json` and `bt-eval-<id>.xml`, named by evaluation id (a rank changes
    when a resumed run's front grows; the id does not): (policy path, XML path, document).
    Raises as export_solution, and OSError when a file cannot be written."""
    exported = export_solution(run_dir, which, task_file)
    xml = exported.xml()  # before anything is written: a refused tree leaves no policy
    evaluation = exported.document["evaluation"]
    policy_path = write_policy(Path(folder) / f"policy-eval-{evaluation}.json", exported.document)
    xml_path = Path(folder) / f"bt-eval-{evaluation}.xml"
    atomic_write(xml_path, xml.encode("utf-8"))
    return policy_path, xml_path, exported.document
