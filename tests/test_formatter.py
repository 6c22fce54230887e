"""`skilang fmt`: idempotent, comments kept, meaning unchanged, syntax errors left alone."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from helpers import skilang

from skilang.compiler import compile_file, write_outputs
from skilang.formatter import format_text, significant_tokens
from skilang.frontend import check_file

ROOT = Path(__file__).resolve().parent.parent
FILES = sorted([*(ROOT / "tasks").glob("*.sk"), *(ROOT / "stdlib_skills").glob("*.sk")])


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_formatting_is_idempotent_and_keeps_tokens_and_comments(path: Path) -> None:
    text = path.read_text()
    once = format_text(text)
    assert format_text(once) == once
    assert significant_tokens(once) == significant_tokens(text)
    comments = [line.strip() for line in text.splitlines() if line.strip().startswith("//")]
    assert all(c in once for c in comments)
    assert once == text, f"{path.name} is not in the canonical layout: run skilang fmt"


def _messy(text: str) -> str:
    """The same tokens with the layout scrambled: indentation, spacing, blank lines (comments
    and their lines left as they are, apart from indentation)."""
    out = []
    for i, line in enumerate(text.splitlines()):
        if not line.strip():
            out.extend(["", "  ", ""])  # several blank lines collapse to one
            continue
        line = line.strip()
        if "//" not in line and '"' not in line:
            line = line.replace(", ", " ,  ").replace(": ", " :").replace(" { ", "{")
        out.append(("\t" if i % 2 else "   ") + line + ("   " if i % 3 else ""))
    return "\n\n\n" + "\n".join(out)


@pytest.mark.parametrize("name", ["peg_in_hole", "push", "peg_sorting"])
def test_formatting_a_scrambled_task_restores_it_and_its_outputs(name: str, tmp_path: Path) -> None:
    original = (ROOT / "tasks" / f"{name}.sk").read_text()
    messy = _messy(original)
    assert format_text(messy) == original
    # the compiled outputs of the scrambled and the formatted file are identical
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a, b = tmp_path / "a" / f"{name}.sk", tmp_path / "b" / f"{name}.sk"
    a.write_text(messy)
    b.write_text(format_text(messy))
    ra, rb = compile_file(str(a)), compile_file(str(b))
    assert ra.ok and rb.ok
    write_outputs(ra, tmp_path / "a" / "out")
    write_outputs(rb, tmp_path / "b" / "out")
    for output in ("domain.pddl", "problem.pddl", "plan.txt", "bt.xml", "bt.txt"):
        assert (tmp_path / "a" / "out" / output).read_bytes() == (
            tmp_path / "b" / "out" / output
        ).read_bytes(), output
    sa, sb = (json.loads((tmp_path / d / "out" / "scenario.json").read_text()) for d in "ab")
    # everything but where in the file things were declared (lines move when layout does)
    assert _without_locations(sa) == _without_locations(sb)


_LOCATION_KEYS = {"source", "file", "span", "line", "column", "end_line", "end_column"}


def _without_locations(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_locations(v) for k, v in value.items() if k not in _LOCATION_KEYS}
    if isinstance(value, list):
        return [_without_locations(v) for v in value]
    return value


def test_the_stdlib_module_checks_the_same_after_formatting(tmp_path: Path) -> None:
    text = (ROOT / "stdlib_skills" / "manipulation.sk").read_text()
    messy = tmp_path / "m.sk"
    messy.write_text(_messy(text))
    assert not check_file(str(messy)).diagnostics
    assert format_text(messy.read_text()) == text


def test_fmt_command_rewrites_checks_and_refuses_syntax_errors(tmp_path: Path) -> None:
    good = tmp_path / "good.sk"
    good.write_text(_messy((ROOT / "tasks" / "push.sk").read_text()))
    bad = tmp_path / "bad.sk"
    bad.write_text("world {\n  a: Arm {\n")
    before = bad.read_text()
    r = skilang("fmt", "--check", str(good))
    assert r.returncode == 1 and "would reformat" in r.stdout
    r = skilang("fmt", str(good), str(bad))
    assert r.returncode == 1
    assert "bad.sk:" in r.stderr and "error[E" in r.stderr
    assert bad.read_text() == before
    assert good.read_text() == (ROOT / "tasks" / "push.sk").read_text()
    assert skilang("fmt", "--check", str(good)).returncode == 0
