"""The VS Code grammar under VS Code's own TextMate engine: vscode-textmate + vscode-oniguruma
from npm, run by editors/vscode/test/tokenize.js, compared token by token with the Python engine
(textmate-grammar-python, tests/test_vscode_grammar.py) on every example task and stdlib file;
and the extension packaged as a .vsix with @vscode/vsce.

The engines report the same text differently in one respect only: vscode-textmate emits one
token per match (and per begin/end of a multi-line rule, as `/*`), the Python engine joins
neighbours with the same scopes (`()`, or a `)` followed by the unscoped space before a vector's
unit). VS Code itself joins them too before it colours a line, so tokens are compared after
joining same-scope neighbours; every other boundary and every scope list must be equal.

Needs node (>= 20) and `npm ci` in editors/vscode (.ci/vscode.sh); skips with the reason
otherwise. Nothing here uses the network.
"""

from __future__ import annotations

import json
import logging
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from test_vscode_grammar import SNIPPET, check_snippet_scopes, check_task_scopes
from textmate_grammar.parsers.base import LanguageParser

ROOT = Path(__file__).resolve().parent.parent
EXT = ROOT / "editors" / "vscode"
SCRIPT = EXT / "test" / "tokenize.js"
TASKS = sorted((ROOT / "tasks").glob("*.sk"))
STDLIB = sorted((ROOT / "stdlib_skills").glob("*.sk"))
FILES = TASKS + STDLIB

# Texts beyond the examples where the engines could part: a block comment over two lines with
# code after it, `//` inside a string, escaped quotes, characters outside ASCII and outside the
# BMP (vscode-textmate counts UTF-16 units: tokenize.js converts to code points), compound and
# signed units, units after a range's `]` and a distribution's `)`, operators, `%`.
EXTRA = {
    "snippet.sk": SNIPPET,
    "edges.sk": (
        "/* a block comment\n"
        "   over two lines */ skill Probe(a: Arm) {\n"
        "    param speed: real in [0.01, 0.2] m/s = 0.1  // naïve 😀 comment\n"
        '    note "say \\"hi\\" // not a comment é"\n'
        "    learn force: real in [-10, 0] N = -5 prior normal(-3, 4) N\n"
        "}\n"
        "x += 3 N/m^2 >= -1.5e-3 rad, 10 % .5 deg != (1, 2) mm\n"
        "\n"
        "   \n"
    ),
}

Token = tuple[int, int, int, tuple[str, ...]]  # line (0-based), start, end (code points), scopes

logging.getLogger("textmate_grammar").setLevel(logging.ERROR)


def joined(tokens: list[Token]) -> list[Token]:
    """`tokens` with neighbours on a line that touch and have the same scopes made one."""
    out: list[Token] = []
    for line, start, end, names in tokens:
        if out and out[-1][0] == line and out[-1][2] == start and out[-1][3] == names:
            out[-1] = (line, out[-1][1], end, names)
        else:
            out.append((line, start, end, names))
    return out


def python_tokens(parser: LanguageParser, text: str) -> list[Token]:
    """The Python engine's tokens of `text`, one per line piece (it can span lines)."""
    out: list[Token] = []
    for (line, col), token, names in parser.parse_string(text).flatten():
        for i, piece in enumerate(token.split("\n")):
            start = col if i == 0 else 0
            if piece:
                out.append((line + i, start, start + len(piece), tuple(names)))
    return joined(out)


def by_text(text: str, tokens: list[Token]) -> dict[tuple[int, str], list[str]]:
    """(line, token text) -> scopes, the shape tests/test_vscode_grammar.py checks."""
    lines = text.splitlines()
    out: dict[tuple[int, str], list[str]] = {}
    for line, start, end, names in tokens:
        out.setdefault((line, lines[line][start:end].strip()), list(names))
    return out


@pytest.fixture(scope="module")
def parser() -> LanguageParser:
    return LanguageParser(json.loads((EXT / "syntaxes" / "skilang.tmLanguage.json").read_text()))


@pytest.fixture(scope="module")
def texts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Every file the engines compare, by test id: the examples and EXTRA written out."""
    folder = tmp_path_factory.mktemp("sk")
    out = {f"{p.parent.name}/{p.name}": p for p in FILES}
    for name, text in EXTRA.items():
        (folder / name).write_text(text, encoding="utf-8")
        out[f"extra/{name}"] = folder / name
    return out


def _skip_reason() -> str | None:
    if shutil.which("node") is None:
        return "node is not installed (Node >= 20; .ci/vscode.sh installs it)"
    for package in ("vscode-textmate", "vscode-oniguruma"):
        if not (EXT / "node_modules" / package / "package.json").exists():
            return (
                f"editors/vscode/node_modules/{package} is missing: run `npm ci` in editors/vscode"
            )
    return None


@pytest.fixture(scope="module")
def vscode(texts: dict[str, Path]) -> dict[str, list[Token]]:
    """vscode-textmate's tokens of every file in `texts` (one node process for all)."""
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    paths = [str(p) for p in texts.values()]
    done = subprocess.run(
        ["node", str(SCRIPT), *paths], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert re.fullmatch(r"vscode-textmate 9\.\d+\.\d+", result["engine"]), result["engine"]
    tokens = {
        f["path"]: joined(
            [(t["line"], t["start"], t["end"], tuple(t["scopes"])) for t in f["tokens"]]
        )
        for f in result["files"]
    }
    return {name: tokens[str(path)] for name, path in texts.items()}


IDS = [f"{p.parent.name}/{p.name}" for p in FILES] + [f"extra/{n}" for n in EXTRA]


@pytest.mark.parametrize("name", IDS)
def test_the_two_engines_agree_on_every_token(
    parser: LanguageParser, texts: dict[str, Path], vscode: dict[str, list[Token]], name: str
) -> None:
    text = texts[name].read_text(encoding="utf-8")
    lines = text.splitlines()
    ours = vscode[name]
    # vscode-textmate covers each line with its tokens, gaps included: nothing is left out.
    for n, line in enumerate(lines):
        spans = [(s, e) for (ln, s, e, _) in ours if ln == n]
        edges = [0] + [e for _, e in spans]
        assert [s for s, _ in spans] == edges[:-1] and edges[-1] == len(line), (n, line)
    theirs = python_tokens(parser, text)
    if ours != theirs:
        pairs = enumerate(zip(ours, theirs, strict=False))
        at = next((i for i, (a, b) in pairs if a != b), min(len(ours), len(theirs)))
        pytest.fail(
            f"{name}: the engines part at token {at}: "
            f"vscode-textmate {ours[at : at + 3]}, Python {theirs[at : at + 3]}"
        )


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.name)
def test_vscode_textmate_gives_the_example_tasks_the_right_scopes(
    vscode: dict[str, list[Token]], path: Path
) -> None:
    text = path.read_text(encoding="utf-8")
    check_task_scopes(text, by_text(text, vscode[f"tasks/{path.name}"]))


def test_vscode_textmate_gives_numbers_units_names_and_comments(
    vscode: dict[str, list[Token]],
) -> None:
    check_snippet_scopes(by_text(SNIPPET, vscode["extra/snippet.sk"]))


@pytest.mark.parametrize("engine", ["vscode-textmate", "python"])
@pytest.mark.parametrize("path", STDLIB, ids=lambda p: p.name)
def test_stdlib_declarations_and_range_units(
    request: pytest.FixtureRequest, parser: LanguageParser, path: Path, engine: str
) -> None:
    """`type`/`skill`/`predicate` name a type, and `in [low, high] unit` scopes the unit."""
    text = path.read_text(encoding="utf-8")
    if engine == "python":
        tokens = python_tokens(parser, text)
    else:
        tokens = request.getfixturevalue("vscode")[f"stdlib_skills/{path.name}"]
    found = by_text(text, tokens)
    declared = ranged = 0
    for n, line in enumerate(text.splitlines()):
        head = re.match(r"\s*(type|skill|predicate)\s+([A-Za-z_]\w*)", line)
        if head:
            assert "keyword.declaration.skilang" in found[(n, head[1])], (n, line)
            assert "entity.name.type.skilang" in found[(n, head[2])], (n, line)
            declared += 1
        code = line.split("//", 1)[0]  # a range quoted in a comment is comment
        for unit in re.findall(r"\bin \[[^\]]*\] ([A-Za-z/^0-9]+)", code):
            assert "keyword.other.unit.skilang" in found.get((n, unit), []), (n, line)
            ranged += 1
    assert declared >= 10 and ranged >= 10, (declared, ranged)


@pytest.mark.slow
def test_the_extension_packages_as_a_vsix_without_warnings(tmp_path: Path) -> None:
    """`npm run package` (vsce, after its prepublish bundle) builds a .vsix with the grammar,
    the language configuration, the bundled extension and the files vsce asks for."""
    reason = _skip_reason()
    if reason is None and not (EXT / "node_modules" / "@vscode" / "vsce").exists():
        reason = (
            "editors/vscode/node_modules/@vscode/vsce is missing: run `npm ci` in editors/vscode"
        )
    if reason or shutil.which("npm") is None:
        pytest.skip(reason or "npm is not installed")
    vsix = tmp_path / "skilang.vsix"
    done = subprocess.run(
        ["npm", "run", "package", "--", "--out", str(vsix)],
        cwd=EXT,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    assert "WARNING" not in output and "ERROR" not in output, output
    with zipfile.ZipFile(vsix) as z:
        names = set(z.namelist())
        manifest = json.loads(z.read("extension/package.json"))
        grammar = z.read("extension/syntaxes/skilang.tmLanguage.json")
        bundle = z.read("extension/dist/extension.js").decode()
    assert {
        "extension/package.json",
        "extension/dist/extension.js",
        "extension/syntaxes/skilang.tmLanguage.json",
        "extension/language-configuration.json",
        "extension/readme.md",
        "extension/changelog.md",
        "extension/LICENSE.txt",
        "extension.vsixmanifest",
    } <= names, sorted(names)
    # Only what runs is packaged: no engine check, no node_modules (the client is bundled).
    assert not any(n.startswith(("extension/test/", "extension/node_modules/")) for n in names)
    assert grammar == (EXT / "syntaxes" / "skilang.tmLanguage.json").read_bytes()
    assert f"extension/{manifest['main'].removeprefix('./')}" in names
    for contributed in manifest["contributes"]["languages"] + manifest["contributes"]["grammars"]:
        key = "configuration" if "configuration" in contributed else "path"
        assert f"extension/{contributed[key].removeprefix('./')}" in names
    # The bundle requires nothing but VS Code's module and Node's own at run time.
    builtins = subprocess.run(
        ["node", "-p", "JSON.stringify(require('module').builtinModules)"],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    required = set(re.findall(r"require\(\"([^\"]+)\"\)", bundle))
    assert "vscode" in required and required - {"vscode"} <= set(json.loads(builtins.stdout))
