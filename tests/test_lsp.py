"""`skilang lsp` end to end: a real client speaking the protocol to the server over stdio."""

from __future__ import annotations

import asyncio
import json
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lsprotocol import types as lsp
from pygls.lsp.client import LanguageClient

from skilang.frontend import check_file

ROOT = Path(__file__).resolve().parent.parent
TASK = ROOT / "tasks" / "peg_in_hole.sk"


def _position(text: str, needle: str, offset: int = 0) -> lsp.Position:
    index = text.index(needle) + offset
    line = text.count("\n", 0, index)
    return lsp.Position(line=line, character=index - (text.rfind("\n", 0, index) + 1))


async def _session(tmp_path: Path) -> dict[str, object]:
    client = LanguageClient("skilang-test", "1")
    published: list[lsp.PublishDiagnosticsParams] = []
    got = asyncio.Event()

    @client.feature(lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
    def on_diagnostics(params: lsp.PublishDiagnosticsParams) -> None:
        published.append(params)
        got.set()

    await client.start_io(sys.executable, "-m", "skilang.cli", "lsp", cwd=str(ROOT))
    await client.initialize_async(
        lsp.InitializeParams(
            process_id=None, root_uri=ROOT.as_uri(), capabilities=lsp.ClientCapabilities()
        )
    )
    client.initialized(lsp.InitializedParams())
    # a copy of the task with an error: an unknown type
    text = TASK.read_text().replace("box: HoleBox {", "box: HoleBoxx {")
    path = tmp_path / "peg.sk"
    path.write_text(text)
    uri = path.as_uri()
    client.text_document_did_open(
        lsp.DidOpenTextDocumentParams(
            text_document=lsp.TextDocumentItem(uri=uri, language_id="skilang", version=1, text=text)
        )
    )
    await asyncio.wait_for(got.wait(), 60)
    first = published[-1]
    got.clear()
    fixed = TASK.read_text()
    client.text_document_did_change(
        lsp.DidChangeTextDocumentParams(
            text_document=lsp.VersionedTextDocumentIdentifier(uri=uri, version=2),
            content_changes=[lsp.TextDocumentContentChangeWholeDocument(text=fixed)],
        )
    )
    await asyncio.wait_for(got.wait(), 60)
    second = published[-1]
    doc = lsp.TextDocumentIdentifier(uri=uri)
    hover = await client.text_document_hover_async(
        lsp.HoverParams(text_document=doc, position=_position(fixed, "box: HoleBox", 6))
    )
    hover_obj = await client.text_document_hover_async(
        lsp.HoverParams(text_document=doc, position=_position(fixed, "relative_to box", 13))
    )
    definition = await client.text_document_definition_async(
        lsp.DefinitionParams(text_document=doc, position=_position(fixed, "box: HoleBox", 6))
    )
    in_learn = await client.text_document_completion_async(
        lsp.CompletionParams(text_document=doc, position=_position(fixed, "task_completion weight"))
    )
    after_number = await client.text_document_completion_async(
        lsp.CompletionParams(text_document=doc, position=_position(fixed, "episode 18 s", 10))
    )
    symbols = await client.text_document_document_symbol_async(
        lsp.DocumentSymbolParams(text_document=doc)
    )
    await client.shutdown_async(None)
    client.exit(None)
    await client.stop()
    return {
        "text": text,
        "path": path,
        "first": first,
        "second": second,
        "hover": hover,
        "hover_obj": hover_obj,
        "definition": definition,
        "in_learn": in_learn,
        "after_number": after_number,
        "symbols": symbols,
    }


@pytest.mark.slow
def test_language_server_over_stdio(tmp_path: Path) -> None:
    r = asyncio.run(_session(tmp_path))
    # diagnostics: the same codes and ranges as `skilang check`
    expected = [d for d in check_file(str(r["path"]), str(r["text"])).diagnostics]
    first = r["first"]
    assert isinstance(first, lsp.PublishDiagnosticsParams)
    assert [d.code for d in first.diagnostics] == [d.code for d in expected] and expected
    for got, want in zip(first.diagnostics, expected, strict=True):
        assert got.range.start.line == want.span.line - 1
        assert got.range.start.character == want.span.column - 1
    second = r["second"]
    assert isinstance(second, lsp.PublishDiagnosticsParams) and not second.diagnostics
    hover = r["hover"]
    assert isinstance(hover, lsp.Hover) and "type HoleBox: Object" in hover.contents.value  # type: ignore[union-attr]
    hover_obj = r["hover_obj"]
    assert isinstance(hover_obj, lsp.Hover) and "box: HoleBox" in hover_obj.contents.value  # type: ignore[union-attr]
    definition = r["definition"]
    assert isinstance(definition, lsp.Location)
    assert definition.uri.endswith("stdlib_skills/manipulation.sk")
    labels = {i.label for i in r["in_learn"].items}  # type: ignore[union-attr]
    assert {"task_completion", "ee_distance_to_goal", "objective"} <= labels
    units = {i.label for i in r["after_number"].items}  # type: ignore[union-attr]
    assert {"s", "mm", "N"} <= units
    names = {s.name for s in r["symbols"]}  # type: ignore[union-attr]
    assert {"box", "peg", "arm", "home"} <= names


def test_hover_on_a_skill_shows_signature_conditions_and_parameters() -> None:
    from skilang.lsp import Document, completions, hover_text
    from skilang.lsp.documents import _index

    text = TASK.read_text()
    result = check_file(str(TASK), text)
    doc = Document(str(TASK), text, result, _index(result))
    shown = hover_text(doc, "peg_insertion")
    assert shown is not None
    assert "skill peg_insertion(" in shown
    assert "pre: " in shown and "post: " in shown and "inserted(" in shown
    assert "learn `force`: real in [-10, 0] N" in shown
    assert "param `insertion_depth`" in shown
    predicate = hover_text(doc, "inserted")
    assert predicate is not None and "predicate inserted(" in predicate
    # in the world block: types, predicates and objects are offered
    line = next(i for i, s in enumerate(text.splitlines()) if s.strip().startswith("at(arm"))
    labels = {c.label for c in completions(doc, line, 4)}
    assert {"HoleBox", "holding", "box"} <= labels


# ---- the protocol at the byte level ---------------------------------------------------------


class RawClient:
    """The server as a subprocess, spoken to byte by byte (pygls' client cannot send a bad
    message); a reader thread collects every message the server sends."""

    def __init__(self, cwd: Path = ROOT, stderr: Any = None) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "skilang.cli", "lsp"],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL if stderr is None else stderr,
        )
        self.inbox: queue.Queue[dict[str, Any]] = queue.Queue()
        self.seen: list[dict[str, Any]] = []
        self._next_id = 1000
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        out = self.proc.stdout
        assert out is not None
        while True:
            length = None
            while True:
                line = out.readline()
                if not line:
                    return
                if line in (b"\r\n", b"\n"):
                    break
                name, _, value = line.decode("ascii").partition(":")
                if name.strip().lower() == "content-length":
                    length = int(value)
            assert length is not None
            self.inbox.put(json.loads(out.read(length)))

    def raw(self, data: bytes) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(data)
        self.proc.stdin.flush()

    def send(self, message: dict[str, Any]) -> None:
        body = json.dumps(message).encode()
        self.raw(b"Content-Length: %d\r\n\r\n" % len(body) + body)

    def request(self, method: str, params: Any, timeout: float = 60) -> dict[str, Any]:
        self._next_id += 1
        self.send({"jsonrpc": "2.0", "id": self._next_id, "method": method, "params": params})
        return self.wait(lambda m: m.get("id") == self._next_id and "method" not in m, timeout)

    def notify(self, method: str, params: Any) -> None:
        self.send({"jsonrpc": "2.0", "method": method, "params": params})

    def wait(self, match: Callable[[dict[str, Any]], bool], timeout: float = 60) -> dict[str, Any]:
        for m in self.seen:
            if match(m):
                self.seen.remove(m)
                return m
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no matching message in {timeout} s; got {self.seen}")
            try:
                m = self.inbox.get(timeout=left)
            except queue.Empty:
                continue
            if match(m):
                return m
            self.seen.append(m)

    def diagnostics(self, uri: str, timeout: float = 60) -> list[dict[str, Any]]:
        """The next diagnostics published for `uri`."""
        m = self.wait(
            lambda m: (
                m.get("method") == "textDocument/publishDiagnostics" and m["params"]["uri"] == uri
            ),
            timeout,
        )
        return list(m["params"]["diagnostics"])

    def initialize(self, encodings: list[str] | None = None) -> dict[str, Any]:
        caps: dict[str, Any] = {}
        if encodings is not None:
            caps["general"] = {"positionEncodings": encodings}
        reply = self.request(
            "initialize", {"processId": None, "rootUri": ROOT.as_uri(), "capabilities": caps}
        )
        self.notify("initialized", {})
        return reply

    def open(self, path: Path, text: str) -> str:
        uri = path.as_uri()
        self.notify(
            "textDocument/didOpen",
            {"textDocument": {"uri": uri, "languageId": "skilang", "version": 1, "text": text}},
        )
        return uri

    def close(self) -> None:
        try:
            self.request("shutdown", None, timeout=10)
            self.notify("exit", None)
            self.proc.wait(timeout=10)
        except (AssertionError, OSError, subprocess.TimeoutExpired):
            pass
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def raw_client() -> Iterator[RawClient]:
    client = RawClient()
    try:
        yield client
    finally:
        client.close()


def _utf16(text: str) -> int:
    return len(text.encode("utf-16-le")) // 2


_SMALL = """\
type Block
predicate clear(x: Block)
world {
    /* größe 😀 */ b0: Block
    b1: Block
    /* ü 😀 */ clear(b0)
    /* ü 😀 */ clear(b1)
}
goal clear(b1)
"""


def test_invalid_messages_get_error_responses_and_the_server_keeps_answering(
    raw_client: RawClient,
) -> None:
    c = raw_client
    symbols = {"textDocument": {"uri": (ROOT / "none.sk").as_uri()}}
    early = c.request("textDocument/documentSymbol", symbols)
    assert early["error"]["code"] == -32002  # before initialize
    assert c.initialize()["result"]["capabilities"]["positionEncoding"] == "utf-16"

    def answers() -> None:
        assert c.request("textDocument/documentSymbol", symbols, timeout=30)["result"] == []

    def error(send: Callable[[], None], code: int, msg_id: object = None) -> None:
        send()
        m = c.wait(lambda m: "error" in m and m.get("id") == msg_id, 30)
        assert m["error"]["code"] == code, m
        answers()

    error(lambda: c.send({"jsonrpc": "2.0", "id": 1, "method": "no/such"}), -32601, 1)
    hover = {"jsonrpc": "2.0", "id": 2, "method": "textDocument/hover", "params": {"x": 1}}
    error(lambda: c.send(hover), -32602, 2)
    error(lambda: c.raw(b"Content-Length: 5\r\n\r\n{abc}"), -32700)
    error(lambda: c.raw(b"Content-Length: 3\r\n\r\n[1]"), -32600)
    error(lambda: c.send({"id": 3, "method": "shutdown"}), -32600, 3)  # no "jsonrpc"
    error(lambda: c.send({"jsonrpc": "2.0", "id": 4, "method": 7}), -32600, 4)
    error(lambda: c.send({"jsonrpc": "2.0", "id": 5}), -32600, 5)
    error(lambda: c.raw(b"Content-Length: abc\r\n\r\n{}"), -32700)
    error(lambda: c.raw(b"garbage without a header\r\n"), -32700)
    # a Content-Length longer than the body: that message only is lost, the next is answered
    error(lambda: c.raw(b"Content-Length: 99999\r\n\r\n{}"), -32700)
    # one shorter than the body: the rest of it is skipped up to the next header
    body = json.dumps({"jsonrpc": "2.0", "method": "initialized", "params": {}}).encode()
    error(lambda: c.raw(b"Content-Length: 10\r\n\r\n" + body), -32700)
    assert c.proc.poll() is None
    # after `shutdown` a request is refused, and `exit` ends the server with status 0
    assert c.request("shutdown", None)["result"] is None
    assert c.request("textDocument/documentSymbol", symbols)["error"]["code"] == -32600
    c.notify("exit", None)
    assert c.proc.wait(timeout=30) == 0


def test_bad_content_length_then_a_valid_request_in_one_write(raw_client: RawClient) -> None:
    c = raw_client
    c.initialize()
    good = json.dumps(
        {
            "jsonrpc": "2.0",
            "id": 7,
            "method": "textDocument/documentSymbol",
            "params": {"textDocument": {"uri": (ROOT / "x.sk").as_uri()}},
        }
    ).encode()
    c.raw(
        b'Content-Length: 4096\r\n\r\n{"jsonrpc": "2.0"}'
        + b"Content-Length: %d\r\n\r\n" % len(good)
        + good
    )
    assert c.wait(lambda m: m.get("id") is None and "error" in m, 30)["error"]["code"] == -32700
    assert c.wait(lambda m: m.get("id") == 7, 30)["result"] == []


@pytest.mark.parametrize("encoding", ["utf-16", "utf-8", "utf-32"])
def test_positions_follow_the_negotiated_encoding(
    raw_client: RawClient, tmp_path: Path, encoding: str
) -> None:
    c = raw_client
    caps = c.initialize([encoding])["result"]["capabilities"]
    assert caps["positionEncoding"] == encoding
    units = {
        "utf-16": _utf16,
        "utf-8": lambda s: len(s.encode("utf-8")),
        "utf-32": len,
    }[encoding]
    text = _SMALL.replace("clear(b1)\n}", "clear(zz)\n}")  # an unknown object
    lines = text.split("\n")
    uri = c.open(tmp_path / "t.sk", text)
    diags = c.diagnostics(uri)
    line = next(i for i, s in enumerate(lines) if "clear(zz)" in s)
    col = lines[line].index("zz")
    (unknown,) = [d for d in diags if d["range"]["start"]["line"] == line]
    assert unknown["range"]["start"]["character"] == units(lines[line][:col])
    assert unknown["range"]["end"]["character"] == units(lines[line][: col + 2])
    # hover on b0 after the non-ASCII comment: the object, not a neighbour
    line = next(i for i, s in enumerate(lines) if "b0: Block" in s)
    col = lines[line].index("b0")
    for offset in (0, 1, 2):  # start, middle and end of the word
        position = {"line": line, "character": units(lines[line][: col + offset])}
        reply = c.request(
            "textDocument/hover", {"textDocument": {"uri": uri}, "position": position}
        )
        assert "b0: Block" in reply["result"]["contents"]["value"]
    reply = c.request(
        "textDocument/definition",
        {
            "textDocument": {"uri": uri},
            "position": {
                "line": line + 2,
                "character": units(lines[line + 2][: lines[line + 2].index("b0") + 1]),
            },
        },
    )
    assert reply["result"]["range"]["start"] == {
        "line": line,
        "character": units(lines[line][:col]),
    }
    reply = c.request("textDocument/documentSymbol", {"textDocument": {"uri": uri}})
    (b0,) = [s for s in reply["result"] if s["name"] == "b0"]
    assert b0["selectionRange"]["end"]["character"] == units(lines[line][: col + 2])


def test_errors_in_a_used_module_are_shown(raw_client: RawClient, tmp_path: Path) -> None:
    c = raw_client
    c.initialize()
    lib = tmp_path / "lib.sk"
    lib.write_text("type Block\npredicate clear(x: Blokk)\n")
    task = tmp_path / "task.sk"
    text = "use lib\n\nworld {\n    b: Block\n    clear(b)\n}\n\ngoal clear(b)\n"
    task.write_text(text)
    uri = c.open(task, text)
    published: dict[str, list[dict[str, Any]]] = {}
    while set(published) != {uri, lib.as_uri()}:
        m = c.wait(lambda m: m.get("method") == "textDocument/publishDiagnostics", 60)
        published[m["params"]["uri"]] = m["params"]["diagnostics"]
    (in_lib,) = published[lib.as_uri()]
    assert in_lib["code"] == "E202" and in_lib["range"]["start"] == {"line": 1, "character": 19}
    on_use = [d for d in published[uri] if d["range"]["start"]["line"] == 0]
    assert on_use and "module 'lib' has 1 error" in on_use[0]["message"]
    assert "lib.sk:2:20: error[E202]" in on_use[0]["message"]
    # fixed in the module (and the task changed): both are cleared
    lib.write_text("type Block\npredicate clear(x: Block)\n")
    c.notify(
        "textDocument/didChange",
        {
            "textDocument": {"uri": uri, "version": 2},
            "contentChanges": [{"text": text + "\n"}],
        },
    )
    published = {}
    while set(published) != {uri, lib.as_uri()}:
        m = c.wait(lambda m: m.get("method") == "textDocument/publishDiagnostics", 60)
        published[m["params"]["uri"]] = m["params"]["diagnostics"]
    assert published == {uri: [], lib.as_uri(): []}


def _big_task(n: int) -> str:
    objects = "".join(f"    b{i}: Block\n" for i in range(n))
    facts = "".join(f"    clear(b{i})\n" for i in range(n))
    return f"type Block\npredicate clear(x: Block)\nworld {{\n{objects}{facts}}}\ngoal clear(b0)\n"


@pytest.mark.slow
def test_requests_are_answered_while_a_large_document_is_checked(
    raw_client: RawClient, tmp_path: Path
) -> None:
    c = raw_client
    c.initialize()
    small = c.open(tmp_path / "small.sk", _SMALL)
    assert c.diagnostics(small) == []
    big = c.open(tmp_path / "big.sk", _big_task(100_000))  # seconds of checking
    time.sleep(0.5)  # its check has started
    lines = _SMALL.split("\n")
    line = next(i for i, s in enumerate(lines) if "b1: Block" in s)
    t0 = time.monotonic()
    reply = c.request(
        "textDocument/hover",
        {"textDocument": {"uri": small}, "position": {"line": line, "character": 5}},
        timeout=60,
    )
    waited = time.monotonic() - t0
    assert "b1: Block" in reply["result"]["contents"]["value"]
    # answered while the big document was still being checked
    assert not any(
        m.get("method") == "textDocument/publishDiagnostics" and m["params"]["uri"] == big
        for m in c.seen
    )
    assert waited < 10
    # the big text replaced before its check ends: the check is cancelled, the new text checked
    bad = _SMALL.replace("b1: Block", "b1: Blokk")
    c.notify(
        "textDocument/didChange",
        {"textDocument": {"uri": big, "version": 2}, "contentChanges": [{"text": bad}]},
    )
    (diag,) = c.diagnostics(big, timeout=60)
    assert diag["code"] == "E202"  # the first publication is the new text's
    log = c.wait(lambda m: m.get("method") == "window/logMessage", 30)
    assert "cancelled" in log["params"]["message"]


def _frame(body: bytes, length: int | None = None) -> bytes:
    return b"Content-Length: %d\r\n\r\n" % (len(body) if length is None else length) + body


_json_text = st.lists(
    st.sampled_from([*'ab é😀{}[]:,"\\\r\n', "Content-Length: 12\r\n\r\n"]), max_size=12
).map("".join)


@settings(max_examples=60, deadline=None)
@given(
    texts=st.lists(_json_text, min_size=1, max_size=6),
    bad=st.integers(min_value=-1, max_value=5),
    delta=st.sampled_from([-3, 7, 10_000]),
    cuts=st.lists(st.integers(min_value=1, max_value=400), max_size=8),
)
def test_framer_recovers_every_well_framed_message(
    texts: list[str], bad: int, delta: int, cuts: list[int]
) -> None:
    """Whatever the strings in the bodies (header-like text included) and however a stream
    is cut into reads, every message comes out whole; one with a wrong length (sent in one
    write with those after it) costs that message alone, and an error when one follows."""
    from skilang.lsp import FrameError, Framer

    bodies = [
        json.dumps({"jsonrpc": "2.0", "method": "m", "params": {"t": t}}).encode() for t in texts
    ]
    corrupt = 0 <= bad < len(bodies)
    stream = b"".join(
        _frame(body, len(body) + delta if i == bad else None) for i, body in enumerate(bodies)
    )
    framer = Framer()
    out: list[bytes | FrameError] = []
    start = 0
    for cut in sorted(set(cuts)) if not corrupt else []:
        out.extend(framer.feed(stream[start:cut]))
        start = max(start, cut)
    out.extend(framer.feed(stream[start:]))
    if not corrupt:
        assert out == bodies
        return
    good = [b for b in out if isinstance(b, bytes) and b in bodies]
    assert good == [b for i, b in enumerate(bodies) if i != bad]
    if bad < len(bodies) - 1:
        assert any(isinstance(e, FrameError) for e in out)


def test_a_quick_check_runs_at_once_and_a_slow_one_waits_for_a_pause() -> None:
    """`Checker`: a change is checked without the debounce when the document's last check
    took less than `instant_s` (benchmarks/lsp_bench.py: the per-keystroke latency)."""
    from skilang.lsp import Checker, Document

    path = str(ROOT / "tasks" / "gripper.sk")
    text = Path(path).read_text()

    async def changed(instant_s: float, wait_s: float) -> Document | None:
        delivered: asyncio.Queue[Document] = asyncio.Queue()
        checker = Checker(
            asyncio.get_running_loop(),
            lambda uri, doc: delivered.put_nowait(doc),
            lambda message, kind: None,
            debounce_s=60.0,
            workers=1,
            instant_s=instant_s,
        )
        checker.change("file:///t.sk", path, text, immediate=True)  # an open: at once
        assert (await asyncio.wait_for(delivered.get(), 60)).text == text
        checker.change("file:///t.sk", path, text + "\n")
        try:
            return await asyncio.wait_for(delivered.get(), wait_s)
        except TimeoutError:
            return None

    quick = asyncio.run(changed(instant_s=60.0, wait_s=30.0))
    assert quick is not None and quick.text == text + "\n"  # long before the 60 s debounce
    assert asyncio.run(changed(instant_s=0.0, wait_s=0.5)) is None  # debounced
