"""`skilang lsp` under a real editor: Neovim's built-in LSP client, headless.

tests/nvim/test.lua opens a task with an error in Neovim (configured by tests/nvim/init.lua),
hovers a skill, goes to its definition in the standard library, fixes the error by editing the
buffer and completes inside the `learn` block; this file writes its plan, runs Neovim and
checks what Neovim received against the compiler (`skilang check --format json`). Skipped with
the reason where Neovim (>= 0.7) is not installed (`bash .ci/nvim.sh` installs it).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
import lsp_bench  # noqa: E402

NVIM_DIR = ROOT / "tests" / "nvim"
TASK = ROOT / "tasks" / "peg_in_hole.sk"
STDLIB = ROOT / "stdlib_skills" / "manipulation.sk"
MIN_VERSION = (0, 7)
#: A line for the task's learn block that names a standard-library skill.
_FREE = "    free go_to_linear.speed in [0.05, 0.3] m/s\n"


def nvim_or_skip() -> str:
    """The `nvim` executable, or a skip saying why there is none fit to use."""
    nvim = shutil.which("nvim")
    if nvim is None:
        pytest.skip("Neovim not found: `nvim` is not on the PATH (bash .ci/nvim.sh installs it)")
    head = subprocess.run(
        [nvim, "--version"], capture_output=True, text=True, timeout=30, check=False
    ).stdout.split("\n", 1)[0]
    m = re.search(r"v(\d+)\.(\d+)", head)
    if m is None or (int(m[1]), int(m[2])) < MIN_VERSION:
        pytest.skip(f"Neovim >= 0.7 is needed for its LSP client; found {head!r}")
    return nvim


def server_command() -> list[str]:
    """This environment's `skilang lsp` (the console script where it is installed)."""
    script = Path(sys.executable).parent / "skilang"
    if script.is_file():
        return [str(script), "lsp"]
    return [sys.executable, "-m", "skilang.cli", "lsp"]


# ---- the editor -----------------------------------------------------------------------------


def run_nvim(script: Path, env: dict[str, str], tmp: Path, timeout: float = 180) -> Any:
    """Runs `script` in headless Neovim with tests/nvim/init.lua; the JSON it wrote."""
    out = tmp / "nvim-out.json"
    home = tmp / "nvim-home"  # Neovim's log, state and cache stay in the test's folder
    full = {
        **os.environ,
        **{f"XDG_{d}_HOME": str(home / d.lower()) for d in ("CONFIG", "DATA", "STATE", "CACHE")},
        "SKILANG_NVIM_CMD": json.dumps(server_command()),
        "SKILANG_NVIM_OUT": str(out),
        **env,
    }
    proc = subprocess.run(
        lsp_bench.nvim_argv(nvim_or_skip(), script),
        cwd=ROOT,
        env=full,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert out.exists(), f"Neovim wrote no results (exit {proc.returncode}): {proc.stderr[-2000:]}"
    result = json.loads(out.read_text())
    assert "error" not in result, result["error"]
    return result


def _at(lines: list[str], needle: str) -> tuple[int, int]:
    """The 0-based line and the byte column of the first `needle`."""
    n = next(i for i, s in enumerate(lines) if needle in s)
    return n, len(lines[n][: lines[n].index(needle)].encode())


def _units(text: str, encoding: str) -> int:
    return len(text.encode(encoding)) // (2 if encoding == "utf-16-le" else 1)


def checked(path: Path) -> list[dict[str, Any]]:
    """`skilang check --format json` of `path`: its diagnostics for that file."""
    proc = subprocess.run(
        [*server_command()[:-1], "check", "--format", "json", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    return [d for d in json.loads(proc.stdout)["diagnostics"] if Path(d["file"]) == path]


def test_neovim_diagnostics_hover_definition_and_completion(tmp_path: Path) -> None:
    # The task with an unknown type after non-ASCII text on its line (so that columns differ
    # in code points, UTF-16 units and bytes) and a skill named in its learn block.
    text = TASK.read_text()
    text = text.replace("    box: HoleBox {", "    /* größe 😀 */ box: HoleBoxx {", 1)
    text = text.replace("    evaluations 400\n", "    evaluations 400\n" + _FREE, 1)
    assert "HoleBoxx" in text and _FREE in text
    path = tmp_path / "peg.sk"
    path.write_text(text)
    lines = text.split("\n")
    expected = checked(path)
    assert [d["code"] for d in expected] == ["E202"]

    hover_line, hover_col = _at(lines, "go_to_linear.speed")
    fix_line, fix_col = _at(lines, "HoleBoxx")
    complete_line = next(i for i, s in enumerate(lines) if "objective force" in s)
    plan = {
        "file": str(path),
        "hover": {"line": hover_line, "col": hover_col + 3},
        "fix": {"line": fix_line, "col": fix_col, "end_col": fix_col + 8, "text": "HoleBox"},
        "complete": {"line": complete_line, "text": "    "},
    }
    plan_file = tmp_path / "plan.json"
    plan_file.write_text(json.dumps(plan))
    got = run_nvim(NVIM_DIR / "test.lua", {"SKILANG_NVIM_PLAN": str(plan_file)}, tmp_path)

    assert got["filetype"] == "skilang"
    assert got["offset_encoding"] == "utf-16"
    # diagnostics: those of `skilang check`, at its line and column, in Neovim's byte columns
    # and in the protocol's UTF-16 units
    assert [(d["code"], d["message"]) for d in got["opened"]["lsp"]] == [
        (d["code"], d["message"]) for d in expected
    ]
    for want, lsp_d, vim_d in zip(
        expected, got["opened"]["lsp"], got["opened"]["vim"], strict=True
    ):
        line = lines[want["line"] - 1]
        start, end = want["column"] - 1, want["end_column"]  # code points, end exclusive
        assert lsp_d["range"]["start"] == {
            "line": want["line"] - 1,
            "character": _units(line[:start], "utf-16-le"),
        }
        assert lsp_d["range"]["end"]["character"] == _units(line[:end], "utf-16-le")
        assert (vim_d["lnum"], vim_d["col"], vim_d["end_col"]) == (
            want["line"] - 1,
            _units(line[:start], "utf-8"),
            _units(line[:end], "utf-8"),
        )
        assert line.encode()[vim_d["col"] : vim_d["end_col"]] == b"HoleBoxx"
        assert vim_d["code"] == want["code"] and vim_d["severity"] == 1  # vim's ERROR

    # hover on the skill: its signature and its parameter
    hover = got["hover"]["value"]
    assert "skill go_to_linear(arm: Arm, from: Location, to: Pose)" in hover
    # (the task does not check yet, so the parameters are shown as declared)
    assert "param speed: real in [0.02, 0.5] m/s = 0.15" in hover

    # definition: the skill's name in the standard library, where Neovim jumped
    stdlib_lines = STDLIB.read_text().split("\n")
    def_line, def_col = _at(stdlib_lines, "skill go_to_linear(")
    def_col += len("skill ")
    location = got["definition"][0] if isinstance(got["definition"], list) else got["definition"]
    assert Path(location["uri"].removeprefix("file://")).resolve() == STDLIB.resolve()
    assert location["range"]["start"] == {"line": def_line, "character": def_col}
    assert Path(got["jumped"]["file"]).resolve() == STDLIB.resolve()
    assert (got["jumped"]["line"], got["jumped"]["col"]) == (def_line, def_col)

    # the fix, typed into the buffer: the diagnostics of exactly that version are empty
    assert got["fixed"]["version"] == got["fixed"]["tick"]
    assert got["fixed"]["lsp"] == []

    # completion on a new line in the learn block: learn settings, reward terms, skills
    labels = {item["label"]: item["detail"] for item in got["completion"]}
    assert labels.get("evaluations") == "learn setting"
    assert labels.get("task_completion") == "reward term"
    assert labels.get("applied_wrench") == "reward term"
    assert labels.get("go_to_linear") == "skill"
    assert "HoleBox" not in labels  # types are not offered in a learn block


# ---- the keystroke benchmark (benchmarks/lsp_bench.py) -----------------------------------------


@pytest.mark.parametrize("client", ["lsp", "nvim"])
def test_keystroke_benchmark_times_the_diagnostics_of_each_version(
    client: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if client == "nvim":
        nvim_or_skip()
    out = tmp_path / "bench.json"
    argv = ["--keys", "3", "--warmup", "1", "--client", client, "--json", str(out)]
    assert lsp_bench.main(argv) == 0
    figures = json.loads(out.read_text())
    # the largest example task
    assert figures["task"] == lsp_bench.largest_task().relative_to(lsp_bench.ROOT).as_posix()
    # every keystroke was answered by the diagnostics of exactly its version
    assert figures["versioned"] is True
    assert figures["latency"]["n"] == 3 and figures["check_file"]["n"] == 3
    assert figures["latency"]["min_ms"] > 0
    assert "keystroke -> publishDiagnostics" in capsys.readouterr().out
