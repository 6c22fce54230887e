"""Shared by the tests: the command line as they run it (a real `skilang` process in the
project root) and the hand-picked peg search of docs/runtime.md."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: A spiral search that inserts the peg in every world (SI units; docs/runtime.md).
SEARCH = {
    "peg_insertion.force": -3.0,
    "peg_insertion.radius": 0.012,
    "peg_insertion.path_velocity": 0.03,
}


def skilang(*args: str, cwd: Path = ROOT, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "skilang.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
