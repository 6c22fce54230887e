"""Shared helpers: compile inline task text with the real front end."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TASKS = sorted((ROOT / "tasks").glob("*.sk"))


@pytest.fixture
def tasks_dir() -> Path:
    return ROOT / "tasks"
