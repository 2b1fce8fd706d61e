"""Reading input files and numbers safely, shared by every loader.

* :func:`read_bytes` / :func:`read_text` read a *regular* file of at most
  :data:`rpdhmm.limits.MAX_INPUT_BYTES`. The path is looked at (``stat``,
  following symbolic links) before it is opened: a FIFO, a device, a socket
  or a directory is refused without being opened, so a loader never blocks on
  a pipe nor reads ``/dev/zero`` until memory runs out. A symbolic link to a
  regular file is read (containment in a dataset directory is checked by the
  dataset loader, :func:`inside`).
* :func:`loads_json` parses JSON and refuses a key that appears twice in an
  object, naming where (the last value would silently win otherwise).
* :func:`read_npz` reads the arrays of an ``.npz`` archive after checking
  that every array's header fits in the bytes the archive holds, so a crafted
  header cannot make numpy allocate terabytes.
* :func:`parse_int` reads an integer written with the ASCII digits 0-9 only
  (Python's ``int`` also accepts Arabic-Indic, full-width and other Unicode
  digits and underscores).
"""

from __future__ import annotations

import errno
import io
import json
import math
import os
import re
import stat
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from . import limits

__all__ = [
    "DuplicateKeyError",
    "InputFileError",
    "describe_size",
    "inside",
    "int_argument",
    "loads_json",
    "parse_int",
    "read_bytes",
    "read_npz",
    "read_text",
]


class InputFileError(ValueError):
    """A path that is not a regular file, a file beyond the size limit, or an
    archive whose contents do not fit it. ``expected`` and ``got`` are the two
    halves of the message, ``path`` the file."""

    def __init__(self, path: str | os.PathLike, expected: str, got: str) -> None:
        super().__init__(f"{path}: expected {expected}, got {got}")
        self.path = str(path)
        self.expected = expected
        self.got = got


class DuplicateKeyError(ValueError):
    """A JSON object with a key written twice: ``field`` is its dotted path
    (``verbs[0].type``), ``key`` the key."""

    def __init__(self, field: str, key: str) -> None:
        super().__init__(f"field {field!r}: expected each key once, got {key!r} twice")
        self.field = field
        self.key = key


_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "a special file"


def describe_size(n: int) -> str:
    """``n`` bytes for a message: "64 MiB", "70.5 MiB", "312 bytes"."""
    if n < 2**10:
        return f"{n} bytes"
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            value = n / size
            return f"{value:.0f} {unit}" if value == int(value) else f"{value:.1f} {unit}"
    return f"{n} bytes"  # pragma: no cover


def _limit_text() -> str:
    return (f"at most {describe_size(limits.MAX_INPUT_BYTES)} "
            "(rpdhmm.limits.MAX_INPUT_BYTES)")


def read_bytes(path: str | os.PathLike, what: str) -> bytes:
    """The bytes of the regular file ``path`` (``what`` names it in errors).

    Raises ``FileNotFoundError`` and ``PermissionError`` as ``open`` does,
    ``IsADirectoryError`` for a directory and :class:`InputFileError` for a
    FIFO, device or socket and for a file larger than
    :data:`rpdhmm.limits.MAX_INPUT_BYTES`."""
    limit = int(limits.MAX_INPUT_BYTES)
    st = os.stat(path)  # follows symbolic links; FileNotFoundError as open() would
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(path, f"a regular {what} file",
                             f"{_kind(st.st_mode)}; rpdhmm reads only regular files")
    if st.st_size > limit:
        raise InputFileError(path, f"a {what} file of {_limit_text()}",
                             f"{describe_size(st.st_size)}")
    # O_NONBLOCK: should the path have become a FIFO since the stat, open()
    # returns at once instead of waiting for a writer; fstat then refuses it.
    flags = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
             | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0))
    fd = os.open(path, flags)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputFileError(path, f"a regular {what} file",
                                 f"{_kind(st.st_mode)}; rpdhmm reads only regular files")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            # One byte more than the limit: a file that grew since the stat
            # (or reports no size, as files in /proc do) is caught too.
            data = fh.read(limit + 1)
    finally:
        os.close(fd)
    if len(data) > limit:
        raise InputFileError(path, f"a {what} file of {_limit_text()}",
                             f"more than {describe_size(limit)}")
    return data


def read_text(path: str | os.PathLike, what: str, encoding: str = "utf-8") -> str:
    """:func:`read_bytes` decoded (``UnicodeDecodeError`` as ``Path.read_text``),
    with ``\\r\\n`` and ``\\r`` line ends read as ``\\n`` as text mode does."""
    text = read_bytes(path, what).decode(encoding)
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text


def inside(root: str | os.PathLike, path: str | os.PathLike) -> tuple[bool, Path]:
    """Whether ``path``, with every symbolic link resolved, is inside the
    directory ``root`` (also resolved); and the resolved path."""
    real = Path(os.path.realpath(path))
    real_root = Path(os.path.realpath(root))
    return real == real_root or real_root in real.parents, real


# --------------------------------------------------------------------------- JSON


def loads_json(text: str) -> Any:
    """``json.loads(text)``, but a key written twice in an object raises
    :class:`DuplicateKeyError` naming the object's path and the key."""
    dups: list[tuple[dict, str]] = []

    def pairs_hook(pairs: list[tuple[str, Any]]) -> dict:
        obj: dict = {}
        for key, value in pairs:
            if key in obj and not dups:
                dups.append((obj, key))
            obj[key] = value
        return obj

    doc = json.loads(text, object_pairs_hook=pairs_hook)
    if dups:
        obj, key = dups[0]
        where = _path_of(doc, obj, "")
        raise DuplicateKeyError(f"{where}.{key}" if where else key, key)
    return doc


def _path_of(node: Any, target: dict, here: str) -> str | None:
    """The dotted path of the object ``target`` in the parsed ``node``."""
    if node is target:
        return here
    if isinstance(node, dict):
        items = ((f"{here}.{k}" if here else str(k), v) for k, v in node.items())
    elif isinstance(node, list):
        items = ((f"{here}[{i}]", v) for i, v in enumerate(node))
    else:
        return None
    for sub, value in items:
        if isinstance(value, (dict, list)):
            found = _path_of(value, target, sub)
            if found is not None:
                return found
    return None


# --------------------------------------------------------------------------- .npz


def read_npz(path: str | os.PathLike, what: str) -> dict[str, np.ndarray] | np.ndarray:
    """Every array of the ``.npz`` file ``path``, read now (``allow_pickle=False``).

    Before numpy reads an array its header is checked: the array it declares
    must fit in the bytes the archive holds for it, and the arrays together
    in :data:`rpdhmm.limits.MAX_INPUT_BYTES`; otherwise :class:`InputFileError`.
    A ``.npy`` file (one array, not an archive) is returned as that array,
    after the same check. Damaged archives raise what ``zipfile`` and numpy
    raise (``BadZipFile``, ``ValueError``, ``EOFError``, ...)."""
    raw = read_bytes(path, what)
    buf = io.BytesIO(raw)
    if raw.startswith(b"\x93NUMPY"):
        _check_npy_header(buf, len(raw), path, "the .npy array")
        buf.seek(0)
        return np.load(buf, allow_pickle=False)
    if zipfile.is_zipfile(buf):
        buf.seek(0)
        with zipfile.ZipFile(buf) as zf:
            infos = zf.infolist()
            total = sum(i.file_size for i in infos)
            if total > limits.MAX_INPUT_BYTES:
                raise InputFileError(path, f"a {what} file whose arrays hold {_limit_text()}",
                                     f"an archive of {describe_size(total)} uncompressed")
            for info in infos:
                if info.filename.endswith(".npy"):
                    with zf.open(info) as fh:
                        _check_npy_header(fh, info.file_size, path,
                                          f"the array {info.filename[:-4]!r}")
    buf.seek(0)
    archive = np.load(buf, allow_pickle=False)
    if isinstance(archive, np.lib.npyio.NpzFile):
        with archive as f:
            return {k: f[k] for k in f.files}
    return archive


def _check_npy_header(fh, size: int, path, name: str) -> None:
    """The array whose .npy header starts ``fh`` fits in ``size`` bytes."""
    fmt = np.lib.format
    version = fmt.read_magic(fh)
    if version == (1, 0):
        shape, _, dtype = fmt.read_array_header_1_0(fh)
    elif version in ((2, 0), (3, 0)):
        shape, _, dtype = fmt.read_array_header_2_0(fh)
    else:  # numpy itself refuses it with a clear message
        return
    header = fh.tell()
    count = math.prod(int(n) for n in shape)
    need = count * dtype.itemsize
    have = size - header
    if need > have:
        raise InputFileError(
            path, f"{name} to fit in the archive ({describe_size(max(have, 0))} of data for it)",
            f"a header declaring shape {tuple(shape)} of {dtype} ({describe_size(need)})")


# --------------------------------------------------------------------------- numbers

_ASCII_INT = re.compile(r"[+-]?[0-9]+")


def parse_int(text: str) -> int:
    """An integer in ASCII digits (an optional sign, spaces around allowed);
    ``ValueError`` for anything else, including other scripts' digits."""
    stripped = text.strip(" \t")
    if not _ASCII_INT.fullmatch(stripped):
        raise ValueError(f"expected an integer in the digits 0-9, got {text!r}")
    return int(stripped)


def int_argument(text: str) -> int:
    """An ``argparse`` type: :func:`parse_int`, its error as argparse's."""
    import argparse

    try:
        return parse_int(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
