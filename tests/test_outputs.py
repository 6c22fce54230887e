"""Writing only what was asked for, all at once, never into a FIFO, every error naming its
file: skilang.fileio's atomic writer (a full disk simulated at os.write, and a real full
tmpfs where this process may mount one), `compile -o`, `learn --out` and `--resume`, the
outputs of `run` (`--series`, `--video`), `export` and `validate`."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import ROOT, peg_without_requirement

from skilang.compiler import OUTPUT_FILES, compile_file
from skilang.fileio import (
    NotRegularFileError,
    atomic_write,
    atomic_write_many,
    check_output,
    error_text,
)
from skilang.frontend import task_hash
from skilang.runtime.learning.loop import LearnError, learn
from skilang.runtime.learning.records import RunSettings
from skilang.runtime.learning.validation_file import write_validation

PUSH = str(ROOT / "tasks" / "push.sk")
PEG = str(ROOT / "tasks" / "peg_in_hole.sk")


def _skilang(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """A real `skilang` process; a FIFO that blocks it fails the test by its timeout."""
    return subprocess.run(
        [sys.executable, "-m", "skilang.cli", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _enospc_after(monkeypatch: pytest.MonkeyPatch, writes: int) -> None:
    """os.write succeeds `writes` times, then fails with ENOSPC (having written half): a disk
    that fills up."""
    real, count = os.write, [0]

    def write(fd: int, data: Any) -> int:
        count[0] += 1
        if count[0] > writes:
            if len(data) > 1:
                real(fd, bytes(data)[: len(data) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd, data)

    monkeypatch.setattr(os, "write", write)


@contextlib.contextmanager
def _full_tmpfs(folder: Path) -> Iterator[Path]:
    """A 1 MiB tmpfs at `folder`, filled up (skipped where this process cannot mount)."""
    folder.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        fd = os.open(folder / ".filler", os.O_WRONLY | os.O_CREAT)
        with contextlib.suppress(OSError):
            while True:
                os.write(fd, b"\0" * 4096)
        os.close(fd)
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


# ---- the atomic writer --------------------------------------------------------------------


def test_a_failed_write_leaves_every_file_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    files = {tmp_path / f"f{i}.txt": f"new {i}\n".encode() for i in range(4)}
    for i, path in enumerate(files):
        if i % 2:
            path.write_text("old\n")
    before = _listing(tmp_path)
    _enospc_after(monkeypatch, 2)  # the third file's write fails
    with pytest.raises(OSError) as info:
        atomic_write_many(files)
    monkeypatch.undo()
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(tmp_path / "f2.txt")
    assert error_text(info.value) == f"{tmp_path / 'f2.txt'}: No space left on device"
    assert _listing(tmp_path) == before  # none replaced, no temporary file left
    assert sorted(os.listdir(tmp_path)) == ["f1.txt", "f3.txt"]
    assert atomic_write_many(files) == list(files)
    assert _listing(tmp_path) == {p.name: data for p, data in files.items()}


def test_a_fifo_or_a_device_is_no_output(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for path, kind in [(fifo, "a FIFO"), (Path("/dev/null"), "a character device"),
                       (tmp_path, "a directory")]:  # fmt: skip
        with pytest.raises(NotRegularFileError) as info:
            atomic_write(path, b"x")
        assert error_text(info.value) == f"{path}: not a regular file ({kind})"
    with pytest.raises(FileNotFoundError, match="does not exist"):
        check_output(tmp_path / "none" / "x.json")
    assert fifo.is_fifo() and os.listdir(tmp_path) == ["pipe"]


def test_a_link_is_followed_and_kept(tmp_path: Path) -> None:
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    atomic_write(link, b"new")
    assert link.is_symlink() and target.read_text() == "new"


def test_a_replaced_file_keeps_its_permissions(tmp_path: Path) -> None:
    path = tmp_path / "private.json"
    path.write_text("old")
    path.chmod(0o600)
    atomic_write(path, b"new")
    assert path.read_text() == "new" and (path.stat().st_mode & 0o777) == 0o600


def test_fmt_on_a_full_disk_leaves_the_task_file_whole(tmp_path: Path) -> None:
    """`fmt` rewrote the task in place (open "w", then write): a full disk cut it short."""
    with _full_tmpfs(tmp_path / "disk") as disk:
        task = disk / "push.sk"
        original = Path(PUSH).read_text().replace("\n", "\n\n", 40)  # unformatted
        os.unlink(disk / ".filler")
        task.write_text(original)
        fd = os.open(disk / ".filler", os.O_WRONLY | os.O_CREAT)
        with contextlib.suppress(OSError):
            while True:
                os.write(fd, b"\0" * 4096)
        os.close(fd)
        r = _skilang("fmt", str(task))
        assert r.returncode == 1 and "Traceback" not in r.stderr
        assert r.stderr.strip() == f"error: {task}: No space left on device (left as it was)"
        assert task.read_text() == original
        assert sorted(os.listdir(disk)) == [".filler", "push.sk"]


def test_a_validation_on_a_full_disk_names_its_file(tmp_path: Path) -> None:
    """What `validate` printed as `[Errno 28] No space left on device`, on a real full disk."""
    with _full_tmpfs(tmp_path / "disk") as disk:
        with pytest.raises(OSError) as info:
            write_validation(disk, {"starts": "known", "solutions": []})
        assert (
            error_text(info.value) == f"{disk / 'validation-known.json'}: No space left on device"
        )
        assert sorted(os.listdir(disk)) == [".filler"]


# ---- compile -o ---------------------------------------------------------------------------


def test_compile_into_a_fifo_is_refused_without_waiting(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "bt.xml")
    r = _skilang("compile", PUSH, "-o", str(out), timeout=60)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        f"error: {out / 'bt.xml'}: not a regular file (a FIFO) (nothing written to {out}/)"
    )
    assert os.listdir(out) == ["bt.xml"] and (out / "bt.xml").is_fifo()


def test_compile_on_a_full_disk_writes_no_part(tmp_path: Path) -> None:
    with _full_tmpfs(tmp_path / "disk") as disk:
        r = _skilang("compile", PUSH, "-o", str(disk / "out"))
        assert r.returncode == 1 and "Traceback" not in r.stderr
        (line,) = [x for x in r.stderr.splitlines() if x.startswith("error: ")]
        assert line.startswith(f"error: {disk / 'out'}/") and "No space left on device" in line
        assert sorted(os.listdir(disk)) == [".filler"]  # not even the folder stays


def test_compile_outputs_are_replaced_all_or_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from skilang.compiler import write_outputs

    compiled = compile_file(PUSH)
    for name in OUTPUT_FILES:
        (tmp_path / name).write_text("old\n")
    _enospc_after(monkeypatch, 3)
    with pytest.raises(OSError, match="No space left"):
        write_outputs(compiled, tmp_path)
    monkeypatch.undo()
    assert _listing(tmp_path) == {name: b"old\n" for name in sorted(OUTPUT_FILES)}


# ---- learn --------------------------------------------------------------------------------


@pytest.mark.parametrize("folder", ["empty", "files", "etc"])
def test_resuming_a_folder_that_is_no_run_writes_nothing(tmp_path: Path, folder: str) -> None:
    """`learn --resume DIR` on a folder without run.json left DIR/run.lock (as root:
    /etc/run.lock); now it is refused before the lock is taken."""
    path = Path("/etc") if folder == "etc" else tmp_path / folder
    if folder != "etc":
        path.mkdir()
    if folder == "files":
        (path / "notes.txt").write_text("mine")
        (path / "evaluations.csv").write_text("id\n")
    before = sorted(os.listdir(path))
    r = _skilang("learn", "--resume", str(path), "--quiet")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        f"error: {path}: not a learning run directory (no run.json)"
    )
    assert sorted(os.listdir(path)) == before


def test_a_new_run_that_cannot_start_leaves_no_trace(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The disk full when the run's files are written: the error names the file, and neither
    the lock nor the compiled artefacts nor the folder stay."""
    out = tmp_path / "new" / "run"
    monkeypatch.setattr(os, "write", _failing_write(os.write, "scenario.json"))
    with pytest.raises(LearnError) as info:
        learn(PEG, out=out, evaluations=1, worlds=1, episode_s=0.05, workers=1,
              optimizer="random")  # fmt: skip
    assert "scenario.json: No space left on device" in str(info.value)
    assert not (tmp_path / "new").exists()
    # a folder that was there keeps what it held, and only that
    out.mkdir(parents=True)
    (out / "mine.txt").write_text("keep")
    with pytest.raises(LearnError):
        learn(PEG, out=out, evaluations=1, worlds=1, episode_s=0.05, workers=1,
              optimizer="random")  # fmt: skip
    assert os.listdir(out) == ["mine.txt"]


def _failing_write(real: Any, name: str) -> Any:
    def write(fd: int, data: Any) -> int:
        if f".{name}." in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd, data)

    return write


def test_learn_out_on_a_full_disk_leaves_nothing(tmp_path: Path) -> None:
    with _full_tmpfs(tmp_path / "disk") as disk:
        r = _skilang(
            "learn", PEG, "--out", str(disk / "run"), "--evaluations", "1", "--worlds", "1",
            "--episode", "0.05", "--workers", "1", "--optimizer", "random", "--quiet",
        )  # fmt: skip
        assert r.returncode == 1 and "Traceback" not in r.stderr
        assert "No space left on device" in r.stderr and f"{disk / 'run'}/" in r.stderr
        assert sorted(os.listdir(disk)) == [".filler"]  # no run.lock, no folder


# ---- run, export, validate: their outputs --------------------------------------------------


@pytest.mark.parametrize("option", ["--series", "--video"])
def test_a_fifo_as_a_run_output_is_refused_before_anything_runs(
    tmp_path: Path, option: str
) -> None:
    fifo = tmp_path / ("out.mp4" if option == "--video" else "series.json")
    os.mkfifo(fifo)
    t0 = time.monotonic()
    r = _skilang("run", PEG, option, str(fifo), "--episode", "0.05", timeout=60)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip() == f"error: {option} {fifo}: not a regular file (a FIFO)"
    assert time.monotonic() - t0 < 30 and fifo.is_fifo()


@pytest.mark.slow
def test_a_series_on_a_full_disk_names_its_file_and_leaves_none(tmp_path: Path) -> None:
    with _full_tmpfs(tmp_path / "disk") as disk:
        series = disk / "series.json"
        r = _skilang("run", PEG, "--series", str(series), "--episode", "0.3", timeout=300)
        assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
        assert r.stderr.strip().splitlines()[-1] == (
            f"error: --series {series}: No space left on device"
        )
        assert sorted(os.listdir(disk)) == [".filler"]


@pytest.fixture
def fake_run(tmp_path: Path) -> Path:
    """run.json (with the task's hash), summary.json and pareto.csv of a one-solution run of
    the peg task without its requirement."""
    task = peg_without_requirement(tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    settings = RunSettings(
        task_file=str(task), optimizer="random", options={}, seed=7, evaluations=1, worlds=1,
        episode_s=0.05, workers=1, created="2024-01-01T00:00:00+00:00",
        task_hash=task_hash(compile_file(str(task)).check),
    )  # fmt: skip
    (run / "run.json").write_text(settings.to_json())
    params = {"peg_insertion.force": -3.0, "peg_insertion.radius": 0.01,
              "peg_insertion.path_velocity": 0.02}  # fmt: skip
    front = [{"rank": 0, "id": 0, "params": params,
              "objectives": {"insertion": 1.0, "force": 2.0}, "success_rate": 1.0}]  # fmt: skip
    objectives = [{"name": "insertion", "direction": "maximize"},
                  {"name": "force", "direction": "minimize"}]  # fmt: skip
    (run / "summary.json").write_text(
        json.dumps({"evaluations": 1, "objectives": objectives, "front": front})
    )
    values = ",".join(map(str, params.values()))
    (run / "pareto.csv").write_text(
        f"rank,id,{','.join(params)},insertion,force,success_rate,feasible\n"
        f"0,0,{values},1.0,2.0,1,\n"
    )
    return run


@pytest.mark.parametrize("option", ["--out", "--xml"])
def test_export_into_a_fifo_is_refused(fake_run: Path, option: str) -> None:
    fifo = fake_run.parent / "pipe"
    os.mkfifo(fifo)
    r = _skilang("export", f"{fake_run}#0", option, str(fifo), timeout=60)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip() == f"error: {option} {fifo}: cannot write: not a regular file (a FIFO)"


def test_a_validation_into_a_fifo_is_refused_before_the_solutions_run(fake_run: Path) -> None:
    os.mkfifo(fake_run / "validation-known.json")
    before = sorted(os.listdir(fake_run))
    r = _skilang("validate", str(fake_run), "--worlds", "1", "--workers", "1", timeout=60)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip() == (
        f"error: {fake_run / 'validation-known.json'}: not a regular file (a FIFO)"
    )
    assert sorted(os.listdir(fake_run)) == before  # no validation-workers.log either


@pytest.mark.slow
def test_a_video_on_a_full_disk_names_its_file_and_leaves_none(tmp_path: Path) -> None:
    from skilang.runtime import render

    backend, reasons = render.available_gl()
    if backend is None:
        pytest.skip(f"no offscreen OpenGL platform works here: {reasons}")
    with _full_tmpfs(tmp_path / "disk") as disk:
        video = disk / "peg.mp4"
        r = _skilang("run", PEG, "--video", str(video), "--episode", "0.5", timeout=300)
        assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
        last = r.stderr.strip().splitlines()[-1]
        assert last.startswith("error: offscreen rendering failed (") and f"{video}: " in last
        assert sorted(os.listdir(disk)) == [".filler"]  # no part of a video, no temporary file
