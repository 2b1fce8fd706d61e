"""External demonstration data sets made into rpdhmm scenes.

Real demonstrations recorded by others, read from a folder outside the
repository (their licences do not allow copying them here; see the
``README.md`` of each data folder).  Each demonstration becomes a
:class:`rpdhmm.data.Demonstration`: the demonstrated point is the trajector
(id :data:`TRAJECTOR`), the task's target is the object ``"target"``, and
distractors are added around it, so that a learner has to find which object
the motion refers to.

Data sets (:data:`DATA_SETS`; ``data_dir`` is the folder holding the data
folders)
---------------------------------------------------------------------------
``reach_target``
    pbdlib-python GUI demos, ``pbdlib_python_tp_demos/reach_target_nopickle.npz``:
    9 mouse demos (72-92 samples) from a nearly fixed start to a target that
    moves widely; the target is frame 1's ``b``.
``tp_hmm_reg``
    pbdlib-python ``TPGMM/tp_hmm_reg*``: 8 demos (171-219 samples) moving a
    point next to a target placed left or right of the start; the target is
    frame 0's ``b`` (positions ``traj[:, :2] + b0``).
``kltpgmm_dch``, ``kltpgmm_izq``
    klTPGMM (Prados et al. 2024) ``datosDch`` / ``datosIzq``: 25 demos of 200
    samples each, start and end anywhere; the target is frame 2's ``b`` (the
    end frame; the trajectory ends exactly on it).

The original sampling is kept: 72-92 (reach_target), 171-219 (tp_hmm_reg)
and 200 (klTPGMM, recorded at 100 Hz) samples per demonstration, 2.4-7.3 s
at 30 frames/s, longer than the paper's 1-3 s but of the same order, and the
generation error D (eq. 16) resamples anyway.

Orientations: reach_target records its target frame turned (frame 1's ``A``
is a rotation R(ψ), ψ from -79° to 56°), and its motions arrive along that
heading (the last 40 % of every motion lies within a few units of the mean
in the target's turned frame, against 7-15 in C2's). Its scenes therefore
give the target its heading (an orientation in the image plane,
:func:`rpdhmm.frames.heading_orientation`) and every distractor a heading
drawn uniformly, deterministic per ``(seed, data set, demonstration)`` from a
stream of its own (positions and object order are as without). The other
sets record no heading (tp_hmm_reg: ``A`` the identity; klTPGMM's end
frame: a scaled matrix, not a rotation), and their scenes hold positions
only.

Workspace map
-------------
One map per data set, ``p -> s p + c`` (uniform scale, no rotation or flip,
so the aspect ratio and the y-up orientation are kept): the bounding box of
all trajectories and targets of the set is scaled to fit the 320 x 240 image
shrunk by :data:`MARGIN` pixels on every side, and centred in it
(:class:`WorkspaceMap`).

Distractors
-----------
Deterministic per ``(seed, data set, demonstration)``.

* ``"easy"``: 2 or 3 distractors uniformly in the image (at least
  :data:`OBJECT_BORDER` from its border), each at least
  :data:`EASY_CLEARANCE` px from every trajectory point, from the target and
  from the other distractors.
* ``"hard"``: the easy scene plus one distractor at
  :data:`NEAR_RADIUS` (8-20 px) from the target and at least
  :data:`NEAR_PATH_GAP` px from every trajectory point (so not on the path,
  nor on its end).

The object order in a scene is shuffled, so the target is not always first.

Ground truth
------------
The reference is ``"target"``.  Its type is the data set's
:data:`NATURAL_FRAME`. For reach_target it is the frame the data set
records, C1 turned with the target's heading (above). For the others it is
the frame at the target in which the time-normalised demonstrations spread
least (:func:`frame_spread`, measured on the data): C2 for klTPGMM, whose
targets are approached from every direction, and C1 for tp_hmm_reg, whose
end point sits a fixed offset above the target whichever side the motion
comes from.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from .._validation import fail
from ..data import DEFAULT_CENTER, Demonstration, GroundTruth, Scene
from ..evaluation import resample
from ..frames import heading_orientation, make_frame, reference_heading, to_intrinsic
from .demonstrator import IMAGE_SIZE

__all__ = [
    "DATA_SETS",
    "EASY_CLEARANCE",
    "MARGIN",
    "NATURAL_FRAME",
    "NEAR_PATH_GAP",
    "NEAR_RADIUS",
    "OBJECT_BORDER",
    "PLACEMENTS",
    "TARGET",
    "TRAJECTOR",
    "ExternalSet",
    "RawDemo",
    "WorkspaceMap",
    "frame_spread",
    "load_external",
    "make_scenes",
    "place_distractors",
    "read_raw",
]

#: Names of the data sets :func:`load_external` reads.
DATA_SETS = ("reach_target", "tp_hmm_reg", "kltpgmm_dch", "kltpgmm_izq")
#: Distractor placements.
PLACEMENTS = ("easy", "hard")
#: The id of the target object and of the trajector in every scene.
TARGET = "target"
TRAJECTOR = "hand"
#: Intrinsic-frame type of the ground truth per data set (module docstring).
NATURAL_FRAME: Mapping[str, str] = MappingProxyType(
    {"reach_target": "C1", "tp_hmm_reg": "C1", "kltpgmm_dch": "C2", "kltpgmm_izq": "C2"}
)
#: The data fill the image shrunk by this many pixels on every side.
MARGIN = 20.0
#: Distractors keep this far from the image border, px.
OBJECT_BORDER = 8.0
#: Easy distractors keep this far from the path, the target and each other, px.
EASY_CLEARANCE = 25.0
#: Range of the hard distractor's distance from the target, px.
NEAR_RADIUS = (8.0, 20.0)
#: The hard distractor keeps this far from every trajectory point, px.
NEAR_PATH_GAP = 6.0
#: It also keeps this far from the other distractors, px.
_NEAR_OBJECT_GAP = 12.0
_ATTEMPTS = 5000
_SET_CODES = {name: k for k, name in enumerate(DATA_SETS)}
_VERBS = {
    "reach_target": "reach-target",
    "tp_hmm_reg": "tp-hmm-reg",
    "kltpgmm_dch": "kltpgmm-dch",
    "kltpgmm_izq": "kltpgmm-izq",
}


class RawDemo(NamedTuple):
    """One demonstration in the data set's own units."""

    #: (T, 2) positions
    trajectory: np.ndarray
    #: (2,) target position
    target: np.ndarray
    #: where it came from (file stem or index)
    source: str
    #: the target's heading (radians) where the data set records the target
    #: frame's orientation, else None
    target_heading: float | None = None


# --------------------------------------------------------------------------- readers


def _read_reach_target(root: Path) -> list[RawDemo]:
    path = root / "pbdlib_python_tp_demos" / "reach_target_nopickle.npz"
    with np.load(path) as z:
        n = int(z["n_demos"])
        # Frame 1 (the target) is turned: its A is the rotation R(psi), constant in time.
        return [
            RawDemo(
                np.array(z[f"x_{i}"], dtype=float),
                np.array(z[f"b_{i}"][0, 1], dtype=float),
                f"reach_target[{i}]",
                float(math.atan2(z[f"A_{i}"][0, 1][1, 0], z[f"A_{i}"][0, 1][0, 0])),
            )
            for i in range(n)
        ]


def _read_tp_hmm_reg(root: Path) -> list[RawDemo]:
    folder = root / "pbdlib_python_tp_demos" / "TPGMM"
    out = []
    k = 0
    while (folder / f"tp_hmm_reg{k}.npy").is_file():
        traj = np.load(folder / f"tp_hmm_reg{k}.npy")
        b0 = np.load(folder / f"tp_hmm_reg_tp_0_d_{k}_b.npy").astype(float).reshape(2)
        out.append(RawDemo(traj[:, 0:2] + b0, b0, f"tp_hmm_reg{k}"))
        k += 1
    if not out:
        raise FileNotFoundError(f"{folder}: no tp_hmm_reg<k>.npy files")
    return out


def _read_kltpgmm(root: Path, side: str) -> list[RawDemo]:
    folder = root / "kltpgmm_tp_demos" / f"datos{side}"
    out = []
    k = 1
    while (folder / f"sample{k}_Data.txt.gz").is_file():
        data = np.loadtxt(folder / f"sample{k}_Data.txt.gz", delimiter=",")
        b2 = np.loadtxt(folder / f"sample{k}_frame2_b.txt.gz", delimiter=",")
        out.append(
            RawDemo(
                np.ascontiguousarray(data[1:3].T),
                np.array(b2[1:3, 0], dtype=float),
                f"datos{side}/sample{k}",
            )
        )
        k += 1
    if not out:
        raise FileNotFoundError(f"{folder}: no sample<k>_Data.txt.gz files")
    return out


def read_raw(name: str, data_dir: str | Path) -> list[RawDemo]:
    """The demonstrations of data set ``name`` in their own units."""
    if name not in DATA_SETS:
        fail("read_raw", "name", f"one of {DATA_SETS}", repr(name))
    root = Path(data_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: not a directory (expected the shared data folder)")
    if name == "reach_target":
        return _read_reach_target(root)
    if name == "tp_hmm_reg":
        return _read_tp_hmm_reg(root)
    return _read_kltpgmm(root, "Dch" if name == "kltpgmm_dch" else "Izq")


# --------------------------------------------------------------------------- workspace map


@dataclass(frozen=True)
class WorkspaceMap:
    """``p -> scale * p + offset``: a data set's units to image pixels."""

    scale: float
    offset: tuple[float, float]

    @classmethod
    def fit(
        cls, points: np.ndarray, size: Sequence[float] = IMAGE_SIZE, margin: float = MARGIN
    ) -> WorkspaceMap:
        """The map that fits the bounding box of ``points`` (n, 2) into the
        image of ``size`` shrunk by ``margin``, centred, aspect ratio kept."""
        pts = np.asarray(points, dtype=float)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        extent = np.maximum(hi - lo, 1e-12)
        room = np.asarray(size, dtype=float) - 2.0 * margin
        scale = float(np.min(room / extent))
        offset = np.asarray(size, dtype=float) / 2.0 - scale * (lo + hi) / 2.0
        return cls(scale, (float(offset[0]), float(offset[1])))

    def __call__(self, points: Any) -> np.ndarray:
        return self.scale * np.asarray(points, dtype=float) + np.asarray(self.offset)


# --------------------------------------------------------------------------- distractors


def _inside(p: np.ndarray, border: float) -> bool:
    w, h = IMAGE_SIZE
    return border <= p[0] <= w - border and border <= p[1] <= h - border


def _min_dist(p: np.ndarray, points: np.ndarray) -> float:
    if len(points) == 0:
        return math.inf
    return float(np.min(np.linalg.norm(points - p, axis=1)))


def _easy_distractors(draw, count: int, traj: np.ndarray, tgt: np.ndarray, clearance: float,
                      fn: str) -> list[np.ndarray]:
    """``count`` points from ``draw()`` (rejection sampling), each at least
    ``clearance`` from every point of ``traj``, from ``tgt`` and from the
    others (m = 2 or 3).  Raises ``RuntimeError`` naming ``fn`` when there is no room."""
    placed: list[np.ndarray] = []
    for _ in range(_ATTEMPTS):
        if len(placed) == count:
            break
        q = draw()
        if (
            _min_dist(q, traj) >= clearance
            and np.linalg.norm(q - tgt) >= clearance
            and _min_dist(q, np.array(placed).reshape(-1, traj.shape[1])) >= clearance
        ):
            placed.append(q)
    if len(placed) < count:
        raise RuntimeError(f"{fn}: found room for {len(placed)} of {count} easy distractors")
    return placed


def place_distractors(
    trajectory: np.ndarray,
    target: np.ndarray,
    placement: str,
    easy_rng: np.random.Generator,
    near_rng: np.random.Generator,
) -> list[np.ndarray]:
    """Distractor positions (pixels) for one scene (module docstring).

    The easy distractors come from ``easy_rng`` alone and the hard one from
    ``near_rng``, so a hard scene is its easy scene plus one object.  Raises
    ``RuntimeError`` when no placement is found.
    """
    if placement not in PLACEMENTS:
        fail("place_distractors", "placement", f"one of {PLACEMENTS}", repr(placement))
    traj = np.asarray(trajectory, dtype=float)
    tgt = np.asarray(target, dtype=float)
    w, h = IMAGE_SIZE

    def draw() -> np.ndarray:
        return np.array(
            [
                easy_rng.uniform(OBJECT_BORDER, w - OBJECT_BORDER),
                easy_rng.uniform(OBJECT_BORDER, h - OBJECT_BORDER),
            ]
        )

    placed = _easy_distractors(draw, int(easy_rng.integers(2, 4)), traj, tgt, EASY_CLEARANCE,
                               "place_distractors")
    if placement == "easy":
        return placed
    lo, hi = NEAR_RADIUS
    for _ in range(_ATTEMPTS):
        angle = near_rng.uniform(0.0, 2.0 * math.pi)
        radius = near_rng.uniform(lo, hi)
        q = tgt + radius * np.array([math.cos(angle), math.sin(angle)])
        if (
            _inside(q, OBJECT_BORDER)
            and _min_dist(q, traj) >= NEAR_PATH_GAP
            and _min_dist(q, np.array(placed)) >= _NEAR_OBJECT_GAP
        ):
            return [*placed, q]
    raise RuntimeError("place_distractors: found no room for the distractor near the target")


# --------------------------------------------------------------------------- scenes


@dataclass(frozen=True, eq=False)
class ExternalSet:
    """An external data set made into scenes.

    ``demonstrations`` in source order (ids ``<name>-NN``), ``truth`` their
    :class:`GroundTruth` (reference ``"target"``, type
    ``NATURAL_FRAME[name]``), kept apart; ``workspace`` the map from the data
    set's units to pixels; ``sources`` where each demonstration came from.
    """

    name: str
    placement: str
    seed: int
    demonstrations: tuple[Demonstration, ...]
    truth: Mapping[str, GroundTruth]
    workspace: WorkspaceMap
    sources: tuple[str, ...]

    def references(self) -> list[str]:
        """The true reference of every demonstration, in order."""
        return [self.truth[d.id].reference for d in self.demonstrations]  # type: ignore[index]

    def __len__(self) -> int:
        return len(self.demonstrations)


def make_scenes(
    name: str, raw: Sequence[RawDemo], *, placement: str = "easy", seed: int = 0
) -> ExternalSet:
    """Scale ``raw`` demonstrations of data set ``name`` to the image and
    place distractors (module docstring)."""
    if name not in DATA_SETS:
        fail("make_scenes", "name", f"one of {DATA_SETS}", repr(name))
    if placement not in PLACEMENTS:
        fail("make_scenes", "placement", f"one of {PLACEMENTS}", repr(placement))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        fail("make_scenes", "seed", "an integer >= 0", repr(seed))
    if not raw:
        fail("make_scenes", "raw", "at least one demonstration", "none")
    wmap = WorkspaceMap.fit(np.vstack([np.vstack([r.trajectory, r.target[None]]) for r in raw]))
    demos = []
    truth = {}
    frame_type = NATURAL_FRAME[name]
    for k, r in enumerate(raw):
        traj = wmap(r.trajectory)
        target = wmap(r.target)
        easy_seq, near_seq, order_seq, heading_seq = np.random.SeedSequence(
            [int(seed), _SET_CODES[name], k]
        ).spawn(4)
        distractors = place_distractors(
            traj,
            target,
            placement,
            np.random.default_rng(easy_seq),
            np.random.default_rng(near_seq),
        )
        objects = [(TARGET, target)] + [(f"obj{i + 1}", q) for i, q in enumerate(distractors)]
        order = np.random.default_rng(order_seq).permutation(len(objects))
        scene_objects = {objects[i][0]: objects[i][1].tolist() for i in order}
        scene_objects[TRAJECTOR] = traj[0].tolist()
        orientations = None
        if r.target_heading is not None:
            # The map neither turns nor flips, so the heading is kept; every
            # distractor is an object turned some way too.
            turns = np.random.default_rng(heading_seq).uniform(-math.pi, math.pi,
                                                               len(distractors))
            orientations = {TARGET: heading_orientation(r.target_heading)}
            orientations.update({f"obj{i + 1}": heading_orientation(h)
                                 for i, h in enumerate(turns)})
        demo_id = f"{name}-{k + 1:02d}"
        demos.append(
            Demonstration(
                _VERBS[name], TRAJECTOR, traj,
                Scene(scene_objects, DEFAULT_CENTER, orientations), id=demo_id
            )
        )
        truth[demo_id] = GroundTruth(frame_type, TARGET)
    return ExternalSet(
        name,
        placement,
        int(seed),
        tuple(demos),
        MappingProxyType(truth),
        wmap,
        tuple(r.source for r in raw),
    )


def load_external(
    name: str, data_dir: str | Path, *, placement: str = "easy", seed: int = 0
) -> ExternalSet:
    """Read data set ``name`` (:data:`DATA_SETS`) from ``data_dir`` (the
    folder holding ``pbdlib_python_tp_demos`` and ``kltpgmm_tp_demos``) and
    make it into scenes with the given distractor ``placement``."""
    return make_scenes(name, read_raw(name, data_dir), placement=placement, seed=seed)


def frame_spread(
    demos: Sequence[Demonstration], references: Sequence[str], frame_type: str, n_samples: int = 100
) -> float:
    """How much the demonstrations differ in a frame: the mean over normalised
    time of the RMS distance to the mean trajectory, with every demonstration
    resampled to ``n_samples`` and expressed in its ``frame_type`` frame at its
    reference (used to choose :data:`NATURAL_FRAME`)."""
    local = []
    for d, r in zip(demos, references):
        frame = make_frame(frame_type, d.x0, d.reference_point(r), d.center,
                           heading=reference_heading(d.scene, r))
        local.append(resample(to_intrinsic(d.trajectory, frame), n_samples))
    arr = np.array(local)
    return float(np.mean(np.sqrt(arr.var(axis=0).sum(axis=-1))))
