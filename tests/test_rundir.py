"""The run directory and the learning loop under hostile conditions: one writer (a lock), torn
and damaged evaluations.csv, full disks, kill -9 (in mid-write too), validated run.json,
resumes that never repeat an evaluation, determinism with several workers, and no process of
a killed learner left behind. Real episodes on tiny budgets (0.2 s, 1 world)."""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import pytest
from helpers import children, rows, skilang
from hypothesis import given, settings
from hypothesis import strategies as st

from skilang.compiler import compile_file
from skilang.runtime.learning import records
from skilang.runtime.learning.evaluation import Evaluation, WorldOutcome
from skilang.runtime.learning.loop import LearnError, learn
from skilang.runtime.learning.records import (
    RunDirectory,
    RunDirectoryError,
    RunLock,
    RunSettings,
)
from skilang.runtime.learning.space import SearchSpace

ROOT = Path(__file__).resolve().parent.parent
PEG = str(ROOT / "tasks" / "peg_in_hole.sk")
TIMING = ("wall_s", "optimizer_s")  # the columns that may differ between equal runs
TINY = {"worlds": 1, "episode_s": 0.2}


@pytest.fixture(scope="module")
def space() -> SearchSpace:
    compiled = compile_file(PEG)
    assert compiled.scenario is not None
    return SearchSpace(compiled.scenario.parameters)


def _evaluation(i: int, force: float = -3.0, error: str = "") -> Evaluation:
    params = {
        "peg_insertion.force": force,
        "peg_insertion.radius": 0.02,
        "peg_insertion.path_velocity": 0.05,
    }
    worlds = [
        WorldOutcome(2 * i, "success", True, {}, 1.0),
        WorldOutcome(2 * i + 1, "timeout", False, {}, 2.0),
    ]
    return Evaluation(i, params, {"insertion": 10.0 + i, "force": 3.5}, worlds, 0.5, 3.0, error)


def _directory(path: Path, space: SearchSpace, n: int) -> RunDirectory:
    run = RunDirectory(path, space, ["insertion", "force"])
    path.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        run.append(_evaluation(i, error="line\nbreak\r" if i == 1 else ""), 0.001)
    return run


def _settings(**changes: Any) -> dict[str, Any]:
    base = RunSettings(
        task_file=PEG, optimizer="random", options={"initial_samples": 2}, seed=1,
        evaluations=4, worlds=1, episode_s=0.2, workers=1, created="now",
    )  # fmt: skip
    return {**json.loads(base.to_json()), **changes}


# ---- evaluations.csv: torn rows, damage ------------------------------------------------------


def test_rows_round_trip_one_line_each(space: SearchSpace, tmp_path: Path) -> None:
    run = _directory(tmp_path, space, 3)
    got = run.read()
    assert [ev.id for ev, _ in got] == [0, 1, 2]
    assert got[1][0].error == "line break "  # one row is one line of the file
    assert got[2][0].objectives == {"insertion": 12.0, "force": 3.5}
    assert run.evaluations_path.read_bytes().count(b"\n") == 4


def test_why_each_world_failed_round_trips(space: SearchSpace, tmp_path: Path) -> None:
    run = RunDirectory(tmp_path, space, ["insertion", "force"])
    ev = _evaluation(0)
    ev.worlds[1].failed_step = "step 4 peg_insertion(arm, peg, box, above)"
    ev.worlds[1].message = "limit touchdown 41.2 N > 30 N in step 4 peg_insertion(...); a\nb"
    run.append(ev, 0.0)
    ((got, _),) = run.read()
    assert (got.worlds[1].failed_step, got.worlds[1].message) == (
        "step 4 peg_insertion(arm, peg, box, above)",
        "limit touchdown 41.2 N > 30 N in step 4 peg_insertion(...); a\nb",
    )
    assert got.worlds[0].message == "" and run.evaluations_path.read_bytes().count(b"\n") == 2


@pytest.mark.parametrize(
    "reasons",
    ['{"0":["s","m"]}', '{"7":["s","m"]}', '["s"]', '{"1":["s"]}', '{"1":[1,"m"]}', "{", "[" * 99],
)
def test_a_damaged_reasons_field_is_refused(
    reasons: str, space: SearchSpace, tmp_path: Path
) -> None:
    run = _directory(tmp_path, space, 1)
    with run.evaluations_path.open(newline="") as f:
        header, row = list(csv.reader(f))
    row[header.index("reasons")] = reasons
    with run.evaluations_path.open("w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows([header, row])
    with pytest.raises(RunDirectoryError, match=r"evaluations.csv:2: reasons "):
        run.read()


def test_a_torn_last_row_is_reported_cut_and_rerun(space: SearchSpace, tmp_path: Path) -> None:
    run = _directory(tmp_path, space, 3)
    whole = run.evaluations_path.read_bytes()
    row = run._encode([run.row(_evaluation(3), 0.0)])
    run.evaluations_path.write_bytes(whole + row[: len(row) // 2])  # what a kill mid-write leaves
    assert len(run.read()) == 3  # read-only: left out, left in the file
    got, warning = run.recover()
    assert [ev.id for ev, _ in got] == [0, 1, 2]
    assert warning is not None and "evaluations.csv:5:" in warning and "torn" in warning
    assert run.evaluations_path.read_bytes() == whole  # cut back to the last complete row
    run.append(_evaluation(3), 0.0)
    assert [ev.id for ev, _ in run.read()] == [0, 1, 2, 3]
    # a torn header (the disk filled at the first row, or a kill then)
    run.evaluations_path.write_bytes(b"id,peg_ins")
    assert run.recover()[0] == [] and run.evaluations_path.read_bytes() == b""


@settings(max_examples=25, deadline=None)
@given(st.data())
def test_a_cut_anywhere_keeps_every_complete_row(
    space: SearchSpace, tmp_path_factory: Any, data: Any
) -> None:
    path = tmp_path_factory.mktemp("cut")
    run = _directory(path, space, 4)
    whole = run.evaluations_path.read_bytes()
    cut = data.draw(st.integers(0, len(whole)))
    run.evaluations_path.write_bytes(whole[:cut])
    got, warning = run.recover()
    complete = whole[:cut].count(b"\n")
    assert [ev.id for ev, _ in got] == list(range(max(complete - 1, 0)))
    assert (warning is None) == (cut == 0 or whole[cut - 1 : cut] == b"\n")
    assert whole.startswith(run.evaluations_path.read_bytes())


def test_an_empty_file_is_a_run_with_no_rows(space: SearchSpace, tmp_path: Path) -> None:
    run = _directory(tmp_path, space, 0)
    run.evaluations_path.write_bytes(b"")  # a full disk at the first row (older versions)
    assert run.recover() == ([], None)
    run.append(_evaluation(0), 0.0)
    assert [ev.id for ev, _ in run.read()] == [0]


def _damaged(run: RunDirectory, line: int, text: str | None) -> None:
    lines = run.evaluations_path.read_text().splitlines(keepends=True)
    if text is None:
        del lines[line - 1]
    else:
        lines[line - 1] = text + "\r\n"
    run.evaluations_path.write_text("".join(lines))


@pytest.mark.parametrize(
    ("line", "edit", "expected"),
    [
        (3, lambda row: row[: len(row) // 2], ":3: a damaged row"),  # a cut inside the file
        (3, lambda row: "", ":3: a damaged row"),
        (1, lambda row: row.replace("force", "farce"), ":1: not this run's columns"),
        (3, lambda row: "0" + row[1:], ":3: id 0 repeats line 2"),
        (3, lambda row: "x" + row[1:], ":3: id 'x': not a non-negative integer"),
        (2, lambda row: row.replace("-3.0", "-30", 1), ":2: peg_insertion.force '-30': outside"),
        (2, lambda row: row.replace("-3.0", "nan", 1), ":2: peg_insertion.force 'nan': not a"),
        (2, lambda row: row.replace("10.0", "ten", 1), ":2: insertion 'ten': not a number"),
        (2, lambda row: row.replace("0:success", "0success"), ":2: statuses"),
        (2, lambda row: row.replace(",1,2,", ",2,2,"), ":2: successes"),
    ],
)  # fmt: skip
def test_other_damage_is_refused_with_file_and_line(
    space: SearchSpace, tmp_path: Path, line: int, edit: Callable[[str], str], expected: str
) -> None:
    run = _directory(tmp_path, space, 3)
    original = run.evaluations_path.read_text().splitlines()[line - 1]
    _damaged(run, line, edit(original))
    with pytest.raises(RunDirectoryError, match=re.escape("evaluations.csv" + expected)):
        run.recover()


# ---- full disks ------------------------------------------------------------------------------


def _full_disk(monkeypatch: pytest.MonkeyPatch, name: str, after: Callable[[], bool]) -> None:
    """os.write to a file called `name` (or its tmp) writes half and fails with ENOSPC once
    `after()` is true: a disk filling in mid-row."""
    real = os.write

    def write(fd: int, data: Any) -> int:
        target = Path(os.readlink(f"/proc/self/fd/{fd}")).name
        # the file itself, or the temporary file its new content goes to (.NAME.XXXX.tmp)
        if (
            re.fullmatch(rf"{re.escape(name)}|\.{re.escape(name)}\.[0-9a-f]+\.tmp", target)
            and after()
        ):
            if len(data) > 1:
                real(fd, bytes(data)[: len(data) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd, data)

    monkeypatch.setattr(os, "write", write)


def test_a_full_disk_loses_no_row_and_leaves_none_half_written(
    space: SearchSpace, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = _directory(tmp_path, space, 2)
    before = run.evaluations_path.read_bytes()
    _full_disk(monkeypatch, "evaluations.csv", lambda: True)
    with pytest.raises(RunDirectoryError, match="evaluation 2 not recorded: No space left"):
        run.append(_evaluation(2), 0.0)
    assert run.evaluations_path.read_bytes() == before
    monkeypatch.undo()
    run.append(_evaluation(2), 0.0)
    assert [ev.id for ev, _ in run.read()] == [0, 1, 2]


@pytest.mark.slow
def test_a_run_stopped_by_a_full_disk_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Real run, in-process: the disk fills at the first row (a 0-byte file), then at the
    third, then at the summary: each stops the run with a clear error, keeps every row it
    reported, and a resume once there is room completes it."""
    out, reported = tmp_path / "run", []
    opts = {"options": {"initial_samples": 2}, "optimizer": "random", "workers": 1, **TINY}

    _full_disk(monkeypatch, "evaluations.csv", lambda: True)
    with pytest.raises(LearnError, match=r"evaluation 0 not recorded: No space left.*--resume"):
        learn(PEG, out=out, evaluations=5, **opts)  # type: ignore[arg-type]
    assert (out / "evaluations.csv").read_bytes() == b""
    monkeypatch.undo()

    _full_disk(monkeypatch, "evaluations.csv", lambda: len(reported) >= 2)
    with pytest.raises(LearnError, match=r"evaluation 2 not recorded.*2 evaluations recorded"):
        learn(resume=out, on_progress=lambda p: reported.append(p.done))
    assert [int(r["id"]) for r in rows(out)] == [0, 1] == list(range(len(reported)))
    assert json.loads((out / "run.json").read_text())["recorded"] == 2
    monkeypatch.undo()

    _full_disk(monkeypatch, "summary.json", lambda: True)
    with pytest.raises(LearnError, match="5 evaluations are recorded, but the summary"):
        learn(resume=out)
    monkeypatch.undo()
    result = learn(resume=out)
    assert result.summary["evaluations"] == 5
    assert [int(r["id"]) for r in rows(out)] == list(range(5))


@pytest.mark.slow
def test_a_real_full_disk_stops_the_run_and_it_resumes(tmp_path: Path) -> None:
    """A learner on a small tmpfs that fills up mid-run (a filler file takes the rest): exit
    1 with one error line, every row kept whole; once space is back, --resume completes it."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(disk)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        out = disk / "run"
        learner = _learner(out, "--evaluations", "60", "--workers", "1")
        _wait_for(lambda: _recorded(out) >= 2, "the learner recorded nothing")
        filler = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)
        with contextlib.suppress(OSError):
            while True:
                os.write(filler, b"\0" * 4096)
        os.close(filler)
        _, stderr = learner.communicate(timeout=300)
        assert learner.returncode == 1, stderr
        lines = stderr.decode().strip().splitlines()
        assert "Traceback" not in stderr.decode()
        assert lines[-1].startswith("error: ") and "No space left on device" in lines[-1]
        assert f"--resume {out}" in lines[-1]
        before = rows(out)
        assert 2 <= len(before) < 60
        assert (out / "evaluations.csv").read_bytes().endswith(b"\n")
        (disk / "filler").unlink()
        resumed = skilang("learn", "--resume", str(out), "--quiet")
        assert resumed.returncode == 0, resumed.stderr
        after = rows(out)
        assert after[: len(before)] == before
        assert [int(r["id"]) for r in after] == list(range(60))
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


# ---- run.json --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"seed": -1}, "field 'seed': Input should be greater than or equal to 0 (got -1)"),
        ({"seed": 2**40}, "field 'seed'"),
        ({"seed": "1"}, "field 'seed': Input should be a valid integer"),
        ({"seed": 1.5}, "field 'seed'"),
        ({"optimizer": "bayes"}, "field 'optimizer': unknown optimiser 'bayes'"),
        ({"options": {"initial_samples": [1]}}, "field 'options.initial_samples"),
        ({"options": "many"}, "field 'options'"),
        (
            {"options": {"sampler": "gp2"}, "optimizer": "optuna"},
            "field 'options': optuna option 'sampler'",
        ),
        ({"options": {"initial_samples": 0}}, "field 'options': random option 'initial_samples'"),
        ({"options": {"colour": 1}}, "field 'options': unknown optimizer option 'colour'"),
        ({"episode_s": 1e9}, "field 'episode_s': Input should be less than or equal to 3600"),
        ({"workers": 10**6}, "field 'workers'"),
        ({"evaluations": 0}, "field 'evaluations'"),
        ({"worlds": -2}, "field 'worlds'"),
        ({"episode_s": "inf"}, "field 'episode_s'"),
        ({"executor": "slurm"}, "field 'executor': unknown executor"),
        ({"recorded": -1}, "field 'recorded'"),
        ({"colour": "red"}, "field 'colour': Extra inputs are not permitted"),
        ({"task_file": None}, "field 'task_file'"),
    ],
)
def test_a_bad_run_json_names_the_file_and_field(
    tmp_path: Path, changes: dict[str, Any], expected: str
) -> None:
    (tmp_path / "run.json").write_text(json.dumps(_settings(**changes)))
    with pytest.raises(RunDirectoryError, match=re.escape(f"run.json: {expected}")):
        RunDirectory.read_settings(tmp_path)
    with pytest.raises(LearnError, match=r"run.json: field"):
        learn(resume=tmp_path)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('{\n  "seed": 1,,\n}', r"run.json:2:13: Expecting property name"),
        ("[1, 2]", "run.json: not a JSON object"),
        ('{"seed": NaN}', "run.json: field 'task_file': Field required"),
        ("\xff", "run.json: not UTF-8"),
    ],
)
def test_an_unreadable_run_json_is_located(tmp_path: Path, text: str, expected: str) -> None:
    (tmp_path / "run.json").write_bytes(text.encode("latin-1"))
    with pytest.raises(RunDirectoryError, match=expected):
        RunDirectory.read_settings(tmp_path)


def test_older_run_json_stays_readable(tmp_path: Path) -> None:
    from skilang.schema import DEFAULT_OPTIMIZER

    old = _settings()
    for field in ("executor", "address", "recorded"):
        del old[field]
    old["optimizer"] = "default"
    (tmp_path / "run.json").write_text(json.dumps(old))
    got = RunDirectory.read_settings(tmp_path)
    assert (got.executor, got.recorded, got.optimizer) == ("local", 0, DEFAULT_OPTIMIZER)


def test_rows_lost_from_the_file_are_not_silently_rerun(space: SearchSpace, tmp_path: Path) -> None:
    """run.json counts the recorded rows: a deleted evaluations.csv, or one cut at a row
    boundary, is refused instead of restarting at the cut."""
    _directory(tmp_path, space, 3)
    (tmp_path / "run.json").write_text(json.dumps(_settings(recorded=3)))
    lines = (tmp_path / "evaluations.csv").read_bytes().splitlines(keepends=True)
    (tmp_path / "evaluations.csv").write_bytes(b"".join(lines[:3]))
    with pytest.raises(LearnError, match=r"evaluations.csv holds 2, but .*run.json records 3"):
        learn(resume=tmp_path)
    (tmp_path / "evaluations.csv").unlink()
    with pytest.raises(LearnError, match=r"evaluations.csv is missing, but .*records 3"):
        learn(resume=tmp_path)


def test_a_refused_resume_leaves_a_torn_last_row_as_it_was(
    space: SearchSpace, tmp_path: Path
) -> None:
    """docs/learning.md: refused damage leaves the file unchanged. The torn last row used to be
    cut before the refusal; now it is cut only once the resume goes ahead."""
    run = _directory(tmp_path, space, 3)
    row = run._encode([run.row(_evaluation(3), 0.0)])
    with run.evaluations_path.open("ab") as f:
        f.write(row[: len(row) // 2])  # what a kill mid-write leaves
    (tmp_path / "run.json").write_text(json.dumps(_settings(recorded=4)))
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(LearnError, match=r"evaluations.csv holds 3, but .*run.json records 4"):
        learn(resume=tmp_path)
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.name != "run.lock"}
    assert after == before  # the torn row, run.json: byte for byte


def test_the_lock_is_taken_only_on_a_run_directory(tmp_path: Path) -> None:
    (tmp_path / "run.json").write_text("[[[")
    with pytest.raises(LearnError, match=r"run.json:1:4: Expecting value"):
        learn(resume=tmp_path)
    assert sorted(os.listdir(tmp_path)) == ["run.json"]


# ---- one writer ------------------------------------------------------------------------------


def test_the_lock_admits_one_writer(tmp_path: Path) -> None:
    first = RunLock.acquire(tmp_path)
    busy = f"being written by another skilang learn (pid {os.getpid()})"
    with pytest.raises(RunDirectoryError, match=re.escape(busy)):
        RunLock.acquire(tmp_path)
    first.release()
    RunLock.acquire(tmp_path).release()


def _learner(
    out: Path, *options: str, env: dict[str, str] | None = None
) -> subprocess.Popen[bytes]:
    cmd = [
        sys.executable, "-m", "skilang.cli", "learn", PEG, "--worlds", "1", "--episode", "0.2",
        "--optimizer", "random", "--out", str(out), "--quiet", *options,
    ]  # fmt: skip
    return subprocess.Popen(
        cmd, cwd=ROOT, env={**os.environ, **(env or {})}, stderr=subprocess.PIPE
    )


def _wait_for(condition: Callable[[], bool], what: str, timeout: float = 240) -> None:
    deadline = time.time() + timeout
    while not condition():
        assert time.time() < deadline, what
        time.sleep(0.05)


def _recorded(out: Path) -> int:
    try:
        return len(rows(out))
    except OSError:
        return 0


@pytest.mark.slow
def test_sigterm_stops_a_learner_as_ctrl_c_does(tmp_path: Path) -> None:
    """SIGTERM (the console's stop) in mid-run, one worker (the episodes and their OSQP solves in
    the learner's own process): exit 130 with the resume hint and the rows kept, each of 3
    times; then --resume continues."""
    for k in range(3):
        out = tmp_path / f"run{k}"
        learner = _learner(out, "--evaluations", "100000", "--workers", "1")
        _wait_for(lambda: _recorded(out) >= 2, "the learner recorded nothing")  # noqa: B023
        learner.send_signal(signal.SIGTERM)
        _, err = learner.communicate(timeout=60)
        assert learner.returncode == 130, err.decode(errors="replace")
        assert b"interrupted: continue with --resume" in err
    done = _recorded(out)
    resumed = skilang("learn", "--resume", str(out), "--quiet", "--evaluations", str(done + 2))
    assert resumed.returncode == 0, resumed.stderr
    assert [int(r["id"]) for r in rows(out)] == list(range(done + 2))


@pytest.mark.slow
def test_a_second_learner_on_a_running_directory_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "run"
    first = _learner(out, "--evaluations", "100000", "--workers", "1")
    try:
        _wait_for(lambda: _recorded(out) >= 1, "the first learner recorded nothing")
        for args in (["--resume", str(out)], [PEG, "--out", str(out)]):
            second = skilang("learn", *args, "--quiet")
            assert second.returncode == 1, second.stderr
            lines = second.stderr.strip().splitlines()
            assert len(lines) == 1 and "being written by another skilang learn (pid" in lines[0]
        assert first.poll() is None
    finally:
        first.kill()
        first.wait()
    ids = [int(r["id"]) for r in rows(out)]
    assert ids == list(range(len(ids)))


# ---- kill -9 ---------------------------------------------------------------------------------


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        for child in children(todo.pop()):
            out.append(child)
            todo.append(child)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("executor", "optimizer"), [("local", "random"), ("ray", "random"), ("local", "hypermapper")]
)
def test_no_process_of_a_killed_learner_outlives_it(
    tmp_path: Path, executor: str, optimizer: str
) -> None:
    """kill -9 of the learner alone (not its process group), 2 workers: its pool workers, the
    forkserver and multiprocessing's resource tracker (local), or its private Ray instance with
    its agents and workers (ray), and the HyperMapper process, are gone within 5 s."""
    if executor == "ray":
        pytest.importorskip("ray")
    out = tmp_path / "run"
    learner = _learner(
        out,
        *("--evaluations", "100000", "--workers", "2", "--executor", executor),
        *("--optimizer", optimizer),
    )
    try:
        _wait_for(lambda: _recorded(out) >= 2, "the learner recorded nothing")
        family = _descendants(learner.pid)
        assert len(family) >= 3, family  # e.g. two workers, their forkserver, the tracker
    finally:
        learner.kill()
        learner.wait()
    deadline = time.time() + 5.0
    while any(_alive(p) for p in family) and time.time() < deadline:
        time.sleep(0.1)
    left = [p for p in family if _alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, f"still running 5 s after the kill: {left}"


def _table(out: Path) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k not in TIMING} for row in rows(out)]


@pytest.mark.slow
def test_a_kill_in_mid_write_is_repaired_and_the_row_rerun(tmp_path: Path) -> None:
    """The learner (2 workers) writes half of row 3 and kills itself (SIGKILL): the resume warns,
    cuts the torn row, runs evaluation 3 again and ends with the rows of an uninterrupted run."""
    killed, whole = tmp_path / "killed", tmp_path / "whole"
    victim = _learner(
        killed, "--evaluations", "6", "--workers", "2", env={records.TORN_ROW_ENV: "3"}
    )
    victim.wait(timeout=300)
    assert victim.returncode == -signal.SIGKILL
    assert not (killed / "evaluations.csv").read_bytes().endswith(b"\n")
    assert [int(r["id"]) for r in rows(killed)[:3]] == [0, 1, 2]
    resumed = skilang("learn", "--resume", str(killed), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert "evaluations.csv:5: the last row was torn" in resumed.stderr
    reference = _learner(whole, "--evaluations", "6", "--workers", "2")
    assert reference.wait(timeout=300) == 0
    assert _table(killed) == _table(whole)


# ---- resume and determinism ------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("optimizer", ["random", "optuna"])
def test_a_resumed_two_worker_run_repeats_nothing(tmp_path: Path, optimizer: str) -> None:
    """kill -9 of the whole process group in mid-run (2 workers, evaluations in flight), then
    --resume: ids 0..n-1, each once, and no parameter set evaluated twice. The budget leaves
    room for the evaluations that finish between the poll that sees 5 rows and the kill (a fast
    machine ran all of 14 in that gap)."""
    out, total = tmp_path / "run", 60
    learner = subprocess.Popen(
        [sys.executable, "-m", "skilang.cli", "learn", PEG, "--worlds", "1", "--episode", "0.2",
         "--optimizer", optimizer, "--out", str(out), "--quiet", "--evaluations", str(total),
         "--workers", "2"],
        cwd=ROOT, start_new_session=True,
    )  # fmt: skip
    _wait_for(lambda: _recorded(out) >= 5, "the learner recorded nothing")
    os.killpg(learner.pid, signal.SIGKILL)
    learner.wait()
    before = rows(out)
    assert 5 <= len(before) < total
    resumed = skilang("learn", "--resume", str(out), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    after = rows(out)
    assert after[: len(before)] == before
    assert [int(r["id"]) for r in after] == list(range(total))
    names = [k for k in after[0] if k.startswith("peg_insertion.")]
    sets = [tuple(r[n] for n in names) for r in after]
    assert len(set(sets)) == len(sets)


class _Reordered:
    """An executor whose results come back late by `delay(id)` seconds: the real pool's
    evaluations, in a finishing order of the test's choosing."""

    def __init__(self, inner: Any, delay: Callable[[int], float]) -> None:
        self.inner, self.delay, self.workers = inner, delay, inner.workers

    def submit(self, request: Any) -> Future[Evaluation]:
        late: Future[Evaluation] = Future()

        def forward(done: Future[Evaluation]) -> None:
            def settle() -> None:
                if done.exception() is not None:
                    late.set_exception(done.exception())  # type: ignore[arg-type]
                else:
                    late.set_result(done.result())

            threading.Timer(self.delay(request.id), settle).start()

        self.inner.submit(request).add_done_callback(forward)
        return late

    def shutdown(self) -> None:
        self.inner.shutdown()


@pytest.mark.slow
@pytest.mark.parametrize("optimizer", ["random", "optuna", "hypermapper"])
def test_the_same_seed_gives_the_same_evaluations(
    tmp_path: Path, optimizer: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two runs, 2 workers, the same seed, opposite finishing orders (the first run's even ids
    come back 0.3 s late, the second's odd ones): the same evaluations.csv but for timing
    columns (past the initial design of 2)."""
    from skilang.runtime.learning import loop

    options: dict[str, Any] = {"initial_samples": 2}
    if optimizer == "hypermapper":
        options["local_search_random_points"] = 200
    n = 6 if optimizer == "hypermapper" else 8
    real = loop.make_executor
    tables = []
    for k in range(2):
        late = lambda i, k=k: 0.3 if i % 2 == k else 0.0  # noqa: E731
        monkeypatch.setattr(loop, "make_executor", lambda *a, late=late: _Reordered(real(*a), late))
        out = tmp_path / f"run{k}"
        learn(
            PEG,
            out=out,
            evaluations=n,
            workers=2,
            seed=5,
            optimizer=optimizer,
            options=options,
            **TINY,  # type: ignore[arg-type]
        )
        tables.append(_table(out))
    assert tables[0] == tables[1]
    assert [int(r["id"]) for r in tables[0]] == list(range(n))


@pytest.mark.slow
def test_a_failing_evaluation_is_recorded_and_the_run_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from skilang.runtime.learning import executor

    real = executor.evaluate

    def flaky(problem: Any, request: Any) -> Evaluation:
        if request.id == 1:
            raise RuntimeError("boom\nsecond line")
        return real(problem, request)

    monkeypatch.setattr(executor, "evaluate", flaky)
    out = tmp_path / "run"
    result = learn(
        PEG, out=out, evaluations=3, workers=1, optimizer="random",
        options={"initial_samples": 2}, **TINY,  # type: ignore[arg-type]
    )  # fmt: skip
    table = rows(out)
    assert [r["id"] for r in table] == ["0", "1", "2"]
    assert table[1]["error"] == "RuntimeError: boom second line"
    assert table[1]["insertion"] == "nan" and table[0]["error"] == ""
    assert result.summary["failed_evaluations"] == 1
