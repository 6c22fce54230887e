"""The lock file: every package a `.[dev]` install brings, pinned (requirements.lock).

    python .ci/lock.py --update     # resolve afresh and rewrite requirements.lock
    python .ci/lock.py --drift      # report what a fresh resolve would change; always exits 0
    python .ci/lock.py --check      # exit 1 when the lock misses a dependency or breaks a bound

The README's install and CI install with `pip install -c requirements.lock -e '.[dev]'`, so a
fresh machine gets the versions that made the project's records, not whatever the registry
serves that day (MuJoCo 4.1.0 once broke the gripper through a removed attribute).

A fresh resolve is pip's own (`pip install --dry-run --ignore-installed --report`): no resolver
of ours, no extra tool. The lock is resolved for this machine's platform (Linux x86_64, the
Python that runs this script); on another platform pip ignores pins it does not need.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LOCK = ROOT / "requirements.lock"
PROJECT = "skilang"
HEADER = """\
# The pinned install of skilang with its `dev` extra: pip install -c requirements.lock -e '.[dev]'
# Written by `python .ci/lock.py --update` (a fresh resolve by pip, {python} on {platform});
# `python .ci/lock.py --drift` shows what a fresh resolve would change. Do not edit by hand.
"""


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def resolve() -> dict[str, str]:
    """What pip would install today for `.[dev]` on an empty environment: name -> version."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "install",
                "--quiet",
                "--dry-run",
                "--ignore-installed",
                "--report",
                str(report),
                f"{ROOT}[dev]",
            ],
            check=True,
            # pip's notes on this machine's index settings are noise here; shown on failure
            capture_output=True,
            text=True,
        )
        data = json.loads(report.read_text())
    pins = {
        _canonical(item["metadata"]["name"]): item["metadata"]["version"]
        for item in data["install"]
    }
    pins.pop(PROJECT, None)
    return dict(sorted(pins.items()))


def read_lock(path: Path = LOCK) -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            pins[_canonical(name)] = version.strip()
    return pins


def write_lock(pins: dict[str, str], path: Path = LOCK) -> None:
    import platform

    header = HEADER.format(
        python=f"Python {platform.python_version()}",
        platform=f"{platform.system()} {platform.machine()}",
    )
    body = "".join(f"{name}=={version}\n" for name, version in pins.items())
    tmp = path.with_suffix(".lock.tmp")
    tmp.write_text(header + body)
    tmp.replace(path)


def drift(locked: dict[str, str], fresh: dict[str, str]) -> list[str]:
    """One line per package a fresh resolve would add, remove or move."""
    lines = []
    for name in sorted(locked.keys() | fresh.keys()):
        old, new = locked.get(name), fresh.get(name)
        if old == new:
            continue
        if old is None:
            lines.append(f"+ {name}=={new}")
        elif new is None:
            lines.append(f"- {name}=={old}")
        else:
            lines.append(f"~ {name} {old} -> {new}")
    return lines


def direct_requirements() -> list[str]:
    """pyproject's dependencies and the `dev` extra, as written there."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [*project["dependencies"], *project["optional-dependencies"]["dev"]]


def check(locked: dict[str, str]) -> list[str]:
    """Problems with the lock itself: a direct dependency it misses or pins outside its bounds,
    or a direct dependency without an upper bound."""
    from packaging.requirements import Requirement

    problems = []
    for text in direct_requirements():
        req = Requirement(text)
        name = _canonical(req.name)
        pinned = locked.get(name)
        if pinned is None:
            problems.append(f"{req.name}: not in requirements.lock")
        elif not req.specifier.contains(pinned, prereleases=True):
            problems.append(f"{req.name}: locked {pinned} is outside {req.specifier}")
        if not any(spec.operator in ("<", "<=", "==", "~=") for spec in req.specifier):
            problems.append(f"{req.name}: no upper bound in pyproject.toml")
    return problems


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--update", action="store_true", help="resolve afresh, rewrite the lock")
    mode.add_argument("--drift", action="store_true", help="report what a fresh resolve changes")
    mode.add_argument("--check", action="store_true", help="the lock covers pyproject's bounds")
    args = ap.parse_args()
    if args.update:
        try:
            pins = resolve()
        except subprocess.CalledProcessError as exc:
            print(f"error: the resolve failed:\n{exc.stderr}", file=sys.stderr)
            return 1
        write_lock(pins)
        print(f"requirements.lock: {len(pins)} packages")
        return 0
    locked = read_lock()
    if args.check:
        problems = check(locked)
        for line in problems:
            print(f"error: {line}", file=sys.stderr)
        return 1 if problems else 0
    try:
        lines = drift(locked, resolve())
    except subprocess.CalledProcessError as exc:
        # A report, never a gate: an unreachable registry must not fail CI.
        print(f"lock drift: a fresh resolve failed; nothing to report\n{exc.stderr[-2000:]}")
        return 0
    if lines:
        print(f"lock drift: a fresh resolve today would change {len(lines)} package(s):")
        print("\n".join(f"  {line}" for line in lines))
    else:
        print("lock drift: none (a fresh resolve gives requirements.lock)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
