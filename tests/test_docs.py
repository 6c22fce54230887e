"""The language reference documents every diagnostic code and every keyword."""

from __future__ import annotations

from pathlib import Path

from skilang.codes import CODES
from skilang.parser import keywords

DOC = (Path(__file__).resolve().parent.parent / "docs" / "language.md").read_text()


def test_every_code_is_documented() -> None:
    missing = [c for c in CODES if f"| {c} |" not in DOC]
    assert not missing


def test_no_undocumented_code_in_docs() -> None:
    import re

    documented = set(re.findall(r"^\| ([EW]\d{3}) \|", DOC, flags=re.M))
    assert documented == set(CODES)


def test_every_keyword_is_documented() -> None:
    missing = [k for k in keywords() if f"`{k}" not in DOC and f" {k} " not in DOC]
    assert not missing
