"""rpdhmm: reference-point-dependent trajectory HMMs.

Learn object-manipulation verbs ("place-on", "jump-over", "raise", ...) from a
few demonstrations and generate smooth trajectories for new object placements
(Sugiura, Iwahashi, Kashioka, IROS 2011).
"""

from __future__ import annotations

from . import _core
from .delta import STANDARD_WINDOWS, DeltaWindows, features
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

__version__: str = _core.__version__

__all__ = [
    "FRAME_TYPES",
    "STANDARD_WINDOWS",
    "DeltaWindows",
    "Frame",
    "FrameType",
    "GenerationInput",
    "__version__",
    "candidate_features",
    "features",
    "generation_input",
    "make_frame",
    "model_to_world",
    "pin_start",
    "to_intrinsic",
    "to_world",
]
