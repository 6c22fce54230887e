"""Hostile JSON for every reader: nested (a 6 KB `[[[...]]]` used to end `skilang lsp` and give
tracebacks from the run commands), huge, malformed. The shared bounded reader
(skilang.jsonio) against hypothesis-made documents; the language server over its real stdio
framing in a subprocess; and each command that reads a run directory over one whose run.json
or summary.json is hostile: one `error: ...` line naming the file, exit 1, no traceback, and
nothing written into the directory."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers import ROOT, cli_in_process, peg_without_requirement
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_lsp import RawClient

from skilang.compiler import compile_file
from skilang.frontend import task_hash
from skilang.jsonio import MAX_DEPTH, JSONInputError, depth_exceeds, loads_bounded
from skilang.lsp import MAX_BODY
from skilang.runtime.learning.records import RunSettings

# ---- the bounded reader -------------------------------------------------------------------

#: JSON values with brackets, quotes and escapes inside strings (which must not count).
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(alphabet=st.sampled_from('[]{}"\\/ab\n\t\u00e9\U0001f600'), max_size=12),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.text(alphabet='[]{}"\\k', max_size=4), inner, max_size=4)
    ),
    max_leaves=40,
)


def _depth(value: Any) -> int:
    if isinstance(value, list):
        return 1 + max((_depth(v) for v in value), default=0)
    if isinstance(value, dict):
        return 1 + max((_depth(v) for v in value.values()), default=0)
    return 0


def _nested(depth: int, kind: str) -> bytes:
    """A document nested `depth` levels: arrays, objects or both in turn."""
    if kind == "array":
        return b"[" * depth + b"]" * depth
    if kind == "object":
        return b'{"a":' * depth + b"1" + b"}" * depth
    opens = b"".join(b"[" if i % 2 else b'{"k":' for i in range(depth))
    closes = b"".join(b"]" if i % 2 else b"}" for i in reversed(range(depth)))
    return opens + b"1" + closes


@settings(max_examples=300, deadline=None)
@given(value=VALUES, indent=st.sampled_from([None, 1]))
def test_the_depth_scan_agrees_with_the_document(value: Any, indent: int | None) -> None:
    text = json.dumps(value, indent=indent, ensure_ascii=False).encode()
    depth = _depth(value)
    assert not depth_exceeds(text, depth)
    assert depth_exceeds(text, depth - 1) == (depth > 0)
    assert loads_bounded(text, max_bytes=1 << 20, what="x") == json.loads(text)


@pytest.mark.parametrize("kind", ["array", "object", "mixed"])
def test_nesting_beyond_the_limit_is_refused_before_decoding(kind: str) -> None:
    assert loads_bounded(_nested(MAX_DEPTH, kind), max_bytes=1 << 20, what="f") is not None
    for depth in (MAX_DEPTH + 1, 3000, 200_000):  # 3000 levels: the 6 KB that ended the server
        with pytest.raises(JSONInputError, match=rf"^f: nested deeper than {MAX_DEPTH} levels$"):
            loads_bounded(_nested(depth, kind), max_bytes=4 << 20, what="f")


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (b"", r"^runs/x/run\.json:1:1: Expecting value$"),
        (b'{"a": 1,,}', r"^runs/x/run\.json:1:9: Expecting property name"),
        (b"\xff\xfe{}", r"^runs/x/run\.json: not UTF-8 text \(invalid start byte at byte 0\)$"),
        (b"[" + b"7" * 5000 + b"]", r"^runs/x/run\.json: a number too long to read"),
        (b'["\\ud800"]', r"^runs/x/run\.json: a string with a lone surrogate \(\\ud800\)$"),
        (b" " * 8193, r"^runs/x/run\.json: larger than 8 KiB \(8193 bytes\)$"),
        (b'"' + b"[" * 500, r"^runs/x/run\.json:1:1: Unterminated string"),
    ],
)
def test_bad_documents_are_one_line_naming_the_file(data: bytes, expected: str) -> None:
    with pytest.raises(JSONInputError, match=expected) as info:
        loads_bounded(data, max_bytes=8192, what="runs/x/run.json")
    assert "\n" not in str(info.value)


def test_a_pair_of_surrogates_is_one_character() -> None:
    assert loads_bounded(b'["\\ud83d\\ude00"]', max_bytes=64, what="f") == ["\U0001f600"]


@settings(max_examples=500, deadline=None)
@given(data=st.one_of(st.binary(max_size=300), VALUES.map(lambda v: json.dumps(v).encode())))
def test_any_bytes_decode_or_are_refused_cleanly(data: bytes) -> None:
    """Whatever the bytes: a document, or JSONInputError (never RecursionError, an int
    conversion's ValueError or UnicodeDecodeError escaping)."""
    cut = data[: len(data) // 2] + b"[" * 2000 + data[len(data) // 2 :]
    for candidate in (data, cut):
        try:
            loads_bounded(candidate, max_bytes=1 << 16, what="f")
        except JSONInputError as exc:
            assert str(exc).startswith("f:") and "\n" not in str(exc)


# ---- the language server over stdio -----------------------------------------------------


def test_hostile_messages_get_parse_errors_and_the_server_keeps_serving(tmp_path: Path) -> None:
    """Each message on the real Content-Length framing: the nested ones that ended the
    server, one just over the limit, an oversized number, a lone surrogate, bytes that are no
    UTF-8, and a body over MAX_BODY: each answered with a Parse error (id null), each followed
    by a request that is answered; `exit` after `shutdown` ends it with 0 and no traceback."""
    log = tmp_path / "stderr"
    with log.open("wb") as err:
        c = RawClient(stderr=err)
        try:
            c.initialize()
            uri = (ROOT / "none.sk").as_uri()

            def answers() -> None:
                reply = c.request("textDocument/documentSymbol", {"textDocument": {"uri": uri}})
                assert reply["result"] == []

            hostile = [
                _nested(3000, "array"),  # the 6 KB message of the finding
                _nested(3000, "object"),
                _nested(100_000, "mixed"),
                b'{"jsonrpc": "2.0", "method": "x", "params": '
                + _nested(MAX_DEPTH, "array")
                + b"}",
                b'{"jsonrpc": "2.0", "id": 1, "method": "x", "params": [' + b"9" * 5000 + b"]}",
                b'{"jsonrpc": "2.0", "method": "initialized", "params": {"a": "\\udc00"}}',
                b'{"jsonrpc": "2.0", "method": "\xff"}',
            ]
            for body in hostile:
                c.raw(b"Content-Length: %d\r\n\r\n" % len(body) + body)
                m = c.wait(lambda m: "error" in m and m.get("id") is None, 30)
                assert m["error"]["code"] == -32700, m
                assert m["error"]["message"].startswith("Parse error: the message")
                answers()
            c.raw(b"Content-Length: %d\r\n\r\n" % (MAX_BODY + 1))
            m = c.wait(lambda m: "error" in m and m.get("id") is None, 30)
            assert "exceeds the limit" in m["error"]["message"]
            answers()
            assert c.request("shutdown", None)["result"] is None
            c.notify("exit", None)
            assert c.proc.wait(timeout=30) == 0
        finally:
            c.close()
    assert b"Traceback" not in log.read_bytes() and b"Fatal" not in log.read_bytes()


# ---- the commands over a hostile run directory -------------------------------------------

PARAMS = {"peg_insertion.force": -3.0, "peg_insertion.radius": 0.01,
          "peg_insertion.path_velocity": 0.02}  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run directory as `learn` leaves it, as far as the commands read it (run.json with
    the task's hash, summary.json, pareto.csv, evaluations.csv), for a copy of the peg task
    without its requirement."""
    folder = tmp_path_factory.mktemp("hostile")
    task = peg_without_requirement(folder)
    compiled = compile_file(str(task))
    run = folder / "run"
    run.mkdir()
    settings = RunSettings(
        task_file=str(task), optimizer="random", options={}, seed=7, evaluations=4, worlds=1,
        episode_s=0.05, workers=1, created="2024-01-01T00:00:00+00:00",
        task_hash=task_hash(compiled.check),
    )  # fmt: skip
    (run / "run.json").write_text(settings.to_json())
    objectives = {"insertion": 1.0, "force": 2.0}
    front = [{"rank": 0, "id": 0, "params": PARAMS, "objectives": objectives, "success_rate": 1.0}]
    summary = {
        "evaluations": 1,
        "objectives": [
            {"name": "insertion", "direction": "maximize"},
            {"name": "force", "direction": "minimize"},
        ],
        "front": front,
    }
    (run / "summary.json").write_text(json.dumps(summary))
    names = ",".join(PARAMS)
    values = ",".join(map(str, PARAMS.values()))
    (run / "pareto.csv").write_text(
        f"rank,id,{names},insertion,force,success_rate,feasible\n0,0,{values},1.0,2.0,1,\n"
    )
    return run


#: The commands that read each file of a run directory (DIR and TASK filled in).
READERS = {
    "run.json": [
        ["export", "DIR#0"],
        ["run", "TASK", "--policy", "DIR#0", "--episode", "0.05"],
        ["learn", "--resume", "DIR", "--quiet"],
        ["validate", "DIR", "--worlds", "1", "--workers", "1"],
    ],
    "summary.json": [
        ["pareto", "DIR"],
        ["export", "DIR#0"],
        ["run", "TASK", "--policy", "DIR#0", "--episode", "0.05"],
        ["validate", "DIR", "--worlds", "1", "--workers", "1"],
        ["evaluate", "TASK", "--policy", "DIR#0", "--episodes", "1", "--workers", "1"],
    ],
}

HOSTILE = st.one_of(
    st.integers(MAX_DEPTH + 1, 20_000).flatmap(
        lambda d: st.sampled_from([_nested(d, k) for k in ("array", "object", "mixed")])
    ),
    st.sampled_from(
        [
            b"[" + b"1" * 5000 + b"]",
            b'{"task_file": "\\ud800"}',
            b"\xef\xbb\xbf{}",
            "{}".encode("utf-16"),
            b"\xff" * 10,
            b"",
            b"null",
            b'{"evaluations": 1e999}',
            b'{"a": NaN, "b": -Infinity}',
        ]
    ),
    st.binary(max_size=200),
)


def _snapshot(folder: Path) -> dict[str, str]:
    """Every file under `folder` (names and content hashes): what a refused command must
    leave as it was."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _argv(template: list[str], run: Path) -> list[str]:
    task = str(run.parent / "peg.sk")
    return [a.replace("DIR", str(run)).replace("TASK", task) for a in template]


@pytest.mark.parametrize("name", list(READERS))
@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
@pytest.mark.slow
def test_every_reader_refuses_a_hostile_file_cleanly_and_writes_nothing(
    run_dir: Path, tmp_path: Path, name: str, data: st.DataObject
) -> None:
    """The file replaced by a hostile document: every command that reads it says `error:`
    with the file's name in one line, exits 1, and leaves the directory as it was (no
    run.lock, no validation, nothing half-written)."""
    original = (run_dir / name).read_bytes()
    (run_dir / name).write_bytes(data.draw(HOSTILE, label="document"))
    try:
        before = _snapshot(run_dir)
        for template in READERS[name]:
            argv = _argv(template, run_dir)
            code, err = cli_in_process(argv)
            assert code == 1, (argv, code, err)
            assert "Traceback" not in err, (argv, err)
            lines = [line for line in err.splitlines() if not line.startswith("warning: ")]
            assert len(lines) == 1 and lines[0].startswith("error: "), (argv, err)
            assert name in lines[0], (argv, err)
            assert _snapshot(run_dir) == before, argv
    finally:
        (run_dir / name).write_bytes(original)


@pytest.mark.parametrize("name", list(READERS))
@pytest.mark.slow
def test_the_nested_file_of_the_finding_is_one_error_line_from_each_command(
    run_dir: Path, name: str
) -> None:
    """The 6 KB `[[[...]]]` that gave tracebacks, in a real process per command."""
    original = (run_dir / name).read_bytes()
    (run_dir / name).write_bytes(_nested(3000, "array"))
    try:
        for template in READERS[name]:
            r = subprocess.run(
                [sys.executable, "-m", "skilang.cli", *_argv(template, run_dir)],
                cwd=ROOT, capture_output=True, text=True, timeout=300,
            )  # fmt: skip
            assert r.returncode == 1, (template, r.stderr)
            assert "Traceback" not in r.stderr, r.stderr
            last = r.stderr.strip().splitlines()[-1]
            assert last.startswith("error: "), r.stderr
            assert f"{run_dir / name}: nested deeper than {MAX_DEPTH} levels" in last
        assert not (run_dir / "run.lock").exists()
    finally:
        (run_dir / name).write_bytes(original)


def test_an_oversized_run_json_is_refused_without_reading_it_whole(run_dir: Path) -> None:
    original = (run_dir / "run.json").read_bytes()
    with (run_dir / "run.json").open("wb") as f:
        f.truncate(8 << 30)  # 8 GiB, sparse: read whole, it would exhaust the memory
    try:
        code, err = cli_in_process(["learn", "--resume", str(run_dir), "--quiet"])
        assert code == 1 and f"{run_dir / 'run.json'}: larger than 1 MiB" in err, err
        assert not (run_dir / "run.lock").exists()
    finally:
        (run_dir / "run.json").write_bytes(original)


# ---- the HyperMapper child's protocol -------------------------------------------------------


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        ("[" * 3000, f"its message: nested deeper than {MAX_DEPTH} levels"),
        ('{"ask": [' + "1" * 5000 + "]}", "its message: a number too long to read"),
        ('{"ask": [1, 2]}', "an ask that is no list of points"),
        ('{"ask": [{"x": 1}]}', "an ask that is no list of points"),
        ("[1]", "not a JSON object"),
        ("{" + " " * (16 << 20), "its message: larger than 16 MiB"),
    ],
)
def test_a_hostile_line_from_the_hypermapper_child_stops_with_its_reason(
    tmp_path: Path, line: str, reason: str
) -> None:
    """The learner reads the child's lines bounded: a real process in the child's place that
    writes one hostile line; the optimiser stops with OptimizerError naming it, no
    RecursionError and no unbounded read."""
    from skilang.runtime.learning.optimizers.base import OptimizerError
    from skilang.runtime.learning.optimizers.hypermapper_backend import HyperMapperOptimizer
    from skilang.runtime.learning.space import SearchSpace

    compiled = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert compiled.scenario is not None
    opt = HyperMapperOptimizer(
        SearchSpace(compiled.scenario.parameters), 2, 0, 2, budget=4, workdir=tmp_path
    )
    (tmp_path / "line").write_text(line + "\n")
    script = "import sys; sys.stdout.write(open(sys.argv[1]).read())"
    try:
        for _ in range(2):  # the prior design comes first, from this process
            (s,) = opt.ask(1)
            opt.tell(s.key, s.params, [1.0, 2.0], None)
        opt._proc = subprocess.Popen(
            [sys.executable, "-c", script, str(tmp_path / "line")], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        with pytest.raises(OptimizerError, match="hypermapper sent no protocol message") as info:
            opt.ask(1)
        assert reason in str(info.value) and "\n" not in str(info.value)
    finally:
        opt.close()
