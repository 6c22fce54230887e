"""The editor features over a checked document: hover, completion and document symbols
(positions in code points)."""

from __future__ import annotations

import re

from lsprotocol import types as lsp

from skilang import ast
from skilang.check.learn import REQUIRABLE
from skilang.lsp.documents import Document
from skilang.lsp.positions import UTF32, reader_of, span_range, split_lines
from skilang.parser import keywords
from skilang.schema import LEARN_SETTINGS, OPTIMIZERS, REWARD_TERMS
from skilang.units import ATOMS

_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_BLOCKS = ("world", "learn", "randomize", "skill", "type", "goal")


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
    line_of = reader_of(doc.lines)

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
