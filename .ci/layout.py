"""The installed layout, read from pyproject.toml: which folder each `skilang...` package comes
from (setuptools' `packages` and `package-dir`), for the tools that cannot read that mapping
themselves (mypy reads module names from folder names).

    python .ci/layout.py tree DIR    # DIR/skilang/...: one link per package folder
    python .ci/layout.py files       # every Python file the installed package holds

The tree links whole folders, so a file added to a package is checked without a change here;
the same two tables that tell setuptools what to install tell mypy what to check.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def package_folders() -> dict[str, Path]:
    """Installed package name -> its source folder, exactly as setuptools maps it: a package
    under a mapped parent lives in that parent's folder (`skilang.runtime.control` in
    runtime/control)."""
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    mapped: dict[str, str] = tool.get("package-dir", {})
    folders = {}
    for package in tool["packages"]:
        parts = package.split(".")
        for cut in range(len(parts), 0, -1):
            prefix = ".".join(parts[:cut])
            if prefix in mapped:
                folders[package] = ROOT / mapped[prefix] / Path(*parts[cut:])
                break
        else:
            folders[package] = ROOT / Path(*parts)
    return folders


def files() -> dict[str, Path]:
    """Every module of the installed package: dotted name -> source file."""
    out = {}
    for package, folder in package_folders().items():
        for path in sorted(folder.glob("*.py")):
            stem = "" if path.stem == "__init__" else f".{path.stem}"
            out[f"{package}{stem}"] = path
    return out


def tree(target: Path) -> None:
    """Links under `target` giving the installed layout: each top-level mapped package as one
    link to its folder, the rest of the `skilang` package linked entry by entry."""
    folders = package_folders()
    top = {p: f for p, f in folders.items() if p.count(".") == 1 and f.parent != folders["skilang"]}
    base = target / "skilang"
    base.mkdir(parents=True)
    for entry in sorted(folders["skilang"].iterdir()):
        if entry.name not in {p.split(".")[1] for p in top}:
            (base / entry.name).symlink_to(entry)
    for package, folder in top.items():
        (base / package.split(".")[1]).symlink_to(folder)


def main() -> int:
    if sys.argv[1:2] == ["tree"] and len(sys.argv) == 3:
        tree(Path(sys.argv[2]))
    elif sys.argv[1:] == ["files"]:
        print("\n".join(str(p.relative_to(ROOT)) for p in files().values()))
    else:
        print(__doc__, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
