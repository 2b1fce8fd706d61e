"""Robot description files shipped with rpdhmm (package data).

``pa10.urdf`` is the kinematic model of the Mitsubishi Heavy Industries PA-10
(7 DOF) used in the paper's generation experiments (Sugiura et al., IROS 2011,
Sec. II-B). See ``docs/robot.md`` for the parameter set it follows.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

__all__ = ["PA10_URDF", "urdf_path", "urdf_text"]

#: Resource name of the PA-10 URDF inside this package.
PA10_URDF = "pa10.urdf"


def urdf_text(name: str = PA10_URDF) -> str:
    """Return the text of a URDF shipped in this package."""
    return resources.files(__name__).joinpath(name).read_text(encoding="utf-8")


@contextlib.contextmanager
def urdf_path(name: str = PA10_URDF) -> Iterator[Path]:
    """Context manager giving a filesystem path to a shipped URDF.

    The path is valid inside the ``with`` block even when the package is
    imported from a zip archive (``importlib.resources.as_file``).
    """
    with resources.as_file(resources.files(__name__).joinpath(name)) as path:
        yield Path(path)
