"""Fuzzing what is not a task file: command-line values of every command, and the files of a
learning run directory (evaluations.csv, run.json, summary.json) damaged at random. Each must
give success or a clean error (argparse's usage error, or `error: ...` with exit 1), never a
traceback."""

from __future__ import annotations

import argparse
import contextlib
import io
import shutil
import tempfile
from pathlib import Path

import pytest
from helpers import ROOT, cli_in_process, skilang
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skilang.cli import _parser

PEG = str(ROOT / "tasks" / "peg_in_hole.sk")

#: Values a user (or a script gone wrong) may type for any option.
NASTY = st.one_of(
    st.sampled_from(
        [
            "",
            "0",
            "-0",
            "-1",
            "1",
            "2",
            "nan",
            "-nan",
            "inf",
            "-inf",
            "1e309",
            "1e-400",
            "4294967296",
            "18446744073709551617",
            "9" * 400,
            "0x10",
            "1_000",
            "1e3",
            "0.5",
            " 3",
            "３",
            "\0",
            "a\0b",
            "#",
            "#0",
            "x#-1",
            "/",
            "/etc/passwd",
            "/dev/zero",
            "..",
            "-",
            "--",
            "k=",
            "=v",
            "a=b=c",
            "initial_samples=0",
            "sampler=cma",
            "\u2028",
        ]
    ),
    st.text(max_size=12),
    st.integers(-(2**70), 2**70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


COMMANDS = _commands()
#: Options that take a value, per command (their values are what is fuzzed).
VALUED = {
    name: sorted(
        opt
        for action in parser._actions
        if action.option_strings and action.nargs != 0 and action.dest != "help"
        for opt in action.option_strings
        if opt.startswith("--")
    )
    for name, parser in COMMANDS.items()
}


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
@pytest.mark.slow
def test_any_option_value_parses_or_is_a_usage_error(data: st.DataObject) -> None:
    """Every value-taking option of every command, given any value: the parser accepts it or
    exits with status 2 and a message; no other exception."""
    command = data.draw(st.sampled_from(sorted(c for c in VALUED if VALUED[c])))
    options = data.draw(st.lists(st.sampled_from(VALUED[command]), min_size=1, max_size=3))
    argv = [command, PEG] if command not in ("lsp", "pareto", "validate") else [command]
    if command in ("pareto", "validate"):
        argv.append(str(ROOT))
    for opt in options:
        argv += [opt, data.draw(NASTY)]
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            _parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2, (argv, err.getvalue())
        assert "error:" in err.getvalue(), argv


# ---- run directories -------------------------------------------------------------------

RUN_FILES = ("evaluations.csv", "run.json", "summary.json")


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real finished run: 3 evaluations of 1 world, 0.1 s episodes, random search."""
    out = tmp_path_factory.mktemp("fuzz") / "run"
    r = skilang(
        "learn", PEG, "--evaluations", "3", "--worlds", "1", "--episode", "0.1", "--workers",
        "1", "--optimizer", "random", "--out", str(out), "--quiet",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return out


@st.composite
def damaged(draw: st.DrawFn, original: bytes) -> bytes:
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "line", "replace"]))
        i = draw(st.integers(0, max(len(data) - 1, 0)))
        if op == "flip" and data:
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            data[i:i] = draw(st.sampled_from([b",", b"\n", b'"', b"\0", b"\xff", b"nan", b"-1"]))
        elif op == "delete" and data:
            del data[i : i + draw(st.integers(1, 8))]
        elif op == "truncate":
            del data[i:]
        elif op == "line":
            lines = bytes(data).split(b"\n")
            j = draw(st.integers(0, len(lines) - 1))
            lines.insert(j, lines[j])  # a duplicated line (a repeated id, a second header)
            data = bytearray(b"\n".join(lines))
        elif op == "replace":
            data[i : i + 4] = draw(st.sampled_from([b"1e99", b"true", b"null", b"[]", b"{}"]))
    return bytes(data)


@pytest.mark.slow
@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_a_damaged_run_directory_is_read_or_refused_cleanly(
    finished_run: Path, tmp_path: Path, data: st.DataObject
) -> None:
    """One of the run's files damaged at random: `skilang pareto`, `skilang run --policy` (up to
    reading the policy) and `skilang learn --resume` (no new evaluation asked for) succeed or
    say `error: ...` with exit 1; a resume that succeeds has the whole budget recorded."""
    name = data.draw(st.sampled_from(RUN_FILES))
    copy = Path(tempfile.mkdtemp(dir=tmp_path)) / "run"
    shutil.copytree(finished_run, copy)
    original = (finished_run / name).read_bytes()
    (copy / name).write_bytes(data.draw(damaged(original)))
    commands = [
        ["pareto", str(copy)],
        ["evaluate", PEG, "--policy", f"{copy}#0", "--episodes", "1", "--episode", "0.05",
         "--starts", "known", "--workers", "1", "--out", str(tmp_path / "evaluate")],
        ["learn", "--resume", str(copy), "--evaluations", "3", "--quiet"],
    ]  # fmt: skip
    for argv in commands:
        code, err = cli_in_process(argv)
        assert code in (0, 1), (argv, code, err)
        assert "Traceback" not in err, (argv, err)
        if code == 1:
            assert "error:" in err, (argv, err)
    if code == 0:
        # a resume that went through leaves the whole budget recorded, one row per id
        # rows end in "\n" only: a damaged field may hold a form feed, which splitlines splits at
        rows = [r for r in (copy / "evaluations.csv").read_text().split("\n")[1:] if r]
        assert sorted(int(r.split(",", 1)[0]) for r in rows) == [0, 1, 2], rows
