"""The fixed map from image coordinates to the robot base frame.

The paper's camera is fixed, so one transformation takes camera coordinates
to world coordinates (Sugiura et al., IROS 2011, Sec. II-B). A
:class:`Calibration` is that map: a plane (scale, origin, axes, plane height)
or a full 4x4 homogeneous transform for 3-D data, stored as JSON
(:func:`save_calibration`, :func:`load_calibration`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._inputs import DuplicateKeyError, loads_json, read_text
from .._io import atomic_write_text
from . import _checks as check

__all__ = [
    "CALIBRATION_NAMES",
    "Calibration",
    "default_calibration",
    "load_calibration",
    "named_calibration",
    "save_calibration",
    "table_calibration",
]

_CALIBRATION_FORMAT = "rpdhmm.calibration"
_CALIBRATION_VERSION = 1


@dataclass(frozen=True, eq=False)
class Calibration:
    """The fixed map from data coordinates to the robot base frame.

    The paper's camera is fixed, so one transformation takes camera
    coordinates to world coordinates (Sec. II-B). Data coordinates are image
    pixels with y pointing up (SPEC §1), or any 3-D unit for 3-D data.

    Two forms:

    * **plane** (``transform is None``): pixel ``(u, v)`` goes to
      ``origin + scale * (u * x_axis + v * y_axis)``; a third data coordinate
      ``w`` adds ``scale * w * (x_axis x y_axis)``. ``origin`` [m] is where
      pixel (0, 0) lands, ``x_axis`` / ``y_axis`` are the orthonormal robot
      directions of the image's +x / +y, ``scale`` is metres per pixel. With
      horizontal axes the plane is a table top at ``plane_height`` = origin z.
    * **transform**: ``robot = transform @ [x, y, z, 1]`` with a 4x4
      homogeneous (affine) matrix; 2-D data use ``z = 0``.

    The default (:func:`default_calibration`, the field defaults) stands the
    320 x 240 image up as a vertical plane 0.60 m in front of the PA-10's base,
    facing it, as the paper's camera sees the desk: image +x goes to the
    robot's right (-y), image +y straight up, so "raise" lifts and
    "jump-over" passes over the landmark. The image covers 0.48 m x 0.36 m
    (1.5 mm per pixel), centred left-right, from 0.05 m to 0.41 m above the
    base; the image centre lands at (0.60, 0, 0.23), next to where the rest
    posture puts the tool. Every corner is reachable with the gripper
    pointing down (``check_workspace``), the wrist centre 0.60-0.68 m from
    the shoulder (full stretch 0.93 m, the elbow's fold limit 0.34 m;
    ``docs/robot.md``). The old horizontal map, the image as a table top, is
    :func:`table_calibration`.

    JSON (``save_calibration``)::

        {"format": "rpdhmm.calibration", "version": 1, "kind": "plane",
         "scale_m_per_px": 0.0015, "origin_m": [0.6, 0.24, 0.05],
         "image_x_axis": [0, -1, 0], "image_y_axis": [0, 0, 1],
         "image_size_px": [320, 240]}
        {"format": "rpdhmm.calibration", "version": 1, "kind": "transform",
         "matrix": [[...], [...], [...], [0, 0, 0, 1]],
         "image_size_px": [320, 240]}
    """

    scale: float = 0.0015
    origin: tuple[float, float, float] = (0.60, 0.24, 0.05)
    x_axis: tuple[float, float, float] = (0.0, -1.0, 0.0)
    y_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    transform: np.ndarray | None = None
    image_size: tuple[float, float] = (320.0, 240.0)

    def __post_init__(self) -> None:
        size = _calibration_size(self.image_size, _CLASS, _PYTHON_NAMES)
        object.__setattr__(self, "image_size", (float(size[0]), float(size[1])))
        if self.transform is not None:
            m = _calibration_transform(self.transform, _CLASS, _PYTHON_NAMES)
            m.setflags(write=False)
            object.__setattr__(self, "transform", m)
            return
        scale, origin, xa, ya = _calibration_plane(self.scale, self.origin, self.x_axis,
                                                   self.y_axis, _CLASS, _PYTHON_NAMES)
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "origin", tuple(float(v) for v in origin))
        object.__setattr__(self, "x_axis", tuple(float(v) for v in xa))
        object.__setattr__(self, "y_axis", tuple(float(v) for v in ya))

    @property
    def kind(self) -> str:
        """``"plane"`` or ``"transform"``."""
        return "plane" if self.transform is None else "transform"

    @property
    def plane_height(self) -> float:
        """Height [m] of the image plane's origin in the robot base frame."""
        return float(self.matrix[2, 3])

    @property
    def matrix(self) -> np.ndarray:
        """The map as a 4x4 homogeneous matrix (either form)."""
        if self.transform is not None:
            return np.array(self.transform)
        xa, ya = np.array(self.x_axis), np.array(self.y_axis)
        m = np.eye(4)
        m[:3, 0] = self.scale * xa
        m[:3, 1] = self.scale * ya
        m[:3, 2] = self.scale * np.cross(xa, ya)
        m[:3, 3] = self.origin
        return m

    def rotation(self) -> np.ndarray:
        """The rotation the map applies to orientations, (3, 3).

        Orientations given in the data's frame are turned into the base frame
        by this rotation only (scale and origin move positions, not
        directions). That needs the map to be a similarity: its linear part
        ``s R`` with ``s > 0`` and ``R`` a proper rotation (a plane is one by
        construction: ``R = [x_axis, y_axis, x_axis x y_axis]``). A
        transform that shears, scales unevenly or mirrors is refused
        (ValueError naming ``transform``), since it has no rotation to give.
        """
        return self._rotation("robot.Calibration.rotation", "transform")

    def _rotation(self, function: str, argument: str) -> np.ndarray:
        """:meth:`rotation`, its errors naming ``argument`` of ``function``."""
        if self.transform is None:
            xa, ya = np.array(self.x_axis), np.array(self.y_axis)
            return np.column_stack([xa, ya, np.cross(xa, ya)])
        linear = np.asarray(self.transform, dtype=float)[:3, :3]
        det = float(np.linalg.det(linear))
        if det <= 0.0:
            check.reject(function, argument, "a transform without a mirror (det > 0) to map "
                         "orientations", f"det {det:.6g}")
        r = linear / np.cbrt(det)
        err = float(np.abs(r.T @ r - np.eye(3)).max())
        if err > 1e-6:
            check.reject(function, argument, "a similarity transform (scale times a "
                         "rotation, R^T R = I within 1e-6) to map orientations",
                         f"|R^T R - I|max = {err:.3g} after dividing out the scale")
        u, _, vt = np.linalg.svd(r)
        return u @ vt

    def to_robot(self, points: Any) -> np.ndarray:
        """Map data points, shape (T, 2) or (T, 3), to robot positions (T, 3) [m]."""
        p = check.points(points, "robot.Calibration.to_robot", "points", (2, 3))
        if p.shape[1] == 2:
            p = np.hstack([p, np.zeros((len(p), 1))])
        m = self.matrix
        return p @ m[:3, :3].T + m[:3, 3]

    def to_image(self, positions: Any) -> np.ndarray:
        """Inverse map: robot positions (T, 3) [m] to data coordinates (T, 3)."""
        p = check.points(positions, "robot.Calibration.to_image", "positions", (3,))
        m = self.matrix
        return np.linalg.solve(m[:3, :3], (p - m[:3, 3]).T).T

    def workspace_corners(self) -> np.ndarray:
        """Robot positions (4, 3) of the image corners (0,0), (W,0), (W,H), (0,H)."""
        w, h = self.image_size
        return self.to_robot([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])

    def to_dict(self) -> dict[str, Any]:
        """The JSON document for this calibration."""
        doc: dict[str, Any] = {"format": _CALIBRATION_FORMAT, "version": _CALIBRATION_VERSION}
        if self.transform is None:
            doc.update(
                kind="plane",
                scale_m_per_px=self.scale,
                origin_m=list(self.origin),
                image_x_axis=list(self.x_axis),
                image_y_axis=list(self.y_axis),
            )
        else:
            doc.update(kind="transform", matrix=np.asarray(self.transform).tolist())
        doc["image_size_px"] = list(self.image_size)
        return doc

    @classmethod
    def from_dict(cls, doc: Any, *, where: str = "calibration") -> Calibration:
        """Build from the JSON document written by :meth:`to_dict`."""
        if not isinstance(doc, dict):
            raise ValueError(f"{where}: expected a JSON object, got {type(doc).__name__}")
        if doc.get("format") != _CALIBRATION_FORMAT:
            raise ValueError(
                f'{where}: expected "format": "{_CALIBRATION_FORMAT}", got {doc.get("format")!r}'
            )
        if doc.get("version") != _CALIBRATION_VERSION:
            raise ValueError(
                f'{where}: expected "version": {_CALIBRATION_VERSION}, got {doc.get("version")!r}'
            )
        kind = doc.get("kind")
        required = {
            "plane": ("scale_m_per_px", "origin_m", "image_x_axis", "image_y_axis"),
            "transform": ("matrix",),
        }
        if kind not in required:
            raise ValueError(f'{where}: expected "kind" "plane" or "transform", got {kind!r}')
        allowed = {"format", "version", "kind", "image_size_px", *required[kind]}
        missing = [k for k in required[kind] if k not in doc]
        unknown = sorted(set(doc) - allowed)
        if missing:
            raise ValueError(
                f"{where}: kind {kind!r} expects keys {list(required[kind])}, missing {missing}"
            )
        if unknown:
            raise ValueError(f"{where}: unexpected keys {unknown}; allowed are {sorted(allowed)}")
        size = doc.get("image_size_px", (320.0, 240.0))
        # Checked under the file's own key names first, so that an error says
        # "field 'scale_m_per_px'", not the attribute's name "scale" (and is a
        # ValueError naming the file).
        in_file = check.InFile(where)
        size = _calibration_size(size, in_file, _JSON_NAMES)
        if kind == "plane":
            scale, origin, xa, ya = _calibration_plane(
                doc["scale_m_per_px"], doc["origin_m"], doc["image_x_axis"], doc["image_y_axis"],
                in_file, _JSON_NAMES)
            return cls(scale=scale, origin=tuple(origin), x_axis=tuple(xa), y_axis=tuple(ya),
                       image_size=tuple(size))
        m = _calibration_transform(doc["matrix"], in_file, _JSON_NAMES)
        return cls(transform=m, image_size=tuple(size))


#: What errors call each field: the attribute names of :class:`Calibration`
#: and, for files, the keys of its JSON form.
_PYTHON_NAMES = {"scale": "scale", "origin": "origin", "x_axis": "x_axis", "y_axis": "y_axis",
                 "image_size": "image_size", "transform": "transform"}
_JSON_NAMES = {"scale": "scale_m_per_px", "origin": "origin_m", "x_axis": "image_x_axis",
               "y_axis": "image_y_axis", "image_size": "image_size_px", "transform": "matrix"}


_CLASS = "robot.Calibration"


def _calibration_size(value: Any, where: check.Where, names: dict[str, str]) -> np.ndarray:
    name = names["image_size"]
    size = check.vector(value, where, name, 2)
    if np.any(size <= 0):
        check.reject(where, name, "two positive numbers", str(size.tolist()))
    return size


def _calibration_transform(value: Any, where: check.Where, names: dict[str, str]) -> np.ndarray:
    name = names["transform"]
    m = check.float_array(value, where, name)
    if m.shape != (4, 4):
        check.reject(where, name, "a 4x4 homogeneous matrix", f"shape {m.shape}")
    check.finite(m, where, name)
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
        check.reject(where, name, "last row [0, 0, 0, 1]", str(m[3].tolist()))
    if abs(np.linalg.det(m[:3, :3])) < 1e-15:
        check.reject(where, name, "an invertible 3x3 linear part", "a singular one")
    return m.copy()


def _calibration_plane(scale: Any, origin: Any, x_axis: Any, y_axis: Any, where: check.Where,
                       names: dict[str, str]) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    scale = check.positive(scale, where, names["scale"])
    origin = check.vector(origin, where, names["origin"], 3)
    xa = check.vector(x_axis, where, names["x_axis"], 3)
    ya = check.vector(y_axis, where, names["y_axis"], 3)
    for nm, a in ((names["x_axis"], xa), (names["y_axis"], ya)):
        if abs(np.linalg.norm(a) - 1.0) > 1e-6:
            check.reject(where, nm, "a unit vector", f"norm {np.linalg.norm(a):.6g}")
    if abs(float(xa @ ya)) > 1e-6:
        check.reject(where, names["x_axis"], f"an axis orthogonal to '{names['y_axis']}'",
                     f"dot product {float(xa @ ya):.3g}")
    return scale, origin, xa, ya


def default_calibration(dims: int = 2) -> Calibration:
    """The default calibration of data with ``dims`` coordinates.

    Image data (``dims=2``): the vertical image plane in front of the PA-10
    (see :class:`Calibration`; ``Calibration()`` is the same map). 3-D data
    (``dims=3``) keep :func:`table_calibration`, whose third axis points up,
    so that a 3-D world with z up keeps its vertical (in the vertical image
    plane the third data axis would point at the robot); give 3-D data in
    their own units a ``Calibration(transform=...)``.
    """
    if isinstance(dims, bool) or dims not in (2, 3):
        check.reject("robot.default_calibration", "dims", "2 (image data) or 3 (3-D data)",
                     repr(dims))
    return Calibration() if dims == 2 else table_calibration()


def table_calibration() -> Calibration:
    """The image as a table top: the horizontal map (named ``"table"``).

    The 320 x 240 image on a 0.48 m x 0.36 m region of a table 0.10 m above
    the PA-10's base, 0.42-0.78 m in front of it and centred left-right;
    image +y points away from the robot and image +x to its right. Every
    corner is reachable with the gripper pointing down (``docs/robot.md``).
    A third data coordinate points up. Image "up" becomes "away from the
    robot" here, so "raise" slides over the table instead of lifting; the
    vertical plane (:func:`default_calibration`) is the paper's camera.
    """
    return Calibration(origin=(0.42, 0.24, 0.10), y_axis=(1.0, 0.0, 0.0))


#: The calibrations :func:`named_calibration` knows: ``"front"`` the default
#: vertical image plane, ``"table"`` the image as a table top.
CALIBRATION_NAMES = ("front", "table")


def named_calibration(name: str) -> Calibration:
    """A built-in calibration by name (:data:`CALIBRATION_NAMES`)."""
    if not isinstance(name, str):
        check.reject("robot.named_calibration", "name", f"one of {CALIBRATION_NAMES}",
                     check.describe(name), TypeError)
    if name not in CALIBRATION_NAMES:
        check.reject("robot.named_calibration", "name", f"one of {CALIBRATION_NAMES}",
                     repr(name))
    return Calibration() if name == "front" else table_calibration()


def save_calibration(calibration: Calibration, path: str | Path) -> None:
    """Write a calibration as JSON (format in :class:`Calibration`)."""
    if not isinstance(calibration, Calibration):
        check.reject("robot.save_calibration", "calibration", "a Calibration",
                     check.describe(calibration), TypeError)
    atomic_write_text(path, json.dumps(calibration.to_dict(), indent=2) + "\n")


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration JSON file; ValueError says what is wrong with it.

    The path must be a regular file (or a symbolic link to one) of at most
    :data:`rpdhmm.limits.MAX_INPUT_BYTES`; a key written twice is refused."""
    path = Path(path)
    try:
        text = read_text(path, "calibration")
    except IsADirectoryError:
        raise ValueError(f"{path}: expected a JSON calibration file, got a directory") from None
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{path}: expected a JSON calibration file, got bytes that are not UTF-8 ({exc})"
        ) from None
    try:
        doc = loads_json(text)
    except DuplicateKeyError as exc:
        raise ValueError(f"{path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"{path}: expected a JSON calibration file, got invalid JSON ({exc})"
        ) from exc
    except RecursionError:
        raise ValueError(
            f"{path}: expected a JSON calibration file, got JSON nested too deeply to read"
        ) from None
    except ValueError as exc:  # integers longer than Python converts
        raise ValueError(
            f"{path}: expected a JSON calibration file, got an integer too long to read ({exc})"
        ) from None
    return Calibration.from_dict(doc, where=str(path))
