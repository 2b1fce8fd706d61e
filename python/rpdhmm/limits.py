"""The documented limits of what rpdhmm reads and computes.

Each limit is checked *before* the work or the allocation it bounds, and a
request beyond it raises a ``ValueError`` (``DataError`` / ``ModelFormatError``
for files) that names the file or argument, the limit and this module. The
values are module attributes read at every use, so a program that needs more
can raise one, e.g. ``rpdhmm.limits.MAX_INPUT_BYTES = 2**30``.

``MAX_INPUT_BYTES``
    The largest file any loader reads (dataset manifest, trajectory CSV,
    ground truth, scene, model, calibration, ``.npz`` files, and the total
    uncompressed size of the arrays in an ``.npz``): 64 MiB. A trajectory CSV
    of that size holds millions of frames; the paper's are a few hundred.
``MAX_GENERATED_FRAMES``
    The longest trajectory :meth:`rpdhmm.VerbModel.generate` makes: the sum of
    the rounded state durations (eq. 9) plus the delta windows' margins, at
    most 100 000 frames (55 minutes at 30 frames/s). A model whose durations
    exceed it loads (``rpdhmm inspect`` shows it) but is refused before it
    generates anything.
``MAX_SAMPLED_FRAMES``
    ``samples`` times the frames of one generation: at most 10 000 000
    positions drawn in one call (160 MB for m = 2).
``MAX_ARRAY_ELEMENTS``
    The most numbers :func:`rpdhmm.resample` returns: 2**27 (1 GiB of
    float64).
``MAX_COORDINATE``
    The largest magnitude of a position that :func:`rpdhmm.learn` learns from
    and :meth:`rpdhmm.Model.recognize` scores: 1e15. Data files and
    :class:`rpdhmm.Demonstration` hold any finite value, but far beyond this
    the squared distances and variances of learning and recognition leave
    the float range or lose all precision (at 1e80 a learned model can no
    longer generate: the state variances, about 1e160, make the generator's
    system singular next to the start pin), so such data is refused when
    learning starts, not after.
"""

from __future__ import annotations

__all__ = [
    "MAX_ARRAY_ELEMENTS",
    "MAX_COORDINATE",
    "MAX_GENERATED_FRAMES",
    "MAX_INPUT_BYTES",
    "MAX_SAMPLED_FRAMES",
]

MAX_INPUT_BYTES = 64 * 2**20
MAX_GENERATED_FRAMES = 100_000
MAX_SAMPLED_FRAMES = 10_000_000
MAX_ARRAY_ELEMENTS = 2**27
MAX_COORDINATE = 1e15


def _beyond_coordinate_bound(values) -> str | None:
    """None when every entry of ``values`` (an array) is within
    ±:data:`MAX_COORDINATE`, else the first entry beyond it and where."""
    import numpy as np

    arr = np.asarray(values, dtype=float)
    over = np.abs(arr) > MAX_COORDINATE
    if not over.any():
        return None
    at = tuple(int(i) for i in np.argwhere(over)[0])
    return f"{float(arr[at])!r} at index {at}" if at else f"{float(arr)!r}"


def _coordinate_bound_text() -> str:
    return (f"positions within ±{MAX_COORDINATE:g} (rpdhmm.limits.MAX_COORDINATE; far beyond "
            "it learning and recognition leave the float range)")
