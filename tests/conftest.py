"""Shared helpers: compile inline task text with the real front end."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TASKS = sorted((ROOT / "tasks").glob("*.sk"))


@pytest.fixture
def tasks_dir() -> Path:
    return ROOT / "tasks"


@pytest.fixture
def clean_trees() -> Iterator[None]:
    """An empty py_trees blackboard and only the installed skill implementations, before and
    after the test (tests register scripted skills)."""
    import py_trees

    from skilang import registry

    py_trees.blackboard.Blackboard.clear()
    yield
    for name in list(registry.registered()):
        registry.unregister(name)
    registry.refresh()
    py_trees.blackboard.Blackboard.clear()
