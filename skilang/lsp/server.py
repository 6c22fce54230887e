"""The server: pygls's LanguageServer with the handlers, wired to the checker and the framer."""

from __future__ import annotations

import asyncio
import logging
import sys
import threading
from typing import BinaryIO

from lsprotocol import types as lsp
from pygls.exceptions import JsonRpcException, JsonRpcInvalidParams
from pygls.io_ import StdoutWriter
from pygls.lsp.server import LanguageServer

from skilang import ast
from skilang.jsonio import JSONInputError, loads_bounded
from skilang.lsp.checker import Checker
from skilang.lsp.documents import Document
from skilang.lsp.features import completions, document_symbols, hover_text, word_in_line
from skilang.lsp.framing import (
    INVALID_PARAMS,
    INVALID_REQUEST,
    MAX_BODY,
    MAX_DEPTH,
    METHOD_NOT_FOUND,
    PARSE_ERROR,
    SERVER_NOT_INITIALIZED,
    FrameError,
    Framer,
    pump_stdin,
)
from skilang.lsp.positions import (
    UTF16,
    from_client_column,
    path_to_uri,
    span_range,
    split_lines,
    uri_to_path,
)
from skilang.lsp.publish import publications

logger = logging.getLogger(__name__)


class SkilangServer(LanguageServer):
    """pygls' language server with its own stdio loop (`Framer`, JSON-RPC errors for bad
    messages) and checks on worker threads (`Checker`)."""

    def __init__(self, debounce_s: float = 0.2, workers: int = 2) -> None:
        super().__init__("skilang", "0.1")
        self.docs: dict[str, Document] = {}
        self.published: dict[str, set[str]] = {}  # open uri -> module uris it published for
        self.debounce_s = debounce_s
        self.workers = workers
        self.checker: Checker | None = None
        self._initialized = False
        self._live: dict[str, tuple[str, list[str]]] = {}

    def live_lines(self, uri: str) -> tuple[str, list[str]]:
        """The current text of an open document and its lines (split once per version)."""
        source = self.workspace.get_text_document(uri).source
        cached = self._live.get(uri)
        if cached is None or cached[0] is not source:
            cached = (source, split_lines(source))
            self._live[uri] = cached
        return cached

    @property
    def encoding(self) -> str:
        try:
            return str(self.workspace.position_encoding or UTF16)
        except RuntimeError:  # not initialised yet
            return UTF16

    # -- checks
    def schedule(self, uri: str, text: str, immediate: bool) -> None:
        if self.checker is None:
            self.checker = Checker(
                asyncio.get_running_loop(),
                self._deliver,
                self._log,
                self.debounce_s,
                self.workers,
            )
        self.checker.change(uri, uri_to_path(uri), text, immediate)

    def _log(self, message: str, kind: lsp.MessageType) -> None:
        self.window_log_message(lsp.LogMessageParams(type=kind, message=message))

    def _deliver(self, uri: str, doc: Document) -> None:
        self.docs[uri] = doc
        pubs = publications(doc, uri, self.encoding)
        before = self.published.get(uri, set())
        modules = {u for u in pubs if u != uri and u not in self.docs}
        for gone in before - modules:  # a module fixed since: clear what was shown for it
            if gone not in self.docs:
                pubs[gone] = []
        self.published[uri] = modules
        # A check is delivered only while its text is the latest (`Checker._finished`), so
        # the open document's current version is the one checked.
        version = self.workspace.get_text_document(uri).version
        for target, diagnostics in pubs.items():
            if target != uri and target in self.docs:
                continue  # an open module shows its own check
            self.text_document_publish_diagnostics(
                lsp.PublishDiagnosticsParams(
                    uri=target, diagnostics=diagnostics, version=version if target == uri else None
                )
            )

    def forget(self, uri: str) -> None:
        if self.checker is not None:
            self.checker.close(uri)
        self.docs.pop(uri, None)
        self._live.pop(uri, None)
        for target in [uri, *self.published.pop(uri, set())]:
            self.text_document_publish_diagnostics(
                lsp.PublishDiagnosticsParams(uri=target, diagnostics=[])
            )

    # -- the stream
    def start_io(self, stdin: BinaryIO | None = None, stdout: BinaryIO | None = None) -> None:
        self._stop_event = threading.Event()
        self.protocol.set_writer(StdoutWriter(stdout or sys.stdout.buffer))
        try:
            asyncio.run(self._serve(stdin or sys.stdin.buffer))
        except BrokenPipeError:
            logger.error("the client closed the connection")
        except (KeyboardInterrupt, SystemExit):
            pass
        finally:
            self.shutdown()

    async def _serve(self, stdin: BinaryIO) -> None:
        loop = asyncio.get_running_loop()
        chunks: asyncio.Queue[bytes] = asyncio.Queue()
        threading.Thread(target=pump_stdin, args=(stdin, loop, chunks), daemon=True).start()
        framer = Framer()
        assert self._stop_event is not None
        while not self._stop_event.is_set():
            data = await chunks.get()
            if not data:
                return
            for item in framer.feed(data):
                if isinstance(item, FrameError):
                    self.send_error(None, PARSE_ERROR, f"Parse error: {item.message}")
                else:
                    self.dispatch(item)

    def send_error(self, msg_id: int | str | None, code: int, message: str) -> None:
        """A JSON-RPC error response (`id` null when the request's id is unknown)."""
        self.protocol._send_data(
            {"jsonrpc": "2.0", "id": msg_id, "error": {"code": code, "message": message}}
        )

    def dispatch(self, body: bytes) -> None:
        """Validates one message and hands it to pygls; a bad one gets its error response."""
        try:
            data = loads_bounded(body, max_depth=MAX_DEPTH, max_bytes=MAX_BODY, what="the message")
        except JSONInputError as exc:  # not JSON, not UTF-8, nested deeper than MAX_DEPTH
            self.send_error(None, PARSE_ERROR, f"Parse error: {exc}")
            return
        if not isinstance(data, dict):
            self.send_error(None, INVALID_REQUEST, "Invalid request: not a JSON object")
            return
        raw_id = data.get("id")
        valid_id = isinstance(raw_id, (int, str)) and not isinstance(raw_id, bool)
        msg_id = raw_id if valid_id else None
        method = data.get("method")
        is_request = "method" in data and "id" in data
        if data.get("jsonrpc") != "2.0":
            self.send_error(msg_id, INVALID_REQUEST, "Invalid request: 'jsonrpc' must be '2.0'")
            return
        if "method" in data and not isinstance(method, str):
            self.send_error(msg_id, INVALID_REQUEST, "Invalid request: 'method' is no string")
            return
        if "id" in data and not valid_id and (is_request or "result" in data):
            self.send_error(None, INVALID_REQUEST, "Invalid request: 'id' is no number or string")
            return
        if "method" not in data and not ("id" in data and ("result" in data or "error" in data)):
            self.send_error(msg_id, INVALID_REQUEST, "Invalid request: no method")
            return
        params = data.get("params")
        if is_request and params is not None and not isinstance(params, (dict, list)):
            self.send_error(msg_id, INVALID_PARAMS, "Invalid params: not an object or array")
            return
        if not self._initialized and method not in ("initialize", "exit"):
            if is_request:
                self.send_error(msg_id, SERVER_NOT_INITIALIZED, "the server is not initialised")
            return  # notifications before initialize are dropped (LSP)
        if self.protocol._shutdown and is_request and method != "exit":
            self.send_error(msg_id, INVALID_REQUEST, "Invalid request: the server shut down")
            return
        fm = self.protocol.fm
        if is_request and method not in fm.features and method not in fm.builtin_features:
            self.send_error(msg_id, METHOD_NOT_FOUND, f"Method not found: {method}")
            return
        try:
            message = self.protocol.structure_message(data)
        except JsonRpcInvalidParams:
            if is_request:
                self.send_error(msg_id, INVALID_PARAMS, f"Invalid params for '{method}'")
            return
        except JsonRpcException as exc:
            if is_request:
                self.send_error(msg_id, exc.code, exc.message)
            return
        if method == "initialize":
            self._initialized = True
        self.protocol.handle_message(message)


def build_server(debounce_s: float = 0.2, workers: int = 2) -> SkilangServer:
    server = SkilangServer(debounce_s, workers)

    @server.feature(lsp.TEXT_DOCUMENT_DID_OPEN)
    def did_open(ls: SkilangServer, params: lsp.DidOpenTextDocumentParams) -> None:
        ls.schedule(params.text_document.uri, params.text_document.text, immediate=True)

    @server.feature(lsp.TEXT_DOCUMENT_DID_CHANGE)
    def did_change(ls: SkilangServer, params: lsp.DidChangeTextDocumentParams) -> None:
        document = ls.workspace.get_text_document(params.text_document.uri)
        ls.schedule(params.text_document.uri, document.source, immediate=False)

    @server.feature(lsp.TEXT_DOCUMENT_DID_CLOSE)
    def did_close(ls: SkilangServer, params: lsp.DidCloseTextDocumentParams) -> None:
        ls.forget(params.text_document.uri)

    def pointed(
        ls: SkilangServer, params: lsp.HoverParams | lsp.DefinitionParams
    ) -> tuple[Document, str] | None:
        """The last check of the document and the word under the cursor in its current text."""
        uri = params.text_document.uri
        doc = ls.docs.get(uri)
        if doc is None:
            return None
        lines = ls.live_lines(uri)[1]
        line = params.position.line
        text = lines[line] if 0 <= line < len(lines) else ""
        column = from_client_column(text, params.position.character, ls.encoding)
        name = word_in_line(text, column)
        return (doc, name) if name else None

    @server.feature(lsp.TEXT_DOCUMENT_HOVER)
    def hover(ls: SkilangServer, params: lsp.HoverParams) -> lsp.Hover | None:
        found = pointed(ls, params)
        text = hover_text(*found) if found else None
        if text is None:
            return None
        return lsp.Hover(contents=lsp.MarkupContent(kind=lsp.MarkupKind.Markdown, value=text))

    @server.feature(
        lsp.TEXT_DOCUMENT_COMPLETION, lsp.CompletionOptions(trigger_characters=[" ", "."])
    )
    def complete(ls: SkilangServer, params: lsp.CompletionParams) -> lsp.CompletionList:
        uri = params.text_document.uri
        doc = ls.docs.get(uri)
        items: list[lsp.CompletionItem] = []
        if doc is not None:
            source, lines = ls.live_lines(uri)
            line = params.position.line
            text = lines[line] if 0 <= line < len(lines) else ""
            column = from_client_column(text, params.position.character, ls.encoding)
            items = completions(doc, line, column, source)
        return lsp.CompletionList(is_incomplete=False, items=items)

    @server.feature(lsp.TEXT_DOCUMENT_DEFINITION)
    def definition(ls: SkilangServer, params: lsp.DefinitionParams) -> lsp.Location | None:
        found = pointed(ls, params)
        sym = found[0].symbols.get(found[1]) if found else None
        if found is None or sym is None:
            return None
        name = getattr(sym.node, "name", None)
        target = name.span if isinstance(name, ast.Name) else sym.node.span
        line_of = found[0].line_of(sym.file)
        return lsp.Location(
            uri=path_to_uri(sym.file), range=span_range(target, line_of, ls.encoding)
        )

    @server.feature(lsp.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
    def symbols(ls: SkilangServer, params: lsp.DocumentSymbolParams) -> list[lsp.DocumentSymbol]:
        doc = ls.docs.get(params.text_document.uri)
        return document_symbols(doc, ls.encoding) if doc else []

    return server


def main() -> int:
    """Serves stdio until `exit` or the end of stdin; the exit status: 0 after a `shutdown`
    request, else 1 (LSP). Run it as `skilang lsp`: the console script then ends the process
    without the interpreter's teardown (skilang.cli.entry), which would wait on (and abort
    over) the daemon thread still blocked reading stdin."""
    server = build_server()
    server.start_io()
    return 0 if server.protocol._shutdown else 1
