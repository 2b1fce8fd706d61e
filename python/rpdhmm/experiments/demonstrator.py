"""A seeded stand-in for the paper's human demonstrator (Subject A, Sec. V-A).

The paper's recordings are not public, so this module simulates a person who
moves objects on a desk seen by a fixed 320 x 240 camera (image plane, pixels,
y up, 30 frames/s) for the seven verbs of the experiment.  It is the
project's default data: :func:`make_experiment` builds the training sets
TA-2 .. TA-9 and the test set RA-5 of Table I, with the true intrinsic frame
and reference of every demonstration kept apart for evaluation.

The motions
-----------
Every verb carries its invariant in the frame the paper found for it
(Table II, :data:`NATURAL_FRAME`), and varies in everything else:

``place-on`` (C1)
    An arc (lift, carry, descend from above) that ends resting on top of the
    landmark: ``landmark + (0, ON_TOP_OFFSET)`` (the two objects' half
    heights), a few pixels of spread.  The start is anywhere on the desk, on
    either side of the landmark and at another image height.
``jump-over`` (C1)
    Rises, passes over the landmark ``JUMP_APEX`` pixels above it and lands
    on the far side ``JUMP_LANDING`` pixels from it, at its image height.
``move-closer`` (C2)
    Slides along the line joining trajector and landmark, whatever its
    direction, and stops ``CLOSER_DISTANCE`` pixels from the landmark (a fixed
    distance, not a fraction of the start distance: with a fraction, C3 beats
    C2).
``move-away`` (C2)
    Leaves along that line; the end distance varies widely (40-130 px added),
    as the paper notes for its subject.
``raise`` (C3)
    Lifts by ``RAISE_HEIGHT`` pixels with a small sideways drift.
``put-down`` (C3)
    The object starts held in the air ``PUT_DOWN_HEIGHT`` pixels above its
    resting place (the height a person carries it at) and is lowered by that
    amount onto the desk.  The desk is seen at an angle, so "the table" is
    at a different image height for every placement: the end point is not
    fixed in the camera frame (C4), nor relative to any other object (C1,
    C2), only relative to the start (C3).
``rotate`` (C3)
    The object is turned in place; its centre draws a small loop (radius
    ``ROTATE_RADIUS``) that begins and ends at the start, lifted a little.

Human variability: minimum-jerk (bell-shaped) speed along a smooth path, with
the peak moved a little early or late; a few still frames at each end;
durations from about 1 to 3 s, longer for longer paths; arc heights, bows,
sideways drift and end points vary by a few pixels; the measured positions
carry tracking noise of ``noise_px`` pixels (default 1.5) standard deviation,
correlated from frame to frame (AR(1), 0.85) like a tracker that smooths its
estimate over a few frames.

Scenes: 2 to 4 objects (one trajector, the others landmark candidates; TA-9
averages 28/9 = 3.1 objects per scene like the paper's), resting on the desk
region ``DESK`` at different image heights.  Distractors are placed (i) near
the middle of the motion's path, (ii) on the other side of the trajector from
the landmark, and (iii) anywhere on the desk; none overlaps another object or
lies on the path.  The landmark is on the left of the trajector in about half
of the scenes.  Every trajectory stays inside the image.

Two landmarks
-------------
:class:`PairDemonstrator` performs two verbs that refer to a pair of
landmarks A and B (:data:`PAIR_VERBS`), each in a frame at the midpoint of A
and B (:data:`PAIR_NATURAL_FRAME`): C5 keeps the camera axes there (the
first flipped toward the trajector's start, as C1), C6 turns them along
A -> B, each axis's sign chosen so that the trajector's start has
non-negative coordinates. Neither depends on which of the two is A.

``place-between`` (C5: the lift is up in the image, whatever the pair's direction)
    A and B 90-220 px apart; the trajector starts 50-150 px from their
    midpoint, at least 40 px from A, from B and from the segment AB, is
    lifted, carried in an arc and put down from above between them: the end
    is the midpoint (a few pixels of spread).
``pass-between`` (C6: the path crosses the line between them)
    A and B 60-140 px apart; the trajector starts on one side of the line AB,
    ``45-90`` px from the midpoint (within 10 px of the perpendicular through
    it), slides through the gap and stops on the other side ``PASS_DISTANCE``
    pixels from the midpoint, a small sideways bump on the way.

Neither moves the trajector through A or B (its centre keeps 24 px, an
object's width, from theirs).  Scenes have 3 to 5 objects (trajector, A, B
and up to two distractors, 3.6 on average), placed and timed as for the
seven verbs; :func:`make_pair_experiment` draws their TA-9 and RA-5.

Determinism: every result is a function of the seed; randomness comes from
``numpy.random.Generator`` objects only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple

import numpy as np

from .._validation import fail
from ..data import (
    DEFAULT_CENTER,
    Demonstration,
    GenerationRequest,
    GroundTruth,
    Scene,
    save_dataset,
    take_per_verb,
)
from ..frames import X0, FrameType

__all__ = [
    "CLOSER_DISTANCE",
    "DESK",
    "FRAME_RATE",
    "IMAGE_SIZE",
    "JUMP_APEX",
    "JUMP_LANDING",
    "LANDMARK_VERBS",
    "NATURAL_FRAME",
    "ON_TOP_OFFSET",
    "PAIR_NATURAL_FRAME",
    "PAIR_VERBS",
    "PASS_DISTANCE",
    "PUT_DOWN_HEIGHT",
    "RAISE_HEIGHT",
    "ROTATE_RADIUS",
    "TABLE_I",
    "VERBS",
    "DataSetSpec",
    "Demonstrator",
    "Experiment",
    "PairDemonstrator",
    "PairExperiment",
    "Sample",
    "make_experiment",
    "make_pair_experiment",
]

#: The seven motion labels of the experiment (Sec. V-A).
VERBS = ("jump-over", "move-away", "move-closer", "place-on", "put-down", "raise", "rotate")
#: The intrinsic-frame type selected for each verb in the paper (Table II).
NATURAL_FRAME: Mapping[str, str] = MappingProxyType(
    {
        "jump-over": "C1",
        "move-away": "C2",
        "move-closer": "C2",
        "place-on": "C1",
        "put-down": "C3",
        "raise": "C3",
        "rotate": "C3",
    }
)
#: Verbs that refer to a landmark (frames C1 and C2).
LANDMARK_VERBS = frozenset(v for v in VERBS if FrameType(NATURAL_FRAME[v]).needs_reference)
#: The two verbs that refer to a pair of landmarks (:class:`PairDemonstrator`).
PAIR_VERBS = ("place-between", "pass-between")
#: Their intrinsic-frame type: at the midpoint of the pair, with the camera's
#: axes (C5) or along the pair (C6).
PAIR_NATURAL_FRAME: Mapping[str, str] = MappingProxyType(
    {"place-between": "C5", "pass-between": "C6"}
)

#: Camera image (width, height) in pixels; y points up.
IMAGE_SIZE = (320, 240)
#: Frames per second of the camera.
FRAME_RATE = 30.0
#: Where objects rest: ((x_min, x_max), (y_min, y_max)), the desk seen at an angle.
DESK = ((30.0, 290.0), (30.0, 140.0))
#: place-on ends this far above the landmark (the two objects' half heights), px.
ON_TOP_OFFSET = 24.0
#: jump-over passes this far above the landmark, px.
JUMP_APEX = 48.0
#: jump-over lands this far beyond the landmark, px.
JUMP_LANDING = 50.0
#: move-closer stops at this distance from the landmark, px.
CLOSER_DISTANCE = 34.0
#: raise lifts by this height, px.
RAISE_HEIGHT = 52.0
#: put-down lowers by this height, px (the object starts held this high).
PUT_DOWN_HEIGHT = 48.0
#: Radius of the loop drawn by the centre of a rotated object, px.
ROTATE_RADIUS = 8.5
#: pass-between stops this far beyond the line through A and B, at their midpoint, px.
PASS_DISTANCE = 45.0

_MIN_FRAMES = 31  # > 1 s at 30 frames/s
_MAX_FRAMES = 89  # < 3 s
_BORDER = 2.0  # every (noisy) point keeps this far from the image border
_OBJECT_GAP = 28.0  # distance between object centres (objects are ~24 px wide)
_PATH_GAP = 20.0  # distance of a distractor from the clean path
_ATTEMPTS = 200
_NOISE_CORRELATION = 0.85  # the tracker smooths its estimate over a few frames
_TA_COUNTS = (2, 3, 3, 3, 3, 3, 3, 4, 4)  # 28 objects in 9 scenes: 3.1 on average
_COUNT_PROBS = {2: 0.2, 3: 0.5, 4: 0.3}  # mean 3.1
_PAIR_TA_COUNTS = (3, 3, 3, 3, 3, 4, 4, 4, 5)  # 32 objects in 9 scenes: 3.6 on average
_PAIR_COUNT_PROBS = {3: 0.5, 4: 0.4, 5: 0.1}  # mean 3.6
_PAIR_CLEARANCE = 24.0  # the moved object's centre keeps this far from A and B (~its width)


@dataclass(frozen=True)
class DataSetSpec:
    """One row of Table I."""

    name: str
    subject: str
    n_labels: int
    n_per_label: int


#: Table I: training sets TA-2 .. TA-9 and test set RA-5.
TABLE_I: tuple[DataSetSpec, ...] = tuple(
    DataSetSpec(f"TA-{n}", "A", 7, n) for n in range(2, 10)
) + (DataSetSpec("RA-5", "A", 7, 5),)


class Sample(NamedTuple):
    """A demonstration with what is kept apart: its true frame and a request to generate it."""

    demonstration: Demonstration
    truth: GroundTruth
    request: GenerationRequest


# --------------------------------------------------------------------------- geometry


def _bezier(
    p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, n: int = 200
) -> np.ndarray:
    u = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * p1 + 3 * (1 - u) * u**2 * p2 + u**3 * p3


def _min_jerk(tau: np.ndarray) -> np.ndarray:
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def _rot(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _path_length(path: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def _room_along(origin: np.ndarray, u: np.ndarray, margin: float) -> float:
    """Largest t with origin + t u inside the image shrunk by ``margin``."""
    lo = np.array([margin, margin])
    hi = np.array(IMAGE_SIZE, dtype=float) - margin
    t = math.inf
    for k in range(2):
        if u[k] > 1e-12:
            t = min(t, (hi[k] - origin[k]) / u[k])
        elif u[k] < -1e-12:
            t = min(t, (lo[k] - origin[k]) / u[k])
    return t


def _inside(points: np.ndarray, margin: float) -> bool:
    w, h = IMAGE_SIZE
    return bool(
        np.all(points[:, 0] >= margin)
        and np.all(points[:, 0] <= w - margin)
        and np.all(points[:, 1] >= margin)
        and np.all(points[:, 1] <= h - margin)
    )


def _on_desk(p: np.ndarray) -> bool:
    (x0, x1), (y0, y1) = DESK
    return x0 <= p[0] <= x1 and y0 <= p[1] <= y1


# --------------------------------------------------------------------------- the simulated person


class Demonstrator:
    """A simulated human demonstrator on a 320 x 240 image plane.

    Parameters
    ----------
    seed:
        Anything ``numpy.random.default_rng`` accepts (int, SeedSequence or a
        Generator, which is then shared).  Calls advance the generator, so the
        n-th call of a method is a function of the seed.
    noise_px:
        Standard deviation of the measurement (tracking) noise, pixels (>= 0);
        the noise is correlated from frame to frame (AR(1), coefficient 0.85).
    """

    #: The verbs it performs, the frame each carries its invariant in, and those of them
    #: that refer to a landmark.
    verbs: ClassVar[tuple[str, ...]] = VERBS
    natural_frame: ClassVar[Mapping[str, str]] = NATURAL_FRAME
    landmark_verbs: ClassVar[frozenset[str]] = LANDMARK_VERBS
    #: Its name in messages, where the objects rest, and the scenes' x_center.
    _name: ClassVar[str] = "Demonstrator"
    _surface: ClassVar[str] = "desk"
    _center: ClassVar[Any] = DEFAULT_CENTER

    def __init__(self, seed: Any = 0, *, noise_px: float = 1.5) -> None:
        if (
            isinstance(noise_px, bool)
            or not isinstance(noise_px, (int, float))
            or not (math.isfinite(noise_px) and noise_px >= 0)
        ):
            fail("Demonstrator", "noise_px", "a finite number >= 0", repr(noise_px))
        self.rng = np.random.default_rng(seed)
        self.noise_px = float(noise_px)

    # ------------------------------------------------------------------ checks

    @classmethod
    def _check_verb(cls, verb: Any, where: str) -> str:
        if verb not in cls.verbs:
            fail(where, "verb", f"one of {cls.verbs}", repr(verb))
        return verb

    @classmethod
    def _check_count(cls, n_objects: Any, verb: str, where: str) -> None:
        low = 2 if verb in cls.landmark_verbs else 1
        if (
            isinstance(n_objects, bool)
            or not isinstance(n_objects, (int, np.integer))
            or not (low <= n_objects <= 6)
        ):
            fail(where, "n_objects", f"an integer from {low} to 6 for {verb!r} (trajector "
                 "included)", repr(n_objects))

    @classmethod
    def _check_roles(cls, verb: Any, scene: Any, trajector: Any, landmark: Any, where: str,
                     m: int, what: str) -> np.ndarray | None:
        """Check the arguments of :meth:`demonstrate`; the landmark's position or None."""
        cls._check_verb(verb, where)
        if not isinstance(scene, Scene):
            fail(where, "scene", "a Scene", type(scene).__name__, TypeError)
        if scene.m != m:
            fail(where, "scene", what, f"m = {scene.m}")
        if trajector not in scene.objects:
            fail(where, "trajector", f"one of {list(scene.objects)}", repr(trajector))
        frame = cls.natural_frame[verb]
        if verb in cls.landmark_verbs:
            others = [k for k in scene.objects if k != trajector]
            if landmark not in others:
                fail(where, "landmark", f"one of {others} for {verb!r} ({frame}, "
                     "needs a landmark)", repr(landmark))
            lm = scene.objects[landmark]
            if np.linalg.norm(scene.objects[trajector] - lm) < 1.0:
                fail(where, "landmark", "an object apart from the trajector",
                     f"{landmark!r} at the trajector's position")
            return lm
        if landmark is not None:
            fail(where, "landmark", f"None for {verb!r} ({frame}, relative to "
                 "the trajector's start)", repr(landmark))
        return None

    # ------------------------------------------------------------------ motions

    def _motion_path(
        self, verb: str, p: np.ndarray, lm: np.ndarray | None, rng: np.random.Generator
    ) -> np.ndarray:
        """A dense clean path (K x 2) from ``p`` for one draw of the person's variability."""
        if verb == "place-on":
            assert lm is not None
            end = lm + np.array([rng.normal(0.0, 1.5), ON_TOP_OFFSET + rng.normal(0.0, 1.5)])
            # Lift clear of both objects, carry, come down onto the landmark from above.
            lift = rng.uniform(20.0, 40.0)
            above = rng.uniform(32.0, 46.0)
            p1 = np.array(
                [p[0] + rng.uniform(0.05, 0.25) * (end[0] - p[0]), max(p[1], end[1]) + lift]
            )
            p2 = end + np.array([rng.normal(0.0, 3.0), above])
            return _bezier(p, p1, p2, end)
        if verb == "jump-over":
            assert lm is not None
            side = 1.0 if p[0] >= lm[0] else -1.0
            apex = lm + np.array([rng.normal(0.0, 3.0), JUMP_APEX + rng.normal(0.0, 2.5)])
            end = lm + np.array(
                [-side * (JUMP_LANDING + rng.normal(0.0, 2.5)), rng.normal(0.0, 2.0)]
            )
            h1 = rng.uniform(0.3, 0.5) * abs(apex[0] - p[0])
            h2 = rng.uniform(0.3, 0.5) * abs(end[0] - apex[0])
            rise = rng.uniform(0.3, 0.6) * max(apex[1] - p[1], 10.0)
            fall = rng.uniform(0.3, 0.6) * (apex[1] - end[1])
            first = _bezier(p, p + np.array([0.0, rise]), apex + np.array([side * h1, 0.0]), apex)
            second = _bezier(
                apex, apex - np.array([side * h2, 0.0]), end + np.array([0.0, fall]), end
            )
            return np.vstack([first, second[1:]])
        if verb in ("move-closer", "move-away"):
            assert lm is not None
            d = p - lm
            dist = float(np.linalg.norm(d))
            u = _rot(d / dist, rng.normal(0.0, math.radians(3.0)))
            if verb == "move-closer":
                end = lm + (CLOSER_DISTANCE + rng.normal(0.0, 2.0)) * u
            else:
                room = _room_along(lm, u, _BORDER + 6.0) - dist
                if room < 40.0:
                    raise _NoRoom()
                end = lm + (dist + rng.uniform(40.0, min(130.0, room))) * u
            s = np.linspace(0.0, 1.0, 200)[:, None]
            line = p + s * (end - p)
            normal = np.array([-(end - p)[1], (end - p)[0]]) / max(np.linalg.norm(end - p), 1e-9)
            bump = np.sin(np.pi * s) * (
                rng.uniform(2.0, 10.0) * np.array([0.0, 1.0]) + rng.normal(0.0, 3.0) * normal
            )
            return line + bump
        if verb in ("raise", "put-down"):
            if verb == "raise":
                end = p + np.array([rng.normal(0.0, 3.0), RAISE_HEIGHT + rng.normal(0.0, 2.5)])
            else:
                end = p + np.array(
                    [rng.normal(0.0, 3.0), -(PUT_DOWN_HEIGHT + rng.normal(0.0, 2.5))]
                )
            dy = end[1] - p[1]
            bow = rng.normal(0.0, 3.0)
            p1 = p + np.array([bow, dy * rng.uniform(0.25, 0.4)])
            p2 = end + np.array([bow, -dy * rng.uniform(0.25, 0.4)])
            return _bezier(p, p1, p2, end)
        if verb == "rotate":
            radius = ROTATE_RADIUS * rng.uniform(0.85, 1.15)
            phi = math.pi / 2 + rng.normal(0.0, math.radians(15.0))
            squash = rng.uniform(0.8, 1.0)
            theta = np.linspace(0.0, 2.0 * np.pi, 200)
            # Loop in a frame whose first axis points from the start to the loop centre.
            a = np.cos(theta)
            b = np.sin(theta) * squash
            local = np.stack([1.0 - a, b], axis=1) * radius
            loop = np.array([_rot(q, phi) for q in local])
            closing = rng.normal(0.0, 1.0, size=2)
            return p + loop + (theta / (2 * np.pi))[:, None] * closing
        raise AssertionError(verb)

    def _timing(self, verb: str, path: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Frames along ``path``: still frames, minimum-jerk speed, still frames."""
        base = 1.35 if verb == "rotate" else 0.85
        return _timed(path, base, 0.0045, rng)[0]

    def _draw(
        self, verb: str, p: np.ndarray, lm: np.ndarray | None, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(clean path, noisy frames) inside the image, or None for this draw."""
        try:
            path = self._motion_path(verb, p, lm, rng)
        except _NoRoom:
            return None
        frames = self._timing(verb, path, rng)
        if self.noise_px > 0:
            frames = frames + _tracking_noise(frames.shape, self.noise_px, rng)
        if not _inside(frames, _BORDER):
            return None
        return path, frames

    # ------------------------------------------------------------------ public API

    def demonstrate(
        self,
        verb: str,
        scene: Scene,
        trajector: str,
        landmark: str | None = None,
        *,
        id: str | None = None,
    ) -> Demonstration:
        """Perform ``verb`` on ``trajector`` (relative to ``landmark``) in ``scene``.

        ``landmark`` is required for the C1/C2 verbs and must be ``None`` for
        the C3 verbs.  The scene must be 2-D.  The returned demonstration's
        scene has the trajector at the first measured frame ``x(0)``.  Raises
        ``ValueError`` if the placement leaves no room for the motion inside
        the image.
        """
        where = "Demonstrator.demonstrate"
        lm = self._check_roles(verb, scene, trajector, landmark, where, 2,
                               "a 2-D scene (the image plane)")
        p = np.array(scene.objects[trajector], dtype=float)
        for _ in range(_ATTEMPTS):
            drawn = self._draw(verb, p, lm, self.rng)
            if drawn is not None:
                frames = drawn[1]
                return Demonstration(
                    verb, trajector, frames, scene.replace_object(trajector, frames[0]), id=id
                )
        fail(where, "scene", f"a placement of trajector {trajector!r} and landmark {landmark!r} "
             f"that leaves room for the motion of {verb!r} inside the "
             f"{IMAGE_SIZE[0]}x{IMAGE_SIZE[1]} image", f"none in {_ATTEMPTS} attempts")

    def scene(
        self, verb: str, n_objects: int | None = None, *, side: int | None = None
    ) -> tuple[Scene, str, str | None]:
        """A scene suited to ``verb``: ``(scene, trajector id, landmark id or None)``.

        ``n_objects`` (trajector included; default 2, 3 or 4 with mean 3.1)
        and ``side`` (+1: the trajector starts to the right of the landmark,
        -1: to the left; default random; ignored by the C3 verbs).  Object
        ids are ``obj1 .. objN`` in random order.
        """
        where = f"{self._name}.scene"
        self._check_verb(verb, where)
        rng = self.rng
        if n_objects is None:
            n_objects = int(rng.choice(list(_COUNT_PROBS), p=list(_COUNT_PROBS.values())))
        self._check_count(n_objects, verb, where)
        if side is not None and side not in (1, -1):
            fail(where, "side", "+1, -1 or None", repr(side))
        p, lm, distractors = self._placement(
            lambda: self._place(verb, n_objects, side, rng), verb, n_objects, where)
        names = [f"obj{k + 1}" for k in rng.permutation(n_objects)]
        objects: dict[str, np.ndarray] = {}
        traj_id = names[0]
        positions = [p] + ([lm] if lm is not None else []) + distractors
        for name, pos in sorted(zip(names, positions), key=lambda t: int(t[0][3:])):
            objects[name] = pos
        lm_id = names[1] if lm is not None else None
        return Scene(objects, self._center), traj_id, lm_id

    def sample(
        self,
        verb: str,
        n_objects: int | None = None,
        *,
        side: int | None = None,
        id: str | None = None,
    ) -> Sample:
        """A new scene and a demonstration in it, with its truth and generation request."""
        scene, traj, lm = self.scene(verb, n_objects, side=side)
        demo = self.demonstrate(verb, scene, traj, lm, id=id)
        frame = self.natural_frame[verb]
        truth = GroundTruth(frame, lm if lm is not None else X0)
        request = GenerationRequest(verb, demo.scene, traj, lm, id=id)
        return Sample(demo, truth, request)

    # ------------------------------------------------------------------ placement

    def _placement(self, place: Any, verb: str, n_objects: int, where: str) -> Any:
        """The first of up to ``_ATTEMPTS`` draws of ``place()`` that is not None;
        refused, naming ``n_objects``, when none fits."""
        for _ in range(_ATTEMPTS):
            placed = place()
            if placed is not None:
                return placed
        fail(where, "n_objects",
             f"a number of objects that fits on the {self._surface} for {verb!r}",
             f"{n_objects} (no placement found in {_ATTEMPTS} attempts)")

    def _place(
        self, verb: str, n_objects: int, side: int | None, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray | None, list[np.ndarray]] | None:
        (x_lo, x_hi), (y_lo, y_hi) = DESK
        sgn = float(side if side is not None else rng.choice([-1, 1]))
        lm: np.ndarray | None = None
        if verb in LANDMARK_VERBS:
            lm = np.array([rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)])
            if verb == "place-on":
                p = lm + np.array([sgn * rng.uniform(50.0, 150.0), rng.uniform(-45.0, 45.0)])
            elif verb == "jump-over":
                p = lm + np.array([sgn * rng.uniform(45.0, 110.0), rng.uniform(-30.0, 30.0)])
            else:
                alpha = rng.uniform(-math.radians(50.0), math.radians(50.0))
                u = np.array([sgn * math.cos(alpha), math.sin(alpha)])
                dist = (
                    rng.uniform(70.0, 160.0) if verb == "move-closer" else rng.uniform(35.0, 70.0)
                )
                p = lm + dist * u
                if verb == "move-away" and _room_along(lm, u, _BORDER + 6.0) < dist + 90.0:
                    return None
        elif verb == "put-down":
            rest = np.array([rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)])
            p = rest + np.array([0.0, PUT_DOWN_HEIGHT])
        else:
            p = np.array([rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)])
        if verb != "put-down" and not _on_desk(p):
            return None
        drawn = self._draw(verb, p, lm, rng)
        if drawn is None:
            return None
        path = drawn[0]
        if not _inside(path, _BORDER + 4.0):
            return None
        taken = [p] + ([lm] if lm is not None else [])
        if verb == "put-down":
            taken.append(path[-1])  # the resting place stays free
        distractors = _distractors(
            n_objects - len(taken) + (1 if verb == "put-down" else 0),
            lambda k: self._distractor(k, verb, p, lm, path, taken, rng), taken)
        return None if distractors is None else (p, lm, distractors)

    def _distractor(
        self,
        kind: int,
        verb: str,
        p: np.ndarray,
        lm: np.ndarray | None,
        path: np.ndarray,
        taken: Sequence[np.ndarray],
        rng: np.random.Generator,
    ) -> np.ndarray | None:
        (x_lo, x_hi), (y_lo, y_hi) = DESK

        def ok(q: np.ndarray) -> bool:
            return (
                _on_desk(q)
                and all(np.linalg.norm(q - t) >= _OBJECT_GAP for t in taken)
                and float(np.min(np.linalg.norm(path - q, axis=1))) >= _PATH_GAP
            )

        for attempt in range(_ATTEMPTS):
            if kind == 0 and attempt < _ATTEMPTS // 2:
                # Near the middle of the path.
                mid = path[int(rng.uniform(0.3, 0.7) * (len(path) - 1))]
                ang = rng.uniform(0.0, 2.0 * math.pi)
                q = mid + rng.uniform(_PATH_GAP + 4.0, 50.0) * np.array(
                    [math.cos(ang), math.sin(ang)]
                )
                q[1] = min(max(q[1], y_lo), y_hi)
            elif kind == 1 and attempt < _ATTEMPTS // 2:
                # On the other side of the trajector from the landmark.
                away = (
                    (1.0 if p[0] >= lm[0] else -1.0)
                    if lm is not None
                    else float(rng.choice([-1, 1]))
                )
                q = p + np.array([away * rng.uniform(35.0, 110.0), rng.uniform(-40.0, 40.0)])
            else:
                q = np.array([rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)])
            if ok(q):
                return q
        return None


def _timed(
    path: np.ndarray,
    base: float,
    per_unit: float,
    rng: np.random.Generator,
    frames_range: tuple[int, int] = (_MIN_FRAMES, _MAX_FRAMES),
) -> tuple[np.ndarray, np.ndarray]:
    """Frames along ``path`` (K x m, any m) as a person moves: a few still frames,
    minimum-jerk speed with its peak moved a little early or late, a few still
    frames.  The moving part lasts ``base + per_unit * length`` seconds (plus
    0.12 s of spread), clipped so the whole takes ``frames_range`` frames.
    Returns the frames and, per frame, the fraction of the path's length done."""
    length = _path_length(path)
    seconds = base + per_unit * length + rng.normal(0.0, 0.12)
    n0, n1 = (int(k) for k in rng.integers(0, 4, size=2))
    lo, hi = frames_range
    moving = int(np.clip(round(seconds * FRAME_RATE), lo - n0 - n1, hi - n0 - n1))
    tau = np.linspace(0.0, 1.0, moving) ** rng.uniform(0.85, 1.15)
    s = _min_jerk(tau) * length
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    frames = np.stack([np.interp(s, cum, path[:, k]) for k in range(path.shape[1])], axis=1)
    done = _min_jerk(tau)
    return (
        np.vstack([np.repeat(frames[:1], n0, axis=0), frames, np.repeat(frames[-1:], n1, axis=0)]),
        np.concatenate([np.zeros(n0), done, np.ones(n1)]),
    )


def _distractors(
    count: int, draw: Any, taken: list[np.ndarray]
) -> list[np.ndarray] | None:
    """``count`` distractors, the k-th from ``draw(k)`` (None: no room), each added to
    ``taken`` as it comes; None when one finds no room."""
    out: list[np.ndarray] = []
    for k in range(count):
        q = draw(k)
        if q is None:
            return None
        out.append(q)
        taken.append(q)
    return out


def _tracking_noise(shape: tuple[int, ...], sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Stationary AR(1) noise, correlation ``_NOISE_CORRELATION`` between frames, std ``sigma``."""
    rho = _NOISE_CORRELATION
    white = rng.normal(0.0, sigma, size=shape)
    out = np.empty(shape)
    out[0] = white[0]
    gain = math.sqrt(1.0 - rho * rho)
    for t in range(1, shape[0]):
        out[t] = rho * out[t - 1] + gain * white[t]
    return out


class _NoRoom(Exception):
    """A drawn motion would leave the image."""


# --------------------------------------------------------------------------- two landmarks


def _segment_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance of point ``q`` from the segment ``a b``."""
    ab = b - a
    t = float(np.clip(np.dot(q - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(q - (a + t * ab)))


def _pair_axes(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Midpoint of ``a`` and ``b``, the unit vector along ``a -> b`` and its normal."""
    along = (b - a) / float(np.linalg.norm(b - a))
    return 0.5 * (a + b), along, np.array([-along[1], along[0]])


class PairDemonstrator(Demonstrator):
    """The simulated demonstrator of :class:`Demonstrator` performing the verbs
    of :data:`PAIR_VERBS`, which refer to a pair of landmarks (module docstring).

    Parameters are those of :class:`Demonstrator`.  Its scenes, demonstrations
    and samples name the two landmarks ``(A, B)`` where the seven verbs name
    one landmark.
    """

    verbs: ClassVar[tuple[str, ...]] = PAIR_VERBS
    natural_frame: ClassVar[Mapping[str, str]] = PAIR_NATURAL_FRAME
    #: No verb of it refers to a single landmark.
    landmark_verbs: ClassVar[frozenset[str]] = frozenset()
    _name: ClassVar[str] = "PairDemonstrator"

    # ------------------------------------------------------------------ checks

    @classmethod
    def _check_count(cls, n_objects: Any, verb: str, where: str) -> None:
        if (
            isinstance(n_objects, bool)
            or not isinstance(n_objects, (int, np.integer))
            or not (3 <= n_objects <= 6)
        ):
            fail(where, "n_objects", f"an integer from 3 to 6 for {verb!r} (trajector and "
                 "the two landmarks included)", repr(n_objects))

    @classmethod
    def _check_pair(cls, verb: Any, scene: Any, trajector: Any, landmarks: Any,
                    where: str) -> np.ndarray:
        """Check the arguments of :meth:`demonstrate`; the landmarks' positions (2 x 2)."""
        cls._check_verb(verb, where)
        if not isinstance(scene, Scene):
            fail(where, "scene", "a Scene", type(scene).__name__, TypeError)
        if scene.m != 2:
            fail(where, "scene", "a 2-D scene (the image plane)", f"m = {scene.m}")
        if not isinstance(trajector, str) or trajector not in scene.objects:
            fail(where, "trajector", f"one of {list(scene.objects)}", repr(trajector))
        frame = cls.natural_frame[verb]
        others = [k for k in scene.objects if k != trajector]
        if not isinstance(landmarks, (tuple, list)):
            fail(where, "landmarks", f"a pair (A, B) of object ids for {verb!r} ({frame}, "
                 "needs two landmarks)", repr(landmarks), TypeError)
        if len(landmarks) != 2:
            fail(where, "landmarks", f"two object ids (A, B) for {verb!r} ({frame})",
                 f"{len(landmarks)}: {list(landmarks)!r}")
        for k in landmarks:
            if isinstance(k, str) and k == trajector:
                fail(where, "landmarks", "two objects other than the trajector",
                     f"the trajector {k!r} in {list(landmarks)!r}")
            if not isinstance(k, str) or k not in scene.objects:
                fail(where, "landmarks", f"ids among {others}", f"{k!r} in {list(landmarks)!r}")
        if landmarks[0] == landmarks[1]:
            fail(where, "landmarks", "two distinct objects", repr(list(landmarks)))
        x0 = scene.objects[trajector]
        pair = np.stack([scene.objects[landmarks[0]], scene.objects[landmarks[1]]])
        if np.linalg.norm(pair[1] - pair[0]) < 1.0:
            fail(where, "landmarks", "two objects apart (their midpoint and direction make "
                 f"the {frame} frame)", f"{list(landmarks)!r} at the same position")
        for k, q in zip(landmarks, pair):
            if np.linalg.norm(x0 - q) < 1.0:
                fail(where, "landmarks", "objects apart from the trajector",
                     f"{k!r} at the trajector's position")
        if verb == "pass-between":
            mid, _, normal = _pair_axes(pair[0], pair[1])
            if abs(float(np.dot(x0 - mid, normal))) < 1.0:
                fail(where, "trajector", f"an object off the line through {landmarks[0]!r} "
                     f"and {landmarks[1]!r} for 'pass-between' (it passes between them to "
                     "the other side)", f"{trajector!r} on that line")
        return pair

    # ------------------------------------------------------------------ motions

    def _motion_path(
        self, verb: str, p: np.ndarray, lm: np.ndarray | None, rng: np.random.Generator
    ) -> np.ndarray:
        """A dense clean path (K x 2) from ``p``; ``lm`` holds A and B (2 x 2)."""
        assert lm is not None
        a, b = lm
        mid, along, normal = _pair_axes(a, b)
        if verb == "place-between":
            end = mid + rng.normal(0.0, 1.5, size=2)
            # Lift clear of the three objects, carry, come down between A and B from above.
            lift = rng.uniform(20.0, 40.0)
            above = rng.uniform(32.0, 46.0)
            p1 = np.array(
                [p[0] + rng.uniform(0.05, 0.25) * (end[0] - p[0]), max(p[1], a[1], b[1]) + lift]
            )
            p2 = end + np.array([rng.normal(0.0, 3.0), above])
            path = _bezier(p, p1, p2, end)
        elif verb == "pass-between":
            side = 1.0 if float(np.dot(p - mid, normal)) >= 0.0 else -1.0
            end = mid - side * (PASS_DISTANCE + rng.normal(0.0, 3.0)) * normal
            end = end + rng.normal(0.0, 2.0) * along
            s = np.linspace(0.0, 1.0, 200)[:, None]
            line = p + s * (end - p)
            sideways = np.array([-(end - p)[1], (end - p)[0]]) / max(
                np.linalg.norm(end - p), 1e-9
            )
            bump = np.sin(np.pi * s) * (
                rng.uniform(1.0, 5.0) * np.array([0.0, 1.0]) + rng.normal(0.0, 3.0) * sideways
            )
            path = line + bump
        else:
            raise AssertionError(verb)
        # The moved object goes round A and B, never through them.
        for q in (a, b):
            if float(np.min(np.linalg.norm(path - q, axis=1))) < _PAIR_CLEARANCE:
                raise _NoRoom()
        return path

    # ------------------------------------------------------------------ public API

    def demonstrate(  # type: ignore[override]
        self,
        verb: str,
        scene: Scene,
        trajector: str,
        landmarks: Sequence[str],
        *,
        id: str | None = None,
    ) -> Demonstration:
        """Perform ``verb`` on ``trajector`` relative to the pair ``landmarks = (A, B)``.

        ``landmarks`` are two distinct ids of objects of ``scene`` other than
        the trajector, at different positions; the scene must be 2-D.  The
        returned demonstration's scene has the trajector at the first
        measured frame ``x(0)``.  Raises ``ValueError`` if the placement
        leaves no room for the motion inside the image, no way between A and
        B that keeps clear of them, or no free place to end.
        """
        where = f"{self._name}.demonstrate"
        pair = self._check_pair(verb, scene, trajector, landmarks, where)
        p = np.array(scene.objects[trajector], dtype=float)
        others = [q for k, q in scene.objects.items() if k != trajector]
        for _ in range(_ATTEMPTS):
            drawn = self._draw(verb, p, pair, self.rng)
            # It is put down where no other object stands.
            if drawn is not None and all(
                np.linalg.norm(drawn[0][-1] - q) >= _OBJECT_GAP for q in others
            ):
                frames = drawn[1]
                return Demonstration(
                    verb, trajector, frames, scene.replace_object(trajector, frames[0]), id=id
                )
        fail(where, "scene", f"a placement of trajector {trajector!r} and landmarks "
             f"{list(landmarks)!r} that leaves room for the motion of {verb!r} inside the "
             f"{IMAGE_SIZE[0]}x{IMAGE_SIZE[1]} image, {_PAIR_CLEARANCE:g} px clear of the "
             f"landmarks and ending {_OBJECT_GAP:g} px from every other object",
             f"none in {_ATTEMPTS} attempts")

    def scene(  # type: ignore[override]
        self, verb: str, n_objects: int | None = None
    ) -> tuple[Scene, str, tuple[str, str]]:
        """A scene suited to ``verb``: ``(scene, trajector id, (A id, B id))``.

        ``n_objects``: 3 to 6, trajector and landmarks included (default 3,
        4 or 5 with mean 3.6).  Object ids are ``obj1 .. objN`` in random
        order.
        """
        where = f"{self._name}.scene"
        self._check_verb(verb, where)
        rng = self.rng
        if n_objects is None:
            n_objects = int(
                rng.choice(list(_PAIR_COUNT_PROBS), p=list(_PAIR_COUNT_PROBS.values()))
            )
        self._check_count(n_objects, verb, where)
        p, pair, distractors = self._placement(
            lambda: self._place_pair(verb, n_objects, rng), verb, n_objects, where)
        names = [f"obj{k + 1}" for k in rng.permutation(n_objects)]
        positions = [p, pair[0], pair[1]] + distractors
        objects = dict(sorted(zip(names, positions), key=lambda t: int(t[0][3:])))
        return Scene(objects, self._center), names[0], (names[1], names[2])

    def sample(  # type: ignore[override]
        self, verb: str, n_objects: int | None = None, *, id: str | None = None
    ) -> Sample:
        """A new scene and a demonstration in it, with its truth (the verb's
        frame at the pair) and generation request."""
        scene, traj, pair = self.scene(verb, n_objects)
        demo = self.demonstrate(verb, scene, traj, pair, id=id)
        truth = GroundTruth(self.natural_frame[verb], pair)  # type: ignore[arg-type]
        request = GenerationRequest(verb, demo.scene, traj, pair, id=id)  # type: ignore[arg-type]
        return Sample(demo, truth, request)

    # ------------------------------------------------------------------ placement

    def _place_pair(
        self, verb: str, n_objects: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]] | None:
        """Start, A and B (2 x 2) and the distractors of one placement, or None."""
        (x_lo, x_hi), (y_lo, y_hi) = DESK
        gap = rng.uniform(90.0, 220.0) if verb == "place-between" else rng.uniform(60.0, 140.0)
        angle = rng.uniform(0.0, 2.0 * math.pi)
        ab = gap * np.array([math.cos(angle), math.sin(angle)])
        # A where both A and B = A + ab rest on the desk.
        lo = np.array([x_lo, y_lo]) - np.minimum(ab, 0.0)
        hi = np.array([x_hi, y_hi]) - np.maximum(ab, 0.0)
        if np.any(lo > hi):
            return None
        a = rng.uniform(lo, hi)
        b = a + ab
        mid, along, normal = _pair_axes(a, b)
        if verb == "place-between":
            angle = rng.uniform(0.0, 2.0 * math.pi)
            p = mid + rng.uniform(50.0, 150.0) * np.array([math.cos(angle), math.sin(angle)])
            if min(float(np.linalg.norm(p - a)), float(np.linalg.norm(p - b)),
                   _segment_distance(p, a, b)) < 40.0:
                return None  # not at A or B, nor already between them
        else:
            side = float(rng.choice([-1, 1]))
            p = mid + side * rng.uniform(45.0, 90.0) * normal + rng.uniform(-10.0, 10.0) * along
        if not _on_desk(p):
            return None
        pair = np.stack([a, b])
        drawn = self._draw(verb, p, pair, rng)
        if drawn is None:
            return None
        path = drawn[0]
        if not _inside(path, _BORDER + 4.0) or not _on_desk(path[-1]):
            return None
        taken = [p, a, b, path[-1]]  # where the trajector comes to rest stays free
        distractors = _distractors(
            n_objects - 3,
            lambda k: self._distractor(k, verb, p, mid, path, taken, rng), taken)
        return None if distractors is None else (p, pair, distractors)


# --------------------------------------------------------------------------- the experiment


@dataclass(frozen=True, eq=False)
class Experiment:
    """The paper's data sets (Table I) drawn from the demonstrator.

    Attributes
    ----------
    seed:
        The seed it was made from.
    ta9:
        TA-9: nine demonstrations per verb, verb by verb in :data:`VERBS`
        order.  :meth:`training` gives TA-L.
    test:
        RA-5: five demonstrations per verb in new placements.
    requests:
        One :class:`GenerationRequest` per RA-5 demonstration (same id, its
        scene, trajector and true landmark, or ``None`` for C3 verbs), to
        generate and compare with eq. 16.
    truth:
        Demonstration id -> :class:`GroundTruth` (true type and reference:
        an object id, or ``"x0"`` for C3) for TA-9 and RA-5, kept apart.
    """

    seed: int
    ta9: tuple[Demonstration, ...]
    test: tuple[Demonstration, ...]
    requests: tuple[GenerationRequest, ...]
    truth: Mapping[str, GroundTruth]

    #: The verbs of the experiment, in the order of its data sets.
    verbs: ClassVar[tuple[str, ...]] = VERBS
    #: verb -> the frame it carries its invariant in (Table II).
    natural_frame: ClassVar[Mapping[str, str]] = NATURAL_FRAME

    def training(self, n: int) -> list[Demonstration]:
        """TA-n: the first ``n`` (1..9) demonstrations of every verb of TA-9."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 9:
            fail("Experiment.training", "n", "an integer from 1 to 9", repr(n))
        return take_per_verb(self.ta9, int(n))

    def by_verb(self, demos: Iterable[Demonstration]) -> dict[str, list[Demonstration]]:
        """Group demonstrations by verb, in :attr:`verbs` order."""
        out: dict[str, list[Demonstration]] = {v: [] for v in self.verbs}
        for d in demos:
            out.setdefault(d.verb, []).append(d)
        return out

    def save(self, path_dir: Any, *, overwrite: bool = False) -> None:
        """Write ``<path_dir>/TA-9`` and ``<path_dir>/RA-5`` datasets, each with its ground truth.

        TA-L is the first L demonstrations of every verb of ``TA-9`` in
        manifest order (:func:`rpdhmm.data.take_per_verb`).
        """
        root = Path(path_dir)
        for name, demos in (("TA-9", self.ta9), ("RA-5", self.test)):
            truth = {d.id: self.truth[d.id] for d in demos}  # type: ignore[index]
            save_dataset(root / name, demos, ground_truth=truth, overwrite=overwrite)


def make_experiment(seed: int = 0, *, noise_px: float = 1.5) -> Experiment:
    """Draw TA-9 and RA-5 (Table I) from the demonstrator, deterministically per ``seed``.

    Each (set, verb) pair has its own random stream, so TA-9 of one verb does
    not change when another verb's design changes.  TA-9 scenes of a verb have
    2, 3 (six times) or 4 (twice) objects in random order (3.1 on average)
    and the landmark on each side of the trajector at least four times.
    Demonstration ids: ``TA-<verb>-01 .. 09``, ``RA-<verb>-1 .. 5``.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        fail("make_experiment", "seed", "an integer >= 0", repr(seed))
    ta9, test, requests, truth = _draw_sets(
        int(seed), VERBS, lambda rng: Demonstrator(rng, noise_px=noise_px)
    )
    return Experiment(int(seed), ta9, test, requests, truth)


def _draw_sets(
    seed: int,
    verbs: Sequence[str],
    person: Any,
    salt: Sequence[int] = (),
    *,
    ta_counts: Sequence[int] = _TA_COUNTS,
    count_probs: Mapping[int, float] = _COUNT_PROBS,
    sides: bool = True,
) -> tuple[
    tuple[Demonstration, ...],
    tuple[Demonstration, ...],
    tuple[GenerationRequest, ...],
    Mapping[str, GroundTruth],
]:
    """TA-9 and RA-5 of ``verbs`` as :func:`make_experiment` draws them.

    ``person(rng)`` makes the demonstrator of one (set, verb) pair from its
    own random stream (seeded by ``[seed, set, verb index, *salt]``); it has
    ``sample(verb, n_objects, side=, id=)``, or ``sample(verb, n_objects,
    id=)`` when ``sides`` is false (no sides are then drawn).  The scenes of
    TA-9 have the object counts ``ta_counts`` in random order, those of RA-5
    counts drawn from ``count_probs`` (count -> probability).  Returns TA-9,
    RA-5, the requests of RA-5 and the ground truth of both.
    """
    ta9: list[Demonstration] = []
    test: list[Demonstration] = []
    requests: list[GenerationRequest] = []
    truth: dict[str, GroundTruth] = {}
    for set_code, (prefix, count, fmt) in enumerate((("TA", 9, "{:02d}"), ("RA", 5, "{:d}"))):
        for v_index, verb in enumerate(verbs):
            rng = np.random.default_rng(
                np.random.SeedSequence([int(seed), set_code, v_index, *salt])
            )
            demonstrator = person(rng)
            side_of: list[Any] = []
            if prefix == "TA":
                counts = list(rng.permutation(ta_counts))
                if sides:
                    side_of = list(rng.permutation([1] * 5 + [-1] * 4) * rng.choice([-1, 1]))
            else:
                counts = [
                    int(c)
                    for c in rng.choice(
                        list(count_probs), size=count, p=list(count_probs.values())
                    )
                ]
                if sides:
                    side_of = list(rng.permutation([1, 1, -1, -1, int(rng.choice([-1, 1]))]))
            for i in range(count):
                demo_id = f"{prefix}-{verb}-" + fmt.format(i + 1)
                side = {"side": int(side_of[i])} if sides else {}
                smp = demonstrator.sample(verb, int(counts[i]), id=demo_id, **side)
                truth[demo_id] = smp.truth
                if prefix == "TA":
                    ta9.append(smp.demonstration)
                else:
                    test.append(smp.demonstration)
                    requests.append(smp.request)
    return tuple(ta9), tuple(test), tuple(requests), MappingProxyType(truth)


@dataclass(frozen=True, eq=False)
class PairExperiment(Experiment):
    """TA-9 and RA-5 of the two-landmark verbs (:func:`make_pair_experiment`).

    As :class:`Experiment`, with the verbs of :data:`PAIR_VERBS`: each
    request and ground truth names the pair ``(A, B)`` of object ids as its
    reference, and every true type is C5 or C6 (:data:`PAIR_NATURAL_FRAME`).
    """

    verbs: ClassVar[tuple[str, ...]] = PAIR_VERBS
    natural_frame: ClassVar[Mapping[str, str]] = PAIR_NATURAL_FRAME


def make_pair_experiment(seed: int = 0, *, noise_px: float = 1.5) -> PairExperiment:
    """Draw TA-9 and RA-5 of :data:`PAIR_VERBS` from :class:`PairDemonstrator`,
    deterministically per ``seed``, as :func:`make_experiment` does (streams
    of their own, so the seven verbs' data do not change).  TA-9 scenes of a
    verb have 3 (five times), 4 (three times) or 5 objects in random order
    (3.6 on average), RA-5 scenes 3, 4 or 5 (probabilities 0.5, 0.4, 0.1).
    Demonstration ids: ``TA-<verb>-01 .. 09``, ``RA-<verb>-1 .. 5``.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        fail("make_pair_experiment", "seed", "an integer >= 0", repr(seed))
    ta9, test, requests, truth = _draw_sets(
        int(seed), PAIR_VERBS, lambda rng: PairDemonstrator(rng, noise_px=noise_px),
        salt=(2,), ta_counts=_PAIR_TA_COUNTS, count_probs=_PAIR_COUNT_PROBS, sides=False)
    return PairExperiment(int(seed), ta9, test, requests, truth)
