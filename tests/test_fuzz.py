"""Fuzzing the front end: mutated example tasks must give success or located diagnostics,
never a traceback. Mutations: byte flips/insertions/deletions, token deletions, duplications
and swaps, and deleted lines."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skilang.codes import CODES
from skilang.diagnostics import render_json, render_text
from skilang.frontend import check_file

ROOT = Path(__file__).resolve().parent.parent
SOURCES = [p.read_text() for p in sorted((ROOT / "tasks").glob("*.sk"))] + [
    p.read_text() for p in sorted((ROOT / "stdlib_skills").glob("*.sk"))
]
TOKEN = re.compile(r"\w+|[^\w\s]|\s+")


def _assert_located(text: str, path: str) -> None:
    result = check_file(path, text=text)
    lines = text.splitlines() or [""]
    for d in result.diagnostics:
        assert d.code in CODES
        assert d.line >= 1 and d.column >= 1
        if d.file == path:
            assert d.line <= len(lines) + 1, (d, len(lines))
        render_text(d, result.sources)
    render_json(result.diagnostics)
    if result.task is None:
        assert any(d.severity == "error" for d in result.diagnostics)


@st.composite
def token_mutations(draw: st.DrawFn) -> str:
    source = draw(st.sampled_from(SOURCES))
    tokens = TOKEN.findall(source)
    for _ in range(draw(st.integers(1, 4))):
        if not tokens:
            break
        i = draw(st.integers(0, len(tokens) - 1))
        op = draw(st.sampled_from(["delete", "duplicate", "swap", "replace"]))
        if op == "delete":
            del tokens[i]
        elif op == "duplicate":
            tokens.insert(i, tokens[i])
        elif op == "swap":
            j = draw(st.integers(0, len(tokens) - 1))
            tokens[i], tokens[j] = tokens[j], tokens[i]
        else:
            tokens[i] = draw(
                st.sampled_from(
                    [
                        "(",
                        ")",
                        "{",
                        "}",
                        "[",
                        "]",
                        ",",
                        ":",
                        "=",
                        "+=",
                        "not",
                        "learn",
                        "param",
                        "5",
                        "-1e9",
                        "1e400",
                        "mm",
                        "N/m",
                        "kg",
                        "x",
                        "world",
                        "goal",
                        "in",
                        '"s"',
                        "choice",
                        "prior",
                        "clip",
                        ".",
                        "\n",
                        "//",
                        "/*",
                    ]
                )
            )
    return "".join(tokens)


@st.composite
def line_deletions(draw: st.DrawFn) -> str:
    lines = draw(st.sampled_from(SOURCES)).splitlines()
    for _ in range(draw(st.integers(1, 6))):
        if lines:
            del lines[draw(st.integers(0, len(lines) - 1))]
    return "\n".join(lines)


@st.composite
def byte_mutations(draw: st.DrawFn) -> bytes:
    data = bytearray(draw(st.sampled_from(SOURCES)).encode())
    for _ in range(draw(st.integers(1, 8))):
        i = draw(st.integers(0, len(data) - 1))
        op = draw(st.sampled_from(["flip", "insert", "delete"]))
        if op == "flip":
            data[i] = draw(st.integers(0, 255))
        elif op == "insert":
            data.insert(i, draw(st.integers(0, 255)))
        else:
            del data[i]
    return bytes(data)


pytestmark = pytest.mark.slow

# 800 + 700 + 600 = 2,100 mutated inputs per run.
FUZZ = settings(
    max_examples=800,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
)


@FUZZ
@given(token_mutations())
def test_token_mutations(text: str) -> None:
    _assert_located(text, "fuzz.sk")


@settings(
    max_examples=700,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
)
@given(line_deletions())
def test_line_deletions(text: str) -> None:
    _assert_located(text, "fuzz.sk")


@settings(
    max_examples=600, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(byte_mutations())
def test_byte_mutations(tmp_path_factory, data: bytes) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path_factory.mktemp("fuzz") / "task.sk"
    path.write_bytes(data)
    result = check_file(str(path))
    for d in result.diagnostics:
        assert d.code in CODES and d.line >= 1 and d.column >= 1
        render_text(d, result.sources)
