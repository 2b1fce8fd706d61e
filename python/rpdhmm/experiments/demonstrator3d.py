"""A seeded 3-D demonstrator: a person moving objects on a table (SPEC §9).

The 3-D counterpart of :mod:`rpdhmm.experiments.demonstrator`: the same
seven verbs of Table I with the same natural frames (Table II), and an eighth,
``pour``, whose orientation matters.  Every demonstration carries the
trajector's position and its orientation (unit quaternions, scalar first) at
every frame.  :func:`make_experiment3d` builds TA-2 .. TA-9 and RA-5 with the
true frame and reference of every demonstration kept apart, as
:func:`rpdhmm.experiments.demonstrator.make_experiment` does for the image.

The world
---------
Millimetres, 30 frames/s.  The table top is the rectangle :data:`TABLE`
(1200 x 800 mm) at z = 0, z up; the person sits at its near edge (y < 0),
facing +y.  The objects are about :data:`OBJECT_HEIGHT` (100 mm) tall and
:data:`OBJECT_RADIUS` (40 mm) in radius; a position is the object's centre,
so an object resting on the table is at z = :data:`REST_Z` (50 mm).  The
workspace centre ``x_center`` is the middle of the table top.

Which frame carries which invariant, in 3-D
-------------------------------------------
In 3-D the frame C2 keeps the vertical (its second axis is the world
vertical made orthogonal to the line from the reference to the start,
SPEC §4), so lifting and lowering no longer tell C1 from C2 as they do in
the image, where C2 turns the vertical over for a start on the left.  What
tells them apart is the horizontal axis across that line: C1 mirrors world x
only and keeps the world's depth axis y for a start on either side of the
landmark; C2 turns it with the start's direction (its third axis, ``e1 x z``,
points to -y for a start on the +x side and to +y for one on the -x side).
So a C1 verb's invariant is tied to the world (the person's body, the
table's edges) across the direction of motion, and a C2 verb's to the line
between the objects, whatever its direction:

``place-on`` (C1)
    Lift, carry, and set down on top of the landmark, ``landmark + (0, 0,
    ON_TOP_OFFSET)``: the lifted object is drawn toward the body while it is
    carried (``ARC_BULGE``, -y: one carries a load close), and the hand
    comes in for the last part from the person's side and from above
    (``PLACE_APPROACH``: 90 mm toward the person, 75 mm up).  The start is
    200-450 mm to the left or right of the landmark and up to 60 mm nearer
    or farther.  The end alone is the same in C1 and C2; the carry's bulge
    and the approach are fixed in the world and flip sides in C2.
``jump-over`` (C1)
    Rises, passes ``JUMP_APEX`` above the landmark's centre and lands on the
    table ``JUMP_LANDING`` beyond it along world x, level with it in depth,
    whatever the start's depth (up to 100 mm off: in C2 the landing would
    swing with the start's direction); its arcs are drawn toward the body
    as place-on's.
``move-closer`` (C2)
    Slides over the table toward the landmark along the line that joins them
    (from any direction within 60° of the table's long axis) and stops
    ``CLOSER_DISTANCE`` from it.
``move-away`` (C2)
    Slides away along that line; the end distance varies widely (120-350
    mm added), as the paper notes for its subject.
``raise`` (C3)
    Lifts by ``RAISE_HEIGHT`` with a small drift.
``put-down`` (C3)
    The object starts held about ``PUT_DOWN_HEIGHT`` above its resting place
    (140-160 mm: the height one carries at varies) and is lowered onto the
    table (z = ``REST_Z``).
``rotate`` (C3)
    The object is lifted ``ROTATE_LIFT``, turned ``ROTATE_ANGLE`` (90°, a
    quarter turn counter-clockwise seen from above) about the vertical and
    set down where it was: its orientation turns while its centre stays
    within ``ROTATE_RADIUS`` of the start.
``pour`` (C2)
    A jug stands with its spout (its x axis) turned toward a container
    (about 10° off), 200-400 mm from it in any direction within 60° of the
    table's long axis.  It is carried to above the container,
    ``POUR_OFFSET`` (60 mm toward the side it came from, 150 mm above the
    container's centre), tilted ``POUR_TILT`` (90°) about the horizontal
    axis across the line from the container to its start, so that its
    spout turns down into the container, held for about half a second
    while it pours, then tilted back upright and held there (it is not put
    back).  The pouring position, the tilt axis and the jug's heading are
    fixed relative to the line between jug and container: C2, for the
    position and for the orientation.

Orientations: an object rests roughly square with the table's edges (its
yaw about 10° off, tilt about 1°; pour's jug faces the container); while it
is carried it sways by a few degrees and comes to rest upright, its yaw
changed by a degree or two.  Only ``rotate`` and ``pour`` turn it on purpose; the
other verbs keep the world orientation an object had, so their orientation
is not fixed relative to C2's axes (move-closer's and move-away's object is
slid, not turned).

Human variability and noise as in the 2-D demonstrator: minimum-jerk speed
with its peak a little early or late, a few still frames at each end, 1 to
3 s per motion (pour, with its tilt: 3 to 5.3 s), end points and heights spread by a few
millimetres; the tracker adds AR(1) noise (correlation 0.85) of ``noise_mm``
(default 2 mm) to the positions and a rotation of ``noise_deg`` (default
0.5°) per axis to the orientations.

Scenes: 2 to 4 objects (3.1 on average in TA-9, as the 2-D one), each whole
on the table, their footprints 30 mm apart at least; distractors are placed
near the middle of the path, on the far side of the trajector from the
landmark, and anywhere, never under the path.  No motion passes through an
object.

Determinism: every result is a function of the seed; randomness comes from
``numpy.random.Generator`` objects only.

``python -m rpdhmm.experiments demonstrator3d`` learns TA-9 with its
orientations and prints Table II, the references found, and D and the
orientation error on RA-5 (:func:`run_demonstrator3d`; ``--positions``: from
the positions alone). ``rpdhmm demo --3d`` writes the whole report.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from .._validation import fail
from ..data import Demonstration, Scene
from ..frames import FrameType, same_reference
from ..orientation import exp_map, multiply
from .demonstrator import (
    _MAX_FRAMES,
    _MIN_FRAMES,
    NATURAL_FRAME,
    VERBS,
    Demonstrator,
    Experiment,
    _bezier,
    _distractors,
    _draw_sets,
    _min_jerk,
    _rot,
    _timed,
    _tracking_noise,
)

__all__ = [
    "ARC_BULGE",
    "CLOSER_DISTANCE",
    "JUMP_APEX",
    "JUMP_LANDING",
    "LANDMARK_VERBS3D",
    "NATURAL_FRAME3D",
    "OBJECT_HEIGHT",
    "OBJECT_RADIUS",
    "ON_TOP_OFFSET",
    "PLACE_APPROACH",
    "POUR_OFFSET",
    "POUR_TILT",
    "PUT_DOWN_HEIGHT",
    "RAISE_HEIGHT",
    "REST_Z",
    "ROTATE_ANGLE",
    "ROTATE_LIFT",
    "ROTATE_RADIUS",
    "TABLE",
    "TABLE_CENTER",
    "VERBS3D",
    "Demonstrator3D",
    "Experiment3D",
    "Results3D",
    "format_results3d",
    "make_experiment3d",
    "run_demonstrator3d",
]

#: The seven verbs of Table I and ``pour``.
VERBS3D = (*VERBS, "pour")
#: The frame each verb carries its invariant in: Table II, and C2 for pour.
NATURAL_FRAME3D: Mapping[str, str] = MappingProxyType({**NATURAL_FRAME, "pour": "C2"})
#: Verbs that refer to a landmark (frames C1 and C2).
LANDMARK_VERBS3D = frozenset(
    v for v in VERBS3D if FrameType(NATURAL_FRAME3D[v]).needs_reference
)

#: The table top, ((x_min, x_max), (y_min, y_max)) in mm, at z = 0; the person sits at y < 0.
TABLE = ((0.0, 1200.0), (0.0, 800.0))
#: The workspace centre x_center: the middle of the table top, mm.
TABLE_CENTER = (600.0, 400.0, 0.0)
#: Height and footprint radius of every object, mm.
OBJECT_HEIGHT = 100.0
OBJECT_RADIUS = 40.0
#: The centre of an object resting on the table is this high, mm.
REST_Z = OBJECT_HEIGHT / 2
#: place-on ends this far above the landmark's centre (resting on its top), mm.
ON_TOP_OFFSET = OBJECT_HEIGHT
#: place-on's last part comes from this point relative to the end: toward the person, up; mm.
PLACE_APPROACH = (90.0, 75.0)
#: The carries of place-on and jump-over bulge this far out across the table (+y), mm.
ARC_BULGE = 60.0
#: jump-over passes this far above the landmark's centre, mm.
JUMP_APEX = 180.0
#: jump-over lands this far beyond the landmark along world x, mm.
JUMP_LANDING = 200.0
#: move-closer stops at this distance from the landmark, mm.
CLOSER_DISTANCE = 150.0
#: raise lifts by this height, mm.
RAISE_HEIGHT = 150.0
#: put-down lowers by about this height onto the table, mm.
PUT_DOWN_HEIGHT = 150.0
#: rotate: lift, quarter turn about the vertical (degrees), and the radius its centre stays in.
ROTATE_LIFT = 20.0
ROTATE_ANGLE = 90.0
ROTATE_RADIUS = 30.0
#: pour: the cup's pouring position relative to the container (toward its start, up), mm.
POUR_OFFSET = (60.0, 150.0)
#: pour: the tilt toward the container, degrees.
POUR_TILT = 90.0

_SECONDS_PER_MM = 0.0018  # a motion takes 0.85 s plus this per mm of path
_MARGIN = OBJECT_RADIUS + 20.0  # an object's centre keeps this far from the table's edges
_OBJECT_GAP = 2 * OBJECT_RADIUS + 30.0  # between object centres
_PATH_GAP = 2 * OBJECT_RADIUS + 20.0  # from a distractor's centre to the path, horizontally
_CLEARANCE = 2.0  # a carried object may touch the landmark's top by this much (mm)
_TOP_Z = 600.0  # no motion goes higher (mm)
_ATTEMPTS = 200
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class Experiment3D(Experiment):
    """TA-9 and RA-5 of the 3-D demonstrator (:func:`make_experiment3d`).

    As :class:`rpdhmm.experiments.demonstrator.Experiment`, with the eight
    verbs of :data:`VERBS3D`; positions in mm, orientations per frame.
    """

    verbs: ClassVar[tuple[str, ...]] = VERBS3D
    natural_frame: ClassVar[Mapping[str, str]] = NATURAL_FRAME3D

    def positions(self) -> Experiment3D:
        """The same experiment without the orientations: every verb is then
        learned from its positions alone (a position verb; with them, a pose
        verb, docs/orientation.md)."""
        def strip(demos):
            return tuple(dataclasses.replace(d, orientation=None) for d in demos)

        return Experiment3D(self.seed, strip(self.ta9), strip(self.test), self.requests,
                            self.truth)


# --------------------------------------------------------------------------- geometry


def _horizontal(v: np.ndarray) -> np.ndarray:
    return np.array([v[0], v[1], 0.0])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _on_table(p: np.ndarray, margin: float = _MARGIN) -> bool:
    (x0, x1), (y0, y1) = TABLE
    return bool(x0 + margin <= p[0] <= x1 - margin and y0 + margin <= p[1] <= y1 - margin)


def _inside(points: np.ndarray) -> bool:
    """Every point over the table (the object's centre over it) and between it and _TOP_Z."""
    (x0, x1), (y0, y1) = TABLE
    r = OBJECT_RADIUS
    return bool(
        np.all(points[:, 0] >= x0 + r) and np.all(points[:, 0] <= x1 - r)
        and np.all(points[:, 1] >= y0 + r) and np.all(points[:, 1] <= y1 - r)
        and np.all(points[:, 2] >= REST_Z - 10.0) and np.all(points[:, 2] <= _TOP_Z)
    )


def _clears(path: np.ndarray, lm: np.ndarray) -> bool:
    """Whether the carried object stays out of the landmark: wherever their footprints
    overlap, the carried one is above the landmark's top."""
    near = np.linalg.norm(path[:, :2] - lm[:2], axis=1) < 2 * OBJECT_RADIUS
    return bool(np.all(path[near, 2] >= lm[2] + OBJECT_HEIGHT - _CLEARANCE))


def _smoothstep(u: np.ndarray) -> np.ndarray:
    return _min_jerk(np.clip(u, 0.0, 1.0))


def _continuous(q: np.ndarray) -> np.ndarray:
    """Quaternions with the sign of each chosen next to the previous one (q and -q are one
    rotation), so the sequence has no jumps of the double cover."""
    q = np.array(q)
    for t in range(1, len(q)):
        if np.dot(q[t], q[t - 1]) < 0.0:
            q[t] = -q[t]
    return q


def _yaw(angle: float) -> np.ndarray:
    return exp_map(np.array([0.0, 0.0, angle]))


# --------------------------------------------------------------------------- the person


class _NoRoom(Exception):
    """A drawn motion would leave the table or hit the landmark."""


class Demonstrator3D(Demonstrator):
    """A simulated person moving objects on a table, in 3-D (module docstring).

    Parameters
    ----------
    seed:
        Anything ``numpy.random.default_rng`` accepts; calls advance the
        generator, so the n-th call of a method is a function of the seed.
    noise_mm:
        Standard deviation of the tracker's position noise, mm (>= 0; AR(1),
        correlation 0.85 from frame to frame).
    noise_deg:
        Standard deviation of its orientation noise per axis, degrees (>= 0;
        AR(1) as the positions).
    """

    # the verbs, their frames, the name in messages, the surface and x_center (see the base)
    verbs, natural_frame, landmark_verbs = VERBS3D, NATURAL_FRAME3D, LANDMARK_VERBS3D
    _name, _surface, _center = "Demonstrator3D", "table", TABLE_CENTER

    def __init__(self, seed: Any = 0, *, noise_mm: float = 2.0, noise_deg: float = 0.5) -> None:
        for name, value in (("noise_mm", noise_mm), ("noise_deg", noise_deg)):
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value >= 0)
            ):
                fail("Demonstrator3D", name, "a finite number >= 0", repr(value))
        self.rng = np.random.default_rng(seed)
        self.noise_mm = float(noise_mm)
        self.noise_deg = float(noise_deg)

    # ------------------------------------------------------------------ motions

    def _path(
        self, verb: str, p: np.ndarray, lm: np.ndarray | None, rng: np.random.Generator
    ) -> np.ndarray:
        """A dense clean path (K x 3) from ``p`` for one draw of the person's variability."""
        if verb == "place-on":
            assert lm is not None
            end = lm + np.array([rng.normal(0.0, 4.0), rng.normal(0.0, 4.0),
                                 ON_TOP_OFFSET + rng.normal(0.0, 1.0)])
            toward, up = PLACE_APPROACH
            p2 = end + np.array([rng.normal(0.0, 8.0), -(toward + rng.normal(0.0, 8.0)),
                                 up + rng.normal(0.0, 8.0)])
            lift = rng.uniform(90.0, 140.0)
            p1 = p + np.array([rng.uniform(0.1, 0.3) * (end[0] - p[0]),
                               -ARC_BULGE * rng.uniform(1.5, 2.5), 0.0])
            p1[2] = max(p[2], end[2]) + lift
            return _bezier(p, p1, p2, end)
        if verb == "jump-over":
            assert lm is not None
            side = 1.0 if p[0] >= lm[0] else -1.0
            apex = lm + np.array([rng.normal(0.0, 6.0), rng.normal(0.0, 6.0),
                                  JUMP_APEX + rng.normal(0.0, 6.0)])
            end = lm + np.array([-side * (JUMP_LANDING + rng.normal(0.0, 6.0)),
                                 rng.normal(0.0, 6.0), 0.0])
            end[2] = REST_Z
            bulge = np.array([0.0, -ARC_BULGE * rng.uniform(1.0, 1.6), 0.0])
            h1 = rng.uniform(0.3, 0.5) * abs(apex[0] - p[0])
            h2 = rng.uniform(0.3, 0.5) * abs(end[0] - apex[0])
            rise = rng.uniform(0.4, 0.7) * (apex[2] - p[2])
            fall = rng.uniform(0.4, 0.7) * (apex[2] - end[2])
            first = _bezier(p, p + np.array([0.0, 0.0, rise]) + bulge,
                            apex + np.array([side * h1, 0.0, 0.0]) + bulge, apex)
            second = _bezier(apex, apex - np.array([side * h2, 0.0, 0.0]) + bulge,
                             end + np.array([0.0, 0.0, fall]) + bulge, end)
            return np.vstack([first, second[1:]])
        if verb in ("move-closer", "move-away", "pour"):
            assert lm is not None
            d = _horizontal(p - lm)
            dist = float(np.linalg.norm(d))
            # the line, a person's aim a little off
            u = np.r_[_rot(d[:2] / dist, rng.normal(0.0, math.radians(2.0))), 0.0]
            if verb == "pour":
                ahead, up = POUR_OFFSET
                end = lm + (ahead + rng.normal(0.0, 4.0)) * u
                end[2] = lm[2] + up + rng.normal(0.0, 5.0)
                lift = rng.uniform(60.0, 110.0)
                p1 = p + np.array([0.0, 0.0, lift]) + rng.uniform(0.1, 0.3) * (end - p)
                p2 = end + rng.uniform(60.0, 100.0) * u + np.array([0.0, 0.0, 20.0])
                return _bezier(p, p1, p2, end)
            if verb == "move-closer":
                end = lm + (CLOSER_DISTANCE + rng.normal(0.0, 5.0)) * u
            else:
                end = lm + (dist + rng.uniform(120.0, 350.0)) * u
            end[2] = p[2]
            s = np.linspace(0.0, 1.0, 200)[:, None]
            side = np.cross(_Z, u)
            bump = np.sin(np.pi * s) * (rng.uniform(3.0, 15.0) * _Z
                                        + rng.normal(0.0, 10.0) * side)
            return p + s * (end - p) + bump
        if verb in ("raise", "put-down"):
            drift = np.array([rng.normal(0.0, 8.0), rng.normal(0.0, 8.0), 0.0])
            if verb == "raise":
                end = p + drift + np.array([0.0, 0.0, RAISE_HEIGHT + rng.normal(0.0, 6.0)])
            else:
                end = p + drift
                end[2] = REST_Z
            dz = end[2] - p[2]
            bow = np.array([rng.normal(0.0, 6.0), rng.normal(0.0, 6.0), 0.0])
            p1 = p + bow + np.array([0.0, 0.0, dz * rng.uniform(0.25, 0.4)])
            p2 = end + bow - np.array([0.0, 0.0, dz * rng.uniform(0.25, 0.4)])
            return _bezier(p, p1, p2, end)
        if verb == "rotate":
            up = p + np.array([rng.normal(0.0, 3.0), rng.normal(0.0, 3.0),
                               ROTATE_LIFT + rng.normal(0.0, 4.0)])
            end = p + np.array([rng.normal(0.0, 4.0), rng.normal(0.0, 4.0), 0.0])
            first = _bezier(p, p + np.array([0.0, 0.0, 10.0]), up, up)
            second = _bezier(up, up, end + np.array([0.0, 0.0, 10.0]), end)
            return np.vstack([first, second[1:]])
        raise AssertionError(verb)

    @staticmethod
    def _turn(verb: str, done: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The rotation vector (T x 3, world axes) applied to the start orientation at every
        frame, from the fraction ``done`` of the path: the sway of a carried object, the
        quarter turn of ``rotate``."""
        sway = np.sin(np.pi * done)[:, None] * rng.normal(0.0, math.radians(3.0), size=3)
        settle = done[:, None] * np.array([0.0, 0.0, rng.normal(0.0, math.radians(2.0))])
        if verb != "rotate":
            return sway + settle
        angle = math.radians(ROTATE_ANGLE + rng.normal(0.0, 6.0))
        return sway * 0.5 + _smoothstep((done - 0.1) / 0.8)[:, None] * (angle * _Z)

    @staticmethod
    def _pour(
        frames: np.ndarray, lm: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """The tilt of ``pour`` after the carry (``frames``): (positions, rotation vectors)."""
        u = _unit(_horizontal(frames[-1] - lm))
        axis = np.cross(u, _Z)  # a positive turn about u x z tips the cup's top toward -u
        tilt = math.radians(POUR_TILT + rng.normal(0.0, 6.0))
        # about a second to tilt, half a second of pouring, a second back
        rise, hold, back = (int(k) for k in (rng.integers(24, 34), rng.integers(12, 25),
                                              rng.integers(24, 34)))
        overlap = int(rng.integers(3, 8))  # the tilt begins before the cup arrives
        n_move = len(frames)
        total = n_move + rise + hold + back - overlap
        t = np.arange(total, dtype=float)
        start = n_move - overlap
        up = _smoothstep((t - start) / rise)
        down = _smoothstep((t - start - rise - hold) / back)
        angle = tilt * (up - down)
        # While it pours the hand dips a little toward the container.
        dip = (up - down)[:, None] * (rng.uniform(5.0, 15.0) * (-u - 0.5 * _Z))
        tail = np.repeat(frames[-1:], total - n_move, axis=0)
        positions = np.vstack([frames, tail]) + dip
        return positions, angle[:, None] * axis

    def _draw(
        self, verb: str, p: np.ndarray, lm: np.ndarray | None, q0: np.ndarray,
        rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(clean path, noisy positions, noisy orientations), or None when the motion leaves
        the table or hits the landmark."""
        path = self._path(verb, p, lm, rng)
        if lm is not None and not _clears(path, lm):
            return None
        if verb == "pour":
            assert lm is not None
            frames, _ = _timed(path, 0.85, _SECONDS_PER_MM, rng, (31, 70))
            frames, turn = self._pour(frames, lm, rng)
            turn = turn + self._turn(verb, np.linspace(0.0, 1.0, len(frames)), rng)
        else:
            base = 1.35 if verb == "rotate" else 0.85
            frames, done = _timed(path, base, _SECONDS_PER_MM, rng, (_MIN_FRAMES, _MAX_FRAMES))
            if verb == "rotate":  # the turn, not the short path, sets the pace
                done = np.linspace(0.0, 1.0, len(frames))
            turn = self._turn(verb, done, rng)
        q = multiply(exp_map(turn), q0)
        if self.noise_mm > 0:
            frames = frames + _tracking_noise(frames.shape, self.noise_mm, rng)
        if self.noise_deg > 0:
            wobble = _tracking_noise((len(q), 3), math.radians(self.noise_deg), rng)
            q = multiply(exp_map(wobble), q)
        q = _continuous(q / np.linalg.norm(q, axis=1, keepdims=True))
        if not _inside(frames):
            return None
        return path, frames, q

    # ------------------------------------------------------------------ public API

    def demonstrate(self, verb: str, scene: Scene, trajector: str, landmark: str | None = None,
                    *, id: str | None = None, start_orientation: Any = None) -> Demonstration:
        """Perform ``verb`` on ``trajector`` (relative to ``landmark``) in the 3-D ``scene``.

        ``landmark`` is required for the C1/C2 verbs and must be ``None`` for
        the C3 verbs.  ``start_orientation`` (a unit quaternion, scalar
        first) is the trajector's orientation at the start; by default
        roughly square with the table (yaw about 10°, tilt about 1° off).
        The demonstration carries the orientation of every frame; its scene
        has the trajector at ``x(0)``.  Raises ``ValueError`` if the placement
        leaves no room for the motion over the table.
        """
        where = "Demonstrator3D.demonstrate"
        lm = self._check_roles(verb, scene, trajector, landmark, where, 3,
                               "a 3-D scene (the table, mm)")
        p = np.array(scene.objects[trajector], dtype=float)
        rng = self.rng
        if start_orientation is None:
            q0 = self._resting(verb, p, lm, rng)
        else:
            from ..orientation import as_quaternions

            q0 = as_quaternions(start_orientation, where, "start_orientation")
            if q0.shape != (4,):
                fail(where, "start_orientation", "one quaternion (qw, qx, qy, qz)",
                     f"shape {q0.shape}")
        for _ in range(_ATTEMPTS):
            drawn = self._draw(verb, p, lm, q0, rng)
            if drawn is not None:
                _, frames, q = drawn
                return Demonstration(verb, trajector, frames,
                                     scene.replace_object(trajector, frames[0]), id=id,
                                     orientation=q)
        fail(where, "scene", f"a placement of trajector {trajector!r} and landmark {landmark!r} "
             f"that leaves room for the motion of {verb!r} over the table",
             f"none in {_ATTEMPTS} attempts")

    @staticmethod
    def _resting(verb: str, p: np.ndarray, lm: np.ndarray | None,
                 rng: np.random.Generator) -> np.ndarray:
        """The orientation of an object set on the table by hand: about square with the
        table; the jug of ``pour`` with its spout (its x axis) toward the container."""
        heading = 0.0
        if verb == "pour":
            assert lm is not None
            heading = math.atan2(lm[1] - p[1], lm[0] - p[0])
        yaw = _yaw(heading + rng.normal(0.0, math.radians(10.0)))
        tilt = exp_map(np.array([*rng.normal(0.0, math.radians(1.0), size=2), 0.0]))
        return multiply(yaw, tilt)

    # ------------------------------------------------------------------ placement

    def _place(
        self, verb: str, n_objects: int, side: int | None, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray | None, list[np.ndarray]] | None:
        (x_lo, x_hi), (y_lo, y_hi) = TABLE

        def anywhere() -> np.ndarray:
            return np.array([rng.uniform(x_lo + _MARGIN, x_hi - _MARGIN),
                             rng.uniform(y_lo + _MARGIN, y_hi - _MARGIN), REST_Z])

        sgn = float(side if side is not None else rng.choice([-1, 1]))
        lm: np.ndarray | None = None
        if verb in self.landmark_verbs:
            lm = anywhere()
            if verb == "place-on":
                p = lm + np.array([sgn * rng.uniform(200.0, 450.0), rng.uniform(-60.0, 60.0),
                                   0.0])
            elif verb == "jump-over":
                p = lm + np.array([sgn * rng.uniform(150.0, 300.0), rng.uniform(-100.0, 100.0),
                                   0.0])
            else:
                alpha = rng.uniform(-math.radians(60.0), math.radians(60.0))
                u = np.array([sgn * math.cos(alpha), math.sin(alpha), 0.0])
                dist = {"move-closer": (250.0, 450.0), "move-away": (130.0, 220.0),
                        "pour": (200.0, 400.0)}[verb]
                p = lm + rng.uniform(*dist) * u
        elif verb == "put-down":
            p = anywhere() + np.array([0.0, 0.0, PUT_DOWN_HEIGHT + rng.uniform(-10.0, 10.0)])
        else:
            p = anywhere()
        if not _on_table(p):
            return None
        drawn = self._draw(verb, p, lm, self._resting(verb, p, lm, rng), rng)
        if drawn is None:
            return None
        path = drawn[0]
        taken = [p] + ([lm] if lm is not None else [])
        if verb in ("put-down", "jump-over", "move-closer", "move-away"):
            taken.append(path[-1])  # where it comes to rest on the table stays free
        distractors = _distractors(
            n_objects - (2 if lm is not None else 1),
            lambda k: self._distractor(k, p, lm, path, taken, anywhere, rng), taken)
        return None if distractors is None else (p, lm, distractors)

    def _distractor(
        self,
        kind: int,
        p: np.ndarray,
        lm: np.ndarray | None,
        path: np.ndarray,
        taken: Sequence[np.ndarray],
        anywhere: Any,
        rng: np.random.Generator,
    ) -> np.ndarray | None:
        def ok(q: np.ndarray) -> bool:
            return (
                _on_table(q)
                and all(np.linalg.norm((q - t)[:2]) >= _OBJECT_GAP for t in taken)
                and float(np.min(np.linalg.norm((path - q)[:, :2], axis=1))) >= _PATH_GAP
            )

        for attempt in range(_ATTEMPTS):
            if kind == 0 and attempt < _ATTEMPTS // 2:
                # Near the middle of the path.
                mid = path[int(rng.uniform(0.3, 0.7) * (len(path) - 1))]
                ang = rng.uniform(0.0, 2.0 * math.pi)
                q = mid + rng.uniform(_PATH_GAP + 10.0, 250.0) * np.array(
                    [math.cos(ang), math.sin(ang), 0.0])
                q[2] = REST_Z
            elif kind == 1 and attempt < _ATTEMPTS // 2:
                # On the other side of the trajector from the landmark.
                if lm is None:
                    away = float(rng.choice([-1, 1]))
                else:
                    away = 1.0 if p[0] >= lm[0] else -1.0
                q = np.array([p[0] + away * rng.uniform(120.0, 350.0),
                              p[1] + rng.uniform(-150.0, 150.0), REST_Z])
            else:
                q = anywhere()
            if ok(q):
                return q
        return None


# --------------------------------------------------------------------------- the experiment


def make_experiment3d(seed: int = 0, *, noise_mm: float = 2.0,
                      noise_deg: float = 0.5) -> Experiment3D:
    """Draw TA-9 and RA-5 of the eight verbs of :data:`VERBS3D` from the 3-D demonstrator,
    deterministically per ``seed``, as :func:`rpdhmm.experiments.demonstrator.make_experiment`
    does (the same object counts, sides and ids; streams of their own)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        fail("make_experiment3d", "seed", "an integer >= 0", repr(seed))
    ta9, test, requests, truth = _draw_sets(
        int(seed), VERBS3D,
        lambda rng: Demonstrator3D(rng, noise_mm=noise_mm, noise_deg=noise_deg), salt=(3,))
    return Experiment3D(int(seed), ta9, test, requests, truth)


# --------------------------------------------------------------------------- learning it


@dataclass
class Results3D:
    """Table II, the references and D (eq. 16, mm) of the 3-D demonstrator at one L."""

    seed: int
    L: int
    #: verb -> report of the learner
    reports: dict[str, Any]
    #: verb -> mean D over RA-5 (mm), generating with the true references
    D: dict[str, float]
    #: (right, total) references of the training demonstrations of the C1/C2 verbs
    reference_counts: tuple[int, int]
    seconds: float
    #: verb -> mean orientation error over RA-5 (degrees, SPEC §9) of a pose verb;
    #: empty when learned from positions
    theta: dict[str, float] = dataclasses.field(default_factory=dict)

    @property
    def table2(self) -> dict[str, str]:
        """verb -> chosen type."""
        return {v: r.chosen_type for v, r in self.reports.items()}


def run_demonstrator3d(seed: int = 0, L: int = 9, *, config: Any = None, executor: Any = None,
                       experiment: Experiment3D | None = None,
                       positions: bool = False) -> Results3D:
    """Learn TA-``L`` of the 3-D demonstrator with :func:`rpdhmm.learn`, with
    its orientations (pose verbs), or from its positions alone
    (``positions=True``, :meth:`Experiment3D.positions`), and measure Table
    II, the references of the C1/C2 training demonstrations, and D and (pose
    verbs) the orientation error on RA-5 generating with the true references;
    ``executor`` as for :func:`rpdhmm.learn`."""
    from ..evaluation import orientation_error
    from ..learner import learn
    from ..model import Model
    from .paper import _mean_D, _test_generations

    t0 = time.perf_counter()
    exp = experiment if experiment is not None else make_experiment3d(seed)
    if positions:
        exp = exp.positions()
    models, reports = learn(exp.training(L), config=config, executor=executor)
    model = Model(models)
    D = {v: _mean_D(model, exp, v) for v in exp.verbs if v in model}
    theta = {v: float(np.mean([orientation_error(d.orientation, g.orientation)
                               for d, g in _test_generations(model, exp, v)]))
             for v in exp.verbs if v in model and model[v].has_orientation}
    right = total = 0
    for v, r in reports.items():
        if v not in LANDMARK_VERBS3D:
            continue
        for demo_id, ref in zip(r.demonstration_ids, r.references):
            total += 1
            right += same_reference(exp.truth[demo_id].reference, ref)
    return Results3D(exp.seed, int(L), dict(reports), D, (right, total),
                     time.perf_counter() - t0, theta)


def format_results3d(res: Results3D) -> str:
    """The results as Markdown."""
    pose = bool(res.theta)
    what = "positions and orientations" if pose else "positions"
    lines = [f"3-D demonstrator seed {res.seed}, TA-{res.L} ({what}, mm); RA-5.", "",
             "| verb | chosen type | natural (Table II) | states | D on RA-5, mm |"
             + (" θ on RA-5, deg | orientation relative to |" if pose else ""),
             "|---|---|---|---|---|" + ("---|---|" if pose else "")]
    for v in VERBS3D:
        r = res.reports.get(v)
        if r is None:
            continue
        row = (f"| {v} | {r.chosen_type} | {NATURAL_FRAME3D[v]} | {r.n_states} | "
               f"{res.D.get(v, math.nan):.1f} |")
        if pose:
            row += (f" {res.theta.get(v, math.nan):.2f} | "
                    f"{r.type_scores[r.chosen_type].orientation_relative_to} |")
        lines.append(row)
    seven = sum(res.reports[v].chosen_type == NATURAL_FRAME3D[v] for v in VERBS
                if v in res.reports)
    right, total = res.reference_counts
    lines += ["", f"Table II: {seven}/{len(VERBS)} of the seven verbs.",
              f"References of C1/C2 training demonstrations right: {right}/{total}.",
              f"Time: {res.seconds:.1f} s."]
    return "\n".join(lines)
