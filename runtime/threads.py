"""One BLAS thread for the runtime's processes, set when an episode first runs, and around an
optimiser's model fits.

The controller works on 7x7 matrices: BLAS worker threads only add latency there (a 7x7
triangular solve took 12 ms instead of microseconds with the other core busy, see
runtime/control/README.md). The limit is applied through threadpoolctl to the BLAS libraries
this process has loaded, when the runtime first needs it, instead of an environment variable
set as a side effect of importing the runtime.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from functools import cache
from typing import Any


@cache
def single_threaded_blas() -> None:
    """Limits every loaded BLAS library of this process to one thread (once per process)."""
    one_blas_thread()  # a threadpool_limits applies on creation; not undone here


def one_blas_thread() -> AbstractContextManager[Any]:
    """A context in which every BLAS library loaded so far runs one thread: for an optimiser's
    model fits in the learning loop's driver, whose workers keep every core busy (a threaded
    BLAS fighting them made the Cholesky factorisation of 400 results 100x slower, 2 ms ->
    230 ms, and a `gp` suggestion 7x slower)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")
