"""`skilang lsp` end to end: a real client speaking the protocol to the server over stdio."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

import pytest
from lsprotocol import types as lsp
from pygls.lsp.client import LanguageClient

from skilang.frontend import check_file

ROOT = Path(__file__).resolve().parent.parent
TASK = ROOT / "tasks" / "peg_in_hole.sk"


def _position(text: str, needle: str, offset: int = 0) -> lsp.Position:
    index = text.index(needle) + offset
    line = text.count("\n", 0, index)
    return lsp.Position(line=line, character=index - (text.rfind("\n", 0, index) + 1))


async def _session(tmp_path: Path) -> dict[str, object]:
    client = LanguageClient("skilang-test", "1")
    published: list[lsp.PublishDiagnosticsParams] = []
    got = asyncio.Event()

    @client.feature(lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
    def on_diagnostics(params: lsp.PublishDiagnosticsParams) -> None:
        published.append(params)
        got.set()

    await client.start_io(sys.executable, "-m", "skilang.cli", "lsp", cwd=str(ROOT))
    await client.initialize_async(
        lsp.InitializeParams(
            process_id=None, root_uri=ROOT.as_uri(), capabilities=lsp.ClientCapabilities()
        )
    )
    client.initialized(lsp.InitializedParams())
    # a copy of the task with an error: an unknown type
    text = TASK.read_text().replace("box: HoleBox {", "box: HoleBoxx {")
    path = tmp_path / "peg.sk"
    path.write_text(text)
    uri = path.as_uri()
    client.text_document_did_open(
        lsp.DidOpenTextDocumentParams(
            text_document=lsp.TextDocumentItem(uri=uri, language_id="skilang", version=1, text=text)
        )
    )
    await asyncio.wait_for(got.wait(), 60)
    first = published[-1]
    got.clear()
    fixed = TASK.read_text()
    client.text_document_did_change(
        lsp.DidChangeTextDocumentParams(
            text_document=lsp.VersionedTextDocumentIdentifier(uri=uri, version=2),
            content_changes=[lsp.TextDocumentContentChangeWholeDocument(text=fixed)],
        )
    )
    await asyncio.wait_for(got.wait(), 60)
    second = published[-1]
    doc = lsp.TextDocumentIdentifier(uri=uri)
    hover = await client.text_document_hover_async(
        lsp.HoverParams(text_document=doc, position=_position(fixed, "box: HoleBox", 6))
    )
    hover_obj = await client.text_document_hover_async(
        lsp.HoverParams(text_document=doc, position=_position(fixed, "relative_to box", 13))
    )
    definition = await client.text_document_definition_async(
        lsp.DefinitionParams(text_document=doc, position=_position(fixed, "box: HoleBox", 6))
    )
    in_learn = await client.text_document_completion_async(
        lsp.CompletionParams(text_document=doc, position=_position(fixed, "task_completion weight"))
    )
    after_number = await client.text_document_completion_async(
        lsp.CompletionParams(text_document=doc, position=_position(fixed, "episode 18 s", 10))
    )
    symbols = await client.text_document_document_symbol_async(
        lsp.DocumentSymbolParams(text_document=doc)
    )
    await client.shutdown_async(None)
    client.exit(None)
    await client.stop()
    return {
        "text": text,
        "path": path,
        "first": first,
        "second": second,
        "hover": hover,
        "hover_obj": hover_obj,
        "definition": definition,
        "in_learn": in_learn,
        "after_number": after_number,
        "symbols": symbols,
    }


@pytest.mark.slow
def test_language_server_over_stdio(tmp_path: Path) -> None:
    r = asyncio.run(_session(tmp_path))
    # diagnostics: the same codes and ranges as `skilang check`
    expected = [d for d in check_file(str(r["path"]), str(r["text"])).diagnostics]
    first = r["first"]
    assert isinstance(first, lsp.PublishDiagnosticsParams)
    assert [d.code for d in first.diagnostics] == [d.code for d in expected] and expected
    for got, want in zip(first.diagnostics, expected, strict=True):
        assert got.range.start.line == want.span.line - 1
        assert got.range.start.character == want.span.column - 1
    second = r["second"]
    assert isinstance(second, lsp.PublishDiagnosticsParams) and not second.diagnostics
    hover = r["hover"]
    assert isinstance(hover, lsp.Hover) and "type HoleBox: Object" in hover.contents.value  # type: ignore[union-attr]
    hover_obj = r["hover_obj"]
    assert isinstance(hover_obj, lsp.Hover) and "box: HoleBox" in hover_obj.contents.value  # type: ignore[union-attr]
    definition = r["definition"]
    assert isinstance(definition, lsp.Location)
    assert definition.uri.endswith("stdlib_skills/manipulation.sk")
    labels = {i.label for i in r["in_learn"].items}  # type: ignore[union-attr]
    assert {"task_completion", "ee_distance_to_goal", "objective"} <= labels
    units = {i.label for i in r["after_number"].items}  # type: ignore[union-attr]
    assert {"s", "mm", "N"} <= units
    names = {s.name for s in r["symbols"]}  # type: ignore[union-attr]
    assert {"box", "peg", "arm", "home"} <= names


def test_hover_on_a_skill_shows_signature_conditions_and_parameters() -> None:
    from skilang.lsp import Document, _index, completions, hover_text

    text = TASK.read_text()
    result = check_file(str(TASK), text)
    doc = Document(str(TASK), text, result, _index(result))
    shown = hover_text(doc, "peg_insertion")
    assert shown is not None
    assert "skill peg_insertion(" in shown
    assert "pre: " in shown and "post: " in shown and "inserted(" in shown
    assert "learn `force`: real in [-10, 0] N" in shown
    assert "param `insertion_depth`" in shown
    predicate = hover_text(doc, "inserted")
    assert predicate is not None and "predicate inserted(" in predicate
    # in the world block: types, predicates and objects are offered
    line = next(i for i, s in enumerate(text.splitlines()) if s.strip().startswith("at(arm"))
    labels = {c.label for c in completions(doc, line, 4)}
    assert {"HoleBox", "holding", "box"} <= labels
