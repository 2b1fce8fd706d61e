"""Imported first by every benchmark, before numpy.

BLAS and OpenMP get one thread each (the environment must say so before
numpy is imported): the peers are timed on the one core rpdhmm's kernels use
unless a benchmark asks for more. When rpdhmm is not installed, the source
checkout's package (``python/``) is used.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

try:
    import rpdhmm  # noqa: F401
except ImportError:  # running from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
