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

from . import files, types
from .files import *  # noqa: F403
from .files import GROUND_TRUTH_NAME, MANIFEST_NAME, TRAJECTORY_DIR  # noqa: F401 (public)
from .types import *  # noqa: F403

__all__ = [*types.__all__, *files.__all__]
