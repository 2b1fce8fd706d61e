"""Dataset, scene, trajectory and ground-truth files.

Documented in ``docs/dataset_format.md``: a dataset is a directory with
``manifest.json``, one CSV file per trajectory and, optionally,
``ground_truth.json``; a scene is one JSON file.  Writing then reading gives
back exactly the same floating-point values.  Every write is atomic (temporary
file or directory, then rename), so a reader never sees a half-written file.

Every invalid file raises :class:`~rpdhmm.data.DataError` whose message names
the file, the demonstration and the field, what was expected and what was
found.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import _io
from .._inputs import InputFileError, inside, read_text
from .._io import atomic_write_text
from .types import (
    RESERVED_REFERENCES,
    UNIT_QUATERNION_TOLERANCE,
    DataError,
    Demonstration,
    GroundTruth,
    Scene,
    _as_orientations,
    _as_trajectory,
    _demo_owner,
    _fail,
    _scene_parts,
    _scene_with_owner,
    _short,
    _unit_rows,
)

__all__ = [
    "DATASET_FORMAT",
    "DATASET_VERSION",
    "GROUND_TRUTH_FORMAT",
    "GROUND_TRUTH_VERSION",
    "SCENE_FORMAT",
    "SCENE_VERSION",
    "load_dataset",
    "load_ground_truth",
    "load_scene",
    "read_pose_csv",
    "read_trajectory_csv",
    "save_dataset",
    "save_ground_truth",
    "save_scene",
    "write_trajectory_csv",
]

DATASET_FORMAT = "rpdhmm-dataset"
DATASET_VERSION = 1
SCENE_FORMAT = "rpdhmm-scene"
SCENE_VERSION = 1
GROUND_TRUTH_FORMAT = "rpdhmm-ground-truth"
GROUND_TRUTH_VERSION = 1

MANIFEST_NAME = "manifest.json"
GROUND_TRUTH_NAME = "ground_truth.json"
TRAJECTORY_DIR = "trajectories"

#: CSV headers for m = 2 and m = 3.
_CSV_HEADERS = {2: ("x", "y"), 3: ("x", "y", "z")}
#: the orientation columns after x, y, z: a unit quaternion, scalar first
_ORIENTATION_COLUMNS = ("qw", "qx", "qy", "qz")
_POSE_HEADER = _CSV_HEADERS[3] + _ORIENTATION_COLUMNS
# ASCII digits only: float() also reads Arabic-Indic, full-width and other digits.
_NUMBER_RE = re.compile(r"^[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_SAFE_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


# --------------------------------------------------------------------------- low-level IO


def _file_error(
    path: Path | str, message: str, *, field: str | None = None, demonstration: str | None = None
) -> DataError:
    """A :class:`DataError` about the file ``path``, whose name starts the message."""
    return DataError(f"{path}: {message}", file=str(path), demonstration=demonstration, field=field)


def _in_file(err: DataError, file: Path | str, demonstration: str | None = None) -> DataError:
    """The same error, with the file name in front (always a ValueError)."""
    demo = err.demonstration if err.demonstration is not None else demonstration
    prefix = f"{file}: "
    if demo is not None and f"{demo!r}" not in str(err):
        prefix += f"demonstration {demo!r}: "
    return DataError(prefix + str(err), file=str(file), demonstration=demo, field=err.field)


class _JsonObject(dict):
    """A JSON object that remembers keys that appeared more than once."""

    duplicates: tuple[str, ...] = ()


def _object_pairs(pairs: list[tuple[str, Any]]) -> _JsonObject:
    obj = _JsonObject()
    dups = []
    for k, v in pairs:
        if k in obj:
            dups.append(k)
        obj[k] = v
    obj.duplicates = tuple(dups)
    return obj


def _read_json(path: Path, what: str) -> Any:
    try:
        text = read_text(path, what)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no {what} file here") from None
    except IsADirectoryError:
        raise _file_error(path, f"expected a {what} file, got a directory") from None
    except InputFileError as exc:  # a FIFO, a device, a file beyond the size limit
        raise DataError(str(exc), file=str(path)) from None
    except UnicodeDecodeError as exc:
        raise _file_error(path, f"expected UTF-8 text, got undecodable bytes ({exc})") from None
    try:
        # NaN and Infinity are parsed so that validation can name the field they are in.
        return json.loads(text, object_pairs_hook=_object_pairs)
    except json.JSONDecodeError as exc:
        raise _file_error(
            path,
            f"line {exc.lineno} column {exc.colno}: expected valid JSON, got an error: {exc.msg}",
        ) from None
    except RecursionError:
        raise _file_error(
            path, f"expected a {what} file, got JSON nested too deeply to read"
        ) from None
    except ValueError as exc:  # an integer literal too long to convert
        raise _file_error(path, f"expected valid JSON numbers, got an error: {exc}") from None


def _nested_duplicate(node: Any, here: str) -> str | None:
    """The dotted path of the first key written twice in ``node``, or None."""
    if isinstance(node, _JsonObject):
        if node.duplicates:
            return f"{here}.{node.duplicates[0]}"
        items = ((f"{here}.{k}", v) for k, v in node.items())
    elif isinstance(node, list):
        items = ((f"{here}[{i}]", v) for i, v in enumerate(node))
    else:
        return None
    for sub, value in items:
        found = _nested_duplicate(value, sub)
        if found is not None:
            return found
    return None


def _json_dumps(obj: Any, indent: int = 0) -> str:
    """JSON with lists of numbers on one line; floats written with repr (exact)."""
    pad = "  " * indent
    inner = "  " * (indent + 1)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{inner}{json.dumps(k)}: {_json_dumps(v, indent + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, (list, tuple)):
        if all(isinstance(v, (int, float, str, bool)) or v is None for v in obj):
            return "[" + ", ".join(json.dumps(v, allow_nan=False) for v in obj) + "]"
        items = [inner + _json_dumps(v, indent + 1) for v in obj]
        return "[\n" + ",\n".join(items) + "\n" + pad + "]"
    return json.dumps(obj, allow_nan=False)


def _check_header(doc: Any, path: Path, fmt: str, version: int, allowed: Sequence[str]) -> None:
    if not isinstance(doc, dict):
        raise _file_error(
            path, f"expected a JSON object at the top level, got {type(doc).__name__}"
        )
    if doc.duplicates:
        raise _file_error(
            path,
            f"field {doc.duplicates[0]!r}: expected each key once, got it twice",
            field=doc.duplicates[0],
        )
    if doc.get("format") != fmt:
        raise _file_error(
            path,
            f"field 'format': expected {fmt!r}, got {_short(doc.get('format'))}",
            field="format",
        )
    ver = doc.get("version")
    if isinstance(ver, bool) or not isinstance(ver, int) or ver != version:
        raise _file_error(
            path,
            f"field 'version': expected {version} (the version this library reads), got {_short(ver)}",
            field="version",
        )
    dup = _nested_duplicate(doc.get("description"), "description")
    if dup is not None:  # free text, but not a silently resolved conflict
        raise _file_error(path, f"field {dup!r}: expected each key once, got it twice", field=dup)
    unknown = [k for k in doc if k not in allowed]
    if unknown:
        raise _file_error(
            path,
            f"field {unknown[0]!r}: expected only the fields {list(allowed)}, got an unknown field",
            field=unknown[0],
        )


def _read_document(
    path: Path, what: str, fmt: str, version: int, fields: Sequence[str], root: Path | None = None
) -> dict:
    """The JSON document ``path`` with a valid header (``format``, ``version``,
    an optional ``description``) and no fields other than ``fields``; inside
    the dataset directory ``root`` when given."""
    if root is not None:
        _check_inside(root, path, what)
    doc = _read_json(path, what)
    _check_header(doc, path, fmt, version, ("format", "version", "description", *fields))
    return doc


def write_trajectory_csv(path: str | os.PathLike, trajectory: Any,
                         orientation: Any = None) -> None:
    """Write a T x m trajectory as CSV (header ``x,y`` or ``x,y,z``), atomically;
    with ``orientation`` (T x 4 unit quaternions, m = 3) the header is
    ``x,y,z,qw,qx,qy,qz``.

    Values are written with ``repr`` precision, so :func:`read_pose_csv` (and
    :func:`read_trajectory_csv` for the positions) returns exactly the same
    arrays.
    """
    path = Path(path)
    traj = _as_trajectory(trajectory, f"{path}", None, None)
    if orientation is not None:
        orientation = _as_orientations(orientation, f"{path}", traj.shape, None)
    atomic_write_text(path, _trajectory_csv_text(traj, orientation))


def _trajectory_csv_text(traj: np.ndarray, orientation: np.ndarray | None = None) -> str:
    if orientation is not None:
        traj = np.hstack([traj, orientation])
        header = _POSE_HEADER
    else:
        header = _CSV_HEADERS[traj.shape[1]]
    lines = [",".join(header)]
    lines.extend(",".join(repr(float(v)) for v in row) for row in traj)
    return "\n".join(lines) + "\n"


def read_trajectory_csv(
    path: str | os.PathLike, *, m: int | None = None, demonstration: str | None = None
) -> np.ndarray:
    """Read a trajectory CSV: header ``x,y`` (or ``x,y,z``), then one row per frame.

    Blank lines are skipped, a UTF-8 byte-order mark is accepted.  Numbers are
    plain decimals (``12``, ``-3.5``, ``1e-05``).  ``m`` requires a dimension;
    ``demonstration`` is named in errors.  Returns a read-only T x m array: of
    a pose file (``x,y,z,qw,qx,qy,qz``) the positions; :func:`read_pose_csv`
    gives the orientations too.
    """
    return read_pose_csv(path, m=m, demonstration=demonstration)[0]


def read_pose_csv(
    path: str | os.PathLike, *, m: int | None = None, demonstration: str | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a trajectory CSV with or without orientations: ``(positions,
    orientations)``, the orientations a read-only T x 4 array of unit
    quaternions (renormalised) for the header ``x,y,z,qw,qx,qy,qz``, else
    None. Otherwise as :func:`read_trajectory_csv`."""
    path = Path(path)
    demo_part = f"demonstration {demonstration!r}: " if demonstration is not None else ""

    def err(field_name: str, message: str) -> DataError:
        return _file_error(
            path,
            f"{demo_part}field {field_name!r}: {message}",
            field=field_name,
            demonstration=demonstration,
        )

    try:
        text = read_text(path, "trajectory CSV", encoding="utf-8-sig")
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: {demo_part}trajectory file not found") from None
    except IsADirectoryError:
        raise err("trajectory", "expected a CSV file, got a directory") from None
    except InputFileError as exc:  # a FIFO, a device, a file beyond the size limit
        raise err("trajectory", f"expected {exc.expected}, got {exc.got}") from None
    except UnicodeDecodeError as exc:
        raise err("trajectory", f"expected UTF-8 text, got undecodable bytes ({exc})") from None
    lines = [(i + 1, ln.strip()) for i, ln in enumerate(text.splitlines()) if ln.strip()]
    if not lines:
        raise err("trajectory", "expected a header line 'x,y' or 'x,y,z', got an empty file")
    lineno, header = lines[0]
    cols = tuple(c.strip() for c in header.split(","))
    dims = {v: k for k, v in _CSV_HEADERS.items()}
    pose = cols == _POSE_HEADER
    if cols not in dims and not pose:
        raise err(
            "trajectory",
            f"line {lineno}: expected the header 'x,y', 'x,y,z' or 'x,y,z,qw,qx,qy,qz', "
            f"got {header!r}",
        )
    dim = 3 if pose else dims[cols]
    if m is not None and dim != m:
        raise err(
            "trajectory",
            f"line {lineno}: expected the header {','.join(_CSV_HEADERS[m])!r} "
            f"(the scene has m = {m}), got {header!r}",
        )
    rows: list[list[float]] = []
    rows_lines: list[int] = []
    width = len(cols)
    for lineno, line in lines[1:]:
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != width or not all(_NUMBER_RE.match(c) for c in cells):
            other = [ch for ch in line if ch.isdigit() and not ch.isascii()]
            raise err(
                "trajectory",
                f"line {lineno}: expected {width} comma-separated decimal numbers "
                f"({header}) in the digits 0-9, got {_short(line)}"
                + (
                    f" (with the non-ASCII digit {other[0]!r}, U+{ord(other[0]):04X})"
                    if other
                    else ""
                ),
            )
        vals = [float(c) for c in cells]
        if not all(math.isfinite(v) for v in vals):
            raise err("trajectory", f"line {lineno}: expected finite numbers, got {line!r}")
        rows.append(vals)
        rows_lines.append(lineno)
    if not rows:
        raise err("trajectory", "expected at least one frame after the header, got none")
    arr = np.array(rows, dtype=np.float64)
    positions = np.ascontiguousarray(arr[:, :dim])
    positions.setflags(write=False)
    if not pose:
        return positions, None
    q = arr[:, dim:]
    norm = np.linalg.norm(q, axis=1)
    off = np.abs(norm - 1.0)
    if off.max() > UNIT_QUATERNION_TOLERANCE:
        bad = int(np.argmax(off))
        raise err("trajectory", f"line {rows_lines[bad]}: expected a unit quaternion "
                  f"qw,qx,qy,qz (|q| within {UNIT_QUATERNION_TOLERANCE:g} of 1), "
                  f"got |q| = {norm[bad]:.9g}")
    q = _unit_rows(q, norm)
    q.setflags(write=False)
    return positions, q


# --------------------------------------------------------------------------- scene files


def save_scene(path: str | os.PathLike, scene: Scene) -> None:
    """Write a scene as JSON (``{"format": "rpdhmm-scene", "version": 1, "objects", "center"}``,
    and ``"orientations"`` when the scene has any)."""
    if not isinstance(scene, Scene):
        raise _fail("save_scene", "scene", "a Scene", scene, type_error=True)
    doc = {"format": SCENE_FORMAT, "version": SCENE_VERSION, **scene.to_dict()}
    atomic_write_text(Path(path), _json_dumps(doc) + "\n")


def load_scene(path: str | os.PathLike) -> Scene:
    """Read a scene JSON file written by :func:`save_scene` or by hand.

    ``center`` may be omitted for m = 2 (image centre (160, 120)); the
    optional ``orientations`` (m = 3) maps object ids to unit quaternions.
    """
    path = Path(path)
    doc = _read_document(path, "scene", SCENE_FORMAT, SCENE_VERSION,
                         ("objects", "center", "orientations"))
    objects = _objects_field(doc, path, None, "objects")
    orientations = _objects_field(doc, path, None, "orientations", _ORIENTATIONS_TEXT,
                                  required=False)
    try:
        return _scene_with_owner(objects, doc.get("center"), "scene", None, orientations)
    except DataError as exc:
        raise _in_file(exc, path) from None


_OBJECTS_TEXT = "a JSON object {id: [x, y(, z)]}"
_ORIENTATIONS_TEXT = "a JSON object {id: [qw, qx, qy, qz]}"


def _objects_field(entry: dict, path: Path, demo: str | None, name: str,
                   expected: str = _OBJECTS_TEXT, required: bool = True) -> dict | None:
    """The JSON object of field ``name`` keyed by object id (``objects``, or
    ``orientations``, which may be missing when not ``required``: None)."""
    if name not in entry:
        if not required:
            return None
        raise _in_file(
            _fail(
                "scene" if demo is None else _demo_owner(demo),
                name,
                expected,
                "no such field",
                demonstration=demo,
                got_is_text=True,
            ),
            path,
        )
    objects = entry[name]
    if not isinstance(objects, dict):
        raise _in_file(
            _fail(
                "scene" if demo is None else _demo_owner(demo),
                name,
                expected,
                objects,
                demonstration=demo,
            ),
            path,
        )
    if objects.duplicates:
        dup = objects.duplicates[0]
        raise _in_file(
            _fail(
                "scene" if demo is None else _demo_owner(demo),
                f"{name}.{dup}",
                "unique object ids",
                f"{dup!r} twice",
                demonstration=demo,
                got_is_text=True,
            ),
            path,
        )
    return objects


# --------------------------------------------------------------------------- datasets

_DEMO_FIELDS = ("id", "verb", "trajector", "objects", "center", "orientations", "trajectory")
_DEMO_REQUIRED = ("id", "verb", "trajector", "objects", "trajectory")


def _trajectory_name(index: int, demo_id: str, used: set[str]) -> str:
    stem = demo_id if _SAFE_NAME_RE.match(demo_id) else f"demo-{index:04d}"
    name = f"{TRAJECTORY_DIR}/{stem}.csv"
    k = 1
    while name.lower() in used:
        k += 1
        name = f"{TRAJECTORY_DIR}/{stem}-{k}.csv"
    used.add(name.lower())
    return name


def _check_demos_for_saving(demos: Any, where: str) -> list[Demonstration]:
    if isinstance(demos, Demonstration) or not isinstance(demos, Iterable):
        raise _fail(where, "demos", "a sequence of Demonstration", demos, type_error=True)
    demos = list(demos)
    ids: dict[str, int] = {}
    m = None
    for i, d in enumerate(demos):
        if not isinstance(d, Demonstration):
            raise _fail(where, f"demos[{i}]", "a Demonstration", d, type_error=True)
        if d.id is None:
            raise _fail(
                where, f"demos[{i}].id", "a demonstration id (to name it in the manifest)", None
            )
        if d.id in ids:
            raise _fail(
                where,
                f"demos[{i}].id",
                f"unique ids, but demos[{ids[d.id]}] has the same one",
                d.id,
                demonstration=d.id,
            )
        ids[d.id] = i
        if m is None:
            m = d.m
        elif d.m != m:
            raise _fail(
                where,
                f"demos[{i}].trajectory",
                f"m = {m} like the first demonstration",
                f"m = {d.m}",
                demonstration=d.id,
                got_is_text=True,
            )
    return demos


def _check_truth_for_saving(
    truth: Any, demos: Sequence[Demonstration] | None, where: str
) -> dict[str, GroundTruth]:
    if not isinstance(truth, Mapping):
        raise _fail(
            where,
            "ground_truth",
            "a mapping demonstration id -> GroundTruth",
            truth,
            type_error=True,
        )
    by_id = {d.id: d for d in demos} if demos is not None else None
    out = {}
    for demo_id, gt in truth.items():
        if isinstance(gt, tuple) and not isinstance(gt, GroundTruth):
            gt = GroundTruth(*gt)
        if not isinstance(gt, GroundTruth):
            raise _fail(
                where,
                f"ground_truth.{demo_id}",
                "a GroundTruth",
                gt,
                demonstration=demo_id,
                type_error=True,
            )
        if by_id is not None:
            if demo_id not in by_id:
                raise _fail(
                    where,
                    "ground_truth",
                    "ids of the dataset's demonstrations",
                    demo_id,
                    demonstration=demo_id,
                )
            _check_truth_reference(gt, by_id[demo_id], where)
        out[demo_id] = gt
    return out


def _check_truth_reference(gt: GroundTruth, demo: Demonstration, where: str) -> None:
    allowed = list(demo.static_objects) + list(RESERVED_REFERENCES)
    if isinstance(gt.reference, tuple):
        allowed = list(demo.static_objects)
        bad = next((r for r in gt.reference if r not in allowed), None)
        if bad is not None:
            raise _fail(
                f"{where}: demonstration {demo.id!r}",
                "reference",
                f"a pair of the demonstration's static objects {allowed} "
                f"({gt.frame_type})",
                gt.reference,
                demonstration=demo.id,
            )
        return
    if gt.reference not in allowed:
        raise _fail(
            f"{where}: demonstration {demo.id!r}",
            "reference",
            f"one of the demonstration's reference candidates {allowed}",
            gt.reference,
            demonstration=demo.id,
        )


def _truth_doc(truth: Mapping[str, GroundTruth]) -> dict:
    return {
        "format": GROUND_TRUTH_FORMAT,
        "version": GROUND_TRUTH_VERSION,
        "demonstrations": {
            k: {"type": g.frame_type, "reference": g.reference} for k, g in truth.items()
        },
    }


def save_dataset(
    path_dir: str | os.PathLike,
    demos: Iterable[Demonstration],
    *,
    ground_truth: Mapping[str, GroundTruth] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write demonstrations as a dataset directory; returns the manifest path.

    Layout: ``manifest.json``, ``trajectories/<id>.csv`` (ids that are not
    safe file names get ``demo-NNNN.csv``) and, when ``ground_truth`` is
    given, ``ground_truth.json``.  Every demonstration needs a unique id and
    all must share m.  The directory is written whole under a temporary name
    next to ``path_dir`` and then renamed into place, so ``path_dir`` is never
    half-written.  An existing non-empty ``path_dir`` is replaced entirely
    when ``overwrite`` is true, otherwise ``FileExistsError`` is raised.

    The replacement is safe against a kill at any point: the new directory
    and the old one swap names in one step (``renameat2(RENAME_EXCHANGE)``);
    where the system cannot do that, the old directory is renamed to a hidden
    ``.<name>.<hex>.old`` before the new one takes its name, and the next
    :func:`save_dataset` or :func:`load_dataset` of ``path_dir`` renames a
    leftover ``.old`` back when ``path_dir`` is missing.  A ``path_dir`` that
    is a symbolic link is written through (the directory it names is
    replaced, the link stays).  A failed save leaves nothing new behind,
    not even the parent directories it created.
    """
    demos = _check_demos_for_saving(demos, "save_dataset")
    truth = (
        _check_truth_for_saving(ground_truth, demos, "save_dataset")
        if ground_truth is not None
        else None
    )
    given = Path(path_dir)
    target = Path(os.path.realpath(given)) if os.path.islink(given) else given
    _recover_replacement(target, clean=True)
    if target.exists():
        if not target.is_dir():
            raise FileExistsError(f"{given}: exists and is not a directory")
        if any(target.iterdir()) and not overwrite:
            raise FileExistsError(
                f"{given}: directory is not empty (pass overwrite=True to replace it)"
            )
    tmp = _io.temporary_name(target)
    created = _missing_parents(target.parent)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        os.mkdir(tmp)
    except OSError as err:
        _remove_empty(created)
        raise _in_dataset(err, given, tmp) from None
    try:
        (tmp / TRAJECTORY_DIR).mkdir()
        used: set[str] = set()
        entries = []
        for i, d in enumerate(demos):
            rel = _trajectory_name(i, d.id, used)  # type: ignore[arg-type]
            with open(tmp / rel, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(_trajectory_csv_text(d.trajectory, d.orientation))
            scene = d.scene.to_dict()
            entry = {
                "id": d.id,
                "verb": d.verb,
                "trajector": d.trajector,
                "objects": scene["objects"],
                "center": scene["center"],
            }
            if "orientations" in scene:
                entry["orientations"] = scene["orientations"]
            entries.append({**entry, "trajectory": rel})
        manifest = {"format": DATASET_FORMAT, "version": DATASET_VERSION, "demonstrations": entries}
        with open(tmp / MANIFEST_NAME, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(_json_dumps(manifest) + "\n")
        if truth is not None:
            with open(tmp / GROUND_TRUTH_NAME, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(_json_dumps(_truth_doc(truth)) + "\n")
        _swap_directory(tmp, target)
    except BaseException as err:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(created)
        if isinstance(err, OSError):
            raise _in_dataset(err, given, tmp) from None
        raise
    return given / MANIFEST_NAME


def _missing_parents(directory: Path) -> list[Path]:
    """``directory`` and its ancestors that do not exist, deepest first: what
    a save creates and a failed save removes again."""
    missing = []
    p = directory
    while not os.path.lexists(p) and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def _remove_empty(directories: list[Path]) -> None:
    for d in directories:  # deepest first
        try:
            os.rmdir(d)
        except OSError:
            break


def _in_dataset(err: OSError, given: Path, tmp: Path) -> OSError:
    """``err`` naming the dataset the caller asked for instead of the
    temporary directory (a file in it keeps its place: <dataset>/trajectories/...),
    and naming the dataset when it names no file (a full disk)."""
    if err.errno is None:
        return err
    prefix = os.fspath(tmp)
    name = None if err.filename is None else os.fspath(err.filename)
    if name is None or name == prefix:
        where = os.fspath(given)
    elif name.startswith(prefix + os.sep):
        where = os.fspath(given) + name[len(prefix) :]
    else:
        return err
    try:
        new = type(err)(err.errno, err.strerror, where)
    except TypeError:  # a subclass with its own constructor
        return err
    new.__traceback__ = err.__traceback__
    return new


_REPLACEMENT_PATTERN = r"^\.{name}\.[0-9a-f]{{12}}\.{kind}$"


def _leftovers(target: Path, kind: str) -> list[Path]:
    """The hidden ``.<name>.<hex>.<kind>`` directories (not links) beside ``target``."""
    pattern = re.compile(_REPLACEMENT_PATTERN.format(name=re.escape(target.name), kind=kind))
    try:
        names = os.listdir(target.parent)
    except OSError:
        return []
    out = []
    for n in names:
        p = target.parent / n
        if pattern.match(n) and p.is_dir() and not p.is_symlink():
            out.append(p)
    return out


def _recover_replacement(target: Path, *, clean: bool = False) -> Path | None:
    """Undo a replacement of the dataset ``target`` that was killed between
    its two renames: when ``target`` is missing, the newest leftover
    ``.<name>.<hex>.old`` (the complete previous dataset) takes its name back.
    With ``clean``, leftovers that are no longer needed are removed: ``.old``
    directories when ``target`` exists, and ``.tmp`` directories of killed
    saves older than :data:`rpdhmm._io.STALE_SECONDS`. Returns the directory
    restored, if one was; errors are ignored (the caller reports what is
    missing)."""
    olds = _leftovers(target, "old")
    restored = None
    if olds and not os.path.lexists(target):

        def changed(p: Path) -> float:
            try:
                return p.stat().st_ctime
            except OSError:
                return -math.inf

        newest = max(olds, key=changed)
        try:
            os.rename(newest, target)
            restored = newest
            olds.remove(newest)
        except OSError:
            return None
    if clean and os.path.lexists(target):
        for p in olds:
            shutil.rmtree(p, ignore_errors=True)
        now = time.time()
        uid = os.geteuid() if hasattr(os, "geteuid") else None
        for p in _leftovers(target, "tmp"):
            try:
                stats = [p.stat()]
                with contextlib.suppress(OSError):
                    stats.append((p / TRAJECTORY_DIR).stat())
            except OSError:
                continue
            if (uid is None or stats[0].st_uid == uid) and all(
                now - s.st_mtime > _io.STALE_SECONDS for s in stats
            ):
                shutil.rmtree(p, ignore_errors=True)
    return restored


def _swap_directory(tmp: Path, target: Path) -> None:
    """Give the complete directory ``tmp`` the name ``target``; whatever was
    at ``target`` is removed. At every instant ``target`` holds the old or
    the new dataset (see :func:`save_dataset`)."""
    if target.is_dir() and not any(target.iterdir()):
        target.rmdir()
    if not os.path.lexists(target):
        os.rename(tmp, target)
        return
    if _io.exchange(tmp, target):
        # ``tmp`` now holds the old dataset.
        shutil.rmtree(tmp, ignore_errors=True)
        return
    backup = _io.temporary_name(target, ".old")
    os.rename(target, backup)
    try:
        os.rename(tmp, target)
    except BaseException:
        os.rename(backup, target)
        raise
    shutil.rmtree(backup, ignore_errors=True)


def _resolve_trajectory_path(root: Path, rel: Any, manifest: Path, demo: str) -> Path:
    owner = _demo_owner(demo)
    expected = "a relative path (with '/') to a CSV file inside the dataset directory"
    if not isinstance(rel, str) or not rel:
        raise _in_file(_fail(owner, "trajectory", expected, rel, demonstration=demo), manifest)
    parts = rel.replace("\\", "/").split("/")
    if (
        rel.startswith(("/", "\\"))
        or re.match(r"^[A-Za-z]:", rel)
        or any(p in ("", ".", "..") for p in parts)
    ):
        raise _in_file(_fail(owner, "trajectory", expected, rel, demonstration=demo), manifest)
    path = root.joinpath(*parts)
    ok, real = inside(root, path)
    if not ok:  # a symbolic link (the file or a directory on the way) leads out
        raise _in_file(
            _fail(
                owner,
                "trajectory",
                expected,
                f"{rel!r}, which a symbolic link leads out of the dataset to {real}",
                demonstration=demo,
                got_is_text=True,
            ),
            manifest,
        )
    return path


def _check_inside(root: Path, path: Path, what: str) -> None:
    """Refuse a dataset file that a symbolic link leads out of the dataset."""
    if os.path.lexists(path):
        ok, real = inside(root, path)
        if not ok:
            raise _file_error(
                path,
                f"expected the {what} file inside the dataset directory {root}, got a "
                f"symbolic link out of it to {real}",
            )


def load_dataset(path_dir: str | os.PathLike) -> list[Demonstration]:
    """Read and validate a dataset directory; returns the demonstrations in manifest order.

    ``center`` may be omitted for m = 2, and the trajector may be omitted
    from ``objects`` (it is then placed at the first trajectory row).  Errors
    name the file, the demonstration and the field.
    """
    root = Path(path_dir)
    manifest = root / MANIFEST_NAME
    _recover_replacement(root)  # a replacement by save_dataset killed between its renames
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: not a dataset directory")
    doc = _read_document(manifest, "dataset manifest", DATASET_FORMAT, DATASET_VERSION,
                         ("demonstrations",), root=root)
    entries = doc.get("demonstrations")
    if not isinstance(entries, list):
        raise _file_error(
            manifest,
            "field 'demonstrations': expected a list of demonstration objects, "
            f"got {_short(entries)}",
            field="demonstrations",
        )
    demos: list[Demonstration] = []
    seen: dict[str, int] = {}
    m_first: tuple[int, str] | None = None
    for i, entry in enumerate(entries):
        label = f"#{i}"
        if not isinstance(entry, dict):
            raise _file_error(
                manifest,
                f"demonstration {label}: expected a JSON object, got {_short(entry)}",
                demonstration=label,
            )
        demo_id = entry.get("id")
        if not isinstance(demo_id, str) or not demo_id or demo_id != demo_id.strip():
            raise _file_error(
                manifest,
                f"demonstration {label}: field 'id': expected a non-empty string, "
                f"got {_short(demo_id)}",
                field="id",
                demonstration=label,
            )
        owner = f"demonstration {demo_id!r} ({label})"
        if entry.duplicates:
            dup = entry.duplicates[0]
            raise _file_error(
                manifest,
                f"{owner}: field {dup!r}: expected each key once, got it twice",
                field=dup,
                demonstration=demo_id,
            )
        if demo_id in seen:
            raise _file_error(
                manifest,
                f"{owner}: field 'id': expected unique ids, got the id of "
                f"demonstration #{seen[demo_id]} again",
                field="id",
                demonstration=demo_id,
            )
        seen[demo_id] = i
        for key in entry:
            if key not in _DEMO_FIELDS:
                raise _file_error(
                    manifest,
                    f"{owner}: field {key!r}: expected only the fields {list(_DEMO_FIELDS)}, "
                    f"got an unknown field",
                    field=key,
                    demonstration=demo_id,
                )
        for key in _DEMO_REQUIRED:
            if key not in entry:
                raise _file_error(
                    manifest,
                    f"{owner}: field {key!r}: expected it, got no such field",
                    field=key,
                    demonstration=demo_id,
                )
        for key in ("verb", "trajector"):
            value = entry[key]
            if not isinstance(value, str) or not value or value != value.strip():
                raise _file_error(
                    manifest,
                    f"{owner}: field {key!r}: expected a non-empty string, got {_short(value)}",
                    field=key,
                    demonstration=demo_id,
                )
        objects = _objects_field(entry, manifest, demo_id, "objects")
        orientations = _objects_field(entry, manifest, demo_id, "orientations",
                                      _ORIENTATIONS_TEXT, required=False)
        traj_in_objects = entry["trajector"] in objects
        m_scene = None
        if objects:
            try:
                _, center = _scene_parts(
                    objects, entry.get("center"), _demo_owner(demo_id), demo_id
                )
            except DataError as exc:
                raise _in_file(exc, manifest, demo_id) from None
            m_scene = int(center.shape[0])
        csv_path = _resolve_trajectory_path(root, entry["trajectory"], manifest, demo_id)
        try:
            traj, orientation = read_pose_csv(csv_path, m=m_scene, demonstration=demo_id)
        except FileNotFoundError:
            raise _file_error(
                manifest,
                f"{owner}: field 'trajectory': expected an existing CSV file, "
                f"got {entry['trajectory']!r} ({csv_path} does not exist)",
                field="trajectory",
                demonstration=demo_id,
            ) from None
        try:
            all_objects = dict(objects)
            if not traj_in_objects:
                all_objects[entry["trajector"]] = traj[0].tolist()
            scene = _scene_with_owner(
                all_objects, entry.get("center"), _demo_owner(demo_id), demo_id, orientations
            )
            demo = Demonstration(entry["verb"], entry["trajector"], traj, scene, id=demo_id,
                                 orientation=orientation)
        except DataError as exc:
            raise _in_file(exc, manifest, demo_id) from None
        if m_first is None:
            m_first = (demo.m, demo_id)
        elif demo.m != m_first[0]:
            raise _file_error(
                manifest,
                f"{owner}: field 'objects': expected m = {m_first[0]} like demonstration "
                f"{m_first[1]!r}, got m = {demo.m}",
                field="objects",
                demonstration=demo_id,
            )
        demos.append(demo)
    return demos


def save_ground_truth(
    path_dir: str | os.PathLike,
    truth: Mapping[str, GroundTruth],
    demos: Sequence[Demonstration] | None = None,
) -> Path:
    """Write ``ground_truth.json`` into an existing dataset directory, atomically.

    The ids and references are checked against ``demos`` (default: the
    dataset's manifest).  Returns the file path.
    """
    root = Path(path_dir)
    if demos is None:
        demos = load_dataset(root)
    truth = _check_truth_for_saving(truth, list(demos), "save_ground_truth")
    path = root / GROUND_TRUTH_NAME
    atomic_write_text(path, _json_dumps(_truth_doc(truth)) + "\n")
    return path


def load_ground_truth(
    path_dir: str | os.PathLike, demos: Sequence[Demonstration] | None = None
) -> dict[str, GroundTruth]:
    """Read ``ground_truth.json`` of a dataset: demonstration id -> :class:`GroundTruth`.

    Ids must be demonstrations of the dataset (``demos``, default: its
    manifest) and each reference one of that demonstration's candidates.  It
    may cover a subset of the demonstrations.  Raises ``FileNotFoundError``
    when the dataset has no ground truth.
    """
    root = Path(path_dir)
    path = root / GROUND_TRUTH_NAME
    doc = _read_document(path, "ground truth", GROUND_TRUTH_FORMAT, GROUND_TRUTH_VERSION,
                         ("demonstrations",), root=root)
    if demos is None:
        demos = load_dataset(root)
    by_id = {d.id: d for d in demos}
    entries = doc.get("demonstrations")
    if not isinstance(entries, dict):
        raise _file_error(
            path,
            f"field 'demonstrations': expected a JSON object {{id: {{type, reference}}}}, "
            f"got {_short(entries)}",
            field="demonstrations",
        )
    if entries.duplicates:
        dup = entries.duplicates[0]
        raise _file_error(
            path,
            f"demonstration {dup!r}: expected each id once, got it twice",
            field="demonstrations",
            demonstration=dup,
        )
    out = {}
    for demo_id, item in entries.items():
        if demo_id not in by_id:
            raise _file_error(
                path,
                f"demonstration {demo_id!r}: field 'id': expected an id of the dataset's "
                f"demonstrations, got an unknown id",
                field="id",
                demonstration=demo_id,
            )
        if isinstance(item, _JsonObject) and item.duplicates:
            dup = item.duplicates[0]
            raise _file_error(
                path,
                f"demonstration {demo_id!r}: field 'demonstrations.{demo_id}.{dup}': "
                f"expected each key once, got {dup!r} twice",
                field=f"demonstrations.{demo_id}.{dup}",
                demonstration=demo_id,
            )
        if not isinstance(item, dict) or set(item) != {"type", "reference"}:
            raise _file_error(
                path,
                f"demonstration {demo_id!r}: field 'demonstrations.{demo_id}': expected an object "
                f"with exactly the fields 'type' and 'reference', got {_short(item)}",
                field=f"demonstrations.{demo_id}",
                demonstration=demo_id,
            )
        try:
            gt = GroundTruth(item["type"], item["reference"])
            _check_truth_reference(gt, by_id[demo_id], "GroundTruth")
        except DataError as exc:
            raise _in_file(exc, path, demo_id) from None
        out[demo_id] = gt
    return out
