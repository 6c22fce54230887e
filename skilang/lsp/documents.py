"""Documents: an open text checked by the compiler, with the symbols it declares."""

from __future__ import annotations

from dataclasses import dataclass, field

from skilang import ast
from skilang.frontend import CheckResult, check_file
from skilang.lsp.positions import LineOf, reader_of, split_lines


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
            return reader_of(self.lines)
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
