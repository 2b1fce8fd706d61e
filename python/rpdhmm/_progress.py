"""The command line's progress bar and job counting.

:class:`ProgressBar` draws one line on a terminal; :class:`_CountingExecutor`
wraps a learner's executor and reports jobs finished / submitted, which the
bar shows while ``rpdhmm demo``, ``train``, ``evaluate`` and ``execute`` run.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from typing import Any, TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """A one-line progress bar on ``stream`` (default stderr).

    Drawn only when ``enabled`` (default: the stream is a terminal); at most
    ten redraws a second. ``update(done, total, message)`` sets the stage,
    ``detail(text)`` a note after it (e.g. jobs finished), ``close()`` ends
    the line.
    """

    def __init__(self, label: str, stream: TextIO | None = None, enabled: bool | None = None,
                 width: int = 24) -> None:
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.label, self.width = label, width
        self.done, self.total, self.message, self.note = 0, 0, "", ""
        self._t0 = time.monotonic()
        self._last = -1.0
        self._drawn = False
        self._lock = threading.Lock()

    def update(self, done: int, total: int, message: str = "") -> None:
        with self._lock:
            force = message != self.message or done >= total
            self.done, self.total, self.message = int(done), int(total), message
            self._draw(force=force)

    def detail(self, text: str) -> None:
        with self._lock:
            self.note = text
            self._draw(force=False)

    def render(self) -> str:
        """The bar's current text (without the carriage return)."""
        frac = self.done / self.total if self.total > 0 else 0.0
        frac = min(max(frac, 0.0), 1.0)
        filled = round(frac * self.width)
        bar = "#" * filled + "-" * (self.width - filled)
        parts = [f"{self.label} [{bar}] {self.done}/{self.total}"]
        if self.message:
            parts.append(self.message)
        if self.note:
            parts.append(f"({self.note})")
        parts.append(f"{time.monotonic() - self._t0:.0f} s")
        return " ".join(parts)

    def _draw(self, force: bool) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < 0.1:
            return
        self._last = now
        try:
            columns = os.get_terminal_size(self.stream.fileno()).columns
        except (OSError, ValueError, AttributeError):
            columns = 0
        if columns < 20:  # unknown (0 under some pseudo-terminals) or tiny
            columns = 100
        text = self.render()[: max(10, columns - 1)]
        self.stream.write("\r" + text.ljust(max(10, columns - 1)))
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        with self._lock:
            if self.enabled and self._drawn:
                self.stream.write("\n")
                self.stream.flush()
            self._drawn = False


class _CountingExecutor(Executor):
    """Wraps an executor and reports jobs finished / submitted to ``on_change``."""

    def __init__(self, inner: Any, on_change: Callable[[int, int], None]) -> None:
        self.inner = inner
        self.on_change = on_change
        self.submitted = 0
        self.finished = 0
        self._lock = threading.Lock()

    def submit(self, fn, /, *args, **kwargs):
        with self._lock:
            self.submitted += 1
        fut = self.inner.submit(fn, *args, **kwargs)
        fut.add_done_callback(self._done)
        return fut

    def _done(self, _fut) -> None:
        with self._lock:
            self.finished += 1
            done, total = self.finished, self.submitted
        self.on_change(done, total)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self.inner.shutdown(wait=wait, cancel_futures=cancel_futures)

    def kill_workers(self) -> None:
        """Stop at once: the inner executor's queued jobs cancelled, its workers
        killed (:func:`rpdhmm.learner.kill_workers`)."""
        from .learner import kill_workers

        kill_workers(self.inner)


def _executor(serial: bool, on_change: Callable[[int, int], None]) -> _CountingExecutor:
    from .learner import SerialExecutor, default_executor

    inner = SerialExecutor() if serial else default_executor()
    return _CountingExecutor(inner, on_change)


@contextlib.contextmanager
def _jobs(serial: bool, on_change: Callable[[int, int], None],
          bar: ProgressBar) -> Iterator[_CountingExecutor]:
    """A counting executor (:func:`_executor`) for the block. A block left by
    an exception (interrupted, terminated or failed) first stops the jobs
    still running; then the executor is shut down and ``bar`` closed."""
    ex = _executor(serial, on_change)
    try:
        yield ex
    except BaseException:
        ex.kill_workers()
        raise
    finally:
        ex.shutdown()
        bar.close()


def _bar(args: argparse.Namespace, label: str) -> ProgressBar:
    return ProgressBar(f"rpdhmm {label}", enabled=False if args.quiet else None)
