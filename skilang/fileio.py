"""Writing output files safely: all at once or not at all, never into a FIFO, every error
naming its file.

- `check_output(path)` refuses, before any work is done, an output that exists and is no
  regular file (a FIFO would block the writer until someone reads it; a device or a directory
  is no place for a document) or whose folder does not exist.
- `atomic_write(path, data)` writes `data` to a new, uniquely named temporary file in the same
  folder and renames it over `path`: a reader, or a process killed or out of disk space in
  mid-write, sees the old content or the new, never a part; on a failure the temporary file is
  removed and `path` left as it was. `atomic_write_many` does so for several files: every one
  is written before the first is renamed, so a full disk leaves none of them changed.
- Their errors are OSErrors whose `filename` is the output (what `error_text` prints:
  `runs/x/validation-known.json: No space left on device`).

A symbolic link as an output is followed: the file it points to is replaced, the link stays;
a replaced file keeps its permissions.

Light: the standard library only (the compiler imports it).
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
from collections.abc import Mapping
from pathlib import Path

from skilang.jsonio import kind_of

__all__ = [
    "NotRegularFileError",
    "atomic_write",
    "atomic_write_many",
    "check_output",
    "error_text",
    "temporary_name",
    "write_all",
]


class NotRegularFileError(OSError):
    """An output path that exists and is not a regular file (a FIFO, a device, a directory)."""


def error_text(exc: OSError) -> str:
    """`FILE: reason` for an OSError that names its file, else its reason."""
    reason = exc.strerror or str(exc)
    if exc.filename is not None:
        return f"{os.fsdecode(exc.filename)}: {reason}"
    return reason


def _named(exc: OSError, path: Path) -> OSError:
    """`exc` again, naming the output `path` (not the temporary file it happened on)."""
    if exc.errno is None:
        return OSError(errno.EIO, exc.strerror or str(exc), str(path))
    return type(exc)(exc.errno, exc.strerror or os.strerror(exc.errno), str(path))


def check_output(path: str | os.PathLike[str]) -> Path:
    """The file an output at `path` is written to (`path`, or where its link points), after
    checking that it is a regular file or does not exist yet and that its folder exists.

    Raises NotRegularFileError for a FIFO, device, socket or directory, FileNotFoundError for a
    missing folder, and OSError (a name too long, a loop of links): each with `filename`."""
    shown = os.fspath(path)
    if not shown or "\0" in str(shown):
        raise OSError(errno.EINVAL, "not a file name", str(shown))
    target = Path(os.path.realpath(path))
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise _named(exc, Path(shown)) from None
    if mode is not None and not stat.S_ISREG(mode):
        raise NotRegularFileError(errno.EINVAL, f"not a regular file ({kind_of(mode)})", str(shown))
    if not target.parent.is_dir():
        raise FileNotFoundError(
            errno.ENOENT, f"its folder {Path(shown).parent} does not exist", str(shown)
        )
    return target


def temporary_name(target: Path) -> Path:
    """A fresh, empty file beside `target` for its new content, with `target`'s suffix last
    (`.video.<random>.mp4`), for a writer that picks its format by the name (ffmpeg). Created
    exclusively, so two writers of the same output never share one. Raises OSError naming
    `target`."""
    tmp, fd = _tmp_for(target, keep_suffix=True)
    os.close(fd)
    return tmp


def _tmp_for(target: Path, keep_suffix: bool = False) -> tuple[Path, int]:
    """A temporary file beside `target`, created exclusively and opened for writing: (its
    path, the descriptor). `.NAME.<random>.tmp`, or `.STEM.<random>SUFFIX` (`keep_suffix`).
    It gets the permissions of the `target` it replaces (a file kept private stays so)."""
    import secrets

    try:
        mode: int | None = stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        mode = None

    for _ in range(100):
        token = secrets.token_hex(4)
        if keep_suffix and target.suffix:
            tmp = target.with_name(f".{target.stem}.{token}{target.suffix}")
        else:
            tmp = target.with_name(f".{target.name}.{token}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
        except FileExistsError:
            continue
        except OSError as exc:
            raise _named(exc, target) from None
        if mode is not None:
            with contextlib.suppress(OSError):  # another owner's mode may not be ours to set
                os.fchmod(fd, mode)
        return tmp, fd
    raise FileExistsError(errno.EEXIST, "no free temporary name beside it", str(target))


def write_all(fd: int, data: bytes) -> None:
    """`data` at fd's position; a short write (a filling disk) is continued until it fails."""
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        if n <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        view = view[n:]


def _fsync_directory(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike[str], data: bytes, *, durable: bool = False) -> None:
    """`path` replaced by `data` all at once (see the module's docstring); `durable` also
    fsyncs the file and its folder. Raises OSError naming `path` (NotRegularFileError for a
    FIFO or device there); `path` is then as it was."""
    atomic_write_many({path: data}, durable=durable)


def atomic_write_many(
    files: Mapping[str | os.PathLike[str], bytes], *, durable: bool = False
) -> list[Path]:
    """Every file of `files` (path: content) replaced at once: all are checked
    (`check_output`), then all written to temporary files, and only then renamed one after the
    other. A failure before the renames (a full disk) leaves every file as it was; the
    temporary files are removed. Returns the paths written, in the order given. Raises OSError
    naming the file it failed on."""
    targets = [(Path(p), check_output(p), bytes(data)) for p, data in files.items()]
    written: list[tuple[Path, Path, Path]] = []  # (as given, target, tmp)
    try:
        for given, target, data in targets:
            tmp, fd = _tmp_for(target)
            written.append((given, target, tmp))
            try:
                write_all(fd, data)
                if durable:
                    os.fsync(fd)
            except OSError as exc:
                raise _named(exc, given) from None
            finally:
                os.close(fd)
        for given, target, tmp in written:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise _named(exc, given) from None
    except BaseException:
        for _, _, tmp in written:
            with contextlib.suppress(OSError):
                tmp.unlink()
        raise
    if durable:
        for folder in dict.fromkeys(target.parent for _, target, _ in written):
            try:
                _fsync_directory(folder)
            except OSError as exc:
                raise _named(exc, folder) from None
    return [given for given, _, _ in written]
