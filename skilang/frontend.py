"""The compiler's front end in one call: load, parse and check a task file."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

from skilang.check import check_program
from skilang.diagnostics import Diagnostic, DiagnosticBag, SourceCache
from skilang.loader import LoadedProgram, load_program
from skilang.model import TaskModel


@dataclass
class CheckResult:
    task: TaskModel | None
    diagnostics: list[Diagnostic]
    sources: SourceCache
    program: LoadedProgram

    @property
    def ok(self) -> bool:
        return self.task is not None and not any(d.severity == "error" for d in self.diagnostics)


def check_file(
    path: str, text: str | None = None, search_path: Sequence[str] | None = None
) -> CheckResult:
    """Checks `path` (or `text`, as if it were the contents of `path`). `search_path`: the
    folders `use` may load modules from besides the task's folder and the standard library
    (default: `skilang.loader.search_path()`, i.e. SKILANG_PATH).

    Never raises for bad input: every problem is a diagnostic in the result.
    """
    bag = DiagnosticBag()
    program = load_program(path, bag, text, search_path)
    task = check_program(program, bag) if program.root is not None else None
    return CheckResult(
        task=task, diagnostics=bag.sorted(), sources=program.sources, program=program
    )


#: The prefix of `task_hash`'s value: the digest it is.
HASH_PREFIX = "sha256:"


def task_hash(check: CheckResult) -> str:
    """`sha256:<hex>` of the task's sources: every module the task loads (its `use`s,
    transitively, the standard library's included), in load order (imports first, the task
    file last), each as its UTF-8 length and bytes. The texts are the ones the check read (a
    BOM dropped), so the hash names what was compiled; paths do not enter it, so a task moved
    or run from another folder keeps its hash, while any edit of any module (a comment too)
    changes it. What run.json, policy files and the console compare. ValueError when a
    module's text is not at hand (a partial task is never hashed)."""
    digest = hashlib.sha256(b"skilang-task-sources-1\n")
    for module in check.program.modules:
        text = check.sources.text(module.path)
        if text is None:
            raise ValueError(f"{module.path}: its source is not available")
        data = text.encode("utf-8", "surrogatepass")
        digest.update(f"{len(data)}\n".encode())
        digest.update(data)
    return HASH_PREFIX + digest.hexdigest()
