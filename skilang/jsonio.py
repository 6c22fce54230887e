"""JSON from outside, read with bounds: every JSON document skilang reads (run directories,
policy files, validations, the language server's messages, the HyperMapper child's lines) goes
through `loads_bounded` or `read_json_bounded`.

Python's decoder recurses once per level of nesting: a 6 KB `[[[...]]]` raises RecursionError
(no ValueError, so no caller's `except` sees it) and, on a thread with little stack left, can
abort the interpreter. So the depth is measured first, without recursion and at the speed of
the C string functions (strings removed with one regular expression, then the brackets that are
left counted in chunks), and a document deeper than `max_depth` is refused before the decoder
sees it. The size is checked before anything is decoded. Every refusal is a `JSONInputError`
(a ValueError) whose message starts with `what`, the file (or message) read, and says what is
wrong in one line: `runs/x/run.json:2:13: Expecting property name ...`, `runs/x/summary.json:
nested deeper than 64 levels`, `... larger than 1 MiB`, `... not UTF-8 text`, `... a number
of more than 4300 digits`, `... a string with a lone surrogate (\\ud800)`.

Light: the standard library only (the compiler and the language server import it).
"""

from __future__ import annotations

import itertools
import json
import operator
import os
import re
import stat
from typing import Any

__all__ = [
    "MAX_DEPTH",
    "JSONInputError",
    "depth_exceeds",
    "kind_of",
    "loads_bounded",
    "read_bounded",
    "read_json_bounded",
]

#: The default nesting limit: skilang's own documents nest 2 to 6 levels, LSP messages 8 or so.
MAX_DEPTH = 64

# A JSON string (escapes included), or an unterminated one up to the end (whose brackets are
# text: the decoder reports the string, not a depth); in a valid document every `"` belongs
# to one, so removing the matches leaves exactly the structure. Unrolled (`[^"\\]*` runs
# between escapes): linear.
_STRING = re.compile(rb'"[^"\\]*(?:\\(?:.|\Z)[^"\\]*)*(?:"|\Z)', re.DOTALL)
# Every byte but the four brackets, deleted by bytes.translate (C speed).
_NOT_BRACKET = bytes(b for b in range(256) if b not in b"[]{}")
# Opening brackets become 2, closing ones 0: after k brackets, the sum minus k is the depth.
_STEPS = bytes.maketrans(b"[{]}", b"\x02\x02\x00\x00")
_CHUNK = 1 << 16
# A high-surrogate escape: only then can a decoded string hold a lone surrogate.
_SURROGATE_ESCAPE = re.compile(rb"\\u[dD][89a-fA-F]")


class JSONInputError(ValueError):
    """A JSON document refused: too large, too deeply nested, not UTF-8, not JSON. The message
    starts with the `what` the reader was given (the file) and is one line."""


def depth_exceeds(data: bytes, max_depth: int) -> bool:
    """Whether the arrays and objects of the JSON text `data` nest deeper than `max_depth`
    (exact for valid JSON; for invalid JSON, exact up to the first error, which the decoder
    stops at). No recursion; stops at the first chunk that goes too deep."""
    brackets = _STRING.sub(b"", data).translate(None, _NOT_BRACKET).translate(_STEPS)
    depth = 0
    for start in range(0, len(brackets), _CHUNK):
        chunk = brackets[start : start + _CHUNK]
        # the depth after each bracket of the chunk: depth + (sum of steps so far) - count
        peak = depth + max(map(operator.sub, itertools.accumulate(chunk), itertools.count(1)))
        if peak > max_depth:
            return True
        depth += sum(chunk) - len(chunk)
    return False


def _size(n: int) -> str:
    if n >= 1 << 20 and n % (1 << 20) == 0:
        return f"{n >> 20} MiB"
    if n >= 1 << 10 and n % (1 << 10) == 0:
        return f"{n >> 10} KiB"
    return f"{n} bytes"


def loads_bounded(
    data: bytes | bytearray | str,
    *,
    max_depth: int = MAX_DEPTH,
    max_bytes: int,
    what: str,
) -> Any:
    """The JSON document in `data` (bytes: UTF-8; a str is taken as decoded), after checking
    that it is at most `max_bytes` long (UTF-8 bytes) and nests at most `max_depth` levels.

    Raises JSONInputError, with a message starting `what` (`what:LINE:COL: reason` for a syntax
    error), for a document that is too large, too deep, not UTF-8, not JSON, with an integer
    of more digits than Python converts, or with a string holding a lone surrogate (which no
    UTF-8 output could print)."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    if len(raw) > max_bytes:
        raise JSONInputError(f"{what}: larger than {_size(max_bytes)} ({len(raw)} bytes)")
    if isinstance(data, str):
        text = data
    else:
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise JSONInputError(
                f"{what}: not UTF-8 text ({exc.reason} at byte {exc.start})"
            ) from None
    if depth_exceeds(raw, max_depth):
        raise JSONInputError(f"{what}: nested deeper than {max_depth} levels")
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise JSONInputError(f"{what}:{exc.lineno}:{exc.colno}: {exc.msg}") from None
    except RecursionError:  # only on a stack already deep: the scan bounded the depth
        raise JSONInputError(f"{what}: nested too deeply to decode here") from None
    except ValueError as exc:  # int(): more digits than sys.get_int_max_str_digits()
        reason = str(exc).split(":")[0].split(";")[0].lower()
        raise JSONInputError(f"{what}: a number too long to read ({reason})") from None
    if _SURROGATE_ESCAPE.search(raw):
        try:
            json.dumps(document, ensure_ascii=False).encode("utf-8")
        except UnicodeEncodeError as exc:
            bad = exc.object[exc.start : exc.end].encode("unicode_escape").decode("ascii")
            raise JSONInputError(f"{what}: a string with a lone surrogate ({bad})") from None
    return document


def read_json_bounded(
    path: str | os.PathLike[str],
    *,
    max_depth: int = MAX_DEPTH,
    max_bytes: int,
    what: str | None = None,
) -> Any:
    """The JSON document in the regular file `path` (`read_bounded`, then `loads_bounded`;
    `what` defaults to the path). Raises JSONInputError naming the file for one that is
    missing, not a regular file, unreadable, too large or not a valid document."""
    where = what if what is not None else str(path)
    data = read_bounded(path, max_bytes=max_bytes, what=where)
    return loads_bounded(data, max_depth=max_depth, max_bytes=max_bytes, what=where)


def read_bounded(path: str | os.PathLike[str], *, max_bytes: int, what: str | None = None) -> bytes:
    """The bytes of the regular file `path`, at most `max_bytes` of them. A FIFO, device or
    directory is refused without a read that could block (opened O_NONBLOCK, then fstat).

    Raises JSONInputError naming the file (`what`, else the path) for one that is missing,
    not a regular file, unreadable or larger."""
    where = what if what is not None else str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise JSONInputError(f"{where}: no such file") from None
    except OSError as exc:
        raise JSONInputError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    except ValueError:  # a NUL in the path
        raise JSONInputError(f"{where}: not a file name") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise JSONInputError(f"{where}: not a regular file ({kind_of(mode)})")
        with os.fdopen(os.dup(fd), "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise JSONInputError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    if len(data) > max_bytes:  # what was read stops one byte past the limit
        raise JSONInputError(f"{where}: larger than {_size(max_bytes)}")
    return data


def kind_of(mode: int) -> str:
    """What a file of `st_mode` `mode` is, in words (`a FIFO`, `a directory`, ...)."""
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISREG, "a regular file"),
    ):
        if test(mode):
            return name
    return "not a regular file"
