"""Atomic file writes shared by every writer of the package.

A writer opens :func:`atomic_write` instead of the target: the data goes to a
temporary file in the same directory (a unique name, so concurrent writers
never share it), is flushed to disk and only then renamed over the target with
``os.replace``. A reader therefore sees the old file or the whole new one,
never a half-written file, and a writer that fails (an exception, a full disk)
leaves the target as it was and removes its temporary file.

What the target is decides how it is written, as users of other Unix tools
expect (``cp``, ``gcc -o``, a shell's ``>``):

* a regular file is replaced atomically and keeps its permission bits (and
  its owner and group, where the process may set them); a file that exists
  but is not writable is refused with ``PermissionError``, as ``open`` would;
* a symbolic link is written *through*: the file it points to is replaced
  (or created, for a dangling link) and the link stays a link;
* a character device (``/dev/null``, a terminal) or a FIFO is opened and
  written to directly, never renamed over; a FIFO waits for its reader as it
  does for any program;
* a directory, a socket or a block device is refused (``IsADirectoryError``,
  ``OSError``) before anything is written.

Errors name the target the caller gave, never the temporary file, and an
error without a file name (a full disk) gets it. A writer killed before its
rename leaves a hidden ``.<name>.<12 hex digits>.tmp`` file; the next write
into the same directory removes such files of this process's user that are
older than :data:`STALE_SECONDS`.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import secrets
import stat
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from ._validation import fail

__all__ = ["STALE_SECONDS", "atomic_write", "atomic_write_text", "exchange", "output_target",
           "remove_stale", "temporary_name"]

#: Age (seconds since the last change) after which a temporary file or
#: directory of this package's naming pattern is taken for the leftover of a
#: killed writer and removed by the next writer of the same directory.
STALE_SECONDS = 3600.0

#: ``.<name>.<12 hex digits>.tmp``: the temporary names of :func:`temporary_name`.
TEMPORARY_PATTERN = re.compile(r"^\..+\.[0-9a-f]{12}\.tmp$")

_cleaned: set[str] = set()
_cleaned_lock = threading.Lock()


def temporary_name(path: Path, suffix: str = ".tmp") -> Path:
    """A hidden name, unique per call (threads and processes), in the same
    directory as ``path`` so that a rename stays on one file system."""
    return path.parent / f".{path.name}.{secrets.token_hex(6)}{suffix}"


def _is_ours_and_stale(st: os.stat_result, now: float) -> bool:
    uid = os.geteuid() if hasattr(os, "geteuid") else None
    return (uid is None or st.st_uid == uid) and now - st.st_mtime > STALE_SECONDS


def remove_stale(directory: str | os.PathLike) -> list[str]:
    """Remove the leftover temporary *files* of killed writers in ``directory``:
    regular files (not links) named ``.<name>.<12 hex digits>.tmp``, owned by
    this user, unchanged for :data:`STALE_SECONDS`. Returns the names removed.
    Each directory is looked at once per process; errors are ignored (the
    cleaning is a courtesy, never a reason for a write to fail)."""
    key = os.path.abspath(directory)
    with _cleaned_lock:
        if key in _cleaned:
            return []
        _cleaned.add(key)
    removed: list[str] = []
    now = time.time()
    try:
        with os.scandir(key) as entries:
            for entry in entries:
                if not TEMPORARY_PATTERN.match(entry.name):
                    continue
                try:
                    st = entry.stat(follow_symlinks=False)
                    if stat.S_ISREG(st.st_mode) and _is_ours_and_stale(st, now):
                        os.unlink(entry.path)
                        removed.append(entry.name)
                except OSError:
                    continue
    except OSError:
        pass
    return removed


def _forget_cleaned() -> None:
    """Let :func:`remove_stale` look at every directory again (for tests)."""
    with _cleaned_lock:
        _cleaned.clear()


def output_target(path: str | os.PathLike) -> tuple[str, Path, os.stat_result | None]:
    """What writing ``path`` means: ``("file", final, st)`` for a regular file
    (``final`` is the file a symbolic link points to, ``st`` its status or None
    when it does not exist yet) or ``("stream", path, st)`` for a character
    device or a FIFO, written in place. Raises ``IsADirectoryError``,
    ``PermissionError`` (an existing file that is not writable) or ``OSError``
    (a socket, a block device, a loop of links) naming ``path``."""
    given = Path(path)
    try:
        st = os.stat(given)  # follows symbolic links
    except FileNotFoundError:
        st = None
    except OSError as err:
        raise _named(err, given, None) from None
    if st is not None:
        mode = st.st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(errno.EISDIR, "Is a directory (expected a file to write)",
                                    str(given))
        if stat.S_ISCHR(mode) or stat.S_ISFIFO(mode):
            if not os.access(given, os.W_OK):
                raise PermissionError(errno.EACCES, "Permission denied", str(given))
            return "stream", given, st
        if not stat.S_ISREG(mode):
            kind = "a socket" if stat.S_ISSOCK(mode) else (
                "a block device" if stat.S_ISBLK(mode) else "not a regular file")
            raise OSError(errno.EINVAL, f"expected a regular file, a character device or a "
                          f"FIFO to write, got {kind}", str(given))
        if not os.access(given, os.W_OK):
            raise PermissionError(errno.EACCES, "Permission denied (the file is not "
                                  "writable)", str(given))
    final = Path(os.path.realpath(given)) if os.path.islink(given) else given
    return "file", final, st


def _named(err: OSError, path: Path, tmp: Path | None) -> OSError:
    """``err`` naming ``path``, the file the caller asked for, when it names
    no file or the temporary file ``tmp`` (a full disk, a failed rename)."""
    if err.errno is None:
        return err
    if err.filename is not None and (tmp is None or os.fspath(err.filename) != os.fspath(tmp)):
        return err  # about another file, or already about ``path``
    try:
        new = type(err)(err.errno, err.strerror, os.fspath(path))
    except TypeError:  # a subclass with its own constructor
        return err
    new.__traceback__ = err.__traceback__
    return new


def _keep_owner_and_mode(fd: int, st: os.stat_result) -> None:
    # The owner first: chown clears the set-user-ID and set-group-ID bits.
    if hasattr(os, "fchown"):
        for uid, gid in ((st.st_uid, st.st_gid), (-1, st.st_gid)):
            try:
                os.fchown(fd, uid, gid)
                break
            except OSError:
                continue
    with contextlib.suppress(OSError):
        os.fchmod(fd, stat.S_IMODE(st.st_mode))


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb", **open_kwargs: Any) -> Iterator[IO]:
    """Open ``path`` for writing as the module docstring describes: a regular
    file (or a link to one) through a temporary file that is renamed over it
    when the block ends without an exception and deleted otherwise; a
    character device or a FIFO directly. ``mode`` is "wb" or "w" (then
    ``open_kwargs`` such as ``encoding`` apply)."""
    if mode not in ("w", "wb"):
        fail("atomic_write", "mode", "'w' or 'wb'", repr(mode))
    given = Path(path)
    kind, final, st = output_target(given)
    if kind == "stream":
        try:
            fd = os.open(given, os.O_WRONLY | getattr(os, "O_NOCTTY", 0))
            with os.fdopen(fd, mode, **open_kwargs) as fh:
                yield fh
        except OSError as err:
            raise _named(err, given, None) from None
        return
    remove_stale(final.parent)
    tmp = temporary_name(final)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as err:
        raise _named(err, given, tmp) from None
    try:
        if st is not None:
            _keep_owner_and_mode(fd, st)
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, final)
    except BaseException as err:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            named = _named(err, given, tmp)
            if named is not err:
                raise named from None
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically."""
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


# ----------------------------------------------------------------------------- directories

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_renameat2: Any = None


def _load_renameat2() -> Any:
    global _renameat2
    if _renameat2 is None:
        fn: Any = False
        if sys.platform.startswith("linux"):
            try:
                libc = ctypes.CDLL(None, use_errno=True)
                fn = getattr(libc, "renameat2", False)
                if fn:
                    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int,
                                   ctypes.c_char_p, ctypes.c_uint]
                    fn.restype = ctypes.c_int
            except (OSError, AttributeError):
                fn = False
        _renameat2 = fn
    return _renameat2


def exchange(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Swap the names ``a`` and ``b`` (both exist) in one atomic step
    (``renameat2(RENAME_EXCHANGE)``, Linux 3.15 and later). Returns False where
    the system or the file system cannot do it (the caller then falls back to
    two renames); other failures raise ``OSError``."""
    fn = _load_renameat2()
    if not fn:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), os.fspath(b))
