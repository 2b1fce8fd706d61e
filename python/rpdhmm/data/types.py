"""The data model of reference-point-dependent trajectory HMMs.

The objects of the paper's Sec. III (Sugiura, Iwahashi, Kashioka, IROS 2011):

* :class:`Scene` -- named objects with positions ``x in R^m`` (m = 2: image
  pixels, y up; m = 3 works too), the workspace centre ``x_center`` and, for
  m = 3, optionally some objects' orientations (unit quaternions).
* :class:`Demonstration` -- one training sample ``V = (Xi, O_S)`` of eq. 1:
  the verb (motion label), the trajector id, its trajectory
  ``x_1 .. x_T`` (a T x m array) and the scene at the start.
* :class:`GenerationRequest` -- a verb, a scene, a trajector and a reference
  to generate a motion for (Sec. IV, eq. 10-11).
* :class:`GroundTruth` -- the true intrinsic-frame type and reference of a
  demonstration, kept apart from the demonstrations for evaluation.

and the errors every invalid input raises: :class:`DataError` (a
``ValueError``) or :class:`DataTypeError` (also a ``TypeError``), whose message
names the demonstration and the field, what was expected and what was found.
The files these objects are read from and written to are
:mod:`rpdhmm.data.files`.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from ..frames import CENTER, FRAME_TYPES, RESERVED_REFERENCES, X0, FrameType

__all__ = [
    "DEFAULT_CENTER",
    "FRAME_TYPES",
    "RESERVED_REFERENCES",
    "DataError",
    "DataTypeError",
    "Demonstration",
    "GenerationRequest",
    "GroundTruth",
    "Scene",
    "take_per_verb",
]

#: Image centre of the paper's 320 x 240 camera, the default ``x_center`` for m = 2.
DEFAULT_CENTER = (160.0, 120.0)
_AXIS_COUNTS = (2, 3)
# The trajector's scene position may differ from x(0) by rounding only.
_X0_ATOL = 1e-6
_X0_RTOL = 1e-9


# --------------------------------------------------------------------------- errors


class DataError(ValueError):
    """Invalid data.  ``file``, ``demonstration`` and ``field`` say where."""

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        demonstration: str | None = None,
        field: str | None = None,
    ) -> None:
        super().__init__(message)
        self.file = file
        self.demonstration = demonstration
        self.field = field


class DataTypeError(DataError, TypeError):
    """A value of the wrong Python type was passed to a constructor."""


def _where(owner: str, field_name: str | None) -> str:
    return f"{owner}: field {field_name!r}" if field_name else owner


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _fail(
    owner: str,
    field_name: str | None,
    expected: str,
    got: Any,
    *,
    demonstration: str | None = None,
    type_error: bool = False,
    got_is_text: bool = False,
) -> DataError:
    got_text = got if got_is_text else _short(got)
    cls = DataTypeError if type_error else DataError
    return cls(
        f"{_where(owner, field_name)}: expected {expected}, got {got_text}",
        demonstration=demonstration,
        field=field_name,
    )


# --------------------------------------------------------------------------- validation helpers


def _check_str(value: Any, owner: str, field_name: str, demonstration: str | None = None) -> str:
    if not isinstance(value, str):
        raise _fail(
            owner, field_name, "a string", value, demonstration=demonstration, type_error=True
        )
    if not value or value != value.strip():
        raise _fail(
            owner,
            field_name,
            "a non-empty string without leading or trailing white space",
            value,
            demonstration=demonstration,
        )
    return value


def _as_vector(
    value: Any,
    owner: str,
    field_name: str,
    *,
    m: int | None = None,
    demonstration: str | None = None,
) -> np.ndarray:
    """A read-only float64 position of length m (2 or 3) with finite entries."""
    expected = f"a position of {m} finite numbers" if m else "a position of 2 or 3 finite numbers"
    bad = functools.partial(_fail, owner, field_name, expected, demonstration=demonstration)
    if isinstance(value, (str, bytes, bool)) or value is None:
        raise bad(value, type_error=True)
    try:
        items = list(value)
    except TypeError:
        raise bad(value, type_error=True) from None
    for item in items:
        if isinstance(item, (bool, np.bool_)) or not isinstance(
            item, (int, float, np.integer, np.floating)
        ):
            raise bad(value, type_error=True)
    try:
        arr = np.array(items, dtype=np.float64)
    except OverflowError:  # an integer beyond the float range (JSON allows any length)
        raise bad(value) from None
    if (
        arr.ndim != 1
        or (m is not None and arr.shape[0] != m)
        or (m is None and arr.shape[0] not in _AXIS_COUNTS)
    ):
        raise bad(f"{arr.shape[0]} numbers {_short(items)}", got_is_text=True)
    if not np.all(np.isfinite(arr)):
        raise bad(value)
    arr.setflags(write=False)
    return arr


def _real_array(value: Any, bad: Any) -> np.ndarray:
    """``value`` as a new float64 array; strings, None, bools and other
    non-numbers are refused through ``bad`` (a partial of :func:`_fail`)."""
    if isinstance(value, (str, bytes)) or value is None:
        raise bad(value, type_error=True)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise bad(f"{type(value).__name__} ({exc})", type_error=True, got_is_text=True) from None
    if raw.dtype == np.bool_ or not (
        np.issubdtype(raw.dtype, np.integer) or np.issubdtype(raw.dtype, np.floating)
    ):
        raise bad(f"an array of dtype {raw.dtype}", type_error=True, got_is_text=True)
    return np.array(raw, dtype=np.float64)


def _as_trajectory(value: Any, owner: str, m: int | None, demonstration: str | None) -> np.ndarray:
    field_name = "trajectory"
    expected = (
        f"a T x {m} array (T >= 1) of finite numbers"
        if m
        else "a T x m array (T >= 1, m = 2 or 3) of finite numbers"
    )
    bad = functools.partial(_fail, owner, field_name, expected, demonstration=demonstration)
    arr = _real_array(value, bad)
    if (
        arr.ndim != 2
        or arr.shape[0] < 1
        or (m is not None and arr.shape[1] != m)
        or (m is None and arr.shape[1] not in _AXIS_COUNTS)
    ):
        raise bad(f"an array of shape {arr.shape}", got_is_text=True)
    not_finite = np.argwhere(~np.isfinite(arr))
    if not_finite.size:
        t, k = not_finite[0]
        raise bad(f"{float(arr[t, k])!r} at frame {t}, axis {k}", got_is_text=True)
    arr.setflags(write=False)
    return arr


#: how far |q| of a given orientation may be from 1
UNIT_QUATERNION_TOLERANCE = 1e-6


def _as_orientations(value: Any, owner: str, shape: tuple[int, int],
                     demonstration: str | None) -> np.ndarray:
    """A T x 4 read-only array of unit quaternions for a T x 3 trajectory."""
    T, m = shape
    bad = functools.partial(_fail, owner, "orientation",
                            f"a {T} x 4 array of unit quaternions (qw, qx, qy, qz), one per "
                            "frame of the trajectory", demonstration=demonstration)
    if m != 3:
        raise _fail(owner, "orientation", "no orientation for a 2-D trajectory (orientations "
                    "need m = 3)", f"an orientation with m = {m}", demonstration=demonstration,
                    got_is_text=True)
    q = _real_array(value, bad)
    if q.shape != (T, 4):
        raise bad(f"an array of shape {q.shape}", got_is_text=True)
    not_finite = np.argwhere(~np.isfinite(q))
    if not_finite.size:
        t, k = not_finite[0]
        raise bad(f"{float(q[t, k])!r} at frame {t}, component {k}", got_is_text=True)
    norm = np.linalg.norm(q, axis=1)
    off = np.abs(norm - 1.0)
    if off.max() > UNIT_QUATERNION_TOLERANCE:
        t = int(np.argmax(off))
        raise bad(f"|q| = {norm[t]:.9g} at frame {t}", got_is_text=True)
    q = _unit_rows(q, norm)
    q.setflags(write=False)
    return q


def _as_quaternion(value: Any, owner: str, field_name: str,
                   demonstration: str | None) -> np.ndarray:
    """One read-only unit quaternion (qw, qx, qy, qz), renormalised as
    :func:`_as_orientations` does."""
    bad = functools.partial(_fail, owner, field_name, "a unit quaternion (qw, qx, qy, qz) of 4 "
                            "finite numbers", demonstration=demonstration)
    q = _real_array(value, bad)
    if q.shape != (4,):
        raise bad(f"an array of shape {q.shape}", got_is_text=True)
    if not np.all(np.isfinite(q)):
        raise bad(q.tolist())
    norm = np.linalg.norm(q)
    if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
        raise bad(f"|q| = {norm:.9g} (|q| must be 1 within {UNIT_QUATERNION_TOLERANCE:g})",
                  got_is_text=True)
    q = _unit_rows(q[None, :], np.array([norm]))[0]
    q.setflags(write=False)
    return q


def _unit_rows(q: np.ndarray, norm: np.ndarray) -> np.ndarray:
    """``q`` with each row divided by its ``norm``, except rows already unit
    to rounding (within 4 ulps of 1), which stay as they are: normalising is
    idempotent, so a saved and reloaded orientation keeps its bits."""
    keep = np.abs(norm - 1.0) <= 4 * np.finfo(float).eps
    return np.where(keep[:, None], q, q / norm[:, None])


def _check_object_id(
    obj_id: Any, owner: str, field_name: str, demonstration: str | None = None
) -> str:
    _check_str(obj_id, owner, field_name, demonstration)
    if obj_id in RESERVED_REFERENCES:
        raise _fail(
            owner,
            field_name,
            f"an object id other than the reserved reference names {RESERVED_REFERENCES}",
            obj_id,
            demonstration=demonstration,
        )
    return obj_id


def _check_pair(reference: Any, owner: str, demonstration: str | None = None
                ) -> tuple[str, str]:
    """A C5 or C6 reference: two different object ids, returned as a tuple."""
    if isinstance(reference, str) or not isinstance(reference, (tuple, list)) or (
            len(reference) != 2):
        raise _fail(owner, "reference", "a pair of two different object ids (A, B) for C5 "
                    "and C6", reference, demonstration=demonstration,
                    type_error=not isinstance(reference, (tuple, list, str)))
    for r in reference:
        _check_object_id(r, owner, "reference", demonstration)
    if reference[0] == reference[1]:
        raise _fail(owner, "reference", "a pair of two different object ids (A, B) for C5 "
                    "and C6", reference, demonstration=demonstration)
    return (reference[0], reference[1])


def _same_fields(a: Any, b: Any) -> bool:
    """Whether two dataclasses of one type have equal fields, arrays by value."""
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        arrays = isinstance(x, np.ndarray) or isinstance(y, np.ndarray)
        if not (np.array_equal(x, y) if arrays else x == y):
            return False
    return True


# --------------------------------------------------------------------------- Scene


@dataclass(frozen=True, eq=False)
class Scene:
    """Named objects at their positions plus the workspace centre.

    Parameters
    ----------
    objects:
        Mapping object id (non-empty string, not ``"x0"`` or ``"center"``) to
        its position, a sequence of m = 2 or 3 finite numbers; at least one
        object, all of the same m.  Kept in the given order, read-only.
    center:
        ``x_center`` of eq. 7.  Defaults to the image centre (160, 120) when
        m = 2; must be given when m = 3.
    orientations:
        Optional: mapping object id (any of ``objects``, any subset) to the
        object's orientation, a unit quaternion ``(qw, qx, qy, qz)``, scalar
        first (|q| within 1e-6 of 1; stored renormalised, read-only). In a
        2-D scene it must turn in the image plane only, ``(cos(a/2), 0, 0,
        sin(a/2))`` for the object's angle ``a`` from the image x axis
        toward y (:func:`rpdhmm.frames.heading_orientation`).  A C1 frame at
        an object with an orientation turns with the object's heading (its
        yaw about the vertical, in 2-D its angle in the image;
        :func:`rpdhmm.frames.object_heading`; docs/frames.md).
        Kept as an empty read-only mapping when not given.
    """

    objects: Mapping[str, np.ndarray]
    center: np.ndarray | None = None
    orientations: Mapping[str, np.ndarray] | None = None

    def __post_init__(self) -> None:
        objects, center = _scene_parts(self.objects, self.center, "Scene", None)
        orientations = _scene_orientations(self.orientations, objects, "Scene", None)
        object.__setattr__(self, "objects", MappingProxyType(objects))
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "orientations", MappingProxyType(orientations))

    def __reduce__(self):
        # The read-only mapping does not pickle; rebuild from plain data (and
        # validate again), so scenes travel to process pools and dask workers.
        return (Scene, ({k: v.copy() for k, v in self.objects.items()}, self.center.copy(),
                        {k: q.copy() for k, q in self.orientations.items()} or None))

    @property
    def m(self) -> int:
        """Dimension of the positions (2 or 3)."""
        return int(self.center.shape[0])  # type: ignore[union-attr]

    @property
    def ids(self) -> tuple[str, ...]:
        """Object ids in their order."""
        return tuple(self.objects)

    def __getitem__(self, obj_id: str) -> np.ndarray:
        try:
            return self.objects[obj_id]
        except KeyError:
            raise KeyError(
                f"Scene has no object {obj_id!r}; objects are {list(self.objects)}"
            ) from None

    def __contains__(self, obj_id: object) -> bool:
        return obj_id in self.objects

    def __len__(self) -> int:
        return len(self.objects)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scene):
            return NotImplemented
        return (
            set(self.objects) == set(other.objects)
            and all(np.array_equal(self.objects[k], other.objects[k]) for k in self.objects)
            and np.array_equal(self.center, other.center)  # type: ignore[arg-type]
            and set(self.orientations) == set(other.orientations)  # type: ignore[arg-type]
            and all(np.array_equal(q, other.orientations[k])  # type: ignore[index]
                    for k, q in self.orientations.items())  # type: ignore[union-attr]
        )

    __hash__ = None  # type: ignore[assignment]

    def replace_object(self, obj_id: str, position: Any) -> Scene:
        """A copy with one object (existing or new) at ``position``; every
        orientation is kept."""
        objects = dict(self.objects)
        objects[obj_id] = position
        return Scene(objects, self.center, dict(self.orientations) or None)  # type: ignore[arg-type]

    def orientation(self, obj_id: str) -> np.ndarray | None:
        """The orientation of object ``obj_id`` (a unit quaternion (4,)), or
        None when the scene gives it none."""
        self[obj_id]  # an unknown id is a KeyError naming the objects
        return self.orientations.get(obj_id)  # type: ignore[union-attr]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{"objects": {id: [..]}, "center": [..]}`` with exact
        floats, and ``"orientations": {id: [qw, qx, qy, qz]}`` when the scene
        has any."""
        out: dict[str, Any] = {
            "objects": {k: [float(v) for v in p] for k, p in self.objects.items()},
            "center": [float(v) for v in self.center],  # type: ignore[union-attr]
        }
        if self.orientations:
            out["orientations"] = {k: [float(v) for v in q]
                                   for k, q in self.orientations.items()}  # type: ignore[union-attr]
        return out


def _scene_parts(
    objects: Any, center: Any, owner: str, demonstration: str | None
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Validated objects and centre of a scene; errors name ``owner`` and the field."""
    if not isinstance(objects, Mapping):
        raise _fail(
            owner,
            "objects",
            "a mapping from object id to position",
            objects,
            demonstration=demonstration,
            type_error=True,
        )
    if len(objects) == 0:
        raise _fail(
            owner,
            "objects",
            "at least one object",
            "an empty mapping",
            demonstration=demonstration,
            got_is_text=True,
        )
    checked: dict[str, np.ndarray] = {}
    m: int | None = None
    for obj_id, pos in objects.items():
        _check_object_id(obj_id, owner, "objects", demonstration)
        vec = _as_vector(pos, owner, f"objects.{obj_id}", m=m, demonstration=demonstration)
        m = vec.shape[0] if m is None else m
        checked[obj_id] = vec
    assert m is not None
    if center is None:
        if m != 2:
            raise _fail(
                owner,
                "center",
                f"a centre of {m} numbers for this m = {m} scene (the default (160, 120) exists only for m = 2)",
                None,
                demonstration=demonstration,
            )
        center = DEFAULT_CENTER
    return checked, _as_vector(center, owner, "center", m=m, demonstration=demonstration)


def _scene_orientations(orientations: Any, objects: Mapping[str, np.ndarray], owner: str,
                        demonstration: str | None) -> dict[str, np.ndarray]:
    """Validated object orientations of a scene (m = 3, ids among ``objects``);
    errors name ``owner`` and the field ``orientations[.id]``."""
    if orientations is None:
        return {}
    if not isinstance(orientations, Mapping):
        raise _fail(owner, "orientations", "a mapping from object id to a unit quaternion "
                    "(qw, qx, qy, qz)", orientations, demonstration=demonstration,
                    type_error=True)
    if not orientations:
        return {}
    m = len(next(iter(objects.values())))
    checked: dict[str, np.ndarray] = {}
    for obj_id, q in orientations.items():
        if not isinstance(obj_id, str) or obj_id not in objects:
            raise _fail(owner, f"orientations.{obj_id}",
                        f"the id of one of the scene's objects {list(objects)}", obj_id,
                        demonstration=demonstration)
        checked[obj_id] = _as_quaternion(q, owner, f"orientations.{obj_id}", demonstration)
        if m == 2 and max(abs(checked[obj_id][1]), abs(checked[obj_id][2])) > \
                UNIT_QUATERNION_TOLERANCE:
            raise _fail(owner, f"orientations.{obj_id}",
                        "in a 2-D scene a turn in the image plane, (cos(a/2), 0, 0, sin(a/2)) "
                        "for an angle a (qx = qy = 0)",
                        f"{[float(v) for v in checked[obj_id]]}", demonstration=demonstration,
                        got_is_text=True)
    return checked


def _scene_with_owner(objects: Any, center: Any, owner: str, demonstration: str | None,
                      orientations: Any = None) -> Scene:
    objects, center = _scene_parts(objects, center, owner, demonstration)
    return Scene(objects, center, _scene_orientations(orientations, objects, owner,
                                                      demonstration) or None)


# --------------------------------------------------------------------------- Demonstration


def _demo_owner(demo_id: str | None) -> str:
    return f"Demonstration {demo_id!r}" if demo_id is not None else "Demonstration"


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One training sample ``V = (Xi, O_S)`` (eq. 1).

    Parameters
    ----------
    verb:
        The motion label, e.g. ``"place-on"``.
    trajector:
        Id of the moved object.
    trajectory:
        ``x_1 .. x_T`` as a T x m array (T >= 1, m = 2 or 3), finite values;
        stored as a read-only float64 copy.
    scene:
        The objects at the start.  The trajector is one of them and its
        position *is* ``x(0) = trajectory[0]``: if the scene omits the
        trajector it is added at ``x(0)``; if it lists it, the position must
        equal ``x(0)`` up to rounding (1e-6 px) and is then set to ``x(0)``
        exactly.  The other objects are the static objects ``O_S``.
    id:
        Name of the demonstration (needed to save it in a dataset).
    orientation:
        Optional, for m = 3: the trajector's orientation at every frame, a
        T x 4 array of unit quaternions ``(qw, qx, qy, qz)``, scalar first
        (|q| within 1e-6 of 1; stored renormalised, read-only). ``q`` and
        ``-q`` are the same rotation; either may come.
    """

    verb: str
    trajector: str
    trajectory: np.ndarray
    scene: Scene
    id: str | None = None
    orientation: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.id is not None:
            _check_str(self.id, "Demonstration", "id", None)
        demo = self.id
        owner = _demo_owner(demo)
        _check_str(self.verb, owner, "verb", demo)
        _check_object_id(self.trajector, owner, "trajector", demo)
        if not isinstance(self.scene, Scene):
            raise _fail(owner, "scene", "a Scene", self.scene, demonstration=demo, type_error=True)
        traj = _as_trajectory(self.trajectory, owner, self.scene.m, demo)
        x0 = traj[0]
        if self.trajector in self.scene.objects:
            given = self.scene.objects[self.trajector]
            if not np.allclose(given, x0, rtol=_X0_RTOL, atol=_X0_ATOL):
                raise _fail(
                    owner,
                    f"objects.{self.trajector}",
                    f"the trajector's position to equal the first trajectory row x(0) = {x0.tolist()}",
                    given.tolist(),
                    demonstration=demo,
                )
        scene = self.scene
        if self.trajector not in scene.objects or not np.array_equal(
            scene.objects[self.trajector], x0
        ):
            scene = scene.replace_object(self.trajector, x0)
        object.__setattr__(self, "trajectory", traj)
        object.__setattr__(self, "scene", scene)
        if self.orientation is not None:
            object.__setattr__(self, "orientation",
                               _as_orientations(self.orientation, owner, traj.shape, demo))

    @property
    def T(self) -> int:
        """Number of frames."""
        return int(self.trajectory.shape[0])

    @property
    def m(self) -> int:
        """Dimension of the positions."""
        return int(self.trajectory.shape[1])

    @property
    def x0(self) -> np.ndarray:
        """The trajector's first position ``x(0)``."""
        return self.trajectory[0]

    @property
    def center(self) -> np.ndarray:
        """``x_center`` of the scene."""
        return self.scene.center  # type: ignore[return-value]

    @property
    def static_objects(self) -> dict[str, np.ndarray]:
        """``O_S``: the scene's objects other than the trajector, in order."""
        return {k: v for k, v in self.scene.objects.items() if k != self.trajector}

    def reference_candidates(self) -> dict[str, np.ndarray]:
        """``O_R = O_S + {x(0)} + {x_center}`` of eq. 7, keyed by id, ``"x0"``, ``"center"``."""
        cands = self.static_objects
        cands[X0] = self.x0
        cands[CENTER] = self.center
        return cands

    def reference_orientations(self) -> dict[str, np.ndarray | None]:
        """The orientation of every candidate of :meth:`reference_candidates`,
        by the same names and in the same order: the scene's orientation of a
        static object (a unit quaternion (4,)), None for an object without
        one and for ``"x0"`` and ``"center"``, which are points."""
        out: dict[str, np.ndarray | None] = {
            k: self.scene.orientations.get(k)  # type: ignore[union-attr]
            for k in self.static_objects}
        out[X0] = None
        out[CENTER] = None
        return out

    def reference_point(self, reference: str) -> np.ndarray:
        """Position of a candidate of :meth:`reference_candidates` by name."""
        cands = self.reference_candidates()
        if reference not in cands:
            raise _fail(
                _demo_owner(self.id),
                "reference",
                f"one of {list(cands)}",
                reference,
                demonstration=self.id,
            )
        return cands[reference]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Demonstration):
            return NotImplemented
        return _same_fields(self, other)

    __hash__ = None  # type: ignore[assignment]


# --------------------------------------------------------------------------- GenerationRequest


@dataclass(frozen=True, eq=False)
class GenerationRequest:
    """What to generate (Sec. IV): ``(verb, trajector, reference)`` in a scene.

    ``reference`` is the id of a scene object other than the trajector, or
    ``"x0"`` (the trajector's current position), ``"center"``, or ``None``
    when the verb's frame needs none (C3/C4); for a C5 or C6 verb a pair of two
    such objects (a tuple; a list is taken as one).  ``id`` may name the test
    demonstration the generated trajectory is to be compared with (eq. 16).
    """

    verb: str
    scene: Scene
    trajector: str
    reference: str | None = None
    id: str | None = None

    def __post_init__(self) -> None:
        if self.id is not None:
            _check_str(self.id, "GenerationRequest", "id", None)
        owner = f"GenerationRequest {self.id!r}" if self.id is not None else "GenerationRequest"
        _check_str(self.verb, owner, "verb", self.id)
        if not isinstance(self.scene, Scene):
            raise _fail(
                owner, "scene", "a Scene", self.scene, demonstration=self.id, type_error=True
            )
        _check_object_id(self.trajector, owner, "trajector", self.id)
        if self.trajector not in self.scene.objects:
            raise _fail(
                owner,
                "trajector",
                f"one of the scene's objects {list(self.scene.objects)}",
                self.trajector,
                demonstration=self.id,
            )
        if self.reference is not None and not isinstance(self.reference, (str, tuple, list)):
            raise _fail(owner, "reference", "None, an object id, or a pair of two object ids "
                        "(C5, C6)", self.reference, demonstration=self.id, type_error=True)
        if self.reference is not None and not isinstance(self.reference, str):
            pair = _check_pair(self.reference, owner, self.id)
            others = [k for k in self.scene.objects if k != self.trajector]
            for r in pair:
                if r not in others:
                    raise _fail(owner, "reference", f"a pair of the objects {others}",
                                pair, demonstration=self.id)
            object.__setattr__(self, "reference", pair)
        elif self.reference is not None:
            _check_str(self.reference, owner, "reference", self.id)
            allowed = [k for k in self.scene.objects if k != self.trajector] + list(
                RESERVED_REFERENCES
            )
            if self.reference not in allowed:
                raise _fail(
                    owner,
                    "reference",
                    f"None or one of {allowed}",
                    self.reference,
                    demonstration=self.id,
                )

    @property
    def x_traj(self) -> np.ndarray:
        """The trajector's current position."""
        return self.scene.objects[self.trajector]

    @property
    def reference_point(self) -> np.ndarray | None:
        """Position of the reference (a pair's two positions, (2, m)), or None."""
        if self.reference is None:
            return None
        if isinstance(self.reference, tuple):
            return np.array([self.scene.objects[r] for r in self.reference])
        if self.reference == X0:
            return self.x_traj
        if self.reference == CENTER:
            return self.scene.center
        return self.scene.objects[self.reference]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GenerationRequest):
            return NotImplemented
        return _same_fields(self, other)

    __hash__ = None  # type: ignore[assignment]


# --------------------------------------------------------------------------- GroundTruth


@dataclass(frozen=True)
class GroundTruth:
    """True intrinsic-frame type and reference of one demonstration.

    Canonical pairs only (SPEC §4, equivalent frames): C3 has reference
    ``"x0"``, C4 has ``"center"``, C1 an object id (C1 at x(0) is C3, C1 at
    the centre is C4), C2 an object id or ``"center"`` (C2 at x(0) is
    degenerate).  Unpacks as ``frame_type, reference = truth``.
    """

    frame_type: str
    reference: str

    def __post_init__(self) -> None:
        owner = "GroundTruth"
        if not isinstance(self.frame_type, str) or self.frame_type not in FRAME_TYPES:
            raise _fail(
                owner,
                "type",
                f"one of {FRAME_TYPES}",
                self.frame_type,
                type_error=not isinstance(self.frame_type, str),
            )
        if FrameType(self.frame_type).reference_count == 2:
            object.__setattr__(self, "reference", _check_pair(self.reference, owner))
            return
        if not isinstance(self.reference, str):
            raise _fail(owner, "reference", f"one id for type {self.frame_type} (a pair is for "
                        "C5 and C6)", self.reference, type_error=True)
        _check_str(self.reference, owner, "reference")
        fixed = FrameType(self.frame_type).fixed_reference
        if fixed is not None and self.reference != fixed:
            raise _fail(
                owner,
                "reference",
                f"{fixed!r} for type {self.frame_type}",
                self.reference,
            )
        if self.frame_type == "C1" and self.reference in RESERVED_REFERENCES:
            raise _fail(
                owner,
                "reference",
                "an object id for type C1 (C1 at 'x0' is C3, at 'center' is C4)",
                self.reference,
            )
        if not FrameType(self.frame_type).accepts_start and self.reference == X0:
            raise _fail(
                owner,
                "reference",
                "an object id or 'center' for type C2 (C2 at 'x0' is degenerate)",
                self.reference,
            )

    def __iter__(self) -> Iterator[str]:
        return iter((self.frame_type, self.reference))


# --------------------------------------------------------------------------- subsets


def take_per_verb(demos: Iterable[Demonstration], n: int) -> list[Demonstration]:
    """The first ``n`` demonstrations of every verb, in their order.

    With the demonstrator's TA-9 this gives TA-n (Table I), and TA-2 is a
    subset of TA-3 and so on.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise _fail("take_per_verb", "n", "an integer >= 1", n, type_error=True)
    if n < 1:
        raise _fail("take_per_verb", "n", "an integer >= 1", n)
    counts: dict[str, int] = {}
    out = []
    for d in demos:
        c = counts.get(d.verb, 0)
        if c < n:
            out.append(d)
        counts[d.verb] = c + 1
    return out
