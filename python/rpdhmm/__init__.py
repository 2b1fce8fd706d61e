"""rpdhmm: reference-point-dependent trajectory HMMs.

Learn object-manipulation verbs ("place-on", "jump-over", "raise", ...) from a
few demonstrations and generate smooth trajectories for new object placements
(Sugiura, Iwahashi, Kashioka, IROS 2011).

The paper's concepts each live in the module named after them:
:mod:`rpdhmm.delta` (delta windows, eq. 3-6), :mod:`rpdhmm.hmm` (the
left-to-right HMM, eq. 8-9), :mod:`rpdhmm.frames` (intrinsic coordinate
systems C1-C4, the pair frames C5 and C6, and the transformation to the world, eq. 12-15),
:mod:`rpdhmm.generator` (maximum-likelihood trajectory generation, eq. 24),
:mod:`rpdhmm.learner` (type, reference and state-count selection, eq. 8),
:mod:`rpdhmm.demonstrator` (the embedded stand-in for the paper's subject)
and :mod:`rpdhmm.robot` (the PA-10 arm, imported on first use because it
needs Pinocchio).
"""

from __future__ import annotations

from . import _core, _moved
from .data import (
    DataError,
    DataTypeError,
    Demonstration,
    GenerationRequest,
    GroundTruth,
    Scene,
    load_dataset,
    load_ground_truth,
    load_scene,
    read_pose_csv,
    read_trajectory_csv,
    save_dataset,
    save_ground_truth,
    save_scene,
    take_per_verb,
    write_trajectory_csv,
)
from .delta import STANDARD_WINDOWS, DeltaWindows, features
from .evaluation import generation_error, orientation_error, resample, resample_orientations
from .frames import (
    FRAME_TYPES,
    Frame,
    FrameType,
    GenerationInput,
    candidate_features,
    generation_input,
    make_frame,
    model_to_world,
    pin_start,
    to_intrinsic,
    to_world,
)
from .generator import (
    Obstacle,
    TrajectoryDistribution,
    ViaPoint,
    mlpg,
    mlpg_states,
    precisions_from_covariances,
)
from .hmm import LeftToRightHMM
from .learner import LearnerConfig, VerbReport, learn
from .model import Generated, Model, ModelFormatError, Recognition, VerbModel

__version__: str = _core.__version__


def build_info() -> dict:
    """How the compiled kernels were built: ``version``, ``native`` (compiled
    for the build machine's CPU, as ``scripts/setup.sh`` does), ``simd``
    (Eigen's instruction sets), ``fma``, ``eigen`` (its version), ``cholmod``.
    Results are bit-identical run to run and thread to thread in every build;
    builds with different instruction sets may differ in the last bits."""
    return dict(_core.build_info())


_moved.install()


def __getattr__(name: str):
    import importlib

    if name in ("robot", "plotting", "experiments", "orientation"):  # imported on first use
        return importlib.import_module(f".{name}", __name__)
    return _moved.attribute(name)


__all__ = [
    "FRAME_TYPES",
    "STANDARD_WINDOWS",
    "DataError",
    "DataTypeError",
    "DeltaWindows",
    "Demonstration",
    "Frame",
    "FrameType",
    "Generated",
    "GenerationInput",
    "GenerationRequest",
    "GroundTruth",
    "LearnerConfig",
    "LeftToRightHMM",
    "Model",
    "ModelFormatError",
    "Obstacle",
    "Recognition",
    "Scene",
    "TrajectoryDistribution",
    "VerbModel",
    "VerbReport",
    "ViaPoint",
    "__version__",
    "build_info",
    "candidate_features",
    "features",
    "generation_error",
    "generation_input",
    "learn",
    "load_dataset",
    "load_ground_truth",
    "load_scene",
    "make_frame",
    "mlpg",
    "mlpg_states",
    "model_to_world",
    "orientation_error",
    "pin_start",
    "precisions_from_covariances",
    "read_pose_csv",
    "read_trajectory_csv",
    "resample",
    "resample_orientations",
    "save_dataset",
    "save_ground_truth",
    "save_scene",
    "take_per_verb",
    "to_intrinsic",
    "to_world",
    "write_trajectory_csv",
]
