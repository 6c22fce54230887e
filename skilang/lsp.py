"""`skilang lsp`: a language server (pygls 2, stdio) for task files.

Features: the compiler's diagnostics on open and change (the same codes and ranges as `skilang
check`), hover (a skill's signature, pre/postconditions and parameters with ranges and units;
an object's type and properties; a type's parent and properties; a predicate's signature),
completion (keywords, types, predicates, skills, objects, reward terms, optimisers, units: by
the enclosing block, units after a number), go to definition across `use` imports, and document
symbols. Each open document is checked as it is typed, with `use` resolved from its path.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

from lsprotocol import types as lsp
from pygls.lsp.server import LanguageServer

from skilang import ast
from skilang.diagnostics import Diagnostic
from skilang.frontend import CheckResult, check_file
from skilang.parser import keywords
from skilang.schema import LEARN_SETTINGS, OPTIMIZERS, REWARD_TERMS
from skilang.units import ATOMS

_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_BLOCKS = ("world", "learn", "randomize", "skill", "type", "goal")


def uri_to_path(uri: str) -> str:
    parsed = urlparse(uri)
    return unquote(parsed.path) if parsed.scheme == "file" else uri


def path_to_uri(path: str) -> str:
    return Path(path).resolve().as_uri()


def to_range(span: ast.Span) -> lsp.Range:
    """1-based inclusive spans -> 0-based, end-exclusive LSP ranges."""
    return lsp.Range(
        start=lsp.Position(line=span.line - 1, character=span.column - 1),
        end=lsp.Position(line=span.end_line - 1, character=span.end_column),
    )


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
        props = "\n".join(f"- {_source(doc, sym.file, p)}" for p in node.properties)
        return f"```skilang\ntype {name}{parent}\n```\n\n{props}".rstrip()
    node = sym.node
    assert isinstance(node, ast.PredicateDecl)
    args = ", ".join(f"{p.name.text}: {p.type.text}" for p in node.params)
    return f"```skilang\npredicate {name}({args})\n```"


def word_at(text: str, line: int, character: int) -> str | None:
    lines = text.splitlines()
    if not 0 <= line < len(lines):
        return None
    for m in _WORD.finditer(lines[line]):
        if m.start() <= character <= m.end():
            return m.group()
    return None


def enclosing_block(text: str, line: int, character: int) -> str | None:
    """The top-level block keyword whose braces enclose the position (None at top level)."""
    lines = text.splitlines()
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


def completions(doc: Document, line: int, character: int) -> list[lsp.CompletionItem]:
    lines = doc.text.splitlines()
    prefix = lines[line][:character] if line < len(lines) else ""
    kind = lsp.CompletionItemKind
    items: list[lsp.CompletionItem] = []

    def add(labels: list[str], k: lsp.CompletionItemKind, detail: str) -> None:
        items.extend(lsp.CompletionItem(label=x, kind=k, detail=detail) for x in labels)

    if re.search(r"[0-9.)]\s*$", prefix):  # after a number or a vector: a unit
        add(sorted(ATOMS), kind.Unit, "unit")
        return items
    block = enclosing_block(doc.text, line, character)
    by_kind: dict[str, list[str]] = {}
    for sym in doc.symbols.values():
        by_kind.setdefault(sym.kind, []).append(sym.name)
    add(keywords(), kind.Keyword, "keyword")
    if block == "learn":
        add(sorted(REWARD_TERMS), kind.Function, "reward term")
        add(sorted(OPTIMIZERS), kind.Module, "optimizer")
        add(sorted(LEARN_SETTINGS), kind.Property, "learn setting")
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


def document_symbols(doc: Document) -> list[lsp.DocumentSymbol]:
    root = doc.result.program.root
    if root is None:
        return []
    sk = lsp.SymbolKind
    out: list[lsp.DocumentSymbol] = []

    def sym(name: ast.Name, node: ast.Node, kind: lsp.SymbolKind, detail: str) -> None:
        out.append(
            lsp.DocumentSymbol(
                name=name.text,
                kind=kind,
                range=to_range(node.span),
                selection_range=to_range(name.span),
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


def lsp_diagnostics(path: str, diagnostics: list[Diagnostic]) -> list[lsp.Diagnostic]:
    severity = {
        "error": lsp.DiagnosticSeverity.Error,
        "warning": lsp.DiagnosticSeverity.Warning,
    }
    own = Path(path).resolve()
    return [
        lsp.Diagnostic(
            range=to_range(d.span),
            message=d.message,
            severity=severity.get(d.severity, lsp.DiagnosticSeverity.Information),
            code=d.code,
            source="skilang",
        )
        for d in diagnostics
        if Path(d.file).resolve() == own
    ]


def build_server() -> LanguageServer:
    server = LanguageServer("skilang", "0.1")
    docs: dict[str, Document] = {}

    def refresh(ls: LanguageServer, uri: str, text: str) -> None:
        path = uri_to_path(uri)
        result = check_file(path, text)
        doc = Document(path, text, result, _index(result))
        docs[uri] = doc
        ls.text_document_publish_diagnostics(
            lsp.PublishDiagnosticsParams(
                uri=uri, diagnostics=lsp_diagnostics(path, result.diagnostics)
            )
        )

    @server.feature(lsp.TEXT_DOCUMENT_DID_OPEN)
    def did_open(ls: LanguageServer, params: lsp.DidOpenTextDocumentParams) -> None:
        refresh(ls, params.text_document.uri, params.text_document.text)

    @server.feature(lsp.TEXT_DOCUMENT_DID_CHANGE)
    def did_change(ls: LanguageServer, params: lsp.DidChangeTextDocumentParams) -> None:
        document = ls.workspace.get_text_document(params.text_document.uri)
        refresh(ls, params.text_document.uri, document.source)

    def pointed(params: lsp.TextDocumentPositionParams) -> tuple[Document, str] | None:
        """The open document and the word under the cursor, if both exist."""
        doc = docs.get(params.text_document.uri)
        name = word_at(doc.text, params.position.line, params.position.character) if doc else None
        return (doc, name) if doc and name else None

    @server.feature(lsp.TEXT_DOCUMENT_HOVER)
    def hover(ls: LanguageServer, params: lsp.HoverParams) -> lsp.Hover | None:
        found = pointed(params)
        text = hover_text(*found) if found else None
        if text is None:
            return None
        return lsp.Hover(contents=lsp.MarkupContent(kind=lsp.MarkupKind.Markdown, value=text))

    @server.feature(
        lsp.TEXT_DOCUMENT_COMPLETION, lsp.CompletionOptions(trigger_characters=[" ", "."])
    )
    def complete(ls: LanguageServer, params: lsp.CompletionParams) -> lsp.CompletionList:
        doc = docs.get(params.text_document.uri)
        items = completions(doc, params.position.line, params.position.character) if doc else []
        return lsp.CompletionList(is_incomplete=False, items=items)

    @server.feature(lsp.TEXT_DOCUMENT_DEFINITION)
    def definition(ls: LanguageServer, params: lsp.DefinitionParams) -> lsp.Location | None:
        found = pointed(params)
        sym = found[0].symbols.get(found[1]) if found else None
        if sym is None:
            return None
        target = sym.node.name.span if hasattr(sym.node, "name") else sym.node.span  # type: ignore[attr-defined]
        return lsp.Location(uri=path_to_uri(sym.file), range=to_range(target))

    @server.feature(lsp.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
    def symbols(ls: LanguageServer, params: lsp.DocumentSymbolParams) -> list[lsp.DocumentSymbol]:
        doc = docs.get(params.text_document.uri)
        return document_symbols(doc) if doc else []

    return server


def main() -> int:
    build_server().start_io()
    return 0
