"""Data model and dataset files for reference-point-dependent trajectory HMMs.

The objects of the paper's Sec. III (Sugiura, Iwahashi, Kashioka, IROS 2011),
in :mod:`rpdhmm.data.types`:

* :class:`Scene` -- named objects with positions ``x in R^m`` (m = 2: image
  pixels, y up; m = 3 works too) and the workspace centre ``x_center``.
* :class:`Demonstration` -- one training sample ``V = (Xi, O_S)`` of eq. 1:
  the verb (motion label), the trajector id, its trajectory
  ``x_1 .. x_T`` (a T x m array) and the scene at the start.
* :class:`GenerationRequest` -- a verb, a scene, a trajector and a reference
  to generate a motion for (Sec. IV, eq. 10-11).
* :class:`GroundTruth` -- the true intrinsic-frame type and reference of a
  demonstration, kept apart from the demonstrations for evaluation.

Convention for the trajector.  The trajector is one of the scene's objects and
its position in the scene *is* ``x(0)``, the first row of the trajectory.  The
static objects ``O_S`` of eq. 1 are the scene's other objects
(:attr:`Demonstration.static_objects`), and the reference-point candidates of
eq. 7 are ``O_R = O_S + {x(0)} + {x_center}``
(:meth:`Demonstration.reference_candidates`), named by the object ids plus the
reserved names ``"x0"`` and ``"center"``.  No object may use a reserved name.

Files (:mod:`rpdhmm.data.files`, documented in ``docs/dataset_format.md``): a
dataset is a directory with ``manifest.json``, one CSV file per trajectory
and, optionally, ``ground_truth.json``.  Writing then reading gives back
exactly the same floating-point values.  Every write is atomic (temporary file
or directory, then rename), so a reader never sees a half-written file.

Every invalid input raises :class:`DataError` (a ``ValueError``) or
:class:`DataTypeError` (also a ``TypeError``) whose message names the file
(when there is one), the demonstration and the field, what was expected and
what was found.  The parts are also available as attributes.
"""

from __future__ import annotations

from .files import (
    DATASET_FORMAT,
    DATASET_VERSION,
    GROUND_TRUTH_FORMAT,
    GROUND_TRUTH_VERSION,
    SCENE_FORMAT,
    SCENE_VERSION,
    load_dataset,
    load_ground_truth,
    load_scene,
    read_trajectory_csv,
    save_dataset,
    save_ground_truth,
    save_scene,
    write_trajectory_csv,
)

# The file names of a dataset directory, public but not in ``__all__``.
from .files import GROUND_TRUTH_NAME as GROUND_TRUTH_NAME
from .files import MANIFEST_NAME as MANIFEST_NAME
from .files import TRAJECTORY_DIR as TRAJECTORY_DIR
from .types import (
    DEFAULT_CENTER,
    FRAME_TYPES,
    RESERVED_REFERENCES,
    DataError,
    DataTypeError,
    Demonstration,
    GenerationRequest,
    GroundTruth,
    Scene,
    take_per_verb,
)

__all__ = [
    "DATASET_FORMAT",
    "DATASET_VERSION",
    "DEFAULT_CENTER",
    "FRAME_TYPES",
    "GROUND_TRUTH_FORMAT",
    "GROUND_TRUTH_VERSION",
    "RESERVED_REFERENCES",
    "SCENE_FORMAT",
    "SCENE_VERSION",
    "DataError",
    "DataTypeError",
    "Demonstration",
    "GenerationRequest",
    "GroundTruth",
    "Scene",
    "load_dataset",
    "load_ground_truth",
    "load_scene",
    "read_trajectory_csv",
    "save_dataset",
    "save_ground_truth",
    "save_scene",
    "take_per_verb",
    "write_trajectory_csv",
]
