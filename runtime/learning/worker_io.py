"""A worker's output: its stdout and stderr (fds 1 and 2) pointed at a log file and back.

Shared by the local executors (executor.py: a pool worker for its life, the inline executor
per evaluation) and the Ray executor (ray_executor.py: per world, the text sent back to the
driver). Imports nothing of skilang.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def redirect(log: Path) -> tuple[int, int]:
    """Point this process's stdout and stderr (fds 1 and 2) at `log`; returns the old fds.

    Evaluations print nothing themselves, but native code does (OSQP prints "Polishing not
    needed" whatever its verbosity) and a failing episode's traceback is logged: both belong in
    the run's `workers.log`, not in the CLI's output."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    return saved


def restore(saved: tuple[int, int]) -> None:
    """Fds 1 and 2 back to what `redirect` returned (and those copies closed)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(saved[0], 1)
    os.dup2(saved[1], 2)
    os.close(saved[0])
    os.close(saved[1])
