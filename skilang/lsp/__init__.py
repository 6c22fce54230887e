"""`skilang lsp`: a language server (pygls 2, stdio) for task files.

Features: the compiler's diagnostics on open and change (the same codes and ranges as `skilang
check`), also those of the modules a document `use`s (published for the module's file, and
summed up on the `use` line that imports it), hover (a skill's signature, pre/postconditions
and parameters with ranges and units; an object's type and properties; a type's parent and
properties; a predicate's signature), completion (keywords, types, predicates, skills,
objects, reward terms, optimisers, units: by the enclosing block, units after a number), go to
definition across `use` imports, and document symbols.

Positions: the compiler counts columns in code points; the client counts them in the position
encoding negotiated at `initialize` (UTF-16 unless the client offers another): every column is
converted both ways at the protocol boundary (`to_client_column`, `from_client_column`).

Robustness: the server reads the stdio stream itself (`Framer`): a message whose JSON is bad
gets a Parse error (-32700), one that is no JSON-RPC message an Invalid request (-32600),
bad parameters Invalid params (-32602), a request before `initialize` -32002, and a wrong
`Content-Length` costs that message only: the stream is resynchronised at the next header.

Checks run off the event loop (`Checker`): at once after a change when the document's last
check was quick, else debounced; one at a time per document on a few worker threads, and a
check whose text has been replaced is cancelled, so hover, completion and the other documents
answer while a large document is checked. Diagnostics carry the version they were computed for.

Modules, one concern each: `positions` (URIs, lines, column encodings), `documents` (a checked
text and its symbols), `features` (hover, completion, symbols), `publish` (diagnostics per
file), `framing` (the stdio stream), `checker` (checks off the event loop), `server` (the
handlers).
"""

from skilang.lsp.checker import Checker
from skilang.lsp.documents import Document, analyse
from skilang.lsp.features import completions, hover_text
from skilang.lsp.framing import MAX_BODY, MAX_DEPTH, FrameError, Framer
from skilang.lsp.publish import publications
from skilang.lsp.server import SkilangServer, build_server, main

__all__ = [
    "MAX_BODY",
    "MAX_DEPTH",
    "Checker",
    "Document",
    "FrameError",
    "Framer",
    "SkilangServer",
    "analyse",
    "build_server",
    "completions",
    "hover_text",
    "main",
    "publications",
]
