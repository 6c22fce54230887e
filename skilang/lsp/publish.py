"""Diagnostics as the protocol publishes them: per file, the document's own and those of the
modules it `use`s (summed up on the `use` line)."""

from __future__ import annotations

from pathlib import Path

from lsprotocol import types as lsp

from skilang import ast
from skilang.diagnostics import Diagnostic
from skilang.loader import SourceError, display_path, module_roots, resolve_use
from skilang.lsp.documents import Document
from skilang.lsp.positions import LineOf, path_to_uri, span_range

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
