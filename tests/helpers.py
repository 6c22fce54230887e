"""Shared by the tests: the command line as they run it (a real `skilang` process in the
project root) and the hand-picked peg search of docs/runtime.md."""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: A spiral search that inserts the peg in every world (SI units; docs/runtime.md).
SEARCH = {
    "peg_insertion.force": -3.0,
    "peg_insertion.radius": 0.012,
    "peg_insertion.path_velocity": 0.03,
}


def skilang(*args: str, cwd: Path = ROOT, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "skilang.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def learn_tiny(task: Path, out: Path, evaluations: int = 3, episode_s: float = 1.0) -> Path:
    """A real learning run of `task` into `out` on a tiny budget: random search, one world of
    `episode_s` per evaluation."""
    r = skilang(
        "learn", str(task), "--out", str(out), "--quiet", "--evaluations", str(evaluations),
        "--worlds", "1", "--episode", f"{episode_s:g}", "--optimizer", "random",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return out


def start_console(folder: Path, timeout_s: float = 60.0) -> tuple[subprocess.Popen[bytes], str]:
    """A real `skilang serve folder` on a free port, in a session of its own (the caller stops
    it); returns it with its base URL once it accepts connections."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    server = subprocess.Popen(
        [sys.executable, "-m", "skilang", "serve", str(folder), "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return server, f"http://127.0.0.1:{port}/"
        if server.poll() is not None:
            break
        time.sleep(0.1)
    server.kill()
    why = server.stderr.read().decode() if server.stderr else ""
    pytest.fail(f"the console did not start: {why}")


def rows(run: Path) -> list[dict[str, str]]:
    """The rows of a run's evaluations.csv."""
    with (run / "evaluations.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def peg_without_requirement(folder: Path) -> Path:
    """tasks/peg_in_hole.sk without its `require success` line, in `folder`: the tests' short
    episodes never insert, so under the requirement their fronts would be empty."""
    text = (ROOT / "tasks" / "peg_in_hole.sk").read_text()
    kept = [line for line in text.splitlines() if not line.strip().startswith("require ")]
    assert len(kept) == len(text.splitlines()) - 1
    path = Path(folder) / "peg.sk"
    path.write_text("\n".join(kept) + "\n")
    return path


def kill_and_resume(
    out: Path, budget: int, *options: str, task: str = "tasks/peg_in_hole.sk"
) -> list[dict[str, str]]:
    """Starts a real peg learning run (random search, 2 worlds of 6 s) with `options`, kills
    its whole process group (kill -9) once 3 evaluations are recorded, resumes it and checks
    that the budget is complete, the rows before the kill are unchanged and no id repeats.
    Returns the rows recorded before the kill."""
    cmd = [
        sys.executable, "-m", "skilang.cli", "learn", task, "--evaluations",
        str(budget), "--worlds", "2", "--episode", "6", "--optimizer", "random", "--out",
        str(out), "--quiet", *options,
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline:
        if (out / "evaluations.csv").exists() and len(rows(out)) >= 3:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = rows(out)
    assert 3 <= len(before) < budget
    resumed = skilang("learn", "--resume", str(out), "--quiet", timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    after = rows(out)
    assert len(after) == budget
    assert after[: len(before)] == before
    ids = [int(row["id"]) for row in after]
    assert len(set(ids)) == len(ids)
    return before


def cmdline(pid: int) -> bytes:
    """The process's command line (b"" if it is gone); Ray titles its workers ray::<task>."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def children(pid: int) -> list[int]:
    """The processes whose parent is `pid` (Linux /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def assert_same_evaluation(a: Any, b: Any) -> None:
    """Two `Evaluation`s of the same request agree: worlds, statuses, simulated times, values."""
    assert a.id == b.id and a.params == b.params and a.error == b.error == ""
    assert [(w.index, w.status, w.sim_s) for w in a.worlds] == [
        (w.index, w.status, w.sim_s) for w in b.worlds
    ]
    assert a.objectives == pytest.approx(b.objectives, rel=1e-12)


def cli_in_process(argv: list[str]) -> tuple[int, str]:
    """`skilang ARGV` in this process: (exit status, stderr), stdout dropped. Exceptions
    propagate (a traceback is what the fuzz tests look for)."""
    import contextlib
    import io

    from skilang.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 2
    return code, err.getvalue()


#: A pick-and-place task whose arm has a peg tool and holds nothing (W109: no holding fact);
#: with `tool "gripper"` it moves the peg (tests/test_manipulation.py).
PICK_WITH_A_PEG_TOOL = """use stdlib.manipulation
world {
    arm: Arm { start home, tool "peg" }
    home: Pose { joints (0, 0.2652, 0, -1.5307, 0, 1.3456, 0) rad }
    tray: Tray { pose (0.45, -0.2, 0.3) m, size (300, 80, 20) mm }
    a: Pose { relative_to tray, offset (-0.08, 0, 0) m }
    b: Pose { relative_to tray, offset (0.08, 0, 0) m }
    above_a: Pose { relative_to a, offset (0, 0, 0.15) m }
    above_b: Pose { relative_to b, offset (0, 0, 0.15) m }
    peg: Peg { radius 5 mm, length 60 mm }
    at(arm, home)
    hand_empty(arm)
    object_at(peg, a)
    approach_of(above_a, peg)
    approach_of(above_b, b)
}
goal object_at(peg, b), hand_empty(arm)
"""
