"""Which process writes a run directory, and starting or stopping one: the console's only
dealings with processes.

The truth is on disk: a learner holds `run.lock` (an flock, runtime/learning/records.py
`RunLock`) for its whole life, and the kernel lists the lock's holder in /proc/locks. So a
restarted console sees a run that an earlier one started, and nothing is lost when the console
dies: its children run in their own session. A child that has not taken its lock yet (it
compiles the task first) is known from `console.json`, which the console writes when it starts
one. Commands are argument lists for this interpreter's `python -m skilang`; no shell runs.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from skilang.fileio import atomic_write
from skilang.jsonio import read_json_bounded
from skilang.runtime.learning.records import LOCK

#: Written by the console into a run directory it starts a child in: the child's pid, command
#: and start time (UTC, ISO 8601); console.log holds the child's output.
#: console.json is a few lines the console writes itself; anything larger is not one.
_RECORD_MAX_BYTES = 1 << 20
LAUNCH = "console.json"
LOG = "console.log"

#: Children this process started and has not reaped yet (never a source of truth: the run
#: directories are). Each has a thread that waits for it (`_reaper`).
_children: dict[int, subprocess.Popen[bytes]] = {}
_children_lock = threading.Lock()


def _reaper(child: subprocess.Popen[bytes]) -> None:
    """Waits for `child` to end and reaps it at once, whatever else the console is doing: a
    learner the console stopped (or that finished) must not stay a zombie until some request
    happens to look at it. A thread per child, not a SIGCHLD handler: uvicorn owns the main
    thread's signals, and a handler that reaps every child would steal the exit status that
    `subprocess.run` elsewhere in this process waits for."""
    child.wait()
    with _children_lock:
        _children.pop(child.pid, None)


def alive(pid: int) -> bool:
    """Whether `pid` runs (and is not a zombie) and is a skilang command line."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process: it exists
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        if stat.rsplit(")", 1)[1].split()[0] == "Z":
            return False
        return b"skilang" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except (OSError, IndexError):
        return True  # no /proc here: trust the signal test


def lock_holder(folder: Path) -> int | None:
    """The pid of the process holding `folder`'s run lock, or None when no one holds it.
    Reads /proc/locks (which takes no lock itself, so it never disturbs a learner that starts at
    that moment); elsewhere probes the lock without blocking."""
    path = folder / LOCK
    try:
        st = path.stat()
    except OSError:
        return None
    try:
        table = Path("/proc/locks").read_text()
    except OSError:
        return _probe(path)
    for line in table.splitlines():
        parts = line.split()
        if len(parts) < 6 or parts[1] != "FLOCK":
            continue  # POSIX locks and the waiting ("->") entries
        dev = parts[5].split(":")
        if len(dev) != 3 or int(dev[2]) != st.st_ino:
            continue
        if (int(dev[0], 16), int(dev[1], 16)) == (os.major(st.st_dev), os.minor(st.st_dev)):
            return int(parts[4])
    return None


def _probe(path: Path) -> int | None:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
        return int(holder) if holder.isdigit() else -1
    finally:
        os.close(fd)  # also drops the shared lock just taken
    return None


def launch_record(folder: Path) -> dict[str, object] | None:
    try:
        data = read_json_bounded(folder / LAUNCH, max_bytes=_RECORD_MAX_BYTES)
    except (OSError, ValueError):  # JSONInputError is a ValueError
        return None
    return data if isinstance(data, dict) else None


def starting_pid(folder: Path) -> int | None:
    """The pid of a child the console started in `folder` that is still alive (it may not
    hold the lock yet), else None."""
    record = launch_record(folder)
    pid = record.get("pid") if record else None
    return pid if isinstance(pid, int) and alive(pid) else None


def spawn(folder: Path, arguments: list[str], cwd: Path, stdout: Path | None = None) -> int:
    """Starts `python -m skilang ARGUMENTS` in its own session (it outlives the console),
    output to `folder/console.log` (standard output to `stdout` when given); records it in
    `folder/console.json`; returns its pid."""
    command = [sys.executable, "-m", "skilang", *arguments]
    with contextlib.ExitStack() as files:
        log = files.enter_context(open(folder / LOG, "ab"))
        log.write(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} {' '.join(arguments)}\n".encode())
        log.flush()
        out = log if stdout is None else files.enter_context(open(stdout, "wb"))
        child = subprocess.Popen(
            command,
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=log if stdout is not None else subprocess.STDOUT,
            start_new_session=True,
            close_fds=True,
        )
    with _children_lock:
        _children[child.pid] = child
    threading.Thread(target=_reaper, args=(child,), name=f"reap-{child.pid}", daemon=True).start()
    record = {
        "pid": child.pid,
        "arguments": arguments,
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    atomic_write(folder / LAUNCH, json.dumps(record, indent=2).encode())
    return child.pid


def wait_started(folder: Path, pid: int, timeout_s: float = 3.0) -> str | None:
    """Waits until the child `pid` holds `folder`'s lock, or is still compiling after
    `timeout_s`; returns None then, or the last lines of its log when it ended first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if lock_holder(folder) == pid:
            return None
        if not alive(pid):
            return log_tail(folder) or "the learner ended at once"
        time.sleep(0.05)
    return None


def log_tail(folder: Path, lines: int = 8) -> str:
    with contextlib.suppress(OSError):
        text = (folder / LOG).read_bytes()[-8192:].decode(errors="replace")
        return "\n".join(text.strip().splitlines()[-lines:])
    return ""


def interrupt(pid: int) -> None:
    """Asks the learner `pid` to stop as Ctrl-C does: it records what is done and exits, and
    the run resumes later. SIGTERM, which `skilang` takes as Ctrl-C: a SIGINT that lands in an
    OSQP solve is OSQP's, and the episode goes on: the test suite saw a stop lost so."""
    if alive(pid):
        os.kill(pid, signal.SIGTERM)
