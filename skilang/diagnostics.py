"""Located diagnostics: `file:line:col: error[CODE]: message`, the source line and a caret.

Every problem the compiler finds in a task file is a `Diagnostic`; none is ever a traceback.
The catalogue of codes lives in `skilang.codes`.
"""

from __future__ import annotations

import json
import unicodedata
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

    def sorted(self) -> list[Diagnostic]:
        return sorted(self.items, key=Diagnostic.sort_key)


class SourceCache:
    """File contents by path, for rendering the offending source line.

    Lines are split at '\\n' only, as lark counts them (`str.splitlines` also splits at form
    feeds, U+2028 and other separators, which would show the wrong line); a trailing '\\r' is
    dropped. Texts are split on first use: most checks render no line at all."""

    def __init__(self) -> None:
        self._texts: dict[str, str] = {}
        self._lines: dict[str, list[str]] = {}

    def add(self, path: str, text: str) -> None:
        self._texts[path] = text
        self._lines.pop(path, None)

    def text(self, path: str) -> str | None:
        """The whole text of `path` as it was read (None: never added)."""
        return self._texts.get(path)

    def line(self, path: str, line: int) -> str | None:
        lines = self._lines.get(path)
        if lines is None:
            text = self._texts.get(path)
            if text is None:
                return None
            lines = self._lines[path] = text.split("\n")
        if not 1 <= line <= len(lines):
            return None
        return lines[line - 1].removesuffix("\r")


#: Characters shown as U+FFFD in a quoted source line: controls, format characters (e.g. the
#: bidirectional overrides) and line separators would move the terminal's cursor or reorder
#: the text, and a caret could no longer point at the right column.
_HIDDEN = {"Cc", "Cf", "Zl", "Zp", "Cs", "Co", "Cn"}
#: A quoted source line shows at most `_SHOWN` characters, `_CONTEXT` of them before the span.
_SHOWN = 200
_CONTEXT = 80


def printable(text: str) -> str:
    """`text` with every control, format or separator character escaped (`\\x1b`, `\\u2028`),
    for names and paths quoted in a message: a terminal (or a browser console) shows them as
    written instead of obeying them."""
    if text.isprintable():
        return text
    return "".join(
        c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text
    )


def shortened(text: str, limit: int = 80) -> str:
    """`text` cut to at most `limit` characters (an ellipsis ends a cut one), for values
    quoted in a one-line message."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _cell(c: str) -> tuple[str, int]:
    """How a source character is drawn: the text and its width in terminal columns."""
    if c == "\t":
        return c, -1  # a tab stays a tab: the caret line repeats it, so both lines align
    category = unicodedata.category(c)
    if category in _HIDDEN:
        return "\ufffd", 1
    if category in ("Mn", "Me"):
        return c, 0
    return c, 2 if unicodedata.east_asian_width(c) in ("W", "F") else 1


def _pad(cells: list[tuple[str, int]]) -> str:
    return "".join("\t" if w < 0 else " " * w for _, w in cells)


def render_text(diag: Diagnostic, sources: SourceCache) -> str:
    """The human format: header, the source line, and carets under the offending span.

    Columns are lark's: code points, a tab counting one. The caret line reproduces the tabs and
    the widths of wide characters before the span, so it points at the right place."""
    s = diag.span
    header = f"{diag.file}:{s.line}:{s.column}: {diag.severity}[{diag.code}]: {diag.message}"
    out = [printable(part) for part in header.split("\n")]  # planner output keeps its lines
    src = sources.line(diag.file, s.line)
    if src is not None:
        gutter = f"{s.line:>4} | "
        end = s.end_column if s.end_line == s.line else len(src)
        start = min(max(s.column, 1), len(src) + 1)
        stop = max(start, min(end, len(src)))
        # A long line is shown as a window around the span: a minified or hostile file must
        # not print megabytes per diagnostic.
        lo = max(0, min(start - 1 - _CONTEXT, len(src) - _SHOWN))
        hi = min(len(src), lo + _SHOWN)
        cells = [_cell(c) for c in src[lo:hi]]
        before, after = ("...", 3) if lo else ("", 0), ("..." if hi < len(src) else "")
        out.append(gutter + before[0] + "".join(t for t, _ in cells) + after)
        caret = cells[start - 1 - lo : stop - lo]
        width = max(1, sum(max(w, 1) for _, w in caret))
        pad = " " * before[1] + _pad(cells[: start - 1 - lo])
        out.append(" " * (len(gutter) - 2) + "| " + pad + "^" * width)
    out.extend(f"  = note: {printable(n)}" for n in diag.notes)
    return "\n".join(out)


def diagnostic_dicts(diags: list[Diagnostic]) -> list[dict[str, object]]:
    """The diagnostics as `skilang check --format json` reports them (also the console's)."""
    return [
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


def render_json(diags: list[Diagnostic]) -> str:
    return json.dumps({"diagnostics": diagnostic_dicts(diags)}, indent=2)
