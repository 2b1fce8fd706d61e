"""Plots of the library's results, each a :class:`matplotlib.figure.Figure`.

Every function builds and returns a figure through the object-oriented API
(rendered with Agg, pyplot's global state is never touched); ``save(fig,
path)`` writes it atomically as PNG (or the format of the suffix). Image-plane
plots use the camera's 320 x 240 plane with y pointing up and equal axis
scales, widened when the drawing leaves it.

- :func:`output_densities` -- a verb model's output densities (the paper's
  Fig. 5): the mean and 1-σ ellipse of every state's Gaussian over position,
  Δ and Δ² in the intrinsic frame, darker for later states.
- :func:`type_scores` -- the learner's scores (the paper's Fig. 6): average
  log-likelihood per frame of each intrinsic coordinate system per verb, raw
  and penalised.
- :func:`generated_trajectory` -- one generated trajectory with its samples
  and 1-σ band (``rpdhmm generate --plot``).
- :func:`frame_types` -- the four intrinsic coordinate systems C1-C4 in one
  scene (docs/frames.md).
- :func:`plot_joints`, :func:`plot_tool_path` -- a robot's joint trajectory
  (:class:`rpdhmm.robot.JointTrajectory`, ``rpdhmm execute --plot``): the
  joints over time with their limits, and the tool path against the target.

The paper's experiment adds its own figures (Fig. 7-9) in
:mod:`rpdhmm.experiments.figures`. A legend lists only what is drawn, and a
title names only what is visible: the tests check every legend entry against
the drawn artists.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._io import atomic_write
from ._validation import _describe, fail
from .data import Scene
from .frames import FRAME_TYPES, FrameType, reference_name
from .model import Generated, VerbModel

__all__ = [
    "IMAGE_SIZE",
    "draw_band",
    "draw_generated",
    "draw_scene",
    "ellipse_1sigma",
    "frame_types",
    "generated_trajectory",
    "output_densities",
    "plot_joints",
    "plot_tool_path",
    "save",
    "type_scores",
]

#: The image plane drawn by the trajectory plots, pixels (y up).
IMAGE_SIZE = (320.0, 240.0)
_DELTA_NAMES = ("position", "Δ (velocity)", "Δ² (acceleration)")
_DELTA_UNITS = ("px", "px/frame", "px/frame²")
#: Where each frame type has its origin (docs/frames.md).
_ORIGINS = {"C1": "the reference", "C2": "the reference", "C3": "the start x(0)",
            "C4": "the workspace centre", "C5": "the references' midpoint",
            "C6": "the references' midpoint"}


def _figure(**kw):
    from matplotlib.figure import Figure

    return Figure(**kw)


def save(fig, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` as PNG (or the format of the suffix), atomically like every
    writer of the package; returns the path."""
    path = Path(path)
    with atomic_write(path) as fh:
        fig.savefig(fh, dpi=dpi, format=path.suffix[1:].lower() or None)
    return path


# ----------------------------------------------------------------------------- helpers


def ellipse_1sigma(cov: np.ndarray) -> tuple[float, float, float]:
    """(width, height, angle in degrees) of the 1-σ ellipse of a 2x2 covariance:
    the axes are twice the standard deviations along the eigenvectors."""
    cov = np.asarray(cov, dtype=float)
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    vals = np.clip(vals, 0.0, None)
    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
    return 2.0 * math.sqrt(vals[1]), 2.0 * math.sqrt(vals[0]), angle


def _add_ellipse(ax, mean, cov, **kw) -> None:
    from matplotlib.patches import Ellipse

    w, h, ang = ellipse_1sigma(cov)
    ax.add_patch(Ellipse(tuple(mean), w, h, angle=ang, **kw))


def _image_axes(ax, title: str | None = None, points: Sequence[np.ndarray] = ()) -> None:
    """The 320 x 240 image plane (y up, equal scales), widened to show
    ``points`` that leave it; the image border is drawn when it is widened."""
    from matplotlib.patches import Rectangle

    lo = np.zeros(2)
    hi = np.array(IMAGE_SIZE)
    pts = [np.asarray(p, dtype=float).reshape(-1, 2) for p in points if np.size(p)]
    if pts:
        allp = np.vstack(pts)
        lo = np.minimum(lo, allp.min(axis=0) - 8.0)
        hi = np.maximum(hi, allp.max(axis=0) + 8.0)
    widened = bool(np.any(lo < 0) or np.any(hi > np.array(IMAGE_SIZE)))
    if widened:
        ax.add_patch(Rectangle((0.0, 0.0), *IMAGE_SIZE, fill=False, ec="0.45", ls="--", lw=1.0,
                               label="image border", zorder=1))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [px]")
    ax.set_ylabel("y [px] (up)")
    ax.grid(alpha=0.25)
    if title:
        ax.set_title(title, fontsize=10)


def draw_scene(ax, scene: Scene, roles: Mapping[str, str] | None = None) -> None:
    """Objects of ``scene`` as labelled squares, a 2-D object with an
    orientation with an arrow along its heading; ``roles`` maps an object id
    to a role ("trajector", "landmark") shown in its label and colour."""
    roles = roles or {}
    colours = {"trajector": "#d62728", "landmark": "#1f77b4"}
    for name, pos in scene.objects.items():
        role = roles.get(name)
        ax.plot(pos[0], pos[1], "s", ms=11, mfc=colours.get(role, "#bbbbbb"), mec="black",
                mew=0.8, zorder=5)
        q = scene.orientations.get(name) if scene.m == 2 else None
        if q is not None:  # a 2-D object's heading: an arrow along its x axis
            from .frames import object_heading

            psi = float(object_heading(q))
            ax.annotate("", (pos[0] + 20.0 * math.cos(psi), pos[1] + 20.0 * math.sin(psi)),
                        (pos[0], pos[1]), zorder=6,
                        arrowprops=dict(arrowstyle="-|>", color="black", lw=1.1))
        label = f"{name} ({role})" if role else name
        ax.annotate(label, (pos[0], pos[1]), xytext=(0, -13), textcoords="offset points",
                    ha="center", va="top", fontsize=7.5, zorder=6,
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))


def _tint(colour, amount: float = 0.55):
    """``colour`` mixed with white: an opaque light shade, so that overlapping
    parts of a band do not darken."""
    from matplotlib.colors import to_rgb

    rgb = np.asarray(to_rgb(colour))
    return tuple(rgb + (1.0 - rgb) * amount)


def draw_band(ax, x: np.ndarray, cov: np.ndarray, colour, label: str | None = None,
              unit: str = "px"):
    """The 1-σ band of a trajectory: the union of the 1-σ ellipses of every
    frame's position covariance, one opaque light patch under the trajectory.
    Its label (default) gives the largest standard deviation, so a band
    narrower than the line is still read right. Returns the patch."""
    from matplotlib.patches import Ellipse, PathPatch
    from matplotlib.path import Path as MplPath

    x = np.asarray(x, dtype=float)
    cov = np.asarray(cov, dtype=float)
    paths = []
    for t in range(len(x)):
        w, h, ang = ellipse_1sigma(cov[t])
        e = Ellipse(tuple(x[t]), w, h, angle=ang)
        paths.append(e.get_patch_transform().transform_path(e.get_path()))
    sigma = _largest_sigma(cov)
    if label is None:
        # pixels read well with one decimal; other units (3-D data) with 3 digits
        label = (f"1-σ band (largest σ {sigma:.1f} {unit})" if unit
                 else f"1-σ band (largest σ {sigma:.3g})")
    patch = PathPatch(MplPath.make_compound_path(*paths), fc=_tint(colour), ec="none",
                      lw=0, zorder=1.6, label=label)
    ax.add_patch(patch)
    return patch


def _largest_sigma(cov: np.ndarray) -> float:
    """The largest standard deviation of a (T, m, m) stack of covariances."""
    cov = np.asarray(cov, dtype=float)
    if not cov.size:
        return 0.0
    vals = np.linalg.eigvalsh(0.5 * (cov + np.swapaxes(cov, -1, -2)))
    return float(np.sqrt(max(vals.max(), 0.0)))


def draw_generated(ax, g: Generated, colour: str, label: str, *, ellipses: int = 0,
                   samples: bool = True, lw: float = 2.0, band: bool = False,
                   samples_label: str | None = None, unit: str = "px") -> None:
    """A generated trajectory: with ``band`` its 1-σ band, samples (thin; the
    first one carries ``samples_label``), ``ellipses`` 1-σ position ellipse
    outlines spread along it, the mean (thick) and its end point."""
    x = g.trajectory
    if band:
        draw_band(ax, x, g.covariance, colour, unit=unit)
    if samples:
        for i, s in enumerate(g.samples):
            ax.plot(s[:, 0], s[:, 1], "-", color=colour, lw=0.6, alpha=0.6, zorder=2,
                    label=samples_label if i == 0 and samples_label else None)
    if ellipses > 0:
        for t in np.unique(np.linspace(0, len(x) - 1, ellipses).round().astype(int)):
            _add_ellipse(ax, x[t], g.covariance[t], fill=False, ec=colour, lw=0.8, zorder=2)
    ax.plot(x[:, 0], x[:, 1], "-", color=colour, lw=lw, label=label, zorder=3)
    ax.plot(x[-1, 0], x[-1, 1], "o", color=colour, ms=5, zorder=4)


# ----------------------------------------------------------------------------- Fig. 5


def output_densities(model: VerbModel, title: str | None = None):
    """Fig. 5: per-state output densities of ``model`` in its intrinsic frame.

    One panel per delta order k = 0, 1, 2 (position, Δ, Δ²): the mean of
    every state and its 1-σ ellipse (the marginal over that block), the
    colour darker along the left-to-right state order. Only m = 2.
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm, ListedColormap

    means = np.asarray(model.hmm.means_, dtype=float)
    covars = np.asarray(model._full_covars(), dtype=float)
    m, K, N = model.dim, len(model.windows), model.n_states
    if m != 2:
        fail("plotting.output_densities", "model", "a 2-D model", f"m = {m}")
    base = colormaps["Blues"]

    def shade(i: int):
        return base(0.3 + 0.7 * i / max(1, N - 1))

    cmap = ListedColormap([shade(i) for i in range(N)])
    norm = BoundaryNorm(np.arange(0.5, N + 1.5), N)

    fig = _figure(figsize=(4.1 * K + 0.8, 4.4), layout="constrained")
    axes = fig.subplots(1, K, squeeze=False)[0]
    for k, ax in enumerate(axes):
        sl = slice(k * m, (k + 1) * m)
        for i in range(N):
            _add_ellipse(ax, means[i, sl], covars[i][sl, sl], fc=shade(i), ec="black", lw=0.4,
                         alpha=0.45)
        ax.plot(means[:, sl][:, 0], means[:, sl][:, 1], "-", color="0.35", lw=0.8)
        ax.scatter(means[:, sl][:, 0], means[:, sl][:, 1], c=[shade(i) for i in range(N)],
                   edgecolors="black", linewidths=0.5, s=22, zorder=3)
        name = _DELTA_NAMES[k] if k < len(_DELTA_NAMES) else f"Δ^{k}"
        unit = _DELTA_UNITS[k] if k < len(_DELTA_UNITS) else "px"
        ax.set_title(f"k = {k}: {name}", fontsize=10)
        ax.set_xlabel(f"{model.type} x [{unit}]")
        ax.set_ylabel(f"{model.type} y [{unit}]")
        if k == 0:
            ax.plot(0.0, 0.0, "+", color="#b30000", ms=12, mew=2, zorder=4,
                    label=f"origin: {_ORIGINS.get(model.type, 'the frame origin')}")
            ax.legend(loc="best", fontsize=8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.grid(alpha=0.25)
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=list(axes), shrink=0.8,
                      pad=0.01, ticks=range(1, N + 1))
    cb.set_label("state (left to right)")
    fig.suptitle(title or f"Output densities of {model.verb!r} ({N} states, {model.type} "
                 "frame): mean and 1-σ ellipse per state")
    return fig


# ----------------------------------------------------------------------------- Fig. 6


def type_scores(scores: Mapping[str, Mapping[str, Any]], chosen: Mapping[str, str],
                title: str | None = None):
    """Fig. 6: average log-likelihood per frame of each frame type, per verb.

    ``scores``: verb -> type -> an object with ``loglik_per_frame``,
    ``penalised_per_frame``, ``reduces_to`` and ``error`` (a
    :class:`rpdhmm.learner.TypeScore`); ``chosen``: verb -> chosen type.
    Bars: raw (light, plain) and penalised (dark, hatched), so the two read
    apart when the penalty is too small to change the height; the legend
    gives the largest penalty. A type equivalent to a simpler one is faded
    and labelled "≡C3" (it is not a candidate of its own); a type that could
    not be fitted is "n/a". The legend lists only what is drawn.
    """
    verbs = list(scores)
    ncols = 4
    nrows = max(1, -(-len(verbs) // ncols))
    fig = _figure(figsize=(13, 3.3 * nrows + 0.6), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    penalty = max([_finite(s.loglik_per_frame) - _finite(s.penalised_per_frame)
                   for per in scores.values() for s in per.values()
                   if math.isfinite(_finite(s.loglik_per_frame) - _finite(s.penalised_per_frame))]
                  or [0.0])
    pen_label = (f"penalised: log|O_R| nats charged per estimated reference (C1, C2; "
                 f"here at most {penalty:.3f} nats/frame)")
    eq_label = "equivalent to a simpler type (faded, ≡ names it)"
    spare_legend = len(verbs) < nrows * ncols  # a free panel holds the legend
    if spare_legend:
        pen_label, eq_label = _wrap(pen_label, 34), _wrap(eq_label, 34)
    labelled: set[str] = set()

    def once(label: str) -> str | None:
        if label in labelled:
            return None
        labelled.add(label)
        return label

    for idx in range(nrows * ncols):
        ax = axes[idx // ncols][idx % ncols]
        if idx >= len(verbs):
            ax.set_visible(False)
            continue
        verb = verbs[idx]
        per = scores[verb]
        types = [t for t in FRAME_TYPES if t in per]
        raw = np.array([_finite(per[t].loglik_per_frame) for t in types])
        pen = np.array([_finite(per[t].penalised_per_frame) for t in types])
        finite = np.concatenate([raw[np.isfinite(raw)], pen[np.isfinite(pen)]])
        lo, hi = (finite.min(), finite.max()) if finite.size else (-1.0, 0.0)
        span = max(hi - lo, 0.05)
        floor = lo - 0.6 * span
        top = hi + 0.4 * span
        x = np.arange(len(types))
        for j, t in enumerate(types):
            s = per[t]
            if np.isfinite(raw[j]):
                alpha = 0.35 if s.reduces_to else None
                raw_label = once(eq_label) if s.reduces_to else once("raw")
                pen_bar_label = None if s.reduces_to else once(pen_label)
                ax.bar(x[j] - 0.2, raw[j] - floor, 0.38, bottom=floor, color="#9ecae1",
                       edgecolor="black", lw=0.5, alpha=alpha, label=raw_label)
                ax.bar(x[j] + 0.2, (pen[j] if np.isfinite(pen[j]) else raw[j]) - floor, 0.38,
                       bottom=floor, color="#3182bd", edgecolor="black", lw=0.5, hatch="///",
                       alpha=alpha, label=pen_bar_label)
            else:
                ax.text(x[j], floor + 0.1 * span, "n/a", ha="center", fontsize=8)
            bar_top = np.nanmax([raw[j], pen[j]]) if np.isfinite(raw[j]) else floor
            label_y = bar_top + 0.04 * span
            if s.reduces_to:
                ax.text(x[j], label_y, f"≡{s.reduces_to}", ha="center", va="bottom",
                        fontsize=8)
                label_y += 0.12 * span
            if t == chosen.get(verb):
                ax.text(x[j], label_y, "chosen", ha="center", va="bottom", fontsize=8,
                        fontweight="bold", color="#b30000")
        ax.set_xticks(x, types)
        ax.set_xlim(-0.6, len(types) - 0.4)  # room for a type without bars ("n/a")
        ax.set_ylim(floor, top)
        ax.set_title(f"({chr(ord('a') + idx)}) {verb}", fontsize=10)
        ax.set_xlabel("intrinsic coordinate system")
        ax.set_ylabel("log-likelihood / frame [nats]")
        ax.grid(axis="y", alpha=0.3)
    found: dict[str, Any] = {}
    for row in axes:
        for ax in row:
            for h, lb in zip(*ax.get_legend_handles_labels()):
                found.setdefault(lb, h)
    order = [lb for lb in ("raw", pen_label, eq_label) if lb in found]
    handles = [found[lb] for lb in order]
    if spare_legend:
        spare = axes[-1][-1]
        spare.set_visible(True)
        spare.axis("off")
        spare.legend(handles, order, loc="center", fontsize=8.5)
    else:
        fig.legend(handles, order, loc="outside lower center", ncols=len(order), fontsize=9)
    fig.suptitle(title or "Average log-likelihood of the intrinsic coordinate systems")
    return fig


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def _finite(v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return math.nan
    return f if math.isfinite(f) else math.nan


# ----------------------------------------------------------------------------- one trajectory


def generated_trajectory(scene: Scene, g: Generated, trajector: str,
                         reference: Any = None, title: str | None = None, *,
                         free: Generated | None = None, obstacles: Sequence[Any] = (),
                         via: Sequence[Any] = ()):
    """One generated trajectory in its scene, with samples and its 1-σ band.

    Under conditions (docs/constraints.md): ``free`` the trajectory without
    them (dashed), ``obstacles`` (:class:`rpdhmm.Obstacle`, drawn at their
    radius) and ``via`` (:class:`rpdhmm.ViaPoint` in the world, their
    positions marked).

    m = 2: the view is the 320 x 240 image plane, widened when the trajectory
    or the objects leave it. m = 3: three orthographic views of the world
    (top x-y, front x-z and side y-z, z up), each with the objects, the
    samples and the band of the position covariance projected on its plane;
    an obstacle's ball is its circle of the same radius in every view, a
    via-point its projected position (an obstacle or via-point with fewer
    coordinates only in the views of the axes it has).
    """
    m = g.trajectory.shape[1]
    if m not in (2, 3):
        fail("plotting.generated_trajectory", "g", "a 2-D or 3-D trajectory", f"m = {m}")
    if scene.m != m:
        fail("plotting.generated_trajectory", "scene", f"a {m}-D scene like the trajectory",
             f"m = {scene.m}")
    roles = {trajector: "trajector"}
    # a C5 or C6 verb refers to a pair: both are landmarks
    for r in (reference if isinstance(reference, (tuple, list)) else (reference,)):
        if r and r in scene.objects and r != trajector:
            roles[r] = "landmark"
    label = g.verb or "generated"
    samples_label = f"{len(g.samples)} samples" if len(g.samples) else None
    about = f", reference {reference_name(reference)}" if reference else ""
    heading = f"{label}: trajector {trajector}{about} ({len(g.trajectory)} frames)"
    if m == 3:
        return _generated_views(scene, g, roles, label, samples_label, title or heading,
                                free=free, obstacles=obstacles, via=via)
    fig = _figure(figsize=(7.2, 5.8), layout="constrained")
    ax = fig.subplots()
    draw_scene(ax, scene, roles)
    from matplotlib.patches import Circle

    extra = []
    for i, ob in enumerate(obstacles):
        c = np.asarray(ob.center, dtype=float)[:2]
        ax.add_patch(Circle(c, ob.radius, fill=False, ls="--", lw=1.0, ec="#d62728",
                            label="clearance" if i == 0 else None))
        extra += [c - ob.radius, c + ob.radius]
    if free is not None:
        ax.plot(free.trajectory[:, 0], free.trajectory[:, 1], ls="--", lw=1.0, color="0.45",
                label="without conditions")
        extra += list(free.trajectory)
    n = len(g.trajectory)
    marks = [v for v in via if getattr(v, "position", None) is not None]
    for i, v in enumerate(marks):
        t = v.time % n
        ax.plot(*np.asarray(v.position, dtype=float)[:2], marker="x", ms=8, mew=2,
                color="#9467bd", ls="none", label="via-points" if i == 0 else None)
        ax.annotate(f"t={t}", np.asarray(v.position, dtype=float)[:2], fontsize=7,
                    xytext=(4, 4), textcoords="offset points", color="#9467bd")
    draw_generated(ax, g, "#2ca02c", f"{label} (mean)", band=True, lw=1.2,
                   samples_label=samples_label)
    _image_axes(ax, points=[g.trajectory, *g.samples, *scene.objects.values(), *extra])
    _mean_first_legend(ax, loc="upper right")
    ax.set_title(title or heading, fontsize=10)
    return fig


def _mean_first_legend(ax, **kw) -> None:
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda i: (not labels[i].endswith("(mean)"),
                                                       "samples" in labels[i]))
    ax.legend([handles[i] for i in order], [labels[i] for i in order], fontsize=8, **kw)


#: the orthographic views of a 3-D result: (title, world axes drawn as x and y)
VIEWS_3D = (("top view (x, y)", (0, 1)), ("front view (x, z)", (0, 2)),
            ("side view (y, z)", (1, 2)))
_AXIS_NAMES = ("x", "y", "z (up)")


def _projected(g: Generated, axes: tuple[int, int]) -> Generated:
    ix = np.array(axes)
    return dataclasses.replace(
        g, trajectory=g.trajectory[:, ix], covariance=g.covariance[:, ix][:, :, ix],
        samples=g.samples[..., ix] if len(g.samples) else g.samples)


def _plane_axes(ax, axes: tuple[int, int], title: str, points: Sequence[np.ndarray]) -> None:
    """Equal scales, padded to show ``points`` (already projected)."""
    pts = np.vstack([np.asarray(p, dtype=float).reshape(-1, 2) for p in points if np.size(p)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.08 * max(float(np.max(hi - lo)), 1e-9)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(_AXIS_NAMES[axes[0]])
    ax.set_ylabel(_AXIS_NAMES[axes[1]])
    ax.grid(alpha=0.25)
    ax.set_title(title, fontsize=10)


def _generated_views(scene: Scene, g: Generated, roles: Mapping[str, str], label: str,
                     samples_label: str | None, title: str, *, free: Generated | None = None,
                     obstacles: Sequence[Any] = (), via: Sequence[Any] = ()):
    from matplotlib.patches import Circle

    fig = _figure(figsize=(14.0, 5.0), layout="constrained")
    panels = fig.subplots(1, 3)
    n = len(g.trajectory)
    marks = [v for v in via if getattr(v, "position", None) is not None]
    labelled: set[str] = set()

    def once(text: str) -> str | None:  # a legend entry the first time it is drawn
        if text in labelled:
            return None
        labelled.add(text)
        return text

    for ax, (name, axes) in zip(panels, VIEWS_3D):
        ix = list(axes)
        flat = Scene({k: np.asarray(v)[ix] for k, v in scene.objects.items()},
                     np.asarray(scene.center)[ix])
        view = _projected(g, axes)
        draw_scene(ax, flat, roles)
        extra = []
        for ob in obstacles:  # a ball's outline in an orthographic view: its great circle
            c = np.asarray(ob.center, dtype=float)
            if max(axes) >= len(c):
                continue
            ax.add_patch(Circle(c[ix], ob.radius, fill=False, ls="--", lw=1.0, ec="#d62728",
                                label=once("clearance")))
            extra += [c[ix] - ob.radius, c[ix] + ob.radius]
        if free is not None:
            ax.plot(free.trajectory[:, axes[0]], free.trajectory[:, axes[1]], ls="--", lw=1.0,
                    color="0.45", label=once("without conditions"))
            extra += list(free.trajectory[:, ix])
        for v in marks:
            pos = np.asarray(v.position, dtype=float)
            if max(axes) >= len(pos):
                continue
            ax.plot(*pos[ix], marker="x", ms=8, mew=2, color="#9467bd", ls="none",
                    label=once("via-points"))
            ax.annotate(f"t={v.time % n}", pos[ix], fontsize=7, xytext=(4, 4),
                        textcoords="offset points", color="#9467bd")
            extra.append(pos[ix])
        draw_generated(ax, view, "#2ca02c", f"{label} (mean)", band=True, lw=1.2,
                       samples_label=samples_label, unit="")
        _plane_axes(ax, axes, name,
                    [view.trajectory, *view.samples, *flat.objects.values(), *extra])
    # one legend, in the first view: its entries and the conditions' (drawn
    # in a later view when the first has none of them)
    handles, names = panels[0].get_legend_handles_labels()
    for ax in panels[1:]:
        for h, t in zip(*ax.get_legend_handles_labels()):
            if t in labelled and t not in names:
                handles.append(h)
                names.append(t)
    order = sorted(range(len(names)), key=lambda i: (not names[i].endswith("(mean)"),
                                                      "samples" in names[i]))
    panels[0].legend([handles[i] for i in order], [names[i] for i in order], fontsize=8,
                     loc="best")
    fig.suptitle(title, fontsize=11)
    return fig


# ----------------------------------------------------------------------------- frames C1-C4

_FRAME_TITLES = {
    "C1": "C1: origin at the reference ({ref}), camera axes;\n"
          "x mirrored when the start lies at smaller x (det −1)",
    "C2": "C2: origin at the reference ({ref});\n"
          "x toward the start, y turned +90° from it (det +1)",
    "C3": "C3: origin at the trajector's start,\ncamera axes",
    "C4": "C4: origin at the workspace centre,\ncamera axes",
}


def frame_types(scene: Scene | None = None, trajector: str = "cup", reference: str = "box",
                other_start: Sequence[float] | None = (255.0, 40.0),
                point: Sequence[float] = (40.0, 30.0), axis_length: float = 40.0,
                title: str | None = None):
    """The four intrinsic coordinate systems (Sec. III-B) in one scene.

    One panel per type: the frame built by :func:`rpdhmm.make_frame` from the
    trajector's start and ``reference`` (its origin and axes x′, y′ as
    arrows), and where the intrinsic point ``point`` lies in the world -- the
    place a verb learned in that frame would send the trajector. With
    ``other_start`` the same is drawn dashed for the trajector starting
    there instead: C1 mirrors, C2 turns, C3 moves along, C4 stays. The
    default scene has the cup left of the box and the other start right of
    it. Only m = 2.
    """
    from .frames import make_frame, to_world

    if scene is None:
        scene = Scene({trajector: [80.0, 140.0], reference: [190.0, 70.0]})
    for name, value in (("trajector", trajector), ("reference", reference)):
        if value not in scene.objects:
            fail("plotting.frame_types", name, f"an object of the scene {list(scene.objects)}",
                 repr(value))
    if scene.m != 2:
        fail("plotting.frame_types", "scene", "a 2-D scene", f"m = {scene.m}")
    p = np.asarray(point, dtype=float)
    starts = [("start", np.asarray(scene[trajector], dtype=float), "-", "#d62728")]
    if other_start is not None:
        starts.append(("other", np.asarray(other_start, dtype=float), "--", "white"))
    ref = np.asarray(scene[reference], dtype=float)
    centre = np.asarray(scene.center, dtype=float)
    others = {k: v for k, v in scene.objects.items() if k != trajector}
    axis_colours = ("#e6550d", "#31a354")

    fig = _figure(figsize=(11.0, 8.8), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    first = True
    for ax, kind in zip(axes, FRAME_TYPES):
        rest = Scene(others, scene.center) if others else None
        if rest is not None:
            draw_scene(ax, rest, {reference: "landmark"} if FrameType(kind).needs_reference else {})
        points = [centre, ref]
        for tag, x1, ls, face in starts:
            frame = make_frame(kind, x1, ref, centre)
            origin = np.asarray(frame.origin, dtype=float)
            mine = tag == "start"
            ax.plot(*x1, "s", ms=11, mfc=face, mec="#d62728", mew=1.2, zorder=6,
                    label=(f"{trajector}: start, its frame solid" if mine
                           else f"{trajector}: another start, its frame dashed")
                    if first else None)
            if mine:
                ax.annotate(trajector, tuple(x1), xytext=(0, -13), textcoords="offset points",
                            ha="center", va="top", fontsize=7.5, zorder=6)
            for axis in (0, 1):
                direction = np.asarray(frame.R)[:, axis]
                tip = origin + axis_length * direction
                ax.annotate("", xy=tuple(tip), xytext=tuple(origin), zorder=7,
                            arrowprops=dict(arrowstyle="-|>", color=axis_colours[axis],
                                            lw=2.0 if mine else 1.4, ls=ls,
                                            shrinkA=0, shrinkB=0,
                                            alpha=1.0 if mine else 0.8),
                            ).set_gid(f"{kind} {tag} axis {axis}")
                name_at = origin + (axis_length + 9.0) * direction
                ax.text(*name_at, "x′" if axis == 0 else "y′", ha="center", va="center",
                        fontsize=9, color=axis_colours[axis],
                        fontweight="bold" if mine else "normal", zorder=7)
                points += [tip, name_at]
            world = to_world(p, frame)
            ax.plot(*world, "*", ms=14, mfc="#6a3d9a" if mine else "white", mec="#6a3d9a",
                    mew=1.2, zorder=8,
                    label=(f"p′ = ({p[0]:g}, {p[1]:g}) in the frame, in the world" if mine
                           else "p′ for the other start") if first else None)
            ax.plot(*zip(origin, world), ":", color="#6a3d9a", lw=1.0, zorder=4)
            points += [x1, world, origin]
        ax.plot(*centre, "x", color="0.3", ms=9, mew=2, zorder=5,
                label="workspace centre" if first else None)
        _image_axes(ax, _FRAME_TITLES[kind].format(ref=reference), points=points)
        first = False
    handles, labels = axes[0].get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda i: ("p′" in labels[i], "centre" in labels[i]))
    fig.legend([handles[i] for i in order], [labels[i] for i in order],
               loc="outside lower center", ncols=3, fontsize=9)
    fig.suptitle(title or "The intrinsic coordinate systems C1-C4 in one scene: each frame "
                 "puts the same intrinsic point p′ elsewhere", fontsize=11)
    return fig


# ----------------------------------------------------------------------------- the robot


def _joint_trajectory(traj: Any, function: str):
    """``traj`` when it is a :class:`rpdhmm.robot.JointTrajectory`, else TypeError.

    Checked without importing the robot: when :mod:`rpdhmm.robot.trajectory`
    has not been imported, no JointTrajectory exists."""
    module = sys.modules.get("rpdhmm.robot.trajectory")
    if module is None or not isinstance(traj, module.JointTrajectory):
        fail(function, "traj", "a JointTrajectory (rpdhmm.robot.plan_trajectory)",
             _describe(traj), TypeError)
    return traj


def plot_joints(traj: Any, path: str | Path | None = None):
    """The joint angles of a :class:`rpdhmm.robot.JointTrajectory` over time,
    one panel per joint, with the position limits.

    Each panel spans the angles reached; a limit is drawn (dashed) when it
    lies within that view, and every panel states its limits and how close
    the joint came to them. Non-converged waypoints are marked. The legend
    lists only what is drawn. Returns the matplotlib Figure and writes it to
    ``path`` when given (format from the suffix, e.g. .png).
    """
    traj = _joint_trajectory(traj, "plotting.plot_joints")
    nq = len(traj.joint_names)
    ncols = 2 if nq > 3 else 1
    nrows = -(-nq // ncols)
    fig = _figure(figsize=(10, 1.9 * nrows + 0.8), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    bad = ~traj.converged
    deg = np.rad2deg
    entries: dict[str, Any] = {}
    for j in range(nrows * ncols):
        ax = axes[j // ncols][j % ncols]
        if j >= nq:
            ax.set_visible(False)
            continue
        (line,) = ax.plot(traj.times, deg(traj.q[:, j]), color="C0", label="joint angle")
        entries.setdefault("joint angle", line)
        span = deg(traj.upper[j] - traj.lower[j])
        lo_v, hi_v = deg(traj.q[:, j].min()), deg(traj.q[:, j].max())
        pad = max(0.1 * (hi_v - lo_v), 0.02 * span, 1.0)
        view = (max(deg(traj.lower[j]), lo_v) - pad - 0.05 * span,
                min(deg(traj.upper[j]), hi_v) + pad + 0.05 * span)
        ax.set_ylim(*view)
        for limit in (deg(traj.lower[j]), deg(traj.upper[j])):
            if view[0] <= limit <= view[1]:
                shown = "limits" not in entries
                hline = ax.axhline(limit, color="C3", ls="--", lw=1,
                                   label="limits" if shown else "_limit")
                entries.setdefault("limits", hline)
        if bad.any():
            (marks,) = ax.plot(traj.times[bad], deg(traj.q[bad, j]), "x", color="C3",
                               label="IK not converged")
            entries.setdefault("IK not converged", marks)
        ax.set_ylabel(f"{traj.joint_names[j]} [deg]")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        margin = deg(min(traj.q[:, j].min() - traj.lower[j], traj.upper[j] - traj.q[:, j].max()))
        limits = (
            f"limits ±{deg(traj.upper[j]):.0f}°"
            if np.isclose(traj.lower[j], -traj.upper[j])
            else f"limits [{deg(traj.lower[j]):.0f}°, {deg(traj.upper[j]):.0f}°]"
        )
        ax.text(
            0.01,
            0.95,
            f"{limits}; closest approach {margin:.0f}° away",
            transform=ax.transAxes,
            va="top",
            fontsize=8,
            color="C3",
        )
    # With sharex only the last row numbers the time axis; a column that ends
    # a row earlier numbers it on its own last panel.
    for c in range(ncols):
        col = [axes[r][c] for r in range(nrows) if r * ncols + c < nq]
        if col:
            col[-1].xaxis.set_tick_params(labelbottom=True)
    order = [k for k in ("joint angle", "limits", "IK not converged") if k in entries]
    fig.legend([entries[k] for k in order], order, loc="outside lower center",
               ncols=len(order), fontsize=9)
    fig.suptitle(
        f"{traj.robot_name}: joint trajectory ({len(traj.times)} waypoints, "
        f"time scale x{traj.time_scale:.2f}, peak |qdot|/limit "
        f"{traj.peak_velocity_ratio:.2f} at the nominal rate)"
    )
    if path is not None:
        save(fig, path)
    return fig


def plot_tool_path(traj: Any, path: str | Path | None = None):
    """The tool path of a :class:`rpdhmm.robot.JointTrajectory` against its
    target path in the two views the motion lives in, and the residual.

    The first view is the base frame's coordinate plane closest to the
    path's principal plane (the plane of its two largest principal axes):
    the front view (y-z, seen from behind the arm) for a path in the
    vertical image plane, where lifts and arcs show, the top view (x-y) for
    one on a table, the side view (x-z) for one in the arm's sagittal
    plane. The second is the other view that shows the most of the path
    (ties: top, side, front).

    When the trajectory tracked an orientation per waypoint
    (``target_orientations``), the top and side views also draw the reached
    tool axes (x, y, z; forward kinematics) as short triads at a few
    waypoints, projected onto the view's plane, and the title gives the
    largest orientation residual too. Returns the matplotlib Figure and
    writes it to ``path`` when given.
    """
    traj = _joint_trajectory(traj, "plotting.plot_tool_path")
    fig = _figure(figsize=(13, 4.2), layout="constrained")
    ax_top, ax_side, ax_err = fig.subplots(1, 3)
    tg, tp = traj.targets, traj.tool_positions
    bad = ~traj.converged
    triads = _triad_waypoints(traj)
    for ax, (i, j), title in zip((ax_top, ax_side), *zip(*_tool_path_views(tg))):
        ax.plot(tg[:, i], tg[:, j], "-", color="C1", lw=3, alpha=0.5, label="target path")
        ax.plot(tp[:, i], tp[:, j], "-", color="C0", lw=1.2, label="tool path (FK of IK)")
        ax.plot(tg[0, i], tg[0, j], "o", color="C2", label="start")
        if bad.any():
            ax.plot(tg[bad, i], tg[bad, j], "x", color="C3", label="IK not converged")
        if triads is not None:
            _draw_triads(ax, tp, triads, (i, j), labelled=ax is ax_top)
        ax.set_xlabel(_AXIS_LABELS[i])
        ax.set_ylabel(_AXIS_LABELS[j])
        if i == 1:  # the front view, seen from behind the arm: the robot's left on the left
            ax.invert_xaxis()
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    ax_top.legend(fontsize=8, loc="best")
    err_mm = np.maximum(traj.position_error * 1e3, 1e-12)
    ax_err.semilogy(traj.times, err_mm, color="C0", label="position residual [mm]")
    ax_err.semilogy(
        traj.times,
        np.maximum(np.rad2deg(traj.orientation_error), 1e-12),
        color="C4",
        label="orientation residual [deg]",
    )
    ax_err.axhline(1.0, color="C3", ls="--", lw=1, label="1 mm")
    ax_err.set_xlabel("time [s]")
    ax_err.set_ylabel("residual [mm] / [deg]")
    ax_err.set_title("IK residual per waypoint")
    ax_err.grid(alpha=0.3, which="both")
    ax_err.legend(fontsize=8)
    residual = f"max residual {traj.position_error.max() * 1e3:.2g} mm"
    if triads is not None:
        residual += f", {np.rad2deg(traj.orientation_error.max()):.2g}°"
    fig.suptitle(
        f"{traj.robot_name}: tool path vs target ({int(traj.converged.sum())}/{len(traj.status)} "
        f"waypoints converged, {residual})"
    )
    if path is not None:
        save(fig, path)
    return fig


#: the base frame's axes as the tool-path views label them
_AXIS_LABELS = ("x [m] (forward)", "y [m] (left)", "z [m] (up)")
#: the views of :func:`plot_tool_path`: (horizontal axis, vertical axis), title
_VIEWS = (((0, 1), "top view"), ((0, 2), "side view"), ((1, 2), "front view"))


def _tool_path_views(path: np.ndarray) -> list[tuple[tuple[int, int], str]]:
    """The two views :func:`plot_tool_path` draws for a (T, 3) path: first the
    coordinate plane whose normal is closest to the normal of the path's
    principal plane (smallest principal axis), then the other view that
    keeps the most of the path's spread. A path with no spread at all (a
    single point) gets the top and side views."""
    p = np.asarray(path, dtype=float)
    centred = p - p.mean(axis=0)
    spread = (centred**2).sum(axis=0)
    if len(p) < 2 or not np.any(spread > 0):
        return [_VIEWS[0], _VIEWS[1]]
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    if len(sv) == 3 and sv[1] > 1e-9 * sv[0]:
        dropped = int(np.argmax(np.abs(vt[-1])))  # 0: front view, 1: side view, 2: top view
    else:  # a straight line: every plane through it holds it; drop the least-spread axis
        dropped = int(np.argmin(spread))
    first = next(v for v in _VIEWS if dropped not in v[0])
    rest = [v for v in _VIEWS if v is not first]
    second = max(rest, key=lambda v: float(spread[list(v[0])].sum()))
    return [first, second]


#: the tool axes of :func:`plot_tool_path`'s triads, and how many it draws
_TRIAD_COLOURS = (("x", "#d62728"), ("y", "#2ca02c"), ("z", "#1f3fbf"))
_TRIADS = 6


def _triad_waypoints(traj: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """``(indices, rotations)`` of the waypoints whose reached tool axes
    :func:`plot_tool_path` draws, or None when the trajectory tracked no
    orientation per waypoint."""
    reached = getattr(traj, "tool_orientations", None)
    if getattr(traj, "target_orientations", None) is None or reached is None:
        return None
    from .orientation import to_matrix

    idx = np.unique(np.linspace(0, len(reached) - 1, min(_TRIADS, len(reached))).round()
                    .astype(int))
    return idx, to_matrix(reached[idx])


def _draw_triads(ax, tool: np.ndarray, triads: tuple[np.ndarray, np.ndarray],
                 axes: tuple[int, int], labelled: bool) -> None:
    """The tool axes at ``triads`` as segments from the tool position,
    projected onto the view's ``axes``; 1/8 of the path's extent long."""
    idx, rot = triads
    extent = float(np.ptp(tool[:, list(axes)], axis=0).max()) if len(tool) > 1 else 0.0
    length = 0.125 * extent if extent > 0 else 0.05
    i, j = axes
    for k, (name, colour) in enumerate(_TRIAD_COLOURS):
        xs, ys = [], []
        for n, t in enumerate(idx):
            end = tool[t] + length * rot[n][:, k]
            xs += [tool[t, i], end[i], np.nan]
            ys += [tool[t, j], end[j], np.nan]
        label = (f"tool {name} axis (reached, {len(idx)} waypoints)" if labelled
                 else "_nolegend_")
        ax.plot(xs, ys, "-", color=colour, lw=1.5, label=label)
