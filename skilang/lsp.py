"""`skilang lsp`: a language server (pygls 2, stdio) for task files.

Features: the compiler's diagnostics on open and change (the same codes and ranges as `skilang
check`), also those of the modules a document `use`s (published for the module's file, and
summed up on the `use` line that imports it), hover (a skill's signature, pre/postconditions
and parameters with ranges and units; an object's type and properties; a type's parent and
properties; a predicate's signature), completion (keywords, types, predicates, skills,
objects, reward terms, optimisers, units: by the enclosing block, units after a number), go to
definition across `use` imports, and document symbols.

Positions: the compiler counts columns in code points; the client counts them in the position
encoding negotiated at `initialize` (UTF-16 unless the client offers another): every column is
converted both ways at the protocol boundary (`to_client_column`, `from_client_column`).

Robustness: the server reads the stdio stream itself (`Framer`): a message whose JSON is bad
gets a Parse error (-32700), one that is no JSON-RPC message an Invalid request (-32600),
bad parameters Invalid params (-32602), a request before `initialize` -32002, and a wrong
`Content-Length` costs that message only: the stream is resynchronised at the next header.

Checks run off the event loop (`Checker`): at once after a change when the document's last
check was quick, else debounced; one at a time per document on a few worker threads, and a
check whose text has been replaced is cancelled, so hover, completion and the other documents
answer while a large document is checked. Diagnostics carry the version they were computed for.
"""

from __future__ import annotations

import asyncio
import ctypes
import gc
import logging
import queue
import re
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO
from urllib.parse import unquote, urlparse

from lsprotocol import types as lsp
from pygls.exceptions import JsonRpcException, JsonRpcInvalidParams
from pygls.io_ import StdoutWriter
from pygls.lsp.server import LanguageServer

from skilang import ast
from skilang.check.learn import REQUIRABLE
from skilang.diagnostics import Diagnostic
from skilang.frontend import CheckResult, check_file
from skilang.jsonio import MAX_DEPTH as JSON_MAX_DEPTH
from skilang.jsonio import JSONInputError, loads_bounded
from skilang.loader import SourceError, display_path, module_roots, resolve_use
from skilang.parser import keywords
from skilang.schema import LEARN_SETTINGS, OPTIMIZERS, REWARD_TERMS
from skilang.units import ATOMS

logger = logging.getLogger(__name__)

_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_BLOCKS = ("world", "learn", "randomize", "skill", "type", "goal")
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


# ---- positions ------------------------------------------------------------------------------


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


def _line_of(lines: list[str]) -> LineOf:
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


def to_range(span: ast.Span) -> lsp.Range:
    """1-based inclusive spans -> 0-based, end-exclusive ranges, in code points."""
    return lsp.Range(
        start=lsp.Position(line=span.line - 1, character=span.column - 1),
        end=lsp.Position(line=span.end_line - 1, character=span.end_column),
    )


# ---- documents ------------------------------------------------------------------------------


@dataclass
class Symbol:
    name: str
    kind: str  # type | predicate | skill | object
    node: ast.Node
    file: str


@dataclass
class Document:
    """The last check of an open document and the symbols of its program."""

    path: str
    text: str
    result: CheckResult
    symbols: dict[str, Symbol] = field(default_factory=dict)
    lines: list[str] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.lines = split_lines(self.text)

    def line_of(self, file: str) -> LineOf:
        """The lines of `file` as this check read them (the document's own text for itself)."""
        if file == self.path:
            return _line_of(self.lines)
        sources = self.result.sources
        return lambda n: sources.line(file, n + 1) or ""


def _index(result: CheckResult) -> dict[str, Symbol]:
    out: dict[str, Symbol] = {}
    for module in result.program.modules:
        for t in module.types:
            out.setdefault(t.name.text, Symbol(t.name.text, "type", t, module.path))
        for p in module.predicates:
            out.setdefault(p.name.text, Symbol(p.name.text, "predicate", p, module.path))
        for s in module.skills:
            out.setdefault(s.name.text, Symbol(s.name.text, "skill", s, module.path))
        for w in module.worlds:
            for o in w.objects:
                out.setdefault(o.name.text, Symbol(o.name.text, "object", o, module.path))
    return out


def analyse(path: str, text: str) -> Document:
    """Checks `text` as the contents of `path` and indexes its symbols."""
    result = check_file(path, text)
    return Document(path, text, result, _index(result))


# ---- features (positions in code points) ------------------------------------------------------


def _source(doc: Document, file: str, node: ast.Node) -> str:
    """The source text of `node` (its first line when it spans several)."""
    line = doc.result.sources.line(file, node.span.line) or ""
    if node.span.end_line == node.span.line:
        return line[node.span.column - 1 : node.span.end_column].strip()
    return line.strip()


def hover_text(doc: Document, name: str) -> str | None:
    sym = doc.symbols.get(name)
    if sym is None:
        return None
    task = doc.result.task
    if sym.kind == "skill":
        node = sym.node
        assert isinstance(node, ast.SkillDecl)
        args = ", ".join(f"{p.name.text}: {p.type.text}" for p in node.params)
        lines = [f"```skilang\nskill {name}({args})\n```"]
        skill = task.skill(name) if task is not None else None
        pre = (
            [c.text() for c in skill.pre]
            if skill
            else [_source(doc, sym.file, c) for c in node.pre]
        )
        post = (
            [c.text() for c in skill.post]
            if skill
            else [_source(doc, sym.file, c) for c in node.post]
        )
        if pre:
            lines.append("pre: " + ", ".join(pre))
        if post:
            lines.append("post: " + ", ".join(post))
        for p in skill.parameters if skill else []:
            kind = "learn" if p.learnable else "param"
            rng = f" in [{p.low:g}, {p.high:g}] {p.unit}" if p.low is not None else ""
            default = f" = {p.default}" if p.default is not None else ""
            lines.append(f"- {kind} `{p.name}`: {p.type}{rng}{default} (SI)")
        if skill is None:
            lines.extend(f"- {_source(doc, sym.file, p)}" for p in node.parameters)
        return "\n\n".join(lines[:1]) + "\n\n" + "\n".join(lines[1:])
    if sym.kind == "object":
        node = sym.node
        assert isinstance(node, ast.ObjectDecl)
        props = [_source(doc, sym.file, p) for p in node.properties]
        body = "\n".join(f"- {p}" for p in props)
        return f"```skilang\n{name}: {node.type.text}\n```\n\n{body}".rstrip()
    if sym.kind == "type":
        node = sym.node
        assert isinstance(node, ast.TypeDecl)
        parent = f": {node.parent.text}" if node.parent else ""
        listed = "\n".join(f"- {_source(doc, sym.file, p)}" for p in node.properties)
        return f"```skilang\ntype {name}{parent}\n```\n\n{listed}".rstrip()
    node = sym.node
    assert isinstance(node, ast.PredicateDecl)
    args = ", ".join(f"{p.name.text}: {p.type.text}" for p in node.params)
    return f"```skilang\npredicate {name}({args})\n```"


def word_in_line(line: str, character: int) -> str | None:
    """The identifier under (or just before) the code-point column `character`."""
    for m in _WORD.finditer(line):
        if m.start() <= character <= m.end():
            return m.group()
    return None


def word_at(text: str, line: int, character: int) -> str | None:
    lines = split_lines(text)
    return word_in_line(lines[line], character) if 0 <= line < len(lines) else None


def enclosing_block(text: str, line: int, character: int) -> str | None:
    """The top-level block keyword whose braces enclose the position (None at top level)."""
    lines = split_lines(text)
    before = "\n".join([*lines[:line], lines[line][:character] if line < len(lines) else ""])
    depth, block = 0, None
    for m in re.finditer(r"//[^\n]*|\"(?:[^\"\\\n]|\\.)*\"|[{}]|[A-Za-z_]\w*", before):
        tok = m.group()
        if tok == "{":
            depth += 1
        elif tok == "}":
            depth = max(depth - 1, 0)
            if depth == 0:
                block = None
        elif depth == 0 and tok in _BLOCKS:
            block = tok
    return block if depth > 0 or block == "goal" else None


def completions(
    doc: Document, line: int, character: int, text: str | None = None
) -> list[lsp.CompletionItem]:
    """Completions at a code-point position of `text` (default: the checked text), with the
    symbols of the last check."""
    text = doc.text if text is None else text
    lines = doc.lines if text is doc.text else split_lines(text)
    prefix = lines[line][:character] if 0 <= line < len(lines) else ""
    kind = lsp.CompletionItemKind
    items: list[lsp.CompletionItem] = []

    def add(labels: list[str], k: lsp.CompletionItemKind, detail: str) -> None:
        items.extend(lsp.CompletionItem(label=x, kind=k, detail=detail) for x in labels)

    if re.search(r"[0-9.)]\s*$", prefix):  # after a number or a vector: a unit
        add(sorted(ATOMS), kind.Unit, "unit")
        return items
    block = enclosing_block(text, line, character)
    by_kind: dict[str, list[str]] = {}
    for sym in doc.symbols.values():
        by_kind.setdefault(sym.kind, []).append(sym.name)
    add(keywords(), kind.Keyword, "keyword")
    if block == "learn":
        add(sorted(REWARD_TERMS), kind.Function, "reward term")
        add(sorted(OPTIMIZERS), kind.Module, "optimizer")
        add(sorted(LEARN_SETTINGS), kind.Property, "learn setting")
        add(list(REQUIRABLE), kind.Property, "quantity a `require` line can bound")
        add(sorted(by_kind.get("skill", [])), kind.Function, "skill")
        add(sorted(by_kind.get("object", [])), kind.Variable, "object")
    elif block in ("world", "goal", "randomize"):
        add(sorted(by_kind.get("type", [])), kind.Class, "type")
        add(sorted(by_kind.get("predicate", [])), kind.Interface, "predicate")
        add(sorted(by_kind.get("object", [])), kind.Variable, "object")
    elif block in ("skill", "type"):
        add(sorted(by_kind.get("type", [])), kind.Class, "type")
        add(sorted(by_kind.get("predicate", [])), kind.Interface, "predicate")
    else:
        for k, lk in (
            ("type", kind.Class),
            ("predicate", kind.Interface),
            ("skill", kind.Function),
        ):
            add(sorted(by_kind.get(k, [])), lk, k)
    return items


def document_symbols(doc: Document, encoding: str = UTF32) -> list[lsp.DocumentSymbol]:
    root = doc.result.program.root
    if root is None:
        return []
    sk = lsp.SymbolKind
    out: list[lsp.DocumentSymbol] = []
    line_of = _line_of(doc.lines)

    def sym(name: ast.Name, node: ast.Node, kind: lsp.SymbolKind, detail: str) -> None:
        out.append(
            lsp.DocumentSymbol(
                name=name.text,
                kind=kind,
                range=span_range(node.span, line_of, encoding),
                selection_range=span_range(name.span, line_of, encoding),
                detail=detail,
            )
        )

    for t in root.types:
        sym(t.name, t, sk.Class, "type")
    for p in root.predicates:
        sym(p.name, p, sk.Interface, "predicate")
    for s in root.skills:
        sym(s.name, s, sk.Function, "skill")
    for w in root.worlds:
        for o in w.objects:
            sym(o.name, o, sk.Variable, o.type.text)
    return out


# ---- diagnostics ----------------------------------------------------------------------------

_SEVERITY = {"error": lsp.DiagnosticSeverity.Error, "warning": lsp.DiagnosticSeverity.Warning}


def _diagnostic(d: Diagnostic, line_of: LineOf, encoding: str) -> lsp.Diagnostic:
    return lsp.Diagnostic(
        range=span_range(d.span, line_of, encoding),
        message=d.message,
        severity=_SEVERITY.get(d.severity, lsp.DiagnosticSeverity.Information),
        code=d.code,
        source="skilang",
    )


def _by_file(path: str, diagnostics: list[Diagnostic]) -> dict[str, list[Diagnostic]]:
    """The diagnostics grouped by file, `path`'s under `path` (each file resolved once)."""
    own = Path(path).resolve()
    groups: dict[str, list[Diagnostic]] = {}
    for d in diagnostics:
        groups.setdefault(d.file, []).append(d)
    out: dict[str, list[Diagnostic]] = {}
    for file, diags in groups.items():
        key = path if file == path or Path(file).resolve() == own else file
        out.setdefault(key, []).extend(diags)
    return out


def lsp_diagnostics(
    path: str, diagnostics: list[Diagnostic], encoding: str = UTF32, line_of: LineOf | None = None
) -> list[lsp.Diagnostic]:
    """The diagnostics of the file `path`; columns in code points, or in `encoding`'s units
    when `line_of` gives the file's lines."""
    own = _by_file(path, diagnostics).get(path, [])
    if line_of is None:
        return [_diagnostic(d, lambda n: "", UTF32) for d in own]
    return [_diagnostic(d, line_of, encoding) for d in own]


def _imports_by_use(doc: Document) -> list[tuple[ast.UseStmt, set[str]]]:
    """For each `use` of the document, the modules loaded through it (itself and what it
    imports in turn): the loader loads depth first, imports before their importer, so the
    modules of each `use` follow each other in `program.modules`, ending with the one it
    names."""
    program = doc.result.program
    root = program.root
    if root is None:
        return []
    order = {m.path: i for i, m in enumerate(program.modules) if m is not root}
    try:
        roots = module_roots(doc.path)
    except (OSError, ValueError, AssertionError):
        return []
    out: list[tuple[ast.UseStmt, set[str]]] = []
    done = -1
    for use in root.uses:
        try:
            target = resolve_use(use, roots.task_dir, roots)
        except (SourceError, OSError, ValueError):
            continue
        last = order.get(display_path(target))
        if last is None or last <= done:
            continue  # not loaded, or already loaded through an earlier `use`
        out.append((use, {m.path for m in program.modules[done + 1 : last + 1]}))
        done = last
    return out


def publications(doc: Document, uri: str, encoding: str) -> dict[str, list[lsp.Diagnostic]]:
    """The diagnostics to publish after checking `doc`, by URI: the document's own, plus
    those of every imported module with a problem (for the module's own URI), and for each
    `use` that loads a module with errors, an error on the `use` naming the first of them."""
    others = _by_file(doc.path, doc.result.diagnostics)
    line_of = doc.line_of(doc.path)
    own = [_diagnostic(d, line_of, encoding) for d in others.pop(doc.path, [])]
    out: dict[str, list[lsp.Diagnostic]] = {}
    for file, diags in others.items():
        line_of = doc.line_of(file)
        out[path_to_uri(file)] = [_diagnostic(d, line_of, encoding) for d in diags]
    line_of = doc.line_of(doc.path)
    for use, modules in _imports_by_use(doc):
        errors = [d for f in sorted(modules) for d in others.get(f, []) if d.severity == "error"]
        if not errors:
            continue
        first = errors[0]
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        own.append(
            lsp.Diagnostic(
                range=span_range(use.span, line_of, encoding),
                message=(
                    f"module '{use.module}' has {len(errors)} error"
                    f"{'s' if len(errors) != 1 else ''}: {first.file}:{first.span.line}:"
                    f"{first.span.column}: error[{first.code}]: {first.message}{more}"
                ),
                severity=lsp.DiagnosticSeverity.Error,
                code=first.code,
                source="skilang",
            )
        )
    out[uri] = own
    return out


# ---- the stdio stream -----------------------------------------------------------------------

PARSE_ERROR = lsp.ErrorCodes.ParseError.value
INVALID_REQUEST = lsp.ErrorCodes.InvalidRequest.value
INVALID_PARAMS = lsp.ErrorCodes.InvalidParams.value
METHOD_NOT_FOUND = lsp.ErrorCodes.MethodNotFound.value
SERVER_NOT_INITIALIZED = lsp.ErrorCodes.ServerNotInitialized.value

#: The largest message body accepted (bytes): a document of 100k objects is ~5 MB of JSON.
MAX_BODY = 64 * 1024 * 1024
#: The deepest nesting of arrays and objects in a message (LSP's own nest about 8 levels):
#: Python's decoder recurses per level, and a 6 KB `[[[...]]]` would otherwise end the server.
MAX_DEPTH = JSON_MAX_DEPTH
#: A header block longer than this is no header (bytes).
_MAX_HEADER = 8 * 1024
#: Longer header lines are not looked for inside a body whose length is wrong (bytes).
_LONGEST_HEADER_LINE = 128
#: A header line. None can occur in valid JSON: the header name would have to be inside a
#: string, and the raw line break that ends it cannot be (the value allows no quote).
_HEADER = re.compile(
    rb'Content-(?:Length[ \t]*:[ \t]*[0-9]+|Type[ \t]*:[^\r\n"]*)[ \t]*\r\n', re.IGNORECASE
)
_LENGTH = re.compile(rb"Content-Length[ \t]*:[ \t]*([0-9]{1,12})[ \t]*", re.IGNORECASE)
_OTHER_HEADER = re.compile(rb"[A-Za-z][A-Za-z0-9-]*[ \t]*:[^\r\n]*")


@dataclass
class FrameError:
    """Bytes of the stream that are no well-framed message, and why."""

    message: str


class Framer:
    """Cuts the client's byte stream into message bodies (`Content-Length` framing).

    Bytes that are no header, a header block without a valid length, or a length that
    disagrees with the stream (the bytes it claims hold the next message's header) yield a
    `FrameError` for those bytes only; framing resumes at the next header."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def feed(self, data: bytes) -> list[bytes | FrameError]:
        self.buf += data
        out: list[bytes | FrameError] = []
        while (item := self._next()) is not None:
            out.append(item)
        return out

    def _next(self) -> bytes | FrameError | None:
        buf = self.buf
        blank = len(buf) - len(buf.lstrip())
        if blank:
            del buf[:blank]  # whitespace between messages is harmless
        if not buf:
            return None
        if _HEADER.match(buf) is None:
            found = _HEADER.search(buf)
            if found is not None:
                del buf[: found.start()]
                return FrameError("bytes outside any message")
            if b"\n" not in buf and len(buf) < 256:
                return None  # maybe the first bytes of a header: wait for the rest
            keep = buf.rfind(b"\n") + 1  # what follows the last line end may start one
            del buf[: keep if keep and len(buf) - keep < 256 else len(buf)]
            return FrameError("bytes outside any message")
        end = buf.find(b"\r\n\r\n")
        if end < 0:
            if len(buf) > _MAX_HEADER:
                del buf[:1]  # the next search resumes after this header's start
                return FrameError("a header block without an end")
            return None
        length: int | None = None
        for line in bytes(buf[:end]).split(b"\r\n"):
            m = _LENGTH.fullmatch(line)
            if m:
                length = int(m.group(1))
            elif not _OTHER_HEADER.fullmatch(line):
                length = None
                break
        body_start = end + 4
        if length is None:
            del buf[:body_start]
            return FrameError("a header without a valid Content-Length")
        if length > MAX_BODY:
            del buf[:body_start]
            return FrameError(f"Content-Length {length} exceeds the limit of {MAX_BODY} bytes")
        # a header line that starts inside the declared body: it belongs to the next message
        nxt = _HEADER.search(buf, body_start, body_start + length + _LONGEST_HEADER_LINE)
        if nxt is not None and nxt.start() < body_start + length:
            del buf[: nxt.start()]
            return FrameError(
                f"Content-Length {length} does not match the message (the next header follows "
                f"after {nxt.start() - body_start} bytes)"
            )
        if len(buf) < body_start + length:
            return None
        body = bytes(buf[body_start : body_start + length])
        del buf[: body_start + length]
        return body


def _pump(stdin: BinaryIO, loop: asyncio.AbstractEventLoop, chunks: asyncio.Queue[bytes]) -> None:
    """Reads stdin on a daemon thread (so that the process can exit while it blocks)."""
    read = getattr(stdin, "read1", stdin.read)
    while True:
        try:
            data = read(65536)
        except (OSError, ValueError):
            data = b""
        loop.call_soon_threadsafe(chunks.put_nowait, data)
        if not data:
            return


# ---- checking off the event loop -----------------------------------------------------------


class _Cancelled(BaseException):
    """Raised inside a worker thread to abandon the check of a text that was replaced."""


_gc_lock = threading.Lock()
_gc_state = {"paused": 0, "was_enabled": True}


def _pause_gc(pause: bool) -> None:
    """The collector is off while any check runs (as in the `skilang` command): on a large
    document its full collections would make the parser's time grow faster than linearly."""
    with _gc_lock:
        if pause:
            if _gc_state["paused"] == 0:
                _gc_state["was_enabled"] = gc.isenabled()
                gc.disable()
            _gc_state["paused"] += 1
        else:
            _gc_state["paused"] -= 1
            if _gc_state["paused"] == 0 and _gc_state["was_enabled"]:
                gc.enable()


class Checker:
    """Checks documents on worker threads. All methods but `_work` run on the event loop.

    A change is checked at once when the document's last check took less than `instant_s`
    (a check that quick costs less than the wait, and is usually done before the next
    keystroke), else it waits `debounce_s` for the next change (a slow check started at every
    keystroke would mostly be cancelled). Each document has at most one check running and one
    text waiting; a result is delivered only when its text is still the latest, and a running
    check whose text was replaced is interrupted (an asynchronous `_Cancelled` in its thread,
    which only a running check can receive)."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        deliver: Callable[[str, Document], None],
        report: Callable[[str, lsp.MessageType], None],
        debounce_s: float = 0.2,
        workers: int = 2,
        instant_s: float = 0.1,
    ) -> None:
        self.loop = loop
        self.deliver = deliver
        self.report = report
        self.debounce_s = debounce_s
        self.instant_s = instant_s
        self.cost: dict[str, float] = {}  # uri -> seconds its last finished check took
        self.seq: dict[str, int] = {}
        self.waiting: dict[str, tuple[int, str, str]] = {}
        self.timers: dict[str, asyncio.TimerHandle] = {}
        self.running: dict[str, int] = {}  # uri -> seq of its running check
        self.jobs: queue.SimpleQueue[tuple[str, int, str, str]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._current: dict[int, tuple[str, int]] = {}  # thread id -> (uri, seq) in check
        self.cancelled = 0
        for i in range(workers):
            threading.Thread(target=self._work, name=f"skilang-check-{i}", daemon=True).start()

    def change(self, uri: str, path: str, text: str, immediate: bool = False) -> None:
        seq = self.seq.get(uri, 0) + 1
        self.seq[uri] = seq
        self.waiting[uri] = (seq, path, text)
        timer = self.timers.pop(uri, None)
        if timer is not None:
            timer.cancel()
        if uri in self.running:
            self._cancel(uri, self.running[uri])
        quick = self.cost.get(uri, float("inf")) < self.instant_s
        self.timers[uri] = self.loop.call_later(
            0 if immediate or quick else self.debounce_s, self._start, uri
        )

    def close(self, uri: str) -> None:
        self.seq[uri] = self.seq.get(uri, 0) + 1  # whatever runs now is stale
        self.waiting.pop(uri, None)
        self.cost.pop(uri, None)
        timer = self.timers.pop(uri, None)
        if timer is not None:
            timer.cancel()
        if uri in self.running:
            self._cancel(uri, self.running[uri])

    def _start(self, uri: str) -> None:
        self.timers.pop(uri, None)
        if uri in self.running:
            return  # `_finished` starts the waiting text
        job = self.waiting.pop(uri, None)
        if job is None:
            return
        self.running[uri] = job[0]
        self.jobs.put((uri, *job))

    def _cancel(self, uri: str, seq: int) -> None:
        with self._lock:
            for thread_id, current in self._current.items():
                if current == (uri, seq):
                    ctypes.pythonapi.PyThreadState_SetAsyncExc(
                        ctypes.c_ulong(thread_id), ctypes.py_object(_Cancelled)
                    )
                    self._current[thread_id] = ("", -1)  # at most once
                    self.cancelled += 1
                    self.report(
                        f"skilang: cancelled the check of {uri} (its text changed)",
                        lsp.MessageType.Log,
                    )

    def _finished(
        self, uri: str, seq: int, doc: Document | None, error: str | None, seconds: float
    ) -> None:
        if self.running.get(uri) == seq:
            del self.running[uri]
        if doc is not None:
            self.cost[uri] = seconds
        if error is not None:
            self.report(error, lsp.MessageType.Error)
        elif doc is not None and self.seq.get(uri) == seq:
            self.deliver(uri, doc)
        if uri in self.waiting and uri not in self.timers:
            self._start(uri)

    def _work(self) -> None:
        me = threading.get_ident()
        while True:
            uri, seq, path, text = self.jobs.get()
            doc: Document | None = None
            error: str | None = None
            _pause_gc(True)
            start = time.perf_counter()
            try:
                with self._lock:
                    self._current[me] = (uri, seq)
                try:
                    doc = analyse(path, text)
                finally:
                    with self._lock:
                        self._current.pop(me, None)
                    # A cancellation sent just before the pop is delivered at the next check
                    # of the interpreter (a backward jump): here, not after this block.
                    try:
                        for _ in range(8):
                            pass
                    except _Cancelled:
                        doc = None
            except _Cancelled:
                doc = None
            except Exception as exc:  # a compiler bug: report it, keep serving
                logger.exception("checking %s failed", uri)
                error = f"skilang: checking {uri} failed: {type(exc).__name__}: {exc}"
            finally:
                _pause_gc(False)
            seconds = time.perf_counter() - start
            self.loop.call_soon_threadsafe(self._finished, uri, seq, doc, error, seconds)


# ---- the server -----------------------------------------------------------------------------


class SkilangServer(LanguageServer):
    """pygls' language server with its own stdio loop (`Framer`, JSON-RPC errors for bad
    messages) and checks on worker threads (`Checker`)."""

    def __init__(self, debounce_s: float = 0.2, workers: int = 2) -> None:
        super().__init__("skilang", "0.1")
        self.docs: dict[str, Document] = {}
        self.published: dict[str, set[str]] = {}  # open uri -> module uris it published for
        self.debounce_s = debounce_s
        self.workers = workers
        self.checker: Checker | None = None
        self._initialized = False
        self._live: dict[str, tuple[str, list[str]]] = {}

    def live_lines(self, uri: str) -> tuple[str, list[str]]:
        """The current text of an open document and its lines (split once per version)."""
        source = self.workspace.get_text_document(uri).source
        cached = self._live.get(uri)
        if cached is None or cached[0] is not source:
            cached = (source, split_lines(source))
            self._live[uri] = cached
        return cached

    @property
    def encoding(self) -> str:
        try:
            return str(self.workspace.position_encoding or UTF16)
        except RuntimeError:  # not initialised yet
            return UTF16

    # -- checks
    def schedule(self, uri: str, text: str, immediate: bool) -> None:
        if self.checker is None:
            self.checker = Checker(
                asyncio.get_running_loop(),
                self._deliver,
                self._log,
                self.debounce_s,
                self.workers,
            )
        self.checker.change(uri, uri_to_path(uri), text, immediate)

    def _log(self, message: str, kind: lsp.MessageType) -> None:
        self.window_log_message(lsp.LogMessageParams(type=kind, message=message))

    def _deliver(self, uri: str, doc: Document) -> None:
        self.docs[uri] = doc
        pubs = publications(doc, uri, self.encoding)
        before = self.published.get(uri, set())
        modules = {u for u in pubs if u != uri and u not in self.docs}
        for gone in before - modules:  # a module fixed since: clear what was shown for it
            if gone not in self.docs:
                pubs[gone] = []
        self.published[uri] = modules
        # A check is delivered only while its text is the latest (`Checker._finished`), so
        # the open document's current version is the one checked.
        version = self.workspace.get_text_document(uri).version
        for target, diagnostics in pubs.items():
            if target != uri and target in self.docs:
                continue  # an open module shows its own check
            self.text_document_publish_diagnostics(
                lsp.PublishDiagnosticsParams(
                    uri=target, diagnostics=diagnostics, version=version if target == uri else None
                )
            )

    def forget(self, uri: str) -> None:
        if self.checker is not None:
            self.checker.close(uri)
        self.docs.pop(uri, None)
        self._live.pop(uri, None)
        for target in [uri, *self.published.pop(uri, set())]:
            self.text_document_publish_diagnostics(
                lsp.PublishDiagnosticsParams(uri=target, diagnostics=[])
            )

    # -- the stream
    def start_io(self, stdin: BinaryIO | None = None, stdout: BinaryIO | None = None) -> None:
        self._stop_event = threading.Event()
        self.protocol.set_writer(StdoutWriter(stdout or sys.stdout.buffer))
        try:
            asyncio.run(self._serve(stdin or sys.stdin.buffer))
        except BrokenPipeError:
            logger.error("the client closed the connection")
        except (KeyboardInterrupt, SystemExit):
            pass
        finally:
            self.shutdown()

    async def _serve(self, stdin: BinaryIO) -> None:
        loop = asyncio.get_running_loop()
        chunks: asyncio.Queue[bytes] = asyncio.Queue()
        threading.Thread(target=_pump, args=(stdin, loop, chunks), daemon=True).start()
        framer = Framer()
        assert self._stop_event is not None
        while not self._stop_event.is_set():
            data = await chunks.get()
            if not data:
                return
            for item in framer.feed(data):
                if isinstance(item, FrameError):
                    self.send_error(None, PARSE_ERROR, f"Parse error: {item.message}")
                else:
                    self.dispatch(item)

    def send_error(self, msg_id: int | str | None, code: int, message: str) -> None:
        """A JSON-RPC error response (`id` null when the request's id is unknown)."""
        self.protocol._send_data(
            {"jsonrpc": "2.0", "id": msg_id, "error": {"code": code, "message": message}}
        )

    def dispatch(self, body: bytes) -> None:
        """Validates one message and hands it to pygls; a bad one gets its error response."""
        try:
            data = loads_bounded(body, max_depth=MAX_DEPTH, max_bytes=MAX_BODY, what="the message")
        except JSONInputError as exc:  # not JSON, not UTF-8, nested deeper than MAX_DEPTH
            self.send_error(None, PARSE_ERROR, f"Parse error: {exc}")
            return
        if not isinstance(data, dict):
            self.send_error(None, INVALID_REQUEST, "Invalid request: not a JSON object")
            return
        raw_id = data.get("id")
        valid_id = isinstance(raw_id, (int, str)) and not isinstance(raw_id, bool)
        msg_id = raw_id if valid_id else None
        method = data.get("method")
        is_request = "method" in data and "id" in data
        if data.get("jsonrpc") != "2.0":
            self.send_error(msg_id, INVALID_REQUEST, "Invalid request: 'jsonrpc' must be '2.0'")
            return
        if "method" in data and not isinstance(method, str):
            self.send_error(msg_id, INVALID_REQUEST, "Invalid request: 'method' is no string")
            return
        if "id" in data and not valid_id and (is_request or "result" in data):
            self.send_error(None, INVALID_REQUEST, "Invalid request: 'id' is no number or string")
            return
        if "method" not in data and not ("id" in data and ("result" in data or "error" in data)):
            self.send_error(msg_id, INVALID_REQUEST, "Invalid request: no method")
            return
        params = data.get("params")
        if is_request and params is not None and not isinstance(params, (dict, list)):
            self.send_error(msg_id, INVALID_PARAMS, "Invalid params: not an object or array")
            return
        if not self._initialized and method not in ("initialize", "exit"):
            if is_request:
                self.send_error(msg_id, SERVER_NOT_INITIALIZED, "the server is not initialised")
            return  # notifications before initialize are dropped (LSP)
        if self.protocol._shutdown and is_request and method != "exit":
            self.send_error(msg_id, INVALID_REQUEST, "Invalid request: the server shut down")
            return
        fm = self.protocol.fm
        if is_request and method not in fm.features and method not in fm.builtin_features:
            self.send_error(msg_id, METHOD_NOT_FOUND, f"Method not found: {method}")
            return
        try:
            message = self.protocol.structure_message(data)
        except JsonRpcInvalidParams:
            if is_request:
                self.send_error(msg_id, INVALID_PARAMS, f"Invalid params for '{method}'")
            return
        except JsonRpcException as exc:
            if is_request:
                self.send_error(msg_id, exc.code, exc.message)
            return
        if method == "initialize":
            self._initialized = True
        self.protocol.handle_message(message)


def build_server(debounce_s: float = 0.2, workers: int = 2) -> SkilangServer:
    server = SkilangServer(debounce_s, workers)

    @server.feature(lsp.TEXT_DOCUMENT_DID_OPEN)
    def did_open(ls: SkilangServer, params: lsp.DidOpenTextDocumentParams) -> None:
        ls.schedule(params.text_document.uri, params.text_document.text, immediate=True)

    @server.feature(lsp.TEXT_DOCUMENT_DID_CHANGE)
    def did_change(ls: SkilangServer, params: lsp.DidChangeTextDocumentParams) -> None:
        document = ls.workspace.get_text_document(params.text_document.uri)
        ls.schedule(params.text_document.uri, document.source, immediate=False)

    @server.feature(lsp.TEXT_DOCUMENT_DID_CLOSE)
    def did_close(ls: SkilangServer, params: lsp.DidCloseTextDocumentParams) -> None:
        ls.forget(params.text_document.uri)

    def pointed(
        ls: SkilangServer, params: lsp.HoverParams | lsp.DefinitionParams
    ) -> tuple[Document, str] | None:
        """The last check of the document and the word under the cursor in its current text."""
        uri = params.text_document.uri
        doc = ls.docs.get(uri)
        if doc is None:
            return None
        lines = ls.live_lines(uri)[1]
        line = params.position.line
        text = lines[line] if 0 <= line < len(lines) else ""
        column = from_client_column(text, params.position.character, ls.encoding)
        name = word_in_line(text, column)
        return (doc, name) if name else None

    @server.feature(lsp.TEXT_DOCUMENT_HOVER)
    def hover(ls: SkilangServer, params: lsp.HoverParams) -> lsp.Hover | None:
        found = pointed(ls, params)
        text = hover_text(*found) if found else None
        if text is None:
            return None
        return lsp.Hover(contents=lsp.MarkupContent(kind=lsp.MarkupKind.Markdown, value=text))

    @server.feature(
        lsp.TEXT_DOCUMENT_COMPLETION, lsp.CompletionOptions(trigger_characters=[" ", "."])
    )
    def complete(ls: SkilangServer, params: lsp.CompletionParams) -> lsp.CompletionList:
        uri = params.text_document.uri
        doc = ls.docs.get(uri)
        items: list[lsp.CompletionItem] = []
        if doc is not None:
            source, lines = ls.live_lines(uri)
            line = params.position.line
            text = lines[line] if 0 <= line < len(lines) else ""
            column = from_client_column(text, params.position.character, ls.encoding)
            items = completions(doc, line, column, source)
        return lsp.CompletionList(is_incomplete=False, items=items)

    @server.feature(lsp.TEXT_DOCUMENT_DEFINITION)
    def definition(ls: SkilangServer, params: lsp.DefinitionParams) -> lsp.Location | None:
        found = pointed(ls, params)
        sym = found[0].symbols.get(found[1]) if found else None
        if found is None or sym is None:
            return None
        name = getattr(sym.node, "name", None)
        target = name.span if isinstance(name, ast.Name) else sym.node.span
        line_of = found[0].line_of(sym.file)
        return lsp.Location(
            uri=path_to_uri(sym.file), range=span_range(target, line_of, ls.encoding)
        )

    @server.feature(lsp.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
    def symbols(ls: SkilangServer, params: lsp.DocumentSymbolParams) -> list[lsp.DocumentSymbol]:
        doc = ls.docs.get(params.text_document.uri)
        return document_symbols(doc, ls.encoding) if doc else []

    return server


def main() -> int:
    """Serves stdio until `exit` or the end of stdin; the exit status: 0 after a `shutdown`
    request, else 1 (LSP). Run it as `skilang lsp`: the console script then ends the process
    without the interpreter's teardown (skilang.cli.entry), which would wait on (and abort
    over) the daemon thread still blocked reading stdin."""
    server = build_server()
    server.start_io()
    return 0 if server.protocol._shutdown else 1
