"""rpdhmm: reference-point-dependent trajectory HMMs.

Learn object-manipulation verbs ("place-on", "jump-over", "raise", ...) from a
few demonstrations and generate smooth trajectories for new object placements
(Sugiura, Iwahashi, Kashioka, IROS 2011).
"""

from __future__ import annotations

from . import _core
from .delta import STANDARD_WINDOWS, DeltaWindows, features
from .hmm import EMResult, LeftToRightHMM

__version__: str = _core.__version__

__all__ = [
    "STANDARD_WINDOWS",
    "DeltaWindows",
    "EMResult",
    "LeftToRightHMM",
    "__version__",
    "features",
]
