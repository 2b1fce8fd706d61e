"""Checks that a figure shows what its legend and titles say.

A legend entry is true when an artist with the entry's label is visible, not
fully transparent and lies, at least in part, inside its axes' view (an
``axhline`` far outside the y range is in the figure's artists but not on the
page). Labels are matched on the drawn artists of every axes of the figure:
lines, patches, collections and bar containers.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg


def render(fig):
    """Draw ``fig`` with Agg so that limits, layout and extents are final."""
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    return fig


def _opaque(artist) -> bool:
    alpha = artist.get_alpha()
    return alpha is None or alpha > 0


def _inside(points: np.ndarray, bbox, tol: float = 1.0) -> bool:
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return False
    x, y = pts[:, 0], pts[:, 1]
    return bool(np.any((x >= bbox.x0 - tol) & (x <= bbox.x1 + tol)
                       & (y >= bbox.y0 - tol) & (y <= bbox.y1 + tol)))


def _overlaps(extent, bbox) -> bool:
    return (extent.x1 >= bbox.x0 and extent.x0 <= bbox.x1 and extent.y1 >= bbox.y0
            and extent.y0 <= bbox.y1 and (extent.width > 0 or extent.height > 0))


def is_drawn(artist, ax) -> bool:
    """Whether ``artist`` (a Line2D, Patch, Collection or Container) of ``ax``
    shows on the page."""
    from matplotlib.collections import Collection
    from matplotlib.container import Container
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if isinstance(artist, Container):
        return any(is_drawn(a, ax) for a in artist if a is not None)
    if not artist.get_visible() or not _opaque(artist):
        return False
    if isinstance(artist, Line2D):
        if artist.get_linestyle() in ("None", "none", " ", "") and artist.get_marker() in (
                None, "None", "none", " ", ""):
            return False
        return _inside(artist.get_transform().transform(artist.get_xydata()), ax.bbox)
    if isinstance(artist, (Patch, Collection)):
        return _overlaps(artist.get_window_extent(), ax.bbox)
    return True


def labelled_artists(fig, label: str) -> list:
    """(artist, axes) pairs of every artist of ``fig`` whose label is ``label``."""
    out = []
    for ax in fig.axes:
        for a in (*ax.lines, *ax.patches, *ax.collections, *ax.containers):
            if a.get_label() == label:
                out.append((a, ax))
    return out


def legends(fig) -> list:
    """Every legend of ``fig``: the figure's and the axes'."""
    out = list(fig.legends)
    out += [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return out


def legend_labels(fig) -> list[str]:
    return [t.get_text() for leg in legends(fig) for t in leg.get_texts()]


def legend_texts(fig) -> str:
    """Every word of every legend (titles included), one string."""
    parts = []
    for leg in legends(fig):
        parts.append(leg.get_title().get_text())
        parts += [t.get_text() for t in leg.get_texts()]
    return "\n".join(parts)


def untrue_legend_entries(fig) -> list[str]:
    """The legend entries of ``fig`` that no drawn artist carries."""
    render(fig)
    return [label for label in legend_labels(fig)
            if not any(is_drawn(a, ax) for a, ax in labelled_artists(fig, label))]


def titles(fig) -> str:
    parts = [fig._suptitle.get_text()] if fig._suptitle is not None else []
    parts += [ax.get_title() for ax in fig.axes if ax.get_visible()]
    return "\n".join(parts)
