"""The VS Code extension's TextMate grammar, tokenised by a TextMate engine in Python
(textmate-grammar-python); tests/test_vscode_engine.py runs VS Code's own engine on it."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
from textmate_grammar.parsers.base import LanguageParser

ROOT = Path(__file__).resolve().parent.parent
EXT = ROOT / "editors" / "vscode"
TASKS = sorted((ROOT / "tasks").glob("*.sk"))

logging.getLogger("textmate_grammar").setLevel(logging.ERROR)


@pytest.fixture(scope="module")
def parser() -> LanguageParser:
    return LanguageParser(json.loads((EXT / "syntaxes" / "skilang.tmLanguage.json").read_text()))


def scopes(parser: LanguageParser, text: str) -> dict[tuple[int, str], list[str]]:
    """(line, token text) -> its scopes, for every token of `text`."""
    out: dict[tuple[int, str], list[str]] = {}
    for (line, _col), token, names in parser.parse_string(text).flatten():
        out.setdefault((line, token.strip()), names)
    return out


def test_extension_manifest_wires_grammar_language_and_server() -> None:
    manifest = json.loads((EXT / "package.json").read_text())
    lang = manifest["contributes"]["languages"][0]
    assert lang["extensions"] == [".sk"]
    assert (EXT / lang["configuration"]).exists()
    grammar = manifest["contributes"]["grammars"][0]
    assert (EXT / grammar["path"]).exists() and grammar["scopeName"] == "source.skilang"
    config = json.loads((EXT / "language-configuration.json").read_text())
    assert config["comments"]["lineComment"] == "//"
    assert ["{", "}"] in config["brackets"]
    assert '"lsp"' in (EXT / "package.json").read_text()
    assert "LanguageClient" in (EXT / "extension.js").read_text()


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.name)
def test_example_tasks_tokenise_with_the_right_scopes(parser: LanguageParser, path: Path) -> None:
    text = path.read_text()
    check_task_scopes(text, scopes(parser, text))


def check_task_scopes(text: str, found: dict[tuple[int, str], list[str]]) -> None:
    """The scopes of an example task, from either engine (tests/test_vscode_engine.py too)."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        stripped = line.strip()
        if stripped.startswith("//"):
            assert "comment.line.double-slash.skilang" in found[(i, stripped)]
        for kw in ("world", "goal", "randomize", "learn", "use"):
            if stripped.startswith(kw + " ") and (i, kw) in found:
                assert "keyword.control.skilang" in found[(i, kw)], (i, kw)
    assert any("keyword.control.skilang" in s for s in found.values())
    assert any("variable.other.object.skilang" in s for s in found.values())


SNIPPET = (
    "world {\n"
    "    box: HoleBox { pose (0.55, 0.0, 0.30) m, hole_radius 7.5 mm }  // a box\n"
    "}\n"
    "learn {\n"
    "    episode 18 s\n"
    "    objective force minimize { applied_wrench weight 10 }\n"
    "}\n"
)


def test_numbers_units_names_and_comments(parser: LanguageParser) -> None:
    check_snippet_scopes(scopes(parser, SNIPPET))


def check_snippet_scopes(s: dict[tuple[int, str], list[str]]) -> None:
    """The scopes of SNIPPET, from either engine (tests/test_vscode_engine.py too)."""
    assert "keyword.control.skilang" in s[(0, "world")]
    assert "variable.other.object.skilang" in s[(1, "box")]
    assert "entity.name.type.skilang" in s[(1, "HoleBox")]
    assert "constant.numeric.skilang" in s[(1, "7.5")]
    assert "keyword.other.unit.skilang" in s[(1, "mm")]
    assert "keyword.other.unit.skilang" in s[(1, "m")]  # the unit of a vector
    assert "comment.line.double-slash.skilang" in s[(1, "// a box")]
    assert "constant.numeric.skilang" in s[(4, "18")]
    assert "keyword.other.unit.skilang" in s[(4, "s")]
    assert "keyword.control.skilang" in s[(5, "objective")]
    assert "keyword.control.skilang" in s[(5, "minimize")]
