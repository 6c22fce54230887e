"""Positions: paths and URIs, lines, and columns converted between the compiler's code points
and the client's negotiated encoding (UTF-8, UTF-16 or UTF-32)."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from urllib.parse import unquote, urlparse

from lsprotocol import types as lsp

from skilang import ast

#: LSP ends a line at '\n', '\r\n' or '\r' only (not at U+2028 or a form feed, as
#: `str.splitlines` does); lark and the loader count lines the same way.
_EOL = re.compile(r"\r\n|\r|\n")

UTF8, UTF16, UTF32 = (
    lsp.PositionEncodingKind.Utf8.value,
    lsp.PositionEncodingKind.Utf16.value,
    lsp.PositionEncodingKind.Utf32.value,
)


def uri_to_path(uri: str) -> str:
    parsed = urlparse(uri)
    return unquote(parsed.path) if parsed.scheme == "file" else uri


def path_to_uri(path: str) -> str:
    return Path(path).resolve().as_uri()


def split_lines(text: str) -> list[str]:
    """The lines of a document as the protocol numbers them."""
    return _EOL.split(text)


def _units(text: str, encoding: str) -> int:
    """The length of `text` in the code units of `encoding`."""
    if encoding == UTF32 or text.isascii():
        return len(text)
    if encoding == UTF8:
        return len(text.encode("utf-8", "surrogatepass"))
    return len(text.encode("utf-16-le", "surrogatepass")) // 2


def to_client_column(line: str, column: int, encoding: str) -> int:
    """A 0-based code-point column of `line` in the client's code units."""
    return _units(line[: max(column, 0)], encoding)


def from_client_column(line: str, units: int, encoding: str) -> int:
    """A 0-based column in the client's code units as a code-point column of `line` (a
    column inside a character, e.g. between the halves of a surrogate pair, moves past it;
    one beyond the end is the end)."""
    if encoding == UTF32 or line.isascii():
        return max(0, min(units, len(line)))
    count = 0
    for i, ch in enumerate(line):
        if count >= units:
            return i
        count += _units(ch, encoding)
    return len(line)


LineOf = Callable[[int], str]  # 0-based line number -> its text ('' past the end)


def reader_of(lines: list[str]) -> LineOf:
    return lambda n: lines[n] if 0 <= n < len(lines) else ""


def span_range(span: ast.Span, line_of: LineOf, encoding: str) -> lsp.Range:
    """A 1-based, end-inclusive, code-point span as a 0-based, end-exclusive range in the
    client's code units."""
    start_line, end_line = span.line - 1, span.end_line - 1
    return lsp.Range(
        start=lsp.Position(
            line=max(start_line, 0),
            character=to_client_column(line_of(start_line), span.column - 1, encoding),
        ),
        end=lsp.Position(
            line=max(end_line, 0),
            character=to_client_column(line_of(end_line), span.end_column, encoding),
        ),
    )
