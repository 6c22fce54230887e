"""Find or build the BehaviorTree.CPP conformance harness (`btcpp_harness`).

Used by tests/test_btcpp.py and by `.ci/btcpp.sh` (`python3 tests/btcpp/build.py`); standard
library only. BehaviorTree.CPP comes from, in this order:

1. an install the user points to: `SKILANG_BTCPP_PREFIX=DIR` (a prefix holding
   `behaviortree_cppConfig.cmake`), else an entry of `CMAKE_PREFIX_PATH` that holds one;
2. the vendored source release, `SKILANG_BTCPP_ARCHIVE` or else
   `<clone>/../shared/vendor/BehaviorTree.CPP-4.10.0.tar.gz` (its SHA-256 is checked against
   the `SHA256SUMS` beside it), built static together with the harness.

Everything built lives under `${XDG_CACHE_HOME:-~/.cache}/skilang-ci/btcpp/`, outside the
clone, keyed by the source (archive checksum or install prefix) and the harness folder, so a
second run only re-links what changed (ninja). A file lock serialises concurrent builders.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import tarfile
import time
from dataclasses import dataclass
from pathlib import Path

VERSION = "4.10.0"
ARCHIVE_NAME = f"BehaviorTree.CPP-{VERSION}.tar.gz"
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
_CONFIG = "behaviortree_cppConfig.cmake"
#: Where an install keeps its CMake package: lib/cmake (plain CMake), share (ROS 2 / ament).
_CONFIG_GLOBS = (
    f"lib*/cmake/behaviortree_cpp/{_CONFIG}",
    f"share/behaviortree_cpp/cmake/{_CONFIG}",
)


class Unavailable(RuntimeError):
    """No BehaviorTree.CPP (install or source) or no toolchain: the reason, for a skip."""


class BuildFailed(RuntimeError):
    """CMake or the compiler failed: the command and the end of its output."""


@dataclass(frozen=True)
class Harness:
    """The built harness: its executable, where BT.CPP came from, and the build's wall time
    in seconds (0 when everything was up to date)."""

    executable: Path
    source: str
    build_seconds: float


def cache_dir() -> Path:
    """`${XDG_CACHE_HOME:-~/.cache}/skilang-ci/btcpp`."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "skilang-ci" / "btcpp"


def find_install() -> Path | None:
    """The prefix of an installed BehaviorTree.CPP the user points to, or None.

    Raises Unavailable when `SKILANG_BTCPP_PREFIX` is set but holds no CMake package (a
    mistyped prefix should not silently fall back to the archive)."""
    prefix = os.environ.get("SKILANG_BTCPP_PREFIX")
    if prefix:
        if _has_config(Path(prefix)):
            return Path(prefix).resolve()
        raise Unavailable(f"SKILANG_BTCPP_PREFIX={prefix} holds no {_CONFIG}")
    for entry in os.environ.get("CMAKE_PREFIX_PATH", "").split(os.pathsep):
        if entry and _has_config(Path(entry)):
            return Path(entry).resolve()
    return None


def _has_config(prefix: Path) -> bool:
    return any(any(prefix.glob(pattern)) for pattern in _CONFIG_GLOBS)


def find_archive() -> Path | None:
    """The BehaviorTree.CPP source archive (`SKILANG_BTCPP_ARCHIVE` or the vendored one)."""
    named = os.environ.get("SKILANG_BTCPP_ARCHIVE")
    candidate = Path(named) if named else ROOT.parent / "shared" / "vendor" / ARCHIVE_NAME
    return candidate.resolve() if candidate.is_file() else None


def _tools_missing() -> list[str]:
    return [tool for tool in ("cmake", "ninja", "c++") if shutil.which(tool) is None]


def availability() -> str | None:
    """Why the harness cannot be built here (None: it can), without building anything."""
    try:
        install = find_install()
    except Unavailable as exc:
        return str(exc)
    if install is None and find_archive() is None:
        return (
            "no BehaviorTree.CPP: set SKILANG_BTCPP_PREFIX (or CMAKE_PREFIX_PATH) to an install, "
            f"or provide the source archive (SKILANG_BTCPP_ARCHIVE, or ../shared/vendor/"
            f"{ARCHIVE_NAME} beside the clone)"
        )
    missing = _tools_missing()
    if missing:
        return f"{', '.join(missing)} not found (apt-get install cmake ninja-build g++)"
    return None


def build(verbose: bool = False) -> Harness:
    """Builds the harness (and BT.CPP from the archive where no install is given) or reuses
    the cached build. Raises Unavailable (see `availability`) or BuildFailed."""
    why = availability()
    if why is not None:
        raise Unavailable(why)
    cache = cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    with (cache / "build.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return _build_locked(cache, verbose)


def _build_locked(cache: Path, verbose: bool) -> Harness:
    install = find_install()
    options: list[str]
    if install is not None:
        source = f"install {install}"
        key = "install-" + _digest(str(install))
        options = [f"-DCMAKE_PREFIX_PATH={install}"]
    else:
        archive = find_archive()
        assert archive is not None  # availability() said one of the two is there
        checksum = _sha256(archive)
        _verify(archive, checksum)
        tree = _extract(archive, cache / f"src-{VERSION}-{checksum[:12]}")
        source = f"source {archive.name} (sha256 {checksum[:12]})"
        key = f"src-{VERSION}-{checksum[:12]}"
        options = [f"-DSKILANG_BTCPP_SOURCE={tree}"]
    # One build folder per source and per harness folder: CMake refuses a build folder
    # configured for another source folder (two clones sharing the cache).
    build_dir = cache / f"build-{key}-{_digest(str(HERE))}"
    started = time.monotonic()
    if not (build_dir / "build.ninja").is_file():
        _run(
            [
                "cmake",
                "-S",
                str(HERE),
                "-B",
                str(build_dir),
                "-G",
                "Ninja",
                "-DCMAKE_BUILD_TYPE=Release",
                *options,
            ],
            verbose,
        )
    ninja = _run(["ninja", "-C", str(build_dir), "btcpp_harness"], verbose)
    worked = "no work to do" not in ninja
    seconds = time.monotonic() - started if worked else 0.0
    return Harness(build_dir / "btcpp_harness", source, round(seconds, 1))


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _verify(archive: Path, checksum: str) -> None:
    sums = archive.parent / "SHA256SUMS"
    if not sums.is_file():
        return
    for line in sums.read_text().splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].lstrip("*") == archive.name and parts[0] != checksum:
            raise BuildFailed(f"{archive}: SHA-256 {checksum} does not match {sums}")


def _extract(archive: Path, target: Path) -> Path:
    """The archive's single top folder, extracted once under `target` (atomically: a half
    extracted tree from an interrupted run is never used)."""
    done = target / ".extracted"
    if not done.is_file():
        partial = target.with_name(target.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        shutil.rmtree(target, ignore_errors=True)
        partial.mkdir(parents=True)
        with tarfile.open(archive) as tar:
            # Extraction filters came with Python 3.11.4; Debian 12 ships 3.11.2.
            if hasattr(tarfile, "data_filter"):
                tar.extractall(partial, filter="data")
            else:
                tar.extractall(partial)  # the archive is the vendored one or the user's own
        partial.rename(target)
        done.write_text(archive.name + "\n")
    tops = [p for p in target.iterdir() if p.is_dir()]
    if len(tops) != 1:
        raise BuildFailed(f"{archive}: expected one top folder, found {len(tops)}")
    return tops[0]


def _run(command: list[str], verbose: bool) -> str:
    if verbose:
        print("+", " ".join(command), file=sys.stderr, flush=True)
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    output = done.stdout + done.stderr
    if verbose:
        print(output, file=sys.stderr, end="", flush=True)
    if done.returncode != 0:
        raise BuildFailed(f"{' '.join(command)} failed ({done.returncode}):\n{output[-4000:]}")
    return output


def main() -> int:
    """`python3 tests/btcpp/build.py [-v] [--optional]`: build (or find) the harness and print
    its path. `--optional`: where BT.CPP or the tools are missing, say so and exit 0 (the
    tests then skip with the same reason)."""
    verbose = "-v" in sys.argv[1:]
    try:
        harness = build(verbose)
    except Unavailable as exc:
        if "--optional" in sys.argv[1:]:
            print(f"BehaviorTree.CPP harness not built (its tests will skip): {exc}")
            return 0
        print(f"error: BehaviorTree.CPP harness not built: {exc}", file=sys.stderr)
        return 1
    except BuildFailed as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"{harness.executable} ({harness.source}; built in {harness.build_seconds} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
