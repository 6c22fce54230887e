"""Located diagnostics: `file:line:col: error[CODE]: message`, the source line and a caret.

Every problem the compiler finds in a task file is a `Diagnostic`; none is ever a traceback.
The catalogue of codes lives in `skilang.codes`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Literal

from pydantic import BaseModel, ConfigDict

from skilang.ast import Span
from skilang.codes import CODES

Severity = Literal["error", "warning", "note"]


class Diagnostic(BaseModel):
    model_config = ConfigDict(frozen=True)

    severity: Severity
    code: str
    message: str
    file: str
    span: Span
    notes: list[str] = []

    @property
    def line(self) -> int:
        return self.span.line

    @property
    def column(self) -> int:
        return self.span.column

    def sort_key(self) -> tuple[str, int, int, str]:
        return (self.file, self.span.line, self.span.column, self.code)


class CompileError(Exception):
    """Raised to stop compilation; carries every diagnostic collected so far."""

    def __init__(self, diagnostics: list[Diagnostic]) -> None:
        super().__init__("; ".join(d.message for d in diagnostics))
        self.diagnostics = diagnostics


class DiagnosticBag:
    """Collects diagnostics across all checks so that one run reports every error of a file."""

    def __init__(self) -> None:
        self.items: list[Diagnostic] = []
        self._seen: set[tuple[str, str, int, int, str]] = set()

    def add(
        self,
        severity: Severity,
        code: str,
        message: str,
        file: str,
        span: Span | None,
        notes: Iterable[str] = (),
    ) -> None:
        assert code in CODES, f"undocumented diagnostic code {code}"
        span = span or Span()
        key = (code, file, span.line, span.column, message)
        if key in self._seen:
            return
        self._seen.add(key)
        self.items.append(
            Diagnostic(
                severity=severity,
                code=code,
                message=message,
                file=file,
                span=span,
                notes=list(notes),
            )
        )

    def error(self, code: str, message: str, file: str, span: Span | None, *notes: str) -> None:
        self.add("error", code, message, file, span, notes)

    def warning(self, code: str, message: str, file: str, span: Span | None, *notes: str) -> None:
        self.add("warning", code, message, file, span, notes)

    @property
    def has_errors(self) -> bool:
        return any(d.severity == "error" for d in self.items)

    def errors(self) -> list[Diagnostic]:
        return [d for d in self.items if d.severity == "error"]

    def sorted(self) -> list[Diagnostic]:
        return sorted(self.items, key=Diagnostic.sort_key)


class SourceCache:
    """File contents by path, for rendering the offending source line."""

    def __init__(self) -> None:
        self._texts: dict[str, list[str]] = {}

    def add(self, path: str, text: str) -> None:
        self._texts[path] = text.splitlines()

    def line(self, path: str, line: int) -> str | None:
        lines = self._texts.get(path)
        if lines is None or not 1 <= line <= len(lines):
            return None
        return lines[line - 1]


def render_text(diag: Diagnostic, sources: SourceCache) -> str:
    """The human format: header, the source line, and carets under the offending span."""
    s = diag.span
    out = [f"{diag.file}:{s.line}:{s.column}: {diag.severity}[{diag.code}]: {diag.message}"]
    src = sources.line(diag.file, s.line)
    if src is not None:
        gutter = f"{s.line:>4} | "
        out.append(gutter + src.expandtabs(1))
        end = s.end_column if s.end_line == s.line else len(src)
        width = max(1, min(end, max(len(src), s.column)) - s.column + 1)
        out.append(" " * (len(gutter) - 2) + "| " + " " * (s.column - 1) + "^" * width)
    out.extend(f"  = note: {n}" for n in diag.notes)
    return "\n".join(out)


def render_json(diags: list[Diagnostic]) -> str:
    payload = [
        {
            "severity": d.severity,
            "code": d.code,
            "message": d.message,
            "file": d.file,
            "line": d.span.line,
            "column": d.span.column,
            "end_line": d.span.end_line,
            "end_column": d.span.end_column,
            "notes": d.notes,
        }
        for d in diags
    ]
    return json.dumps({"diagnostics": payload}, indent=2)
