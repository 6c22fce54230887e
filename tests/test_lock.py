"""The pinned install (issue 27): a lock file that the README's install and CI use, pinning
every direct dependency inside pyproject's bounds, and an upper bound on every dependency."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

from helpers import ROOT


def _lock_tool():
    spec = importlib.util.spec_from_file_location("skilang_ci_lock", ROOT / ".ci" / "lock.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_lock_pins_every_direct_dependency_within_its_bounds() -> None:
    tool = _lock_tool()
    locked = tool.read_lock()
    assert tool.check(locked) == []
    for name, version in locked.items():
        assert re.fullmatch(r"[a-z0-9-]+", name), name
        assert version and "*" not in version, name


def test_a_dependency_without_an_upper_bound_is_reported(monkeypatch) -> None:
    tool = _lock_tool()
    requirements = [*tool.direct_requirements(), "mujoco>=3.2"]
    monkeypatch.setattr(tool, "direct_requirements", lambda: requirements)
    problems = tool.check(tool.read_lock())
    assert "mujoco: no upper bound in pyproject.toml" in problems


def test_a_pin_outside_the_bounds_is_reported(tmp_path: Path) -> None:
    tool = _lock_tool()
    locked = tool.read_lock()
    locked["mujoco"] = "5.0.0"
    assert any("mujoco: locked 5.0.0 is outside" in p for p in tool.check(locked))


def test_drift_names_what_a_fresh_resolve_changes() -> None:
    tool = _lock_tool()
    lines = tool.drift({"a": "1.0", "b": "2.0"}, {"a": "1.1", "c": "3.0"})
    assert lines == ["~ a 1.0 -> 1.1", "- b==2.0", "+ c==3.0"]


def test_the_readme_install_and_ci_use_the_lock() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    first = next(line for line in readme.splitlines() if "pip install" in line)
    assert "-c requirements.lock" in first
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "pip install -q -c requirements.lock -e '.[dev]'" in ci
    assert ".ci/lock.py --drift" in ci
