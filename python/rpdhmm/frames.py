"""Intrinsic coordinate systems C1-C4 (paper Sec. III-B), C5 and C6 for verbs
with two references (SPEC §11), and moving a model to
the world for generation (Sec. IV, eq. 9, 12-15).

A frame maps a world point ``p`` to ``p' = Rᵀ (p - o)``; velocities and
accelerations use ``R`` alone. ``R`` is orthogonal and its columns are the
intrinsic axes in world coordinates. With ``x_1`` the trajector's first
position (``x(0)`` of a demonstration, the current position ``x_traj`` when
generating), ``x_r`` a reference point and ``x_center`` the workspace centre:

====  ===========  ==========================================================
type  origin o     axes
====  ===========  ==========================================================
C1    x_r          camera axes; the first axis is inverted when the first
                   coordinate of ``x_1 - x_r`` is negative (strictly), so every
                   sample starts on the +x side: ``R = diag(-1, 1[, 1])`` or I
C2    x_r          first axis ``e1`` from x_r toward x_1. m = 2: the second
                   axis is ``e1`` turned by +90°, ``(-e1_y, e1_x)`` (det +1).
                   m = 3: the world vertical is the third coordinate z; the
                   second axis is z made orthogonal to e1, and the third is
                   ``e1 × e2`` (det +1)
C3    x_1          camera axes
C4    x_center     camera axes
C5    (x_a+x_b)/2  the midpoint of two references x_a, x_b ("between A and
                   B"); C1's axes there: camera axes, the first inverted when
                   the first coordinate of ``x_1 - o`` is negative. ``x_ref``
                   is the pair, (2, m)
C6    (x_a+x_b)/2  the same pair, axes along it: first axis along
                   ``x_b - x_a`` (the pair in lexicographic order of its
                   coordinates), second as C2's (2-D: turned by +90°; 3-D: z
                   made orthogonal, third ``e1 × e2``); turned by 180° (the
                   first and the last axis inverted) when the start lies on
                   the negative side of the last axis, so ``x_1`` is on its
                   positive side, ``R`` a rotation (det +1) and ``(a, b)`` and
                   ``(b, a)`` give the same frame. ``x_ref`` is the pair, (2, m)
====  ===========  ==========================================================

A reference object with an orientation (m = 3, :attr:`rpdhmm.Scene.orientations`)
gives C1 its *heading* ψ, the yaw of the object's x axis about the vertical
(:func:`object_heading`): C1's axes are then ``Rz(ψ)`` instead of the camera's
(z stays vertical), and the x flip applies in those axes, ``R = Rz(ψ)`` or
``Rz(ψ) diag(-1, 1, 1)`` (docs/frames.md). ``heading`` / ``headings`` of
:func:`make_frame`, :func:`candidate_frames` and :func:`candidate_features`
take ψ in radians, None or NaN for none; without one C1 is the table's, bit
for bit. C2 to C6 ignore a heading.

A C2 candidate with ``x_r = x_1`` (or, in 3-D, with ``x_1 - x_r`` vertical)
defines no frame, nor does one whose axis cannot be normalised in floating
point (``|x_1 - x_r|²`` overflows or underflows the double range: a distance
beyond about 1.3e154, or below about 1.5e-154 between points that differ):
:func:`make_frame` returns a :class:`Frame` with ``valid=False`` and the reason
in ``why`` instead of raising, so a learner can skip it; the transforms refuse
such a frame. Two points coincide when their distance is at most 1e-9 times
their larger coordinate magnitude.

On a feature vector ``ξ = [x, Δ¹x, Δ²x]`` the transform is ``(I_K ⊗ Rᵀ)`` after
subtracting ``o`` from the static block only; in general block k loses
``c_k o`` with ``c_k = Σ_τ wᵏ(τ)``, the sum of its window, so any windows work.

Generation (SPEC §6): :func:`generation_input` builds the frame from the
trajector's current position, moves the model to the world
(:func:`model_to_world`, eq. 12-14), pins the start (:func:`pin_start`,
eq. 15) and expands the states along their durations (eq. 9). Its result holds
the state means, covariances, precisions and the state of every feature frame,
ready for the trajectory generator (eq. 24).

A pose verb (SPEC §9, docs/orientation.md) adds its orientation to the
static vector, ``[x, v]`` with ``v`` the tangent coordinates of the
orientation relative to the frame: :func:`candidate_orientations`,
:func:`orientation_features`, :func:`pose_features` and
:func:`candidate_pose_features` build its features; in generation the frame
acts on ``x`` and ``v`` passes through.

The reference vocabulary lives here too: the reference-point candidates of
eq. 7 are the scene's objects other than the trajector plus the two reserved
names ``"x0"`` (the trajector's start) and ``"center"`` (the workspace centre);
:class:`FrameType` says which types stand at an estimated landmark and which
at a fixed candidate, and :func:`resolve_reference` turns a request's
reference into the one a verb of a given type generates with.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, Union

import numpy as np

from . import _core
from ._validation import _describe, as_array, fail
from .delta import DeltaWindows, as_windows

__all__ = [
    "ANCHORINGS",
    "CENTER",
    "FRAME_TYPES",
    "ORIENTATION_RELATIVE_TO",
    "RESERVED_REFERENCES",
    "START_FRAME_AXES",
    "START_PINS",
    "X0",
    "CandidateFeatures",
    "Frame",
    "FrameType",
    "GenerationInput",
    "candidate_features",
    "candidate_frames",
    "candidate_orientations",
    "candidate_pose_features",
    "candidate_validity",
    "features_to_intrinsic",
    "features_to_world",
    "generation_input",
    "heading_orientation",
    "make_frame",
    "model_to_world",
    "object_heading",
    "orientation_features",
    "pin_start",
    "pose_features",
    "reference_heading",
    "reference_name",
    "reference_pair",
    "resolve_reference",
    "same_reference",
    "to_intrinsic",
    "to_world",
    "with_start_frame",
]


class FrameType(str, Enum):
    """The paper's intrinsic coordinate system types; equal to their names."""

    C1 = "C1"  #: translated camera frame at the reference, x flipped toward the start
    C2 = "C2"  #: frame at the reference, x axis toward the trajector's start
    C3 = "C3"  #: translated camera frame at the trajector's start
    C4 = "C4"  #: translated camera frame at the workspace centre
    C5 = "C5"  #: translated camera frame between two references, x flipped (SPEC §11)
    C6 = "C6"  #: frame between two references, x axis along the pair (SPEC §11)

    def __str__(self) -> str:
        return self.value

    @property
    def needs_reference(self) -> bool:
        """Whether the frame stands at landmarks, references that are
        estimated (C1, C2: one; C5, C6: a pair), or at a fixed candidate (C3, C4)."""
        return self.reference_count > 0

    @property
    def reference_count(self) -> int:
        """How many references are estimated: 0 (C3, C4), 1 (C1, C2), 2 (C5, C6)."""
        return {FrameType.C1: 1, FrameType.C2: 1, FrameType.C5: 2, FrameType.C6: 2}.get(self, 0)

    @property
    def fixed_reference(self) -> str | None:
        """The candidate the frame always stands at: ``"x0"`` for C3 (the
        trajector's start), ``"center"`` for C4; None for C1 and C2."""
        return {FrameType.C3: X0, FrameType.C4: CENTER}.get(self)

    @property
    def accepts_start(self) -> bool:
        """Whether ``"x0"`` is a usable reference: not for C2, whose axis points
        from the reference toward the start (C1 at ``"x0"`` is C3), nor for C5
        and C6, whose references are two objects."""
        return self is not FrameType.C2 and self.reference_count < 2

    @property
    def default_reference(self) -> str:
        """The candidate that is not an object for a request naming no landmark:
        the fixed one for C3 and C4, ``"x0"`` for C1, ``"center"`` for C2. C5
        and C6 have none (their references are two objects of the scene):
        ValueError."""
        fixed = self.fixed_reference
        if fixed is not None:
            return fixed
        if self.reference_count == 2:
            raise ValueError(f"a {self.value} frame has no default reference: it needs two "
                             "objects")
        return X0 if self.accepts_start else CENTER


#: Type names accepted wherever a frame type is asked for.
FRAME_TYPES: tuple[str, ...] = tuple(t.value for t in FrameType)
_TYPES_WANTED = "one of " + ", ".join(repr(t) for t in FRAME_TYPES)
#: The reference candidate at the trajector's start position x(0) (eq. 7).
X0 = "x0"
#: The reference candidate at the workspace centre x_center (eq. 7).
CENTER = "center"
#: Names of the two reference-point candidates that are not objects (eq. 7).
RESERVED_REFERENCES: tuple[str, ...] = (X0, CENTER)
#: Where the translation goes in :func:`model_to_world` (SPEC §6.2).
ANCHORINGS: tuple[str, ...] = ("origin", "paper")
#: Which feature frames :func:`pin_start` holds at the start (eq. 15).
START_PINS: tuple[str, ...] = ("frame", "state", "none")

#: An intrinsic coordinate system: ``type``, ``R`` (m, m), ``origin`` (m,),
#: ``valid``, ``why`` and ``dim``. Made by :func:`make_frame`; picklable.
Frame = _core.Frame

Windows = Union[DeltaWindows, Sequence[Sequence[float]], None]
_NONE = np.empty(0)


def _frame_type(value: Any, function: str) -> FrameType:
    if isinstance(value, FrameType):
        return value
    if not isinstance(value, str):
        fail(function, "type", _TYPES_WANTED, _describe(value), TypeError)
    if value not in FRAME_TYPES:
        fail(function, "type", _TYPES_WANTED, repr(value))
    return FrameType(value)


def resolve_reference(type: str, scene: Any, trajector: str | None,
                      reference: str | None = None, *, fallback: bool = False,
                      verb: str | None = None, function: str = "resolve_reference",
                      ) -> tuple[str, np.ndarray | None]:
    """The reference a verb whose frame has ``type`` generates with (eq. 7, 10-11).

    Returns ``(name, x_ref)``: the candidate's name and, for C1 and C2, the
    landmark's position (what :func:`make_frame` takes as ``x_ref``). C3 and
    C4 stand at their :attr:`FrameType.fixed_reference` whatever is asked for
    (``x_ref`` None). ``reference`` is None, an object id of ``scene`` other
    than ``trajector``, ``"x0"`` (not for C2) or ``"center"``; a name that is
    none of these is refused for every type, the trajector's own id too (for
    C1 that position is ``"x0"``), and None is refused for C1 and C2 unless
    ``fallback``: then a request that names no landmark, or ``"x0"`` for C2,
    gets :attr:`FrameType.default_reference` (the paper's experiment asks so
    for a verb without a landmark whose model learned C1 or C2). ``scene``
    None resolves the name only (no position, no scene check). ``verb`` is
    named in the errors, which are the library's ``ValueError`` of
    ``function``.

    C5 and C6 take a pair of two different object ids of ``scene`` (a tuple or
    list), neither the trajector, and returns ``(pair, x_ref (2, m))``; a
    pair is refused for the other types.
    """
    kind = _frame_type(type, function)
    about = f"verb {verb!r} has type {kind.value}" if verb is not None else f"type {kind.value}"
    if kind.reference_count == 2 or not (reference is None or isinstance(reference, str)):
        return _resolve_pair(kind, scene, trajector, reference, about, function)
    if reference is not None and reference == trajector:
        hint = {FrameType.C1: "; for a C1 verb 'x0' is the trajector's own start position",
                FrameType.C2: "; a C2 frame needs a reference away from the trajector",
                }.get(kind, f"; {about} and needs no reference: leave it out")
        fail(function, "reference", "a landmark other than the trajector (another object or "
             f"'center'{hint})", f"{reference!r}, the trajector itself")
    if scene is not None:
        if trajector not in scene.objects:
            fail(function, "trajector", f"one of the scene's objects {list(scene.objects)}",
                 repr(trajector))
        if reference is not None and not (isinstance(reference, str) and (
                reference in RESERVED_REFERENCES or reference in scene.objects)):
            fail(function, "reference", f"one of the scene's objects {list(scene.objects)} "
                 f"or {CENTER!r}, {X0!r}", repr(reference))
    if kind.fixed_reference is not None:
        return kind.fixed_reference, None
    if fallback and (reference is None or (reference == X0 and not kind.accepts_start)):
        reference = kind.default_reference
    if reference is None:
        fail(function, "reference", f"a reference object id ({about} and refers to a "
             "landmark)", "None")
    if reference == X0 and not kind.accepts_start:
        fail(function, "reference", "an object other than the trajector",
             f"{reference!r} (a C2 frame needs a reference away from the trajector)")
    if scene is None:
        return reference, None
    if reference == CENTER:
        return reference, np.asarray(scene.center, dtype=float)
    point = scene.objects[trajector if reference == X0 else reference]
    return reference, np.asarray(point, dtype=float)


def reference_pair(reference: Any, function: str, argument: str = "reference"
                   ) -> tuple[str, str]:
    """A C5 or C6 reference: two distinct object ids, as a tuple (a list or
    tuple of two strings is accepted)."""
    want = "a pair of two different object ids (A, B), the references of a C5 or C6 verb"
    if isinstance(reference, str) or not isinstance(reference, (tuple, list)):
        fail(function, argument, want, _describe(reference),
             ValueError if isinstance(reference, str) else TypeError)
    if len(reference) != 2 or not all(isinstance(r, str) for r in reference):
        fail(function, argument, want, repr(reference))
    if reference[0] == reference[1]:
        fail(function, argument, want, f"{tuple(reference)!r}, the same object twice")
    return (reference[0], reference[1])


def reference_name(reference: Any) -> str:
    """A reference as it is printed: an object id, or a pair (C5, C6; a tuple,
    or a list as a model file holds it) as ``"A+B"``."""
    if isinstance(reference, (tuple, list)):
        return "+".join(str(r) for r in reference)
    return str(reference)


def same_reference(a: Any, b: Any) -> bool:
    """Whether two references name the same: equal ids, or pairs of the same two
    objects in either order (C5 and C6 do not depend on it)."""
    if isinstance(a, (tuple, list)) or isinstance(b, (tuple, list)):
        return (isinstance(a, (tuple, list)) and isinstance(b, (tuple, list))
                and len(a) == len(b) == 2 and set(a) == set(b))
    return a == b


def _resolve_pair(kind: FrameType, scene: Any, trajector: str | None, reference: Any,
                  about: str, function: str) -> tuple[Any, np.ndarray | None]:
    """:func:`resolve_reference` of a C5 or C6 verb (``reference`` a pair of
    object ids), or the refusal of a pair for any other type."""
    if kind.reference_count != 2:
        fail(function, "reference", f"one object id ({about}, one reference)",
             repr(reference))
    if reference is None:
        fail(function, "reference", f"a pair of object ids (A, B) ({about} and refers to two "
             "landmarks)", "None")
    pair = reference_pair(reference, function)
    if trajector in pair:
        fail(function, "reference", "two landmarks other than the trajector",
             f"{pair!r}, which names the trajector {trajector!r}")
    if scene is None:
        return pair, None
    if trajector not in scene.objects:
        fail(function, "trajector", f"one of the scene's objects {list(scene.objects)}",
             repr(trajector))
    for r in pair:
        if r not in scene.objects:
            fail(function, "reference", f"two of the scene's objects {list(scene.objects)}",
                 f"{pair!r} ({r!r} is not one)")
    return pair, np.array([scene.objects[r] for r in pair], dtype=float)


def _choice(value: Any, choices: tuple[str, ...], function: str, argument: str) -> str:
    want = "one of " + ", ".join(repr(c) for c in choices)
    if not isinstance(value, str):
        fail(function, argument, want, _describe(value), TypeError)
    if value not in choices:
        fail(function, argument, want, repr(value))
    return value


def _point(value: Any, function: str, argument: str, m: int | None = None) -> np.ndarray:
    p = as_array(value, function, argument, ndim=1)
    if m is None and p.shape[0] not in (2, 3):
        fail(function, argument, "a point with 2 or 3 coordinates", f"shape {p.shape}")
    if m is not None and p.shape[0] != m:
        fail(function, argument, f"a point with {m} coordinates", f"shape {p.shape}")
    return p


def _center(type_: FrameType, center, m: int, function: str) -> np.ndarray:
    if center is None:
        if type_ is FrameType.C4:
            fail(function, "center", "the workspace centre for C4", "None")
        return _NONE
    return _point(center, function, "center", m)


def _scene(type_: FrameType, x_first, x_ref, center, function: str, first: str = "x_first"):
    x1 = _point(x_first, function, first)
    m = x1.shape[0]
    if x_ref is None:
        if type_.needs_reference:
            what = ("the two reference points, shape (2, m)" if type_.reference_count == 2
                    else "a reference point")
            fail(function, "x_ref", f"{what} for {type_.value}", "None")
        ref = _NONE
    elif type_.reference_count == 2:
        ref = _pair(x_ref, m, function, "x_ref", type_)
    else:
        ref = _point(x_ref, function, "x_ref", m)
    return x1, ref, _center(type_, center, m, function)


def _pair(value: Any, m: int, function: str, argument: str, type_: FrameType) -> np.ndarray:
    """A C5 or C6 reference: the two points (2, m), flattened to x_a then x_b."""
    p = as_array(value, function, argument)
    if p.shape != (2, m):
        fail(function, argument, f"the two reference points of a {type_.value} frame, "
             f"shape (2, {m})",
             f"shape {p.shape}")
    return p.reshape(-1)


def _check_frame(frame: Any, function: str) -> None:
    if not isinstance(frame, Frame):
        fail(function, "frame", "a Frame (see make_frame)", _describe(frame), TypeError)


def _points(x: Any, frame: Frame, function: str, argument: str = "x") -> np.ndarray:
    arr = as_array(x, function, argument, ndim=(1, 2))
    if arr.shape[-1] != frame.dim:
        fail(function, argument, f"(T, {frame.dim}) positions or one point of {frame.dim}",
             f"shape {arr.shape}")
    return arr


def _positive(value: Any, function: str, argument: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        fail(function, argument, "a positive real number", _describe(value), TypeError)
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        fail(function, argument, "a finite number > 0", repr(value))
    return v


def _model(means: Any, covars: Any, m: int, w: DeltaWindows, function: str):
    mu = as_array(means, function, "means", ndim=2)
    D = w.count * m
    if mu.shape[1] != D or mu.shape[0] < 1:
        fail(function, "means", f"(N, {D}) state means (K = {w.count} windows x m = {m})",
             f"shape {mu.shape}")
    cv = as_array(covars, function, "covars", ndim=3)
    if cv.shape != (mu.shape[0], D, D):
        fail(function, "covars", f"shape {(mu.shape[0], D, D)} (one per state of 'means')",
             f"shape {cv.shape}")
    return mu, cv


def _durations(value: Any, n: int, function: str) -> np.ndarray:
    if isinstance(value, (str, bytes)):
        fail(function, "durations", "an array of integers", _describe(value), TypeError)
    d = np.asarray(value)
    if d.dtype == object or d.dtype.kind not in "iuf":
        fail(function, "durations", "an array of integers", _describe(d), TypeError)
    if d.ndim != 1 or d.shape[0] != n:
        fail(function, "durations", f"{n} state durations (one per state)", f"shape {d.shape}")
    if d.dtype.kind == "f" and not np.all(np.isfinite(d) & (d == np.round(d))):
        fail(function, "durations", "whole numbers of frames", str(d))
    d = d.astype(np.int64)
    if np.any(d < 1):
        s = int(np.argmax(d < 1))
        fail(function, "durations", "durations >= 1 (every state visited, eq. 9)",
             f"{d[s]} for state {s}")
    return d


#: below this horizontal length of an object's (unit) x axis its heading is
#: taken from its y axis
_VERTICAL_AXIS = 1e-9


def object_heading(orientation) -> float | np.ndarray:
    """The heading ψ (radians, in (-π, π]) of an object with orientation
    ``orientation``, a unit quaternion (qw, qx, qy, qz) or an (..., 4) array
    of them: the yaw of the object's x axis projected on the horizontal plane,
    ``atan2(x_y, x_x)``. An object whose x axis is vertical (horizontal length
    below 1e-9) takes the heading of its y axis turned back by 90°,
    ``atan2(-y_x, y_y)``. Only the yaw matters: objects on a table turn about
    the vertical, and the frame keeps the world's vertical (docs/frames.md)."""
    from .orientation import as_quaternions

    q = as_quaternions(orientation, "object_heading", "orientation")
    w, x, y, z = np.moveaxis(q, -1, 0)
    ax, ay = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z)  # the x axis' horizontal part
    bx, by = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z)  # the y axis'
    psi = np.where(np.hypot(ax, ay) > _VERTICAL_AXIS, np.arctan2(ay, ax), np.arctan2(-bx, by))
    return float(psi) if psi.ndim == 0 else psi


def heading_orientation(heading: Any) -> np.ndarray:
    """The unit quaternion ``(cos(ψ/2), 0, 0, sin(ψ/2))`` of an object turned by
    ``heading`` ψ (radians) about the vertical z, in 2-D in the image plane:
    :func:`object_heading` of it is ψ (wrapped to (-π, π]). ``heading``: a
    real number or an array of them (then (..., 4))."""
    psi = as_array(heading, "heading_orientation", "heading").reshape(np.shape(heading))
    half = 0.5 * psi
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), zero, zero, np.sin(half)], axis=-1)


def reference_heading(scene: Any, reference: Any) -> float | None:
    """The heading (radians, :func:`object_heading`) of object ``reference`` in
    ``scene`` (a :class:`rpdhmm.data.Scene`), None where the scene gives it no
    orientation, and for ``"x0"``, ``"center"`` and a pair of references."""
    if not isinstance(reference, str):
        return None
    q = scene.orientations.get(reference)
    return None if q is None else float(object_heading(q))


def _heading(value: Any, function: str) -> float:
    """``heading`` for the compiled module: NaN for None."""
    if value is None:
        return math.nan
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        fail(function, "heading", "a yaw angle in radians (a real number) or None",
             _describe(value), TypeError)
    return float(value)


def _headings(value: Any, n: int, function: str) -> np.ndarray:
    """``headings`` for the compiled module: empty for None, else (C,)."""
    if value is None:
        return _NONE
    h = as_array(value, function, "headings", ndim=1, finite=False)
    if h.shape[0] != n:
        fail(function, "headings", f"{n} headings (one per candidate, NaN for none)",
             f"shape {h.shape}")
    return h


def make_frame(type: str, x_first, x_ref=None, center=None, heading=None) -> Frame:
    """The intrinsic coordinate system of ``type`` (Sec. III-B).

    ``x_first`` is the trajector's first position (``x(0)`` in training,
    ``x_traj`` in generation); ``x_ref`` the reference point (needed by C1 and
    C2), for C5 and C6 the two reference points (2, m); ``center`` the workspace
    centre (needed by C4). m = 2 or 3. A
    degenerate C2 candidate (the reference at the start, vertically above it
    in 3-D, or an axis that cannot be normalised in floating point) gives
    ``valid=False`` and a reason in ``why``, and so does a C6 pair whose
    points coincide (or, in 3-D, lie on one vertical). ``heading``: the reference
    object's heading ψ (radians, :func:`object_heading`) for a 3-D C1 frame,
    whose axes become ``Rz(ψ)`` (x flipped in them toward the start); None
    (or NaN) for none; ignored by C2, C3 and C4.
    """
    t = _frame_type(type, "make_frame")
    x1, ref, c = _scene(t, x_first, x_ref, center, "make_frame")
    return _core.make_frame(t.value, x1, ref, c, _heading(heading, "make_frame"))


def candidate_frames(type: str, x_first, candidates, center=None, headings=None) -> list[Frame]:
    """One frame per row of ``candidates`` (C, m), the reference points O_R of
    eq. 7, or for C5 and C6 per pair of ``candidates`` (C, 2, m); degenerate ones
    have ``valid=False``. ``headings``: None, or (C,)
    the heading of each candidate (NaN where it has none), as for
    :func:`make_frame`."""
    t = _frame_type(type, "candidate_frames")
    x1 = _point(x_first, "candidate_frames", "x_first")
    cands = _candidates(candidates, x1.shape[0], "candidate_frames", t)
    c = _center(t, center, x1.shape[0], "candidate_frames")
    h = _headings(headings, cands.shape[0], "candidate_frames")
    return _core.candidate_frames(t.value, x1, cands, c, h)


def _candidates(value: Any, m: int, function: str, type_: FrameType | None = None
                ) -> np.ndarray:
    """Candidate references: (C, m) points, or (C, 2, m) pairs for C5 and C6
    (returned as (C, 2m), x_a then x_b)."""
    if type_ is not None and type_.reference_count == 2:
        cands = as_array(value, function, "candidates")
        if cands.ndim != 3 or cands.shape[1:] != (2, m) or cands.shape[0] < 1:
            fail(function, "candidates", f"a (C, 2, {m}) array of reference pairs with C >= 1 "
                 f"({type_.value})", f"shape {cands.shape}")
        return cands.reshape(cands.shape[0], 2 * m)
    cands = as_array(value, function, "candidates", ndim=2)
    if cands.shape[1] != m or cands.shape[0] < 1:
        fail(function, "candidates", f"a (C, {m}) array of reference points with C >= 1",
             f"shape {cands.shape}")
    return cands


def candidate_validity(type: str, x_first, candidates, center=None):
    """Which candidate references define a frame: ``(valid, why)`` with
    ``valid`` a (C,) bool array and ``why`` the reasons ('' where valid)."""
    frames = candidate_frames(type, x_first, candidates, center)
    return np.array([f.valid for f in frames], dtype=bool), [f.why for f in frames]


def to_intrinsic(x, frame: Frame) -> np.ndarray:
    """World positions (T, m) or one point (m,) in ``frame``: ``Rᵀ (p - o)``."""
    _check_frame(frame, "to_intrinsic")
    arr = _points(x, frame, "to_intrinsic")
    out = _core.to_intrinsic(frame, np.atleast_2d(arr))
    return out.reshape(arr.shape)


def to_world(x, frame: Frame) -> np.ndarray:
    """Intrinsic positions (T, m) or one point (m,) back to the world: ``R p' + o``."""
    _check_frame(frame, "to_world")
    arr = _points(x, frame, "to_world")
    out = _core.to_world(frame, np.atleast_2d(arr))
    return out.reshape(arr.shape)


def _features(xi: Any, m: int, w: DeltaWindows, function: str, argument: str = "features"):
    arr = as_array(xi, function, argument, ndim=2)
    if arr.shape[1] != w.count * m or arr.shape[0] < 1:
        fail(function, argument,
             f"(F, {w.count * m}) features (K = {w.count} windows x m = {m}), F >= 1",
             f"shape {arr.shape}")
    return arr


def features_to_intrinsic(features, frame: Frame, windows: Windows = None) -> np.ndarray:
    """World features (F, K·m) in ``frame``: block k becomes ``Rᵀ(ξᵏ - c_k o)``,
    which equals the features of the intrinsic trajectory."""
    _check_frame(frame, "features_to_intrinsic")
    w = as_windows(windows)
    xi = _features(features, frame.dim, w, "features_to_intrinsic")
    return _core.features_to_intrinsic(frame, xi, w)


def features_to_world(features, frame: Frame, windows: Windows = None) -> np.ndarray:
    """Intrinsic features (F, K·m) back to the world: ``R ξ'ᵏ + c_k o``."""
    _check_frame(frame, "features_to_world")
    w = as_windows(windows)
    xi = _features(features, frame.dim, w, "features_to_world")
    return _core.features_to_world(frame, xi, w)


@dataclass(frozen=True)
class CandidateFeatures:
    """Intrinsic features of one trajectory in every candidate frame."""

    #: (C, F, K·m); zero for an invalid candidate
    features: np.ndarray
    #: (C,) bool: whether candidate c defines a frame
    valid: np.ndarray
    #: reason per candidate, '' where valid
    why: list


def candidate_features(
    features, type: str, x_first, candidates, center=None, windows: Windows = None,
    headings=None,
) -> CandidateFeatures:
    """Intrinsic features of a trajectory for every candidate reference.

    ``features`` are the world features (F, K·m) of the trajectory, computed
    once (:func:`rpdhmm.features`); ``candidates`` (C, m) the reference points
    (eq. 7), (C, 2, m) the pairs for C5 and C6; ``x_first`` the trajector's first
    position; ``headings`` None or the candidates' headings (C,) as for
    :func:`candidate_frames`. For C3 and C4 the references do not enter and
    every block is the same. Runs without the GIL.
    """
    t = _frame_type(type, "candidate_features")
    w = as_windows(windows)
    x1 = _point(x_first, "candidate_features", "x_first")
    m = x1.shape[0]
    xi = _features(features, m, w, "candidate_features")
    cands = _candidates(candidates, m, "candidate_features", t)
    c = _center(t, center, m, "candidate_features")
    h = _headings(headings, cands.shape[0], "candidate_features")
    out, valid, why = _core.candidate_features(t.value, xi, x1, cands, c, w, h)
    return CandidateFeatures(out, valid, list(why))


#: What a pose verb's orientation is taken relative to (docs/orientation.md):
#: the frame's axes, or the frame's axes and the trajector's start orientation
#: (the turn since the start).
ORIENTATION_RELATIVE_TO = ("frame", "start")

#: The axes a verb's start frame (the per-state positions relative to the
#: trajector's start) is learned in: the verb's frame's, or the camera's (the
#: world's; ``rpdhmm.learner.LearnerConfig.start_frame_axes``).
START_FRAME_AXES = ("frame", "camera")


def _relative_to(value: Any, function: str, argument: str = "relative_to") -> str:
    if not isinstance(value, str) or value not in ORIENTATION_RELATIVE_TO:
        fail(function, argument, f"one of {list(ORIENTATION_RELATIVE_TO)}", repr(value))
    return value


def candidate_orientations(orientation, type: str, x_first, candidates, center=None,
                           relative_to: str = "frame", headings=None
                           ) -> tuple[list[np.ndarray | None], np.ndarray]:
    """A trajectory's orientations (T, 4) relative to the frame of every
    candidate reference (:func:`rpdhmm.orientation.orientation_to_frame`):
    ``([q_rel (T, 4) or None for an invalid candidate], valid (C,))``. For C3
    and C4 every frame has the world's axes and ``q_rel = q``; a C1 frame at a
    candidate with a heading (``headings`` as for :func:`candidate_frames`)
    has the object's, so ``q_rel`` is relative to the object's heading. With
    ``relative_to="start"`` each is the turn since the trajectory's first
    orientation, in the frame's axes (``q_rel[0]`` is the identity)."""
    from .orientation import as_quaternions, orientation_to_frame

    fn = "candidate_orientations"
    q = as_quaternions(orientation, fn, "orientation")
    if q.ndim != 2:
        fail(fn, "orientation", "a (T, 4) array of unit quaternions", f"shape {q.shape}")
    start = q[0] if _relative_to(relative_to, fn) == "start" and len(q) else None
    frames = candidate_frames(type, x_first, candidates, center, headings)
    if frames and frames[0].dim != 3:
        fail(fn, "x_first", "a 3-D position (orientations need m = 3)",
             f"{frames[0].dim} coordinates")
    rel = [orientation_to_frame(q, f, start) if f.valid else None for f in frames]
    return rel, np.array([f.valid for f in frames], dtype=bool)


def orientation_features(relative, tangent_point, windows: Windows = None) -> np.ndarray:
    """Delta features (F, K·3) of orientations relative to a frame (T, 4), in
    the tangent space about ``tangent_point``: ``v = Log(μ⁻¹ q_rel)`` (each
    ``q_rel`` in μ's hemisphere) and the same windows as the positions."""
    from .orientation import as_quaternions, to_tangent

    fn = "orientation_features"
    w = as_windows(windows)
    mu = as_quaternions(tangent_point, fn, "tangent_point")
    if mu.shape != (4,):
        fail(fn, "tangent_point", "one unit quaternion (4,)", f"shape {mu.shape}")
    return w.features(to_tangent(as_quaternions(relative, fn, "relative"), mu))


def pose_features(position_features, orientation_features, windows: Windows = None
                  ) -> np.ndarray:
    """A pose verb's features (F, K·6): block k is ``[Δᵏx, Δᵏv]``, the
    position's (F, K·3) beside the orientation's tangent features (F, K·3)."""
    w = as_windows(windows)
    x = _features(position_features, 3, w, "pose_features", "position_features")
    v = _features(orientation_features, 3, w, "pose_features", "orientation_features")
    if v.shape[0] != x.shape[0]:
        fail("pose_features", "orientation_features", f"{x.shape[0]} feature frames (as the "
             "positions')", f"{v.shape[0]}")
    F, K = x.shape[0], w.count
    return np.concatenate([x.reshape(F, K, 3), v.reshape(F, K, 3)], axis=2).reshape(F, K * 6)


def candidate_pose_features(features, orientation, type: str, x_first, candidates,
                            tangent_point, center=None, windows: Windows = None,
                            relative_to: str = "frame", headings=None) -> CandidateFeatures:
    """:func:`candidate_features` of a pose trajectory: in every candidate
    frame the position features beside the orientation's tangent features
    about ``tangent_point`` (:func:`pose_features`), (C, F, K·6); the
    orientation relative to the frame, or to the frame and the start
    (``relative_to``, :func:`candidate_orientations`)."""
    w = as_windows(windows)
    cf = candidate_features(features, type, x_first, candidates, center, w, headings)
    rel, _ = candidate_orientations(orientation, type, x_first, candidates, center,
                                    relative_to, headings)
    C, F = cf.features.shape[:2]
    out = np.zeros((C, F, w.count * 6))
    for c in range(C):
        if cf.valid[c]:
            out[c] = pose_features(cf.features[c], orientation_features(rel[c], tangent_point, w),
                                   w)
    return CandidateFeatures(out, cf.valid, cf.why)


def model_to_world(
    means,
    covars,
    frame: Frame,
    anchoring: str = "origin",
    x_traj=None,
    windows: Windows = None,
):
    """Move HMM state parameters trained in ``frame`` to the world (eq. 12-14).

    ``means`` (N, K·m) and ``covars`` (N, K·m, K·m) are the intrinsic state
    means and full covariances. Delta means become ``R μᵏ`` (eq. 13) and each
    covariance ``(I_K ⊗ R) Σ (I_K ⊗ R)ᵀ`` (eq. 14, cross-covariances between
    delta orders included). Position means:

    - ``anchoring="origin"`` (default): ``R μ⁰(s) + o`` with the frame's
      origin o (x_r for C1/C2, x_traj for C3, x_center for C4);
    - ``anchoring="paper"``: the paper's eq. 12, ``R (μ⁰(s) - μ⁰(1)) + x_traj``
      (needs ``x_traj``), which places state 1 on the trajector.

    Returns ``(means, covars)`` in world coordinates.
    """
    _check_frame(frame, "model_to_world")
    a = _choice(anchoring, ANCHORINGS, "model_to_world", "anchoring")
    w = as_windows(windows)
    mu, cv = _model(means, covars, frame.dim, w, "model_to_world")
    if x_traj is None:
        if a == "paper":
            fail("model_to_world", "x_traj", "the trajector's position for anchoring='paper'",
                 "None")
        xt = _NONE
    else:
        xt = _point(x_traj, "model_to_world", "x_traj", frame.dim)
    return _core.model_to_world(frame, mu, cv, w, a, xt)


@dataclass(frozen=True)
class GenerationInput:
    """The generator's state-indexed input (eq. 9, 24).

    Feature frame i (of F = Σ d_s) is drawn from state ``state_index[i]``; the
    generated trajectory has ``num_positions`` = F + 2L' positions. With
    ``pin="frame"`` the pinned start is an extra last state (index N) used by
    feature frame 0 only.
    """

    #: (N', K·m) state means in world coordinates
    means: np.ndarray
    #: (N', K·m, K·m) state covariances
    covars: np.ndarray
    #: (N', K·m, K·m) their inverses
    precisions: np.ndarray
    #: (F,) int64: the state of every feature frame
    state_index: np.ndarray
    #: T = F + 2L'
    num_positions: int
    #: the frame the model was moved from (None when built from world parameters)
    frame: Frame | None = None

    @property
    def num_feature_frames(self) -> int:
        return int(self.state_index.shape[0])

    def frame_means(self) -> np.ndarray:
        """(F, K·m): the mean of every feature frame."""
        return self.means[self.state_index]

    def frame_precisions(self) -> np.ndarray:
        """(F, K·m, K·m): the precision of every feature frame."""
        return self.precisions[self.state_index]

    def frame_covars(self) -> np.ndarray:
        """(F, K·m, K·m): the covariance of every feature frame."""
        return self.covars[self.state_index]


def _generation(d: dict, frame: Frame | None) -> GenerationInput:
    return GenerationInput(d["means"], d["covars"], d["precisions"], d["state_index"],
                           int(d["num_positions"]), frame)


def pin_start(
    means,
    covars,
    durations,
    x_traj,
    pin: str = "frame",
    eps: float = 1e-4,
    windows: Windows = None,
) -> GenerationInput:
    """Expand world state parameters along their durations (eq. 9) and pin the
    start (eq. 15).

    The pinned parameters keep state 1's delta blocks and set the position mean
    to ``x_traj``, the position covariance to ``eps·I`` (squared world units)
    and the position/delta cross-covariances to 0, so the precision stays
    positive definite. ``pin="frame"`` (default) pins feature frame 0 only,
    through an extra state N, and the rest of state 1 keeps its learned
    parameters; ``pin="state"`` is the paper's: every frame of state 1;
    ``pin="none"`` applies no constraint.
    """
    p = _choice(pin, START_PINS, "pin_start", "pin")
    w = as_windows(windows)
    xt = _point(x_traj, "pin_start", "x_traj")
    mu, cv = _model(means, covars, xt.shape[0], w, "pin_start")
    d = _durations(durations, mu.shape[0], "pin_start")
    e = _positive(eps, "pin_start", "eps") if p != "none" else 1.0
    return _generation(_core.pin_start(mu, cv, d, xt, w, p, e), None)


def with_start_frame(means, covars, start_means, start_covars, x_start) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Each state's Gaussian times its position Gaussian relative to the start.

    ``means`` (N, K·m) and ``covars`` (N, K·m, K·m) are the model in the
    intrinsic frame; ``start_means`` (N, m) and ``start_covars`` (N, m, m) the
    positions of every state relative to the trajector's first position in
    that frame (learned from the training demonstrations); ``x_start`` (m,) the
    trajector's current position in the frame. State i becomes the product
    ``N(μ_i, Σ_i) · N_pos(x_start + μ'_i, Σ'_i)``: precisions add on the position
    block, ``Λ = Σ_i⁻¹ + Pᵀ Σ'_i⁻¹ P``, ``μ = Λ⁻¹ (Σ_i⁻¹ μ_i + Pᵀ Σ'_i⁻¹ (x_start + μ'_i))``.
    Where the demonstrations agree relative to the landmark (the end of
    place-on) the first factor decides; where they agree relative to their
    start (the lift-off), the second, as a task-parameterised GMM weighs its
    frames. Returns the new ``(means, covars)``.
    """
    fn = "with_start_frame"
    mu = as_array(means, fn, "means", ndim=2)
    cv = as_array(covars, fn, "covars", ndim=3)
    x = as_array(x_start, fn, "x_start", ndim=1)
    sm = as_array(start_means, fn, "start_means", ndim=2)
    sc = as_array(start_covars, fn, "start_covars", ndim=3)
    return _core.with_start_frame(mu, cv, sm, sc, x)


def generation_input(
    means,
    covars,
    durations,
    type: str,
    x_traj,
    x_ref=None,
    center=None,
    anchoring: str = "origin",
    pin: str = "frame",
    eps: float = 1e-4,
    windows: Windows = None,
    start_frame: tuple[Any, Any] | None = None,
    orientation=None,
    tangent_point=None,
    orientation_relative_to: str = "frame",
    heading=None,
) -> GenerationInput:
    """The generator's input for a model trained in intrinsic coordinates.

    ``means`` (N, K·m), ``covars`` (N, K·m, K·m) and ``durations`` (N,) are the
    model (state durations of eq. 9, each >= 1); the scene gives the trajector's
    current position ``x_traj``, the reference ``x_ref`` (C1, C2) and the
    workspace centre ``center`` (C4). Builds ``make_frame(type, x_traj, x_ref,
    center)``; with ``start_frame`` ``(start_means, start_covars)`` multiplies
    every state by its position relative to the start (:func:`with_start_frame`,
    at ``x_traj`` in that frame); moves the model to the world
    (:func:`model_to_world`, eq. 12-14) and pins the start (:func:`pin_start`,
    eq. 15). A degenerate frame raises ``ValueError``.

    A pose verb (SPEC §9) gives the trajector's current ``orientation`` (a unit
    quaternion) and the verb's ``tangent_point`` μ: its model's static vector
    is [x, v] (means (N, K·6)), the frame acts on x and passes v through, and
    the start pins x_traj and ``v = Log(μ⁻¹ q_rel)`` of the orientation
    relative to the frame (``orientation_relative_to="frame"``), or of the
    identity for a verb whose orientation is the turn since the start
    (``"start"``).

    ``heading``: the reference object's heading for a 3-D C1 verb learned
    with object orientations (:func:`make_frame`); None for none.
    """
    fn = "generation_input"
    t = _frame_type(type, fn)
    a = _choice(anchoring, ANCHORINGS, fn, "anchoring")
    p = _choice(pin, START_PINS, fn, "pin")
    w = as_windows(windows)
    xt, ref, c = _scene(t, x_traj, x_ref, center, fn, "x_traj")
    psi = _heading(heading, fn)
    if (orientation is None) != (tangent_point is None):
        fail(fn, "orientation" if orientation is None else "tangent_point",
             "both 'orientation' and 'tangent_point' for a pose verb, or neither", "only one")
    if orientation is not None:
        from .orientation import as_quaternions, orientation_to_frame, to_tangent

        q = as_quaternions(orientation, fn, "orientation")
        mu_t = as_quaternions(tangent_point, fn, "tangent_point")
        for name, value in (("orientation", q), ("tangent_point", mu_t)):
            if value.shape != (4,):
                fail(fn, name, "one unit quaternion (4,)", f"shape {value.shape}")
        if xt.shape[0] != 3:
            fail(fn, "x_traj", "a 3-D position for a pose verb", f"{xt.shape[0]} coordinates")
        frame = _core.make_frame(t.value, xt, ref, c, psi)
        # a degenerate frame has no relative orientation: the call below says why
        start = q if _relative_to(orientation_relative_to, fn,
                                  "orientation_relative_to") == "start" else None
        v = (to_tangent(orientation_to_frame(q, frame, start), mu_t) if frame.valid
             else np.zeros(3))
        xt = np.concatenate([xt, v])
    mu, cv = _model(means, covars, xt.shape[0], w, fn)
    d = _durations(durations, mu.shape[0], "generation_input")
    e = _positive(eps, "generation_input", "eps") if p != "none" else 1.0
    sm = sc = None
    if start_frame is not None:
        sm = as_array(start_frame[0], "generation_input", "start_means", ndim=2)
        sc = as_array(start_frame[1], "generation_input", "start_covars", ndim=3)
    # One call: the frame, the start-frame product, the move to the world and the pin.
    out = _core.generation_input(t.value, xt, ref, c, mu, cv, d, w, a, p, e, sm, sc, psi)
    return _generation(out, out["frame"])
