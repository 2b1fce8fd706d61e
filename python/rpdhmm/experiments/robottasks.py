"""The clfd RoboTasks data set made into 3-D rpdhmm scenes, and its
leave-one-out evaluation with position and orientation.

RoboTasks (Auddy et al., "Continual Learning from Demonstration of Robotics
Skills"; MIT licence) holds 4 tasks (:data:`TASKS`) of 9 kinesthetic
demonstrations on a Franka Panda, 1000 samples each, columns
``px py pz qw qx qy qz`` (end-effector position, then a unit quaternion,
scalar first).  It is read from a folder outside the repository
(``clfd_robottasks/<task>.npy`` under the data folder, as the 2-D sets of
:mod:`rpdhmm.experiments.external`).  Every demonstration becomes a
:class:`rpdhmm.data.Demonstration` with m = 3: the end effector is the
trajector (id :data:`TRAJECTOR`), the end pose's position is the object
``"target"``, and distractors are added, so that a learner has to find which
object the motion refers to.  The quaternions are kept beside it
(:attr:`RoboTaskSet.orientations`), for the orientation error.

Sampling and units
------------------
* Every :data:`STRIDE`-th sample is kept (samples 0, 9, ..., 999): 112 frames
  per demonstration, both ends exact, the recorded values unchanged (no
  interpolation, so the quaternions stay unit and recorded).  112 frames is of
  the order of the paper's trajectories and of the 2-D external sets
  (72-219), and keeps a learning fold to seconds.
* The recorded positions (about -58 .. 68) are read as centimetres in the
  robot's base frame (x 33-68 in front of the base, z 15-56 above it, paths of
  55-105: a table-top workspace of the Panda) and scaled by :data:`SCALE` to
  millimetres, so every error is in mm.  z is up, the world vertical of the C2
  frame (:mod:`rpdhmm.frames`).

Placing the task
----------------
In the recording every demonstration of a task ends on the same point (the
object stood still), so a landmark at a fixed world position would be
indistinguishable from the workspace centre (C4) or from the start.  Each
demonstration is therefore placed as if its objects stood elsewhere on the
table: the whole demonstration (positions and orientations) is turned about
the vertical through its end point by a yaw uniform in
± :data:`YAW_RANGE` degrees and shifted horizontally by up to
:data:`SHIFT_RANGE` mm in x and y, deterministic per
``(seed, task, demonstration)``.  A rigid motion keeps the demonstration a
real one; only its placement changes.

Scenes
------
* The workspace centre (``x_center`` of eq. 7) is the centre of the bounding
  box of every trajectory of the placed task.
* ``"easy"``: 2 or 3 distractors uniformly in the bounding box of the scene's
  trajectory grown by :data:`BOX_MARGIN` mm on every side, each at least
  :data:`EASY_CLEARANCE` mm from every trajectory point, from the target and
  from the other distractors.
* ``"hard"``: the easy scene plus one distractor at :data:`NEAR_RADIUS`
  (30-70 mm) from the target in a uniformly random 3-D direction, at least
  :data:`NEAR_PATH_GAP` mm from every trajectory point.
* Deterministic per ``(seed, task, demonstration)``; the object order is
  shuffled.

Ground truth
------------
The reference is ``"target"``; its type is :data:`NATURAL_FRAME`, the frame at
the target in which the time-normalised demonstrations spread least
(:func:`rpdhmm.experiments.external.frame_spread`, measured on the data): C2,
whose first axis points from the target to the start and whose second is the
vertical, follows the task's yaw, which the camera axes of C1 do not.

Evaluation
----------
:func:`rpdhmm.experiments.harness.pose_leave_one_out`: fit on 8
demonstrations, generate for the held-out scene, measure the position error D
(eq. 16 in 3-D, mm) and, for a method that generates orientation, the mean
geodesic angle to the held-out orientations (degrees,
:func:`orientation_error`: :func:`rpdhmm.orientation.angle_between` after
resampling on normalised time by slerp).  A method's ``generate`` may return an
array of positions or an object with ``trajectory`` and, optionally,
``orientation`` (T, 4); a method with ``generate_pose(scene, trajector,
reference, n_frames, start_orientation)`` gets the held-out demonstration's
first orientation, as it gets the trajector's first position from the scene.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from .._validation import fail
from ..data import Demonstration, GroundTruth, Scene
from ..evaluation import orientation_error, resample_orientations
from ..orientation import multiply
from .external import PLACEMENTS, _easy_distractors, _min_dist

__all__ = [
    "BOX_MARGIN",
    "DATA_FOLDER",
    "EASY_CLEARANCE",
    "NATURAL_FRAME",
    "NEAR_PATH_GAP",
    "NEAR_RADIUS",
    "SCALE",
    "SHIFT_RANGE",
    "STRIDE",
    "TARGET",
    "TASKS",
    "TRAJECTOR",
    "YAW_RANGE",
    "RoboTaskSet",
    "load_robottask",
    "make_robottask",
    "orientation_error",
    "place_distractors_3d",
    "read_robottask",
    "resample_orientations",
]

#: The four tasks, in the data set's order.
TASKS = ("openbox", "bottle2shelf", "platestandingtolying", "pouring")
#: The folder under the data folder.
DATA_FOLDER = "clfd_robottasks"
#: The ids of the target object and of the trajector in every scene.
TARGET = "target"
TRAJECTOR = "hand"
#: Every STRIDE-th recorded sample is kept (module docstring).
STRIDE = 9
#: Recorded unit (cm) to mm.
SCALE = 10.0
#: Largest yaw of a placed task, degrees; largest horizontal shift, mm.
YAW_RANGE = 90.0
SHIFT_RANGE = 150.0
#: The distractor box grows the trajectory's bounding box by this, mm.
BOX_MARGIN = 100.0
#: Easy distractors keep this far from the path, the target and each other, mm.
EASY_CLEARANCE = 80.0
#: Range of the hard distractor's distance from the target, mm.
NEAR_RADIUS = (30.0, 70.0)
#: The hard distractor keeps this far from every trajectory point, mm.
NEAR_PATH_GAP = 20.0
_NEAR_OBJECT_GAP = 40.0
_ATTEMPTS = 5000
#: Intrinsic-frame type of the ground truth per task (module docstring).
NATURAL_FRAME: Mapping[str, str] = MappingProxyType({t: "C2" for t in TASKS})
_TASK_CODES = {name: 100 + k for k, name in enumerate(TASKS)}


# --------------------------------------------------------------------------- reading


def read_robottask(name: str, data_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Task ``name``'s recorded positions (9, 1000, 3, cm) and quaternions
    (9, 1000, 4), from ``data_dir/clfd_robottasks/<name>.npy``."""
    if name not in TASKS:
        fail("read_robottask", "name", f"one of {TASKS}", repr(name))
    root = Path(data_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: not a directory (expected the shared data folder)")
    path = root / DATA_FOLDER / f"{name}.npy"
    arr = np.load(path)
    if arr.ndim != 3 or arr.shape[2] != 7 or arr.shape[1] < 2:
        raise ValueError(f"{path}: expected an array (demos, samples, 7), got shape {arr.shape}")
    return np.array(arr[..., :3], dtype=float), np.array(arr[..., 3:], dtype=float)


# --------------------------------------------------------------------------- placing


def _yaw_matrix(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _place_task(positions: np.ndarray, quats: np.ndarray, rng: np.random.Generator):
    """Turn a demonstration about the vertical through its end and shift it
    (module docstring); returns positions, quaternions, yaw (rad), shift."""
    yaw = math.radians(rng.uniform(-YAW_RANGE, YAW_RANGE))
    shift = np.array([rng.uniform(-SHIFT_RANGE, SHIFT_RANGE),
                      rng.uniform(-SHIFT_RANGE, SHIFT_RANGE), 0.0])
    end = positions[-1]
    pos = (positions - end) @ _yaw_matrix(yaw).T + end + shift
    q_yaw = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    return pos, multiply(q_yaw, quats), yaw, shift


def place_distractors_3d(
    trajectory: np.ndarray,
    target: np.ndarray,
    placement: str,
    easy_rng: np.random.Generator,
    near_rng: np.random.Generator,
) -> list[np.ndarray]:
    """Distractor positions (mm) for one 3-D scene (module docstring), as
    :func:`rpdhmm.experiments.external.place_distractors` places them in 2-D:
    the easy ones from ``easy_rng``, the hard one from ``near_rng``."""
    if placement not in PLACEMENTS:
        fail("place_distractors_3d", "placement", f"one of {PLACEMENTS}", repr(placement))
    traj = np.asarray(trajectory, dtype=float)
    tgt = np.asarray(target, dtype=float)
    lo = traj.min(axis=0) - BOX_MARGIN
    hi = traj.max(axis=0) + BOX_MARGIN
    count = int(easy_rng.integers(2, 4))
    placed = _easy_distractors(lambda: easy_rng.uniform(lo, hi), count, traj, tgt,
                               EASY_CLEARANCE, "place_distractors_3d")
    if placement == "easy":
        return placed
    r_lo, r_hi = NEAR_RADIUS
    for _ in range(_ATTEMPTS):
        direction = near_rng.normal(size=3)
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        q = tgt + near_rng.uniform(r_lo, r_hi) * direction
        if _min_dist(q, traj) >= NEAR_PATH_GAP and _min_dist(q, np.array(placed)) >= \
                _NEAR_OBJECT_GAP:
            return [*placed, q]
    raise RuntimeError("place_distractors_3d: found no room for the distractor near the target")


# --------------------------------------------------------------------------- scenes


@dataclass(frozen=True, eq=False)
class RoboTaskSet:
    """One RoboTasks task made into 3-D scenes.

    ``demonstrations`` in recorded order (ids ``<task>-NN``, m = 3, mm),
    ``orientations`` their quaternions (T, 4) by id, ``truth`` their
    :class:`GroundTruth` (reference ``"target"``, type ``NATURAL_FRAME``),
    ``yaws`` (radians) and ``shifts`` (mm) how each was placed
    (module docstring).
    """

    name: str
    placement: str
    seed: int
    demonstrations: tuple[Demonstration, ...]
    orientations: Mapping[str, np.ndarray]
    truth: Mapping[str, GroundTruth]
    yaws: tuple[float, ...]
    shifts: tuple[tuple[float, float, float], ...]

    def references(self) -> list[str]:
        """The true reference of every demonstration, in order."""
        return [self.truth[d.id].reference for d in self.demonstrations]  # type: ignore[index]

    def __len__(self) -> int:
        return len(self.demonstrations)


def make_robottask(
    name: str,
    positions: Any,
    quaternions: Any,
    *,
    placement: str = "easy",
    seed: int = 0,
) -> RoboTaskSet:
    """Subsample, scale and place task ``name``'s recorded ``positions``
    (N, S, 3, cm) and ``quaternions`` (N, S, 4), and add distractors
    (module docstring)."""
    fn = "make_robottask"
    if name not in TASKS:
        fail(fn, "name", f"one of {TASKS}", repr(name))
    if placement not in PLACEMENTS:
        fail(fn, "placement", f"one of {PLACEMENTS}", repr(placement))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        fail(fn, "seed", "an integer >= 0", repr(seed))
    pos = np.asarray(positions, dtype=float)
    quat = np.asarray(quaternions, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 1 or pos.shape[1] < 2:
        fail(fn, "positions", "an (N >= 1, samples >= 2, 3) array", f"shape {pos.shape}")
    if quat.shape != pos.shape[:2] + (4,):
        fail(fn, "quaternions", f"shape {pos.shape[:2] + (4,)} (one per position)",
             f"shape {quat.shape}")
    keep = np.arange(0, pos.shape[1], STRIDE)
    if keep[-1] != pos.shape[1] - 1:
        keep = np.append(keep, pos.shape[1] - 1)
    placed = []
    for k in range(pos.shape[0]):
        seq = np.random.SeedSequence([int(seed), _TASK_CODES[name], k])
        place_seq, easy_seq, near_seq, order_seq = seq.spawn(4)
        p, q, yaw, shift = _place_task(SCALE * pos[k, keep], quat[k, keep],
                                       np.random.default_rng(place_seq))
        placed.append((p, q, yaw, shift, easy_seq, near_seq, order_seq))
    every = np.vstack([p for p, *_ in placed])
    center = ((every.min(axis=0) + every.max(axis=0)) / 2.0).tolist()
    demos, orientations, truth = [], {}, {}
    for k, (p, q, _, _, easy_seq, near_seq, order_seq) in enumerate(placed):
        target = p[-1].copy()
        distractors = place_distractors_3d(p, target, placement, np.random.default_rng(easy_seq),
                                           np.random.default_rng(near_seq))
        objects = [(TARGET, target)] + [(f"obj{i + 1}", d) for i, d in enumerate(distractors)]
        order = np.random.default_rng(order_seq).permutation(len(objects))
        scene_objects = {objects[i][0]: objects[i][1].tolist() for i in order}
        scene_objects[TRAJECTOR] = p[0].tolist()
        demo_id = f"{name}-{k + 1:02d}"
        demos.append(Demonstration(name, TRAJECTOR, p, Scene(scene_objects, center), id=demo_id,
                                   orientation=q))
        orientations[demo_id] = q
        truth[demo_id] = GroundTruth(NATURAL_FRAME[name], TARGET)
    return RoboTaskSet(
        name, placement, int(seed), tuple(demos), MappingProxyType(orientations),
        MappingProxyType(truth), tuple(float(y) for _, _, y, *_ in placed),
        tuple(tuple(float(v) for v in s) for _, _, _, s, *_ in placed),  # type: ignore[misc]
    )


def load_robottask(
    name: str, data_dir: str | Path, *, placement: str = "easy", seed: int = 0
) -> RoboTaskSet:
    """Read task ``name`` (:data:`TASKS`) from ``data_dir`` (the folder holding
    ``clfd_robottasks``) and make it into scenes."""
    pos, quat = read_robottask(name, data_dir)
    return make_robottask(name, pos, quat, placement=placement, seed=seed)


# --------------------------------------------------------------------------- evaluation


# resample_orientations and orientation_error are the library's
# (rpdhmm.evaluation), imported above and kept importable from here.
