"""Export: a front solution as a policy file that `skilang run --policy FILE` accepts, and the
run's behaviour tree as BehaviorTree.CPP XML with the learned values filled in, written into
`RUN/exports/` (and offered for download by the page)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from skilang.console.paths import Root

EXPORTS = "exports"


def export(root: Root, run: Path, form: dict[str, Any]) -> dict[str, Any]:
    """`rank` (a front solution's rank, or "chosen": the validated choice) -> the files
    written, as names under the root, and the policy document."""
    from skilang.runtime.learning.export import export_files

    which = str(form.get("rank", "")).strip()
    if which != "chosen" and not (which.isascii() and which.isdigit()):
        raise ValueError("rank: a front solution's rank (0, 1, ...) or chosen")
    folder = run / EXPORTS
    folder.mkdir(exist_ok=True)
    policy, xml, document = export_files(run, int(which) if which.isdigit() else which, folder)
    return {"policy": root.name_of(policy), "xml": root.name_of(xml), "document": document}
