"""Checking off the event loop: debounced, one check at a time per document on a few worker
threads, a check whose text was replaced cancelled."""

from __future__ import annotations

import asyncio
import ctypes
import gc
import logging
import queue
import threading
import time
from collections.abc import Callable

from lsprotocol import types as lsp

from skilang.lsp.documents import Document, analyse

logger = logging.getLogger(__name__)


class _Cancelled(BaseException):
    """Raised inside a worker thread to abandon the check of a text that was replaced."""


_gc_lock = threading.Lock()
_gc_state = {"paused": 0, "was_enabled": True}


def _pause_gc(pause: bool) -> None:
    """The collector is off while any check runs (as in the `skilang` command): on a large
    document its full collections would make the parser's time grow faster than linearly."""
    with _gc_lock:
        if pause:
            if _gc_state["paused"] == 0:
                _gc_state["was_enabled"] = gc.isenabled()
                gc.disable()
            _gc_state["paused"] += 1
        else:
            _gc_state["paused"] -= 1
            if _gc_state["paused"] == 0 and _gc_state["was_enabled"]:
                gc.enable()


class Checker:
    """Checks documents on worker threads. All methods but `_work` run on the event loop.

    A change is checked at once when the document's last check took less than `instant_s`
    (a check that quick costs less than the wait, and is usually done before the next
    keystroke), else it waits `debounce_s` for the next change (a slow check started at every
    keystroke would mostly be cancelled). Each document has at most one check running and one
    text waiting; a result is delivered only when its text is still the latest, and a running
    check whose text was replaced is interrupted (an asynchronous `_Cancelled` in its thread,
    which only a running check can receive)."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        deliver: Callable[[str, Document], None],
        report: Callable[[str, lsp.MessageType], None],
        debounce_s: float = 0.2,
        workers: int = 2,
        instant_s: float = 0.1,
    ) -> None:
        self.loop = loop
        self.deliver = deliver
        self.report = report
        self.debounce_s = debounce_s
        self.instant_s = instant_s
        self.cost: dict[str, float] = {}  # uri -> seconds its last finished check took
        self.seq: dict[str, int] = {}
        self.waiting: dict[str, tuple[int, str, str]] = {}
        self.timers: dict[str, asyncio.TimerHandle] = {}
        self.running: dict[str, int] = {}  # uri -> seq of its running check
        self.jobs: queue.SimpleQueue[tuple[str, int, str, str]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._current: dict[int, tuple[str, int]] = {}  # thread id -> (uri, seq) in check
        self.cancelled = 0
        for i in range(workers):
            threading.Thread(target=self._work, name=f"skilang-check-{i}", daemon=True).start()

    def change(self, uri: str, path: str, text: str, immediate: bool = False) -> None:
        seq = self.seq.get(uri, 0) + 1
        self.seq[uri] = seq
        self.waiting[uri] = (seq, path, text)
        timer = self.timers.pop(uri, None)
        if timer is not None:
            timer.cancel()
        if uri in self.running:
            self._cancel(uri, self.running[uri])
        quick = self.cost.get(uri, float("inf")) < self.instant_s
        self.timers[uri] = self.loop.call_later(
            0 if immediate or quick else self.debounce_s, self._start, uri
        )

    def close(self, uri: str) -> None:
        self.seq[uri] = self.seq.get(uri, 0) + 1  # whatever runs now is stale
        self.waiting.pop(uri, None)
        self.cost.pop(uri, None)
        timer = self.timers.pop(uri, None)
        if timer is not None:
            timer.cancel()
        if uri in self.running:
            self._cancel(uri, self.running[uri])

    def _start(self, uri: str) -> None:
        self.timers.pop(uri, None)
        if uri in self.running:
            return  # `_finished` starts the waiting text
        job = self.waiting.pop(uri, None)
        if job is None:
            return
        self.running[uri] = job[0]
        self.jobs.put((uri, *job))

    def _cancel(self, uri: str, seq: int) -> None:
        with self._lock:
            for thread_id, current in self._current.items():
                if current == (uri, seq):
                    ctypes.pythonapi.PyThreadState_SetAsyncExc(
                        ctypes.c_ulong(thread_id), ctypes.py_object(_Cancelled)
                    )
                    self._current[thread_id] = ("", -1)  # at most once
                    self.cancelled += 1
                    self.report(
                        f"skilang: cancelled the check of {uri} (its text changed)",
                        lsp.MessageType.Log,
                    )

    def _finished(
        self, uri: str, seq: int, doc: Document | None, error: str | None, seconds: float
    ) -> None:
        if self.running.get(uri) == seq:
            del self.running[uri]
        if doc is not None:
            self.cost[uri] = seconds
        if error is not None:
            self.report(error, lsp.MessageType.Error)
        elif doc is not None and self.seq.get(uri) == seq:
            self.deliver(uri, doc)
        if uri in self.waiting and uri not in self.timers:
            self._start(uri)

    def _work(self) -> None:
        me = threading.get_ident()
        while True:
            uri, seq, path, text = self.jobs.get()
            doc: Document | None = None
            error: str | None = None
            _pause_gc(True)
            start = time.perf_counter()
            try:
                with self._lock:
                    self._current[me] = (uri, seq)
                try:
                    doc = analyse(path, text)
                finally:
                    with self._lock:
                        self._current.pop(me, None)
                    # A cancellation sent just before the pop is delivered at the next check
                    # of the interpreter (a backward jump): here, not after this block.
                    try:
                        for _ in range(8):
                            pass
                    except _Cancelled:
                        doc = None
            except _Cancelled:
                doc = None
            except Exception as exc:  # a compiler bug: report it, keep serving
                logger.exception("checking %s failed", uri)
                error = f"skilang: checking {uri} failed: {type(exc).__name__}: {exc}"
            finally:
                _pause_gc(False)
            seconds = time.perf_counter() - start
            self.loop.call_soon_threadsafe(self._finished, uri, seq, doc, error, seconds)
