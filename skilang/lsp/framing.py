"""The stdio stream: `Content-Length` framing read by the server itself, so that a bad message
costs that message only (Parse error, Invalid request) and the stream resynchronises."""

from __future__ import annotations

import asyncio
import re
from dataclasses import dataclass
from typing import BinaryIO

from lsprotocol import types as lsp

from skilang.jsonio import MAX_DEPTH as JSON_MAX_DEPTH

PARSE_ERROR = lsp.ErrorCodes.ParseError.value
INVALID_REQUEST = lsp.ErrorCodes.InvalidRequest.value
INVALID_PARAMS = lsp.ErrorCodes.InvalidParams.value
METHOD_NOT_FOUND = lsp.ErrorCodes.MethodNotFound.value
SERVER_NOT_INITIALIZED = lsp.ErrorCodes.ServerNotInitialized.value

#: The largest message body accepted (bytes): a document of 100k objects is ~5 MB of JSON.
MAX_BODY = 64 * 1024 * 1024
#: The deepest nesting of arrays and objects in a message (LSP's own nest about 8 levels):
#: Python's decoder recurses per level, and a 6 KB `[[[...]]]` would otherwise end the server.
MAX_DEPTH = JSON_MAX_DEPTH
#: A header block longer than this is no header (bytes).
_MAX_HEADER = 8 * 1024
#: Longer header lines are not looked for inside a body whose length is wrong (bytes).
_LONGEST_HEADER_LINE = 128
#: A header line. None can occur in valid JSON: the header name would have to be inside a
#: string, and the raw line break that ends it cannot be (the value allows no quote).
_HEADER = re.compile(
    rb'Content-(?:Length[ \t]*:[ \t]*[0-9]+|Type[ \t]*:[^\r\n"]*)[ \t]*\r\n', re.IGNORECASE
)
_LENGTH = re.compile(rb"Content-Length[ \t]*:[ \t]*([0-9]{1,12})[ \t]*", re.IGNORECASE)
_OTHER_HEADER = re.compile(rb"[A-Za-z][A-Za-z0-9-]*[ \t]*:[^\r\n]*")


@dataclass
class FrameError:
    """Bytes of the stream that are no well-framed message, and why."""

    message: str


class Framer:
    """Cuts the client's byte stream into message bodies (`Content-Length` framing).

    Bytes that are no header, a header block without a valid length, or a length that
    disagrees with the stream (the bytes it claims hold the next message's header) yield a
    `FrameError` for those bytes only; framing resumes at the next header."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def feed(self, data: bytes) -> list[bytes | FrameError]:
        self.buf += data
        out: list[bytes | FrameError] = []
        while (item := self._next()) is not None:
            out.append(item)
        return out

    def _next(self) -> bytes | FrameError | None:
        buf = self.buf
        blank = len(buf) - len(buf.lstrip())
        if blank:
            del buf[:blank]  # whitespace between messages is harmless
        if not buf:
            return None
        if _HEADER.match(buf) is None:
            found = _HEADER.search(buf)
            if found is not None:
                del buf[: found.start()]
                return FrameError("bytes outside any message")
            if b"\n" not in buf and len(buf) < 256:
                return None  # maybe the first bytes of a header: wait for the rest
            keep = buf.rfind(b"\n") + 1  # what follows the last line end may start one
            del buf[: keep if keep and len(buf) - keep < 256 else len(buf)]
            return FrameError("bytes outside any message")
        end = buf.find(b"\r\n\r\n")
        if end < 0:
            if len(buf) > _MAX_HEADER:
                del buf[:1]  # the next search resumes after this header's start
                return FrameError("a header block without an end")
            return None
        length: int | None = None
        for line in bytes(buf[:end]).split(b"\r\n"):
            m = _LENGTH.fullmatch(line)
            if m:
                length = int(m.group(1))
            elif not _OTHER_HEADER.fullmatch(line):
                length = None
                break
        body_start = end + 4
        if length is None:
            del buf[:body_start]
            return FrameError("a header without a valid Content-Length")
        if length > MAX_BODY:
            del buf[:body_start]
            return FrameError(f"Content-Length {length} exceeds the limit of {MAX_BODY} bytes")
        # a header line that starts inside the declared body: it belongs to the next message
        nxt = _HEADER.search(buf, body_start, body_start + length + _LONGEST_HEADER_LINE)
        if nxt is not None and nxt.start() < body_start + length:
            del buf[: nxt.start()]
            return FrameError(
                f"Content-Length {length} does not match the message (the next header follows "
                f"after {nxt.start() - body_start} bytes)"
            )
        if len(buf) < body_start + length:
            return None
        body = bytes(buf[body_start : body_start + length])
        del buf[: body_start + length]
        return body


def pump_stdin(
    stdin: BinaryIO, loop: asyncio.AbstractEventLoop, chunks: asyncio.Queue[bytes]
) -> None:
    """Reads stdin on a daemon thread (so that the process can exit while it blocks)."""
    read = getattr(stdin, "read1", stdin.read)
    while True:
        try:
            data = read(65536)
        except (OSError, ValueError):
            data = b""
        loop.call_soon_threadsafe(chunks.put_nowait, data)
        if not data:
            return
