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
- :func:`pair_placements` -- verbs with two references (beyond the paper):
  each new placement with its pair, the demonstrator's trajectory and the
  generated one.
- :func:`held_out_generations` -- held-out demonstrations beside what
  several methods generate for their scenes (the rows behind a peer in
  docs/baselines.md, :mod:`rpdhmm.experiments.behind`).
- :func:`seed_errors` -- D per verb and method over many demonstrator seeds,
  with standard errors.
- :func:`pose_views` -- a generated 3-D trajectory beside a demonstration in
  three orthographic views with the objects, and how far each has turned
  from its start orientation (the 3-D report, :mod:`rpdhmm.experiments.report3d`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..data import Scene
from ..model import Generated
from ..orientation import angle_between
from ..plotting import (
    VIEWS_3D,
    _figure,
    _image_axes,
    _largest_sigma,
    _projected,
    draw_band,
    draw_generated,
    draw_scene,
    frame_types,
    generated_trajectory,
    output_densities,
    save,
    type_scores,
)
from .robottasks import resample_orientations

__all__ = [
    "PAPER_ORDER",
    "combinations",
    "error_vs_size",
    "frame_types",
    "generated_trajectory",
    "held_out_generations",
    "output_densities",
    "pair_placements",
    "paired_differences",
    "pose_views",
    "save",
    "seed_errors",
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


# ----------------------------------------------------------------------------- two references


def pair_placements(rows: Mapping[str, Sequence[Mapping[str, Any]]], title: str | None = None):
    """Verbs with two references in new placements: one row of panels per verb
    (``rows``: verb -> a list of placements, each a mapping with ``scene``, ``id``,
    ``trajector``, ``pair`` (the two landmarks), ``demonstrated`` (T, 2) and
    ``generated`` (a :class:`~rpdhmm.model.Generated`) and ``D``): the scene with the
    pair marked and the line between them, the demonstrator's trajectory
    (black) and the generated one with its 1-σ band."""
    from matplotlib import colormaps

    verbs = list(rows)
    ncols = max(len(rows[v]) for v in verbs)
    fig = _figure(figsize=(3.3 * ncols, 3.1 * len(verbs) + 0.6), layout="constrained")
    axes = fig.subplots(len(verbs), ncols, squeeze=False)
    for i, verb in enumerate(verbs):
        colour = colormaps["tab10"](i)
        for j in range(ncols):
            ax = axes[i][j]
            if j >= len(rows[verb]):
                ax.set_visible(False)
                continue
            p = rows[verb][j]
            scene, pair = p["scene"], tuple(p["pair"])
            roles = {p["trajector"]: "trajector", pair[0]: "landmark", pair[1]: "landmark"}
            draw_scene(ax, scene, roles)
            a, b = (np.asarray(scene.objects[k]) for k in pair)
            ax.plot([a[0], b[0]], [a[1], b[1]], ":", color="#1f77b4", lw=1.0, zorder=2)
            mid = (a + b) / 2
            ax.plot(mid[0], mid[1], "+", color="#1f77b4", ms=9, mew=1.4, zorder=4)
            demo = np.asarray(p["demonstrated"])
            ax.plot(demo[:, 0], demo[:, 1], "-", color="black", lw=2.0, zorder=3,
                    label="demonstrator")
            draw_generated(ax, p["generated"], colour, "generated", band=True, samples=False,
                           lw=1.4)
            _image_axes(ax, f"{verb} {p['id']}: D {p['D']:.1f} px",
                        points=[demo, p["generated"].trajectory])
            ax.title.set_fontsize(8.5)
            if j == 0:
                ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(title or "Verbs with two references in new placements (+: the midpoint of "
                 "the pair; dotted: the line between them)")
    return fig


# ----------------------------------------------------------------------------- behind a peer

#: colours of the methods in :func:`held_out_generations` and :func:`seed_errors`
_METHOD_COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#8c564b")


def held_out_generations(panels: Sequence[Mapping[str, Any]], title: str | None = None,
                         ncols: int = 3):
    """One panel per held-out demonstration: its scene (the reference marked,
    an object's heading as an arrow), the demonstration (black) and every
    method's generated trajectory. ``panels``: mappings with ``scene``,
    ``trajector``, ``reference``, ``demonstrated`` (T, 2), ``generated`` (method
    name -> (T', 2) positions, in the legend's order), ``D`` (method name -> D in
    px) and ``title``."""
    if not panels:
        raise ValueError("held_out_generations: expected at least one panel, got none")
    ncols = min(ncols, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    fig = _figure(figsize=(3.6 * ncols, 3.2 * nrows + 0.6), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= len(panels):
            ax.set_visible(False)
            continue
        p = panels[k]
        draw_scene(ax, p["scene"], {p["trajector"]: "trajector", p["reference"]: "landmark"})
        demo = np.asarray(p["demonstrated"])
        ax.plot(demo[:, 0], demo[:, 1], "-", color="black", lw=2.0, zorder=3,
                label="held out")
        pts = [demo]
        for j, (name, traj) in enumerate(p["generated"].items()):
            traj = np.asarray(traj)
            pts.append(traj)
            ax.plot(traj[:, 0], traj[:, 1], "-" if j == 0 else "--",
                    color=_METHOD_COLOURS[j % len(_METHOD_COLOURS)], lw=1.5, zorder=4,
                    label=f"{name} (D {p['D'][name]:.1f})")
        _image_axes(ax, p["title"], points=pts)
        ax.title.set_fontsize(8.5)
        ax.legend(loc="best", fontsize=6.5)
    fig.suptitle(title or "Held-out demonstrations and the generated trajectories")
    return fig


def seed_errors(rows: Mapping[str, Mapping[str, Sequence[float]]], title: str | None = None,
                ylabel: str = "D [px], mean over the test placements (±1 s.e.)"):
    """Mean D per verb (``rows``: verb -> method -> D of every test placement,
    pooled over the seeds; or task -> method -> D of every fold) with one
    standard error of the mean as an error bar, a group of bars per row."""
    verbs = list(rows)
    if not verbs:
        raise ValueError("seed_errors: expected at least one verb, got none")
    methods = list(rows[verbs[0]])
    fig = _figure(figsize=(max(6.0, 1.5 * len(verbs) + 2.0), 4.4), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / len(methods)
    for j, method in enumerate(methods):
        means = [float(np.mean(rows[v][method])) for v in verbs]
        errs = [float(np.std(rows[v][method], ddof=1) / math.sqrt(len(rows[v][method])))
                for v in verbs]
        ax.bar(np.arange(len(verbs)) + (j - (len(methods) - 1) / 2) * width, means, width,
               yerr=errs, capsize=2.5, color=_METHOD_COLOURS[j % len(_METHOD_COLOURS)],
               label=method)
    ax.set_xticks(np.arange(len(verbs)), verbs, rotation=20)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Generation error over many demonstrator seeds", fontsize=10)
    return fig


def paired_differences(rows: Mapping[str, Mapping[str, Sequence[float]]], ours: str,
                       title: str | None = None, unit: str = "px"):
    """Per row (``rows``: row -> method -> D of every fold or test placement,
    in the same order for every method), the differences ``ours`` minus the
    best other method (the one of the lowest mean), one dot per fold, with
    their mean and one standard error: a row whose bar crosses 0 is a tie."""
    names = list(rows)
    if not names:
        raise ValueError("paired_differences: expected at least one row, got none")
    fig = _figure(figsize=(max(6.0, 1.4 * len(names) + 2.0), 4.4), layout="constrained")
    ax = fig.subplots()
    ax.axhline(0.0, color="0.4", lw=0.8)
    labels = []
    for j, name in enumerate(names):
        methods = rows[name]
        if ours not in methods or len(methods) < 2:
            raise ValueError(f"paired_differences: row {name!r}: expected {ours!r} and at least "
                             f"one other method, got {list(methods)}")
        sizes = {m: len(e) for m, e in methods.items()}
        if len(set(sizes.values())) != 1 or 0 in sizes.values():
            raise ValueError(f"paired_differences: row {name!r}: expected the same number (>= 1) "
                             f"of values for every method, got {sizes}")
        others = {m: float(np.mean(e)) for m, e in methods.items() if m != ours}
        best = min(others, key=others.get)  # type: ignore[arg-type]
        diff = np.asarray(methods[ours], dtype=float) - np.asarray(methods[best], dtype=float)
        jitter = np.linspace(-0.15, 0.15, len(diff)) if len(diff) > 1 else np.zeros(1)
        ax.plot(j + jitter, diff, "o", ms=4, color="0.55", alpha=0.8)
        se = float(np.std(diff, ddof=1) / math.sqrt(len(diff))) if len(diff) > 1 else 0.0
        ax.errorbar(j + 0.3, float(diff.mean()), yerr=se, fmt="s", color="#d62728", capsize=4)
        labels.append(f"{name}\nvs {best}")
    ax.set_xticks(np.arange(len(names)), labels, fontsize=8)
    ax.set_ylabel(f"{ours} D − best peer D [{unit}]")
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(title or f"{ours} against the best peer, fold by fold (red: mean ± 1 s.e.)",
                 fontsize=10)
    return fig


# ----------------------------------------------------------------------------- Fig. 9


def error_vs_size(D: Mapping[str, Mapping[int, float]], title: str | None = None,
                  ylabel: str = "generation error D [px] on RA-5"):
    """Fig. 9: generation error D (eq. 16) against the training-set size L;
    with more than three sizes a second panel zooms on the sizes after the
    first two. ``ylabel`` names the error and its unit (another error per
    verb and L, such as an orientation error in degrees, draws the same)."""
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
        ax.set_ylabel(ylabel)
        ax.set_ylim(0.0, 1.08 * top if top > 0 else 1.0)
        ax.grid(alpha=0.3)
        if zoom:
            ax.set_title("all training-set sizes" if panel == 0 else f"L ≥ {zoom_from} (zoom)",
                         fontsize=10)
    axes[0].legend(fontsize=8, ncols=2)
    fig.suptitle(title or "Generation error against the number of training samples")
    return fig


# ----------------------------------------------------------------------------- 3-D poses

_ROLE_COLOURS = {"trajector": "#d62728", "landmark": "#1f77b4"}
#: the panel's size in points in :func:`pose_views` (for placing the objects' labels)
_VIEW_POINTS = (380.0, 268.0)


def _view_limits(ax, points: Sequence[np.ndarray]) -> float:
    """Equal scales showing ``points`` (projected) with a margin, the limits widened
    in one direction to the panel's shape (so that matplotlib need not move them);
    returns the data units per point of the panel."""
    pts = np.vstack([np.asarray(p, dtype=float).reshape(-1, 2) for p in points if np.size(p)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = np.maximum(hi - lo, 1e-9) * 1.16
    per_point = float(max(span[0] / _VIEW_POINTS[0], span[1] / _VIEW_POINTS[1]))
    half = 0.5 * per_point * np.array(_VIEW_POINTS)
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
    ax.set_aspect("equal", adjustable="box")
    return per_point


def _draw_objects(ax, scene: Scene, roles: Mapping[str, str], axes: tuple[int, int],
                  size: tuple[float, float]) -> list[np.ndarray]:
    """The objects of a 3-D ``scene`` at their size (``size``: footprint radius and
    height, the position their centre): a disc seen from above, a box from the front
    or the side; returns the corners drawn (for the view's limits)."""
    from matplotlib.patches import Circle, Rectangle

    r, h = size
    corners = []
    for name, pos in scene.objects.items():
        colour = _ROLE_COLOURS.get(roles.get(name), "#bbbbbb")
        u, v = float(pos[axes[0]]), float(pos[axes[1]])
        if axes[1] != 2:
            ax.add_patch(Circle((u, v), r, fc=colour, ec="black", lw=0.8, alpha=0.45, zorder=1.5))
            corners += [np.array([u - r, v - r]), np.array([u + r, v + r])]
        else:
            ax.add_patch(Rectangle((u - r, v - h / 2), 2 * r, h, fc=colour, ec="black", lw=0.8,
                                   alpha=0.45, zorder=1.5))
            corners += [np.array([u - r, v - h / 2]), np.array([u + r, v + h / 2])]
    return corners


_LABEL_SIZE = 7.5  # points


def _object_labels(scene: Scene, roles: Mapping[str, str], axes: tuple[int, int],
                   size: tuple[float, float], per_point: float
                   ) -> list[tuple[str, float, float, int]]:
    """Where each object's name (and role) goes: ``(label, u, v, line)``, under the
    object at ``(u, v)``, ``line`` lines lower when it would run into a label already
    placed at its height (``per_point``: data units per point of the panel)."""
    r, h = size
    placed: list[tuple[float, float, int, float]] = []  # (left, right, line, bottom)
    out = []
    for name, pos in sorted(scene.objects.items(), key=lambda kv: float(kv[1][axes[0]])):
        role = roles.get(name)
        label = f"{name} ({role})" if role else name
        u, v = float(pos[axes[0]]), float(pos[axes[1]])
        bottom = v - (r if axes[1] != 2 else h / 2)
        half = 0.5 * (0.58 * _LABEL_SIZE * len(label) + 6.0) * per_point
        line = 0
        while any(k == line and left < u + half and u - half < right
                  and abs(bottom - b) < 4 * _LABEL_SIZE * per_point
                  for left, right, k, b in placed):
            line += 1
        placed.append((u - half, u + half, line, bottom))
        out.append((label, u, bottom, line))
    return out


def pose_views(scene: Scene, trajector: str, landmark: str | None, demonstrated: np.ndarray,
               generated: Generated, *, demonstrated_orientation: np.ndarray | None = None,
               object_size: tuple[float, float] = (40.0, 100.0), table_z: float | None = 0.0,
               fps: float = 30.0, unit: str = "mm", verb: str | None = None,
               demonstration: str | None = None, title: str | None = None):
    """A generated 3-D trajectory beside a demonstration of the same request.

    Three orthographic views (top x-y, front x-z, side y-z; z up, equal
    scales) with the objects at their size (``object_size``: footprint
    radius and height, positions at their centres; the trajector at its
    start), the table top at ``table_z``, the demonstration (black), the
    generated mean (green) and its 1-σ band. For a pose verb (``generated``
    has orientations and ``demonstrated_orientation`` is given) a fourth
    panel shows, against time at ``fps``, the angle each has turned from its
    own start orientation and the geodesic angle between them (the generated
    orientations resampled to the demonstration's frames, as the orientation
    error is measured); otherwise that panel is left out.
    """
    demo = np.asarray(demonstrated, dtype=float)
    roles = {trajector: "trajector"}
    if landmark and landmark in scene.objects and landmark != trajector:
        roles[landmark] = "landmark"
    pose = generated.orientation is not None and demonstrated_orientation is not None
    fig = _figure(figsize=(11.5, 9.4), layout="constrained")
    panels = fig.subplots(2, 2).ravel()
    green = "#2ca02c"
    for ax, (name, axes) in zip(panels, VIEWS_3D):
        ix = list(axes)
        corners = _draw_objects(ax, scene, roles, axes, object_size)
        if table_z is not None and axes[1] == 2:
            ax.axhline(table_z, color="0.35", lw=1.2, zorder=1.2, label="table top")
        view = _projected(generated, axes)
        draw_band(ax, view.trajectory, view.covariance, green,
                  label="1-σ band of the generated positions")
        draw_generated(ax, view, green, "generated (mean)", samples=False, lw=1.8)
        ax.plot(demo[:, ix[0]], demo[:, ix[1]], "-", color="black", lw=1.8,
                label="demonstration", zorder=3.5)
        ax.plot(demo[-1, ix[0]], demo[-1, ix[1]], "o", color="black", ms=5, zorder=4)
        ax.plot(demo[0, ix[0]], demo[0, ix[1]], "s", mfc="white", mec="black", ms=6,
                zorder=4.5, label="start")
        # the limits leave room for the labels under the objects
        shown = [view.trajectory, demo[:, ix], *corners]
        per_point = _view_limits(ax, shown)
        labels = _object_labels(scene, roles, axes, object_size, per_point)
        room = [np.array([u, v - (4 + 11 * (line + 1)) * per_point])
                for _, u, v, line in labels]
        per_point = _view_limits(ax, shown + room)
        labels = _object_labels(scene, roles, axes, object_size, per_point)
        for label, u, v, line in labels:
            ax.annotate(label, (u, v), xytext=(0, -3 - 10 * line), textcoords="offset points",
                        ha="center", va="top", fontsize=_LABEL_SIZE, zorder=6,
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))
        ax.set_xlabel(f"{'xyz'[axes[0]]} [{unit}]")
        ax.set_ylabel(f"{'xyz'[axes[1]]} [{unit}]" + (" (up)" if axes[1] == 2 else ""))
        ax.grid(alpha=0.25)
        ax.set_title(name, fontsize=10)
    ax = panels[3]
    if pose:
        q_demo = np.asarray(demonstrated_orientation, dtype=float)
        q_gen = np.asarray(generated.orientation, dtype=float)
        t_demo = np.arange(len(q_demo)) / fps
        ax.plot(t_demo, np.degrees(angle_between(q_demo[0], q_demo)), "-", color="black",
                lw=1.8, label="demonstration: turned from its start")
        ax.plot(np.arange(len(q_gen)) / fps, np.degrees(angle_between(q_gen[0], q_gen)), "-",
                color=green, lw=1.8, label="generated: turned from its start")
        between = np.degrees(angle_between(q_demo, resample_orientations(q_gen, len(q_demo))))
        ax.plot(t_demo, between, "--", color="#9467bd", lw=1.4,
                label=f"between them, at the demonstration's frames (mean {between.mean():.1f}°)")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("geodesic angle [deg]")
        top = max(float(np.max(ax.get_ylim())), 1.0)
        ax.set_ylim(0.0, 1.45 * top)  # room for the legend above the curves
        ax.grid(alpha=0.25)
        ax.legend(fontsize=8, loc="upper left")
        ax.set_title("orientation", fontsize=10)
    else:
        ax.set_visible(False)
    handles, labels = panels[1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=9)
    what = f"'{verb}'" if verb else "generated"
    fig.suptitle(title or (f"{what} of {trajector}" + (f" relative to {landmark}" if landmark
                                                      else "")
                           + (f": demonstration {demonstration} and generated" if demonstration
                              else ": demonstration and generated")), fontsize=11)
    return fig
