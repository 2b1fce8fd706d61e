"""Atomic file writes shared by every writer of the package.

A writer opens :func:`atomic_write` instead of the target: the data goes to a
temporary file in the same directory (a unique name, so concurrent writers
never share it), is flushed to disk and only then renamed over the target with
``os.replace``. A reader therefore sees the old file or the whole new one,
never a half-written file, and a writer that fails (an exception, a full disk)
leaves the target as it was and removes its temporary file.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_write", "atomic_write_text"]


def _temporary_name(path: Path) -> Path:
    # Hidden, unique per call (threads and processes), same directory as the
    # target so that the rename stays on one file system.
    return path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb", **open_kwargs: Any) -> Iterator[IO]:
    """Open a temporary file for writing; rename it to ``path`` when the block
    ends without an exception, delete it otherwise. ``mode`` is "wb" or "w"
    (then ``open_kwargs`` such as ``encoding`` apply)."""
    if mode not in ("w", "wb"):
        raise ValueError(
            f"rpdhmm.atomic_write: argument 'mode': expected 'w' or 'wb', got {mode!r}")
    target = Path(path)
    tmp = _temporary_name(target)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically."""
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
