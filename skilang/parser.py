"""Parses `.sk` source text into a `skilang.ast.Module`; syntax errors become diagnostics."""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

from lark import Lark, Token
from lark.exceptions import (
    LarkError,
    UnexpectedCharacters,
    UnexpectedEOF,
    UnexpectedInput,
    UnexpectedToken,
    VisitError,
)

from skilang import ast
from skilang.diagnostics import Diagnostic
from skilang.transformer import NumberOutOfRange, ToAst
from skilang.units import ATOMS

# Readable names for the grammar's terminals, used in "expected ..." messages.
_TERMINAL_NAMES = {
    "NAME": "a name",
    "SIGNED_NUMBER": "a number",
    "STRING": 'a string ("...")',
    "UNIT": "a unit",
    "LPAR": "'('",
    "RPAR": "')'",
    "LBRACE": "'{'",
    "RBRACE": "'}'",
    "LSQB": "'['",
    "RSQB": "']'",
    "COMMA": "','",
    "COLON": "':'",
    "DOT": "'.'",
    "EQUAL": "'='",
    "__ANON_0": "'+='",
    "$END": "end of file",
}


@lru_cache(maxsize=1)
def _parser() -> Lark:
    grammar = (Path(__file__).parent / "grammar.lark").read_text(encoding="utf-8")
    return Lark(
        grammar,
        parser="lalr",
        propagate_positions=True,
        maybe_placeholders=True,
        cache=True,
    )


def keywords() -> list[str]:
    """Every keyword of the language (for completion and the editor grammar)."""
    return sorted(
        {
            str(t.pattern.value)
            for t in _parser().terminals
            if t.pattern.type == "str" and re.fullmatch(r"[a-z_]+", str(t.pattern.value))
        }
    )


def parse(text: str, path: str) -> tuple[ast.Module | None, list[Diagnostic]]:
    """Returns the module, or `None` and the syntax error as a located diagnostic."""
    try:
        tree = _parser().parse(text)
    except UnexpectedInput as exc:
        return None, [_syntax_diagnostic(exc, text, path)]
    except LarkError as exc:  # pragma: no cover - lark's other errors are grammar bugs
        return None, [_diag("E001", f"syntax error: {exc}", path, ast.Span())]
    try:
        module = ToAst(path).transform(tree)
    except VisitError as exc:
        # The only value the transformer rejects is a number that is not a finite double.
        if isinstance(exc.orig_exc, NumberOutOfRange):
            tok = exc.orig_exc.token
            return None, [
                _diag(
                    "E404",
                    f"{exc.orig_exc}: numbers must be finite doubles",
                    path,
                    _token_span(tok),
                )
            ]
        raise
    return module, []


def _diag(code: str, message: str, path: str, span: ast.Span) -> Diagnostic:
    return Diagnostic(severity="error", code=code, message=message, file=path, span=span)


def _describe(expected: set[str] | frozenset[str]) -> str:
    names = sorted({_TERMINAL_NAMES.get(t, _keyword_of(t)) for t in expected})
    if len(names) > 8:
        names = [*names[:8], "..."]
    return ", ".join(names)


def _keyword_of(terminal: str) -> str:
    for t in _parser().terminals:
        if t.name == terminal:
            if t.pattern.type == "str":
                return f"'{t.pattern.value}'"
            return terminal.lower()
    return terminal.lower()


def _token_span(tok: Token) -> ast.Span:
    line = tok.line or 1
    col = tok.column or 1
    length = max(len(str(tok)), 1)
    return ast.Span(line=line, column=col, end_line=line, end_column=col + length - 1)


def _syntax_diagnostic(exc: UnexpectedInput, text: str, path: str) -> Diagnostic:
    if isinstance(exc, UnexpectedEOF) or (
        isinstance(exc, UnexpectedToken) and exc.token.type == "$END"
    ):
        line = text.count("\n") + 1
        col = len(text) - (text.rfind("\n") + 1) + 1
        expected = getattr(exc, "expected", None) or getattr(exc, "accepts", set())
        msg = "unexpected end of file"
        if expected:
            msg += f"; expected {_describe(expected)}"
        return _diag(
            "E002", msg, path, ast.Span(line=line, column=col, end_line=line, end_column=col)
        )
    if isinstance(exc, UnexpectedToken):
        tok = exc.token
        span = _token_span(tok)
        if tok.type == "NAME" and _follows_number(text, tok.start_pos or 0):
            units = ", ".join(sorted(ATOMS))
            return _diag(
                "E401",
                f"unknown unit '{tok}' (known units: {units}, combined with '*', '/' and '^')",
                path,
                span,
            )
        unit = _unit_like_word_before(text, tok.start_pos or 0)
        if unit is not None:
            word, start = unit
            line = text.count("\n", 0, start) + 1
            col = start - (text.rfind("\n", 0, start) + 1) + 1
            return _diag(
                "E401",
                f"unknown unit '{word}' (known units: {', '.join(sorted(ATOMS))}, combined "
                "with '*', '/' and '^')",
                path,
                ast.Span(line=line, column=col, end_line=line, end_column=col + len(word) - 1),
            )
        expected = exc.accepts or exc.expected
        return _diag(
            "E001",
            f"unexpected {_token_text(tok)}; expected {_describe(expected)}",
            path,
            span,
        )
    if isinstance(exc, UnexpectedCharacters):
        line, col = exc.line, exc.column
        char = text[exc.pos_in_stream] if exc.pos_in_stream < len(text) else "?"
        rest = text[exc.pos_in_stream : exc.pos_in_stream + 2]
        if rest == "/*" or char == '"':
            what = "block comment (missing */)" if rest == "/*" else 'string (missing ")'
            return _diag(
                "E001",
                f"unterminated {what}",
                path,
                ast.Span(line=line, column=col, end_line=line, end_column=col),
            )
        if char.isalpha() and _follows_number(text, exc.pos_in_stream):
            word = re.match(r"[A-Za-z_]\w*", text[exc.pos_in_stream :])
            unit = word.group(0) if word else char
            return _diag(
                "E401",
                f"unknown unit '{unit}'",
                path,
                ast.Span(line=line, column=col, end_line=line, end_column=col + len(unit) - 1),
            )
        return _diag(
            "E001",
            f"unexpected character {char!r}",
            path,
            ast.Span(line=line, column=col, end_line=line, end_column=col),
        )
    return _diag("E001", "syntax error", path, ast.Span())  # pragma: no cover


def _token_text(tok: Token) -> str:
    if tok.type in ("NAME", "SIGNED_NUMBER", "UNIT"):
        return f"{_TERMINAL_NAMES.get(tok.type, tok.type.lower())} '{tok}'"
    return f"'{tok}'"


def _follows_number(text: str, pos: int) -> bool:
    """True when the text before `pos` (skipping blanks on the same line) ends with a digit."""
    i = pos - 1
    while i >= 0 and text[i] in " \t":
        i -= 1
    return i >= 0 and text[i].isdigit()


def _unit_like_word_before(text: str, pos: int) -> tuple[str, int] | None:
    """`5 furlong }`: the parser takes `furlong` for the next property's name and fails on the
    token after it. When the word before the failing token directly follows a number on the
    same line, the word was meant as a unit: report it as one."""
    m = re.search(r"([0-9.])[ \t]*([A-Za-z_]\w*)[ \t]*$", text[:pos].split("\n")[-1])
    if m is None:
        return None
    line_start = text.rfind("\n", 0, pos) + 1
    return m.group(2), line_start + m.start(2)
