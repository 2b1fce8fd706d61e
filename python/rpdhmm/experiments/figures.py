"""The paper's own figures of its experiment (Fig. 7-9).

Built like the library's plots (:mod:`rpdhmm.plotting`, which also draws the
paper's Fig. 5 and Fig. 6 for any model): each function returns a
:class:`matplotlib.figure.Figure`; ``save(fig, path)`` writes it.

- :func:`training_sizes` -- Fig. 7: one verb generated in one scene from
  models trained on different numbers of demonstrations, beside the
  demonstrator's own trajectory.
- :func:`combinations` -- Fig. 8: several (verb, trajector, landmark)
  requests in one scene.
- :func:`error_vs_size` -- Fig. 9: generation error D against L per verb.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from ..data import Scene
from ..model import Generated
from ..plotting import (
    _figure,
    _image_axes,
    _largest_sigma,
    draw_generated,
    draw_scene,
    frame_types,
    generated_trajectory,
    output_densities,
    save,
    type_scores,
)

__all__ = [
    "PAPER_ORDER",
    "combinations",
    "error_vs_size",
    "frame_types",
    "generated_trajectory",
    "output_densities",
    "save",
    "training_sizes",
    "type_scores",
]

#: The verbs in the order of the paper's Fig. 6, (a) ... (g).
PAPER_ORDER = ("place-on", "jump-over", "move-closer", "move-away", "raise", "put-down", "rotate")

# ----------------------------------------------------------------------------- Fig. 7


def training_sizes(scene: Scene, trajector: str, landmark: str | None,
                   demonstrated: np.ndarray, generated: Mapping[int, Generated],
                   types: Mapping[int, str] | None = None, verb: str = "place-on",
                   title: str | None = None):
    """Fig. 7: ``verb`` generated in ``scene`` by models trained on L
    demonstrations per verb (``generated``: L -> trajectory; ``types``: L ->
    the model's frame type, shown in the legend), beside the demonstrator's
    trajectory in the same scene."""
    from matplotlib import colormaps

    fig = _figure(figsize=(7.6, 6.0), layout="constrained")
    ax = fig.subplots()
    roles = {trajector: "trajector"}
    if landmark:
        roles[landmark] = "landmark"
    draw_scene(ax, scene, roles)
    demo = np.asarray(demonstrated)
    ax.plot(demo[:, 0], demo[:, 1], "-", color="black", lw=2.6, label="demonstrator", zorder=3)
    ax.plot(demo[-1, 0], demo[-1, 1], "o", color="black", ms=6, zorder=4)
    cmap = colormaps["plasma"]
    Ls = sorted(generated)
    types = types or {}
    for i, L in enumerate(Ls):
        colour = cmap(0.05 + 0.8 * i / max(1, len(Ls) - 1))
        label = f"TA-{L}" + (f" ({types[L]})" if L in types else "")
        draw_generated(ax, generated[L], colour, label, samples=False, lw=1.8)
    _image_axes(ax, points=[generated[L].trajectory for L in Ls] + [demo])
    ax.legend(loc="upper right", fontsize=9, title="trajectory (model's frame type)",
              title_fontsize=8)
    ax.set_title(title or f"{verb!r}: {trajector} onto {landmark}, models trained on "
                 f"TA-{', TA-'.join(str(L) for L in Ls)}", fontsize=10)
    return fig


# ----------------------------------------------------------------------------- Fig. 8


def combinations(scene: Scene, requests: Sequence[tuple[str, str, str | None]],
                 generated: Sequence[Generated], title: str | None = None):
    """Fig. 8: one panel per (verb, trajector, landmark) request in ``scene``
    with its trajectory, 1-σ band (its largest σ in the panel's title) and
    samples, and a last panel with all of them."""
    from matplotlib import colormaps

    n = len(requests)
    ncols = 3
    nrows = -(-(n + 1) // ncols)
    fig = _figure(figsize=(13.5, 3.9 * nrows + 0.5), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    colours = [colormaps["tab10"](i % 10) for i in range(n)]
    tags = [f"({chr(ord('a') + i)})" for i in range(n)]
    for i, ((verb, traj, lm), g) in enumerate(zip(requests, generated)):
        ax = axes[i // ncols][i % ncols]
        roles = {traj: "trajector"}
        if lm:
            roles[lm] = "landmark"
        draw_scene(ax, scene, roles)
        draw_generated(ax, g, colours[i], verb, band=True, lw=1.0)
        _image_axes(ax, f"{tags[i]} [{verb}, {traj}, {lm or '-'}]; largest σ "
                    f"{_largest_sigma(g.covariance):.1f} px",
                    points=[x.trajectory for x in generated])
    ax = axes[n // ncols][n % ncols]
    draw_scene(ax, scene)
    for i, ((verb, _, _), g) in enumerate(zip(requests, generated)):
        draw_generated(ax, g, colours[i], f"{tags[i]} {verb}", samples=False, lw=1.6)
    _image_axes(ax, "all requests", points=[x.trajectory for x in generated])
    ax.legend(loc="upper left", fontsize=7.5)
    for j in range(n + 1, nrows * ncols):
        axes[j // ncols][j % ncols].set_visible(False)
    fig.suptitle(title or "Generated trajectories for several [verb, trajector, landmark] "
                 "(light band: 1-σ of each position, narrow where σ is small; thin lines: "
                 "samples)")
    return fig


# ----------------------------------------------------------------------------- Fig. 9


def error_vs_size(D: Mapping[str, Mapping[int, float]], title: str | None = None):
    """Fig. 9: generation error D (eq. 16) against the training-set size L;
    with more than three sizes a second panel zooms on the sizes after the
    first two."""
    markers = "osD^v<>p"
    allL = sorted({int(L) for per in D.values() for L in per})
    zoom = len(allL) > 3
    zoom_from = allL[2] if zoom else (allL[0] if allL else 0)
    fig = _figure(figsize=(12.0, 4.8) if zoom else (7.2, 4.8), layout="constrained")
    axes = fig.subplots(1, 2 if zoom else 1, squeeze=False)[0]
    for panel, ax in enumerate(axes):
        top = 0.0
        for i, (verb, per) in enumerate(D.items()):
            Ls = sorted(int(L) for L in per if panel == 0 or int(L) >= zoom_from)
            ys = [per[L] for L in Ls]
            top = max([top] + [y for y in ys if math.isfinite(y)])
            ax.plot(Ls, ys, "-", marker=markers[i % len(markers)], ms=5, label=verb)
        ax.set_xticks([L for L in allL if panel == 0 or L >= zoom_from])
        ax.set_xlabel("training samples per verb L (TA-L)")
        ax.set_ylabel("generation error D [px] on RA-5")
        ax.set_ylim(0.0, 1.08 * top if top > 0 else 1.0)
        ax.grid(alpha=0.3)
        if zoom:
            ax.set_title("all training-set sizes" if panel == 0 else f"L ≥ {zoom_from} (zoom)",
                         fontsize=10)
    axes[0].legend(fontsize=8, ncols=2)
    fig.suptitle(title or "Generation error against the number of training samples")
    return fig
