"""The console's one door to the file system: names relative to the served folder.

Every path a request names goes through `Root.resolve`: relative, without `..`, NUL or
backslash tricks, and still inside the folder once symlinks are followed (a link that points
out of it is refused like `../`). The console never opens a path it did not get from here.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path, PurePosixPath

#: Folders never searched for tasks or runs (tools' trees, virtual environments).
SKIPPED = frozenset({".git", ".venv", "venv", "node_modules", "__pycache__", ".mypy_cache"})
#: The most directory levels and entries a listing walks (a huge tree stays responsive).
MAX_DEPTH = 6
MAX_ENTRIES = 20_000
MAX_NAME = 1024


class PathRefused(ValueError):
    """A request named a path outside the served folder or one that cannot be a name there."""


class Root:
    """The served folder `path` (resolved once; every answer is relative to it)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path).resolve(strict=True)
        if not self.path.is_dir():
            raise NotADirectoryError(f"{path}: not a folder")

    def resolve(self, name: str, *, must_exist: bool = True) -> Path:
        """The file or folder `name` (POSIX separators, relative to the root). Raises
        PathRefused for an absolute name, `..`, a NUL byte, an over-long name, or a name whose
        real location (symlinks followed) is outside the root; FileNotFoundError when
        `must_exist` and it is not there."""
        if not isinstance(name, str) or not name or len(name) > MAX_NAME:
            raise PathRefused("a path relative to the served folder is needed")
        if "\0" in name or "\\" in name:
            raise PathRefused("the path holds a character a name cannot have here")
        pure = PurePosixPath(name)
        if pure.is_absolute() or name.startswith("~"):
            raise PathRefused("absolute paths are refused: name a path inside the served folder")
        if any(part == ".." for part in pure.parts):
            raise PathRefused("'..' is refused: name a path inside the served folder")
        target = self.path.joinpath(*pure.parts)
        real = Path(os.path.realpath(target))
        if real != self.path and not real.is_relative_to(self.path):
            raise PathRefused("the path leads out of the served folder (a symbolic link?)")
        if must_exist and not real.exists():
            raise FileNotFoundError(name)
        return real

    def name_of(self, path: Path) -> str:
        """`path` (inside the root) as the name requests use."""
        return Path(os.path.realpath(path)).relative_to(self.path).as_posix()

    def inside(self, path: Path) -> bool:
        """Whether `path`'s real location (symbolic links followed) exists inside the root."""
        real = Path(os.path.realpath(path))
        return (real == self.path or real.is_relative_to(self.path)) and real.exists()

    def walk(self) -> Iterator[tuple[Path, list[str], list[str]]]:
        """os.walk over the root that stays inside it: no symlinked folders, no skipped or
        hidden folders, no files that are symbolic links leading out of it (or nowhere: a
        listing must neither name nor open their targets), at most MAX_DEPTH levels and
        MAX_ENTRIES entries."""
        seen = 0
        base = len(self.path.parts)
        for folder, dirs, files in os.walk(self.path, followlinks=False):
            here = Path(folder)
            depth = len(here.parts) - base
            dirs[:] = sorted(
                d for d in dirs if d not in SKIPPED and not d.startswith(".") and depth < MAX_DEPTH
            )
            seen += len(dirs) + len(files)
            kept = [f for f in files if not (here / f).is_symlink() or self.inside(here / f)]
            yield here, dirs, sorted(kept)
            if seen > MAX_ENTRIES:
                return
