"""The main job's report: the paper's whole experiment on the embedded demonstrator.

:func:`run_demo` learns every verb from TA-2 ... TA-9, evaluates on RA-5
(:func:`rpdhmm.experiments.paper.run_experiment`), draws the paper's figures from the
models it learned (:mod:`rpdhmm.experiments.figures`; nothing is trained twice), executes
one generated trajectory on the PA-10 (:mod:`rpdhmm.robot`, when Pinocchio is
installed) and writes into one directory

- ``report.md`` and ``report.html`` (the same document; the HTML is
  self-contained apart from the PNG figures beside it),
- ``results.json``, the same numbers for programs (:func:`results_dict`),
- ``fig5_*.png`` ... ``fig9_*.png`` and ``robot_*.png``.

The document is a list of blocks (:class:`Heading`, :class:`Paragraph`,
:class:`Table`, :class:`Image`, :class:`Bullets`) rendered by
:func:`to_markdown` and :func:`to_html`.
"""

from __future__ import annotations

import functools
import html
import json
import math
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import plotting
from .._core import __version__
from .._io import atomic_write_text
from .._validation import fail
from ..data import Scene
from ..evaluation import generation_error
from ..frames import FRAME_TYPES, FrameType, same_reference
from ..learner import LearnerConfig, result_of
from ..model import Model
from . import figures
from .demonstrator import (
    NATURAL_FRAME,
    TABLE_I,
    VERBS,
    Experiment,
    make_experiment,
)
from .pairs import PAIR_COLUMNS, pairs_dict, run_pairs
from .paper import LANDMARK_TYPES, ExperimentResults, request_reference, run_experiment

__all__ = [
    "FIG7_SIZES",
    "FIG8_REQUESTS",
    "FIG8_SCENE",
    "Bullets",
    "Demo",
    "Heading",
    "Image",
    "Paragraph",
    "Table",
    "Video",
    "execute_on_robot",
    "fmt",
    "results_dict",
    "run_demo",
    "to_html",
    "to_markdown",
]

#: Training-set sizes whose place-on trajectories Fig. 7 shows (the paper's).
FIG7_SIZES = (2, 4, 6, 8)
#: The scene of Fig. 8: four objects at different image heights, laid out
#: like the paper's so that its five requests make sense (obj3 between obj1
#: and obj2, so that jumping over either lands on opposite sides).
FIG8_SCENE = Scene({"obj1": [90.0, 70.0], "obj2": [245.0, 60.0], "obj3": [170.0, 95.0],
                    "obj4": [235.0, 140.0]})
#: The paper's Fig. 8 requests: (a) [jump-over, 3, 2], (b) [jump-over, 3, 1],
#: (c) [move-closer, 4, 1], (d) [move-closer, 1, 3], (e) [rotate, 1].
FIG8_REQUESTS: tuple[tuple[str, str, str | None], ...] = (
    ("jump-over", "obj3", "obj2"),
    ("jump-over", "obj3", "obj1"),
    ("move-closer", "obj4", "obj1"),
    ("move-closer", "obj1", "obj3"),
    ("rotate", "obj1", None),
)
#: Trajectories drawn from each Fig. 8 trajectory distribution.
FIG8_SAMPLES = 5
#: What the paper reports, quoted for comparison (Sec. V-VI).
PAPER_STATES = {v: (10 if v == "put-down" else 18) for v in VERBS}
PAPER_LEARN_SECONDS = 9.8
PAPER_RECOGNITION = 0.90
PAPER_FINAL_VARIANCE = {2: 26.6, 4: 23.5, 6: 5.41, 8: 7.44}
_VARIANTS = ("origin/exact", "origin/frame", "origin/state", "paper/exact", "paper/frame",
             "paper/state", "origin/exact/no start frame", "origin/frame/no start frame",
             "origin/state/no start frame")

Progress = Callable[[int, int, str], None]


# ----------------------------------------------------------------------------- document


@dataclass
class Heading:
    text: str
    level: int = 2


@dataclass
class Paragraph:
    text: str


@dataclass
class Bullets:
    items: list[str]


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass
class Image:
    path: str  # relative to the report
    alt: str
    caption: str


@dataclass
class Video:
    path: str  # relative to the report
    alt: str
    caption: str


Block = Any


def to_markdown(blocks: Sequence[Block]) -> str:
    """The document as Markdown (GitHub flavour: pipe tables)."""
    out: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            out += ["#" * b.level + " " + b.text, ""]
        elif isinstance(b, Paragraph):
            out += [b.text, ""]
        elif isinstance(b, Bullets):
            out += [f"- {item}" for item in b.items] + [""]
        elif isinstance(b, Table):
            if b.caption:
                out += [b.caption, ""]
            out.append("| " + " | ".join(b.header) + " |")
            out.append("|" + "---|" * len(b.header))
            out += ["| " + " | ".join(row) + " |" for row in b.rows]
            out.append("")
        elif isinstance(b, Image):
            out += [f"![{b.alt}]({b.path})", "", b.caption, ""]
        elif isinstance(b, Video):
            out += [f"[{b.alt} (video)]({b.path})", "", b.caption, ""]
        else:
            fail("experiments.report.to_markdown", "blocks", "Heading, Paragraph, Bullets, "
                 "Table or Image blocks", f"an unknown block {type(b).__name__}", TypeError)
    return "\n".join(out).rstrip() + "\n"


_INLINE = re.compile(r"`([^`]+)`|\*\*([^*]+)\*\*")


def _inline_html(text: str) -> str:
    """Escape ``text`` and turn the inline Markdown this report uses (`code`,
    **bold**) into HTML."""
    parts, pos = [], 0
    for m in _INLINE.finditer(text):
        parts.append(html.escape(text[pos:m.start()]))
        if m.group(1) is not None:
            parts.append(f"<code>{html.escape(m.group(1))}</code>")
        else:
            parts.append(f"<strong>{html.escape(m.group(2))}</strong>")
        pos = m.end()
    parts.append(html.escape(text[pos:]))
    return "".join(parts)


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 62rem; margin: 2rem auto;
       padding: 0 1rem; line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 0.5rem 0 1.2rem; font-size: 0.92rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: left; }
th { background: #f0f3f7; }
code { background: #f4f4f4; padding: 0 0.2rem; border-radius: 3px; }
figure { margin: 1rem 0 1.6rem; }
figure img, figure video { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9rem; color: #444; margin-top: 0.3rem; }
"""


def to_html(blocks: Sequence[Block], title: str) -> str:
    """The document as one HTML page (inline style; images referenced by path)."""
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           f"<title>{html.escape(title)}</title>", f"<style>{_CSS}</style>", "</head>",
           "<body>"]
    for b in blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}>{_inline_html(b.text)}</h{b.level}>")
        elif isinstance(b, Paragraph):
            out.append(f"<p>{_inline_html(b.text)}</p>")
        elif isinstance(b, Bullets):
            out.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b.items)
                       + "</ul>")
        elif isinstance(b, Table):
            if b.caption:
                out.append(f"<p>{_inline_html(b.caption)}</p>")
            head = "".join(f"<th>{_inline_html(h)}</th>" for h in b.header)
            body = "".join("<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in row)
                           + "</tr>" for row in b.rows)
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif isinstance(b, Image):
            out.append(f'<figure><img src="{html.escape(b.path)}" alt="{html.escape(b.alt)}">'
                       f"<figcaption>{_inline_html(b.caption)}</figcaption></figure>")
        elif isinstance(b, Video):
            out.append(f'<figure><video src="{html.escape(b.path)}" controls loop muted '
                       f'playsinline title="{html.escape(b.alt)}"></video>'
                       f"<figcaption>{_inline_html(b.caption)}</figcaption></figure>")
        else:
            fail("experiments.report.to_html", "blocks", "Heading, Paragraph, Bullets, Table "
                 "or Image blocks", f"an unknown block {type(b).__name__}", TypeError)
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"


def fmt(value: float, digits: int = 2) -> str:
    """A number as the report prints it (``n/a`` for NaN and infinities)."""
    v = float(value)
    return f"{v:.{digits}f}" if math.isfinite(v) else "n/a"


def _pct(value: float) -> str:
    return f"{100.0 * value:.1f} %" if math.isfinite(value) else "n/a"


# ----------------------------------------------------------------------------- robot


def execute_on_robot(points: np.ndarray, out_dir: Path | None = None,
                     prefix: str = "robot", *, orientation: np.ndarray | None = None,
                     calibration: Any = None, tool_offset: np.ndarray | None = None
                     ) -> dict[str, Any]:
    """Execute a generated trajectory on the PA-10: calibration (default: the
    image-plane one), IK along the trajectory, velocity check and time scaling
    (:func:`rpdhmm.robot.plan_trajectory`).

    Without ``orientation`` the gripper points down at every waypoint; with
    one (T x 4 unit quaternions, a pose verb's generated orientations, 3-D
    ``points``) the tool follows it, held as ``tool_offset`` says (the tool's
    rotation in the object's axes) through ``calibration``'s rotation.
    ``calibration``: a :class:`rpdhmm.robot.Calibration` or a 4 x 4 matrix (a
    transform calibration, data to robot base).

    Returns a summary (``available`` False with the ``reason`` when Pinocchio
    is missing) and writes ``<prefix>_joints.png`` and ``<prefix>_tool_path.png``
    into ``out_dir`` when given.
    """
    try:
        from .. import robot
    except ImportError as err:
        return {"available": False, "reason": str(err)}
    arm = robot.load_robot("pa10")
    if calibration is None:
        cal = robot.default_calibration()
    elif isinstance(calibration, robot.Calibration):
        cal = calibration
    else:
        cal = robot.Calibration(transform=np.asarray(calibration, dtype=float))
    if orientation is None:
        jt = robot.plan_trajectory(arm, points, cal)
    else:
        jt = robot.plan_trajectory(arm, points, cal, orientation=orientation,
                                   tool_offset=tool_offset)
    converged = jt.converged
    summary: dict[str, Any] = {
        "available": True,
        "robot": jt.robot_name,
        "waypoints": len(jt.status),
        "converged": int(converged.sum()),
        "ik_success_rate": float(converged.mean()),
        "status_counts": {s.value: int(sum(1 for x in jt.status if x is s))
                          for s in robot.IKStatus if any(x is s for x in jt.status)},
        "worst_position_residual_m": float(np.max(jt.position_error)),
        "worst_orientation_residual_rad": float(np.max(jt.orientation_error)),
        "velocity_scale_factor": float(jt.time_scale),
        "peak_velocity_ratio": float(jt.peak_velocity_ratio),
        "duration_s": float(jt.times[-1]) if len(jt.times) else 0.0,
        "nominal_duration_s": float((len(jt.times) - 1) / robot.DEFAULT_FPS),
        "within_limits": bool(jt.within_limits),
        "calibration": cal.to_dict(),
    }
    if out_dir is not None:
        figs = {"joints": f"{prefix}_joints.png", "tool_path": f"{prefix}_tool_path.png"}
        figures.save(plotting.plot_joints(jt), out_dir / figs["joints"])
        figures.save(plotting.plot_tool_path(jt), out_dir / figs["tool_path"])
        summary["figures"] = figs
    return summary


# ----------------------------------------------------------------------------- the demo


@dataclass
class Demo:
    """What :func:`run_demo` computed and wrote."""

    out_dir: Path
    results: ExperimentResults
    experiment: Experiment
    summary: dict[str, Any]
    blocks: list[Block]
    figures: dict[str, Path]
    seconds: float
    files: dict[str, Path] = field(default_factory=dict)


def _fig7_demo(exp: Experiment, verb: str = "place-on"):
    """The RA-5 demonstration of ``verb`` that Fig. 7 uses: the first one with
    at least three objects (the paper's scene has three), else the first."""
    pairs = [(d, r) for d, r in zip(exp.test, exp.requests) if d.verb == verb]
    for d, r in pairs:
        if len(d.scene.objects) >= 3:
            return d, r
    return pairs[0]


def _final_variance(model: Model, verb: str, axis: int = 1) -> float:
    """Variance of position coordinate ``axis`` (1: vertical) in the last state."""
    vm = model[verb]
    return float(vm._full_covars()[-1][axis, axis])


def results_dict(res: ExperimentResults, **extra: Any) -> dict[str, Any]:
    """The experiment's numbers as JSON-ready data (``results.json``).

    ``table2`` verb -> chosen type, ``states`` verb -> chosen state count,
    ``reference_accuracy``, ``recognition_accuracy``, ``D`` verb -> {L: D},
    ``D_anchoring`` verb -> {"origin", "paper"} at the largest L with the
    default pin, ``D_variants`` (every variant), ``seed``, ``version``, plus
    ``extra``. Wall-clock times are in :func:`timings_dict`.
    """
    Lmax = max(res.sizes)
    doc = {
        "version": __version__,
        "seed": res.seed,
        "sizes": list(res.sizes),
        "table2": res.table2,
        "states": res.states,
        "reference_accuracy": _num(res.reference_accuracy),
        "reference_counts": list(res.reference_counts),
        "recognition_accuracy": _num(res.recognition_accuracy),
        "recognition": {k: {"verb": t, "recognised": p, "reference": r}
                        for k, (t, p, r) in res.recognition.items()},
        "D": {v: {str(L): _num(d) for L, d in sorted(per.items())} for v, per in res.D.items()},
        "D_anchoring": {v: {"origin": _num(d["origin/exact"]), "paper": _num(d["paper/exact"])}
                        for v, d in res.D_variants.items()},
        "D_variants": {v: {k: _num(x) for k, x in d.items()} for v, d in res.D_variants.items()},
        "type_scores": {
            v: {t: {"raw": _num(s.loglik_per_frame), "penalised": _num(s.penalised_per_frame),
                    "reduces_to": s.reduces_to, "error": s.error}
                for t, s in r.type_scores.items()}
            for v, r in res.reports[Lmax].items()
        },
        "cv_scores": {v: {str(n): _num(s) for n, s in r.cv_scores.items()}
                      for v, r in res.reports[Lmax].items()},
    }
    doc.update(extra)
    return doc


def timings_dict(res: ExperimentResults, **extra: Any) -> dict[str, Any]:
    """The experiment's wall-clock times (``timings.json``), kept apart from
    ``results.json`` so that the same seed writes the same results file:
    ``learn_seconds`` verb -> seconds at the largest L, ``experiment_seconds``,
    plus ``extra``."""
    doc = {
        "version": __version__,
        "seed": res.seed,
        "learn_seconds": {v: float(s) for v, s in res.learn_seconds.items()},
        "experiment_seconds": float(res.total_seconds),
    }
    doc.update(extra)
    return doc


def _num(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def _render(kind: str, path: str, kwargs: dict[str, Any]) -> str:
    """Draw one figure of :mod:`rpdhmm.experiments.figures` and write it to ``path`` (a
    job for a process pool: a scene travels as a plain dict)."""
    fn = {"fig5": figures.output_densities, "fig6": figures.type_scores,
          "fig7": figures.training_sizes, "fig8": figures.combinations,
          "fig9": figures.error_vs_size, "pose_views": figures.pose_views,
          "pairs": figures.pair_placements}[kind]
    kwargs = dict(kwargs)
    if "scene" in kwargs:
        kwargs["scene"] = Scene(**kwargs["scene"])
    if "rows" in kwargs:  # the placements of pair_placements
        kwargs["rows"] = {v: [{**p, "scene": Scene(**p["scene"])} for p in ps]
                          for v, ps in kwargs["rows"].items()}
    figures.save(fn(**kwargs), path)
    return path


def _robot_job(points: np.ndarray, out_dir: str, **kwargs: Any) -> dict[str, Any]:
    return execute_on_robot(points, Path(out_dir), **kwargs)


def _sim_job(model: Model, seed: int, out_dir: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The simulated part (:func:`rpdhmm.experiments.execution.run_section`)."""
    try:
        from . import execution
    except ImportError as err:  # no Pinocchio: the robot section says so already
        return {"available": False, "reason": str(err), "install": 'pip install "rpdhmm[sim]"'}, {}
    return execution.run_section(model, make_experiment(seed), out_dir)


def run_demo(out_dir: str | Path, seed: int = 0, sizes: Sequence[int] = tuple(range(2, 10)),
             config: LearnerConfig | None = None, executor: Any = None,
             progress: Progress | None = None, robot: bool = True) -> Demo:
    """Run the paper's experiment and write the report into ``out_dir``.

    ``sizes``: the training sets TA-L (default 2 ... 9); ``config`` and
    ``executor`` as for :func:`rpdhmm.learn` (``None``: one process pool for
    the whole demo, ``"serial"``: this process); the figures and the robot
    run on the same executor. ``progress(done, total, message)`` is called as
    the work advances; ``robot=False`` leaves out the robot section's
    computation (the section then says so).
    """
    return _run_report("run_demo", out_dir, seed, sizes, config, executor, progress,
                       make_experiment, functools.partial(_paper_figures, robot=robot), _TITLE)


#: What a report draws once its experiment has run: ``draw(out, results, experiment,
#: executor, step)`` -> ``(summary, blocks, figures, timings)``, ``timings`` the
#: wall-clock times of its parts for ``timings.json``; ``step(k, message)`` reports
#: the k-th of its three steps (1: the figures are drawn, 2: the robot has run).
Draw = Callable[[Path, ExperimentResults, Experiment, Any, Callable[[int, str], None]],
                tuple[dict[str, Any], list[Block], dict[str, Path], dict[str, Any]]]


def _run_report(function: str, out_dir: str | Path, seed: int, sizes: Sequence[int],
               config: LearnerConfig | None, executor: Any, progress: Progress | None,
               make: Callable[[int], Experiment], draw: Draw, title: str) -> Demo:
    """The frame of a demo report (:func:`run_demo`, and
    :func:`rpdhmm.experiments.report3d.run_demo3d` for the 3-D demonstrator): check
    ``sizes`` (errors name ``function``), make the experiment of ``seed``
    (``make``), run it (:func:`rpdhmm.experiments.paper.run_experiment`) and
    ``draw`` its figures and document on one executor, then write the report
    (:func:`_write_report`) with the wall time of the whole."""
    from ..learner import running

    t0 = time.perf_counter()
    out = Path(out_dir)
    sizes = _training_sizes(sizes, function)
    out.mkdir(parents=True, exist_ok=True)
    n_exp = len(sizes) + 2
    total = n_exp + 3

    def tick(done: int, message: str) -> None:
        if progress:
            progress(done, total, message)

    with running(executor) as ex:
        exp = make(seed)
        res = run_experiment(seed=seed, sizes=sizes, config=config, executor=ex, experiment=exp,
                             progress=(lambda d, _t, msg: tick(d, msg)) if progress else None)
        summary, blocks, figs, times = draw(out, res, exp, ex,
                                            lambda k, msg: tick(n_exp + k, msg))
    seconds = time.perf_counter() - t0
    blocks.append(Paragraph(f"Wall time of the whole demo (experiment, figures, robot, "
                            f"report): {seconds:.1f} s."))
    files = _write_report(out, blocks, title, summary,
                          timings_dict(res, demo_seconds=seconds, **times))
    tick(total, "done")
    return Demo(out, res, exp, summary, blocks, figs, seconds, files)


def _training_sizes(sizes: Sequence[int], function: str) -> list[int]:
    """The training-set sizes L of a demo, sorted and without repeats (1 to 9)."""
    sizes = sorted({int(L) for L in sizes})
    if not sizes or sizes[0] < 1 or sizes[-1] > 9:
        fail(function, "sizes", "training-set sizes from 1 to 9", str(list(sizes)))
    return sizes


def _collect_figures(out: Path, jobs: Mapping[str, Any], names: Mapping[str, str],
                    robot_job: Any, step: Callable[[int, str], None], robot_step: str,
                    skipped: str) -> tuple[dict[str, Path], dict[str, Any]]:
    """Wait for the figure ``jobs`` (key -> future of the path of ``names[key]``) and
    the robot's (or say ``skipped`` when there is none): the figures by key, the
    robot's among them as ``robot_<figure>``, and the robot's summary."""
    figs: dict[str, Path] = {k: Path(result_of(jobs[k])) for k in names}
    step(1, robot_step)
    rob = result_of(robot_job) if robot_job is not None else {
        "available": False, "reason": skipped}
    for key, name in rob.get("figures", {}).items():
        figs[f"robot_{key}"] = out / name
    step(2, "writing the report")
    return figs, rob


def _paper_figures(out: Path, res: ExperimentResults, exp: Experiment, ex: Any,
                   step: Callable[[int, str], None], robot: bool
                   ) -> tuple[dict[str, Any], list[Block], dict[str, Path]]:
    sizes = res.sizes
    Lmax = sizes[-1]
    model = res.models[Lmax]
    reports = res.reports[Lmax]
    step(0, "figures and robot")

    # Fig. 7: place-on from TA-2/4/6/8 in one RA-5 scene.
    demo7, req7 = _fig7_demo(exp)
    fig7_sizes = [L for L in FIG7_SIZES if L in res.models] or list(sizes)
    gen7 = {L: res.models[L].generate(req7.scene, "place-on", req7.trajector,
                                      request_reference(res.models[L], "place-on",
                                                        req7.reference))
            for L in fig7_sizes}
    fig7 = {
        "demonstration": demo7.id,
        "trajector": req7.trajector,
        "landmark": req7.reference,
        "by_L": {str(L): {
            "D": generation_error(demo7.trajectory, g.trajectory),
            "end_distance": float(np.linalg.norm(g.trajectory[-1] - demo7.trajectory[-1])),
            "final_state_vertical_variance": _final_variance(res.models[L], "place-on"),
            "type": res.models[L]["place-on"].type,
        } for L, g in gen7.items()},
    }
    # Fig. 8: the paper's five requests in one scene.
    gen8 = [model.generate(FIG8_SCENE, v, t, request_reference(model, v, r),
                           samples=FIG8_SAMPLES, seed=res.seed + i)
            for i, (v, t, r) in enumerate(FIG8_REQUESTS)]
    order = [v for v in figures.PAPER_ORDER if v in reports]
    names = {
        "fig5": "fig5_output_densities_place_on.png",
        "fig6": "fig6_type_scores.png",
        "fig7": "fig7_training_sizes_place_on.png",
        "fig8": "fig8_combinations.png",
        "fig9": "fig9_error_vs_size.png",
        "pairs": "pairs_two_references.png",
    }
    # Verbs with two references (beyond the paper): their own TA-9 and RA-5.
    pairs = run_pairs(res.seed, executor=ex)
    payloads: dict[str, dict[str, Any]] = {
        "fig5": {"model": model["place-on"]},
        "fig6": {"scores": {v: reports[v].type_scores for v in order},
                 "chosen": {v: reports[v].chosen_type for v in order},
                 "title": "Average log-likelihood per frame of the intrinsic coordinate "
                          f"systems (TA-{Lmax})"},
        "fig7": {"scene": req7.scene.to_dict(), "trajector": req7.trajector,
                 "landmark": req7.reference, "demonstrated": np.array(demo7.trajectory),
                 "generated": gen7, "types": {L: res.models[L]["place-on"].type for L in gen7},
                 "title": f"'place-on' in RA-5 scene {demo7.id}: {req7.trajector} onto "
                          f"{req7.reference}"},
        "fig8": {"scene": FIG8_SCENE.to_dict(), "requests": FIG8_REQUESTS, "generated": gen8},
        "fig9": {"D": {v: res.D[v] for v in VERBS if res.D.get(v)}},
        "pairs": {"rows": {v: [{"scene": q.scene.to_dict(), "id": d.id, "trajector": q.trajector,
                                "pair": list(q.reference), "demonstrated": np.array(d.trajectory),
                                "generated": g,
                                "D": generation_error(d.trajectory, g.trajectory)}
                               for d, q, g in rows]
                           for v, rows in pairs.generated.items()}},
    }
    jobs = {k: ex.submit(_render, k, str(out / names[k]), payloads[k]) for k in names}
    robot_job = sim_job = None
    if robot:
        # The robot executes the TA-Lmax place-on in the scene of Fig. 7, and every
        # RA-5 request in the simulated world (with the [sim] extra).
        g_robot = gen7[Lmax] if Lmax in gen7 else model.generate(
            req7.scene, "place-on", req7.trajector,
            request_reference(model, "place-on", req7.reference))
        robot_job = ex.submit(_robot_job, np.array(g_robot.trajectory), str(out))
        sim_job = ex.submit(_sim_job, model, res.seed, str(out))
    figs, rob = _collect_figures(out, jobs, names, robot_job, step, "robot (IK on the PA-10)",
                                "skipped (robot=False)")
    sim, sim_times = result_of(sim_job) if sim_job is not None else (
        {"available": False, "reason": "skipped (robot=False)"}, {})
    for verb, name in (sim.get("strips") or {}).items():
        figs[f"robot_strip_{verb}"] = out / name
    for verb, name in (sim.get("strips_clearance") or {}).items():
        figs[f"robot_strip_{verb}_clearance"] = out / name
    summary = results_dict(res, fig7=fig7, robot=rob,
                           reference_by_verb=_reference_table(res, exp), simulation=sim,
                           pairs=pairs_dict(pairs))
    return (summary, _document(res, exp, summary, figs, out), figs,
            {"simulation": sim_times, "pairs_learn_seconds": pairs.seconds})


_TITLE = "rpdhmm: the paper's experiment on the embedded demonstrator"


def _write_report(out: Path, blocks: Sequence[Block], title: str, results: Mapping[str, Any],
                 timings: Mapping[str, Any]) -> dict[str, Path]:
    """Write the report's four files into ``out``: ``report.md``, ``report.html``
    (the same document), ``results.json`` (``results``) and ``timings.json``
    (``timings``, the wall-clock times kept apart so that a seed always writes the
    same results file); returns them by kind."""
    files = {
        "markdown": out / "report.md",
        "html": out / "report.html",
        "json": out / "results.json",
        "timings": out / "timings.json",
    }
    atomic_write_text(files["markdown"], to_markdown(blocks))
    atomic_write_text(files["html"], to_html(blocks, title))
    atomic_write_text(files["json"], json.dumps(results, indent=2, allow_nan=False) + "\n")
    atomic_write_text(files["timings"], json.dumps(timings, indent=2, allow_nan=False) + "\n")
    return files


def _calibration_text(rob: Mapping[str, Any]) -> str:
    cal = rob.get("calibration", {})
    if cal.get("kind") != "plane":
        return "a 4x4 transform"
    w, h = cal["image_size_px"]
    k = cal["scale_m_per_px"]
    if abs(cal["image_y_axis"][2]) > 0.5:  # image y up: a vertical plane facing the arm
        return (f"{w:g} x {h:g} px onto a vertical plane of {w * k:.2f} m x {h * k:.2f} m, "
                f"{cal['origin_m'][0]:.2f} m in front of the base, image y up")
    return (f"{w:g} x {h:g} px onto {w * k:.2f} m x {h * k:.2f} m, {cal['origin_m'][2]:.2f} m "
            "above the base")


def _reference_table(res: ExperimentResults, exp: Experiment) -> dict[str, dict[str, int]]:
    """verb -> {"right", "total"}: chosen references of the TA-Lmax demonstrations
    against the truth (verbs whose natural frame has a landmark only)."""
    Lmax = max(res.sizes)
    out = {}
    for v, r in res.reports[Lmax].items():
        if exp.natural_frame.get(v) not in LANDMARK_TYPES:
            continue
        pairs = list(zip(r.demonstration_ids, r.references))
        out[v] = {"right": sum(same_reference(exp.truth[i].reference, ref) for i, ref in pairs),
                  "total": len(pairs)}
    return out


def _cv_rows(reports: Mapping[str, Any], verbs: Sequence[str]
             ) -> tuple[list[int], list[list[str]]]:
    """The state counts tried and, per verb, the held-out log-likelihood per frame of
    each (* = chosen)."""
    counts = sorted({n for v in verbs for n in reports[v].cv_scores})
    rows = [[v] + [fmt(reports[v].cv_scores.get(n, math.nan), 3)
                   + (" *" if n == reports[v].n_states else "") for n in counts]
            for v in verbs]
    return counts, rows


def _type_score_rows(reports: Mapping[str, Any], verbs: Sequence[str]) -> list[list[str]]:
    """Per verb, raw / penalised nats per frame of every type (bold: chosen)."""
    rows = []
    for v in verbs:
        ts = reports[v].type_scores
        cells = []
        for t in FRAME_TYPES:
            sc = ts.get(t)
            if sc is None:
                cells.append("-")
                continue
            c = f"{fmt(sc.loglik_per_frame, 3)} / {fmt(sc.penalised_per_frame, 3)}"
            if sc.reduces_to:
                c += f" (≡{sc.reduces_to})"
            if t == reports[v].chosen_type:
                c = f"**{c}**"
            cells.append(c)
        rows.append([v, *cells])
    return rows


def _variant_rows(res: ExperimentResults, verbs: Sequence[str]) -> list[list[str]]:
    """Per verb, D of every anchoring, pin and start-frame variant and the best."""
    reports = res.reports[max(res.sizes)]
    rows = []
    for v in verbs:
        d = res.D_variants[v]
        best = min(_VARIANTS, key=lambda k: d[k])
        rows.append([v, reports[v].chosen_type] + [fmt(d[k]) for k in _VARIANTS] + [best])
    return rows


def _learning_time(res: ExperimentResults, verbs: Sequence[str]) -> list[Block]:
    """The section on learning time per verb at the largest L."""
    mean_s = float(np.mean(list(res.learn_seconds.values()))) if res.learn_seconds else math.nan
    return [Heading(f"Learning time per verb (TA-{max(res.sizes)})"),
            Table(["verb", "seconds"], [[v, fmt(res.learn_seconds[v])] for v in verbs]
                  + [["mean", fmt(mean_s)]]),
            Paragraph(f"Seconds of computation spent on each verb's jobs (reference search per "
                      f"type, cross-validation folds, refit), whichever process ran them. The "
                      f"paper reports {PAPER_LEARN_SECONDS} s per verb on a quad-core 2.66 GHz "
                      f"computer. The whole experiment (all {len(res.sizes)} training sets, "
                      f"D, variants, recognition) took {fmt(res.total_seconds, 1)} s of wall "
                      "time.")]


def _robot_rows(rob: Mapping[str, Any]) -> list[list[str]]:
    """The robot section's table: IK, residuals, speeds and limits."""
    sc = rob["status_counts"]
    return [
        ["waypoints", str(rob["waypoints"])],
        ["IK success rate", f"{rob['converged']}/{rob['waypoints']} "
                            f"({_pct(rob['ik_success_rate'])})"],
        ["status counts", ", ".join(f"{k}: {n}" for k, n in sc.items())],
        ["worst position residual", f"{rob['worst_position_residual_m'] * 1e3:.3g} mm"],
        ["worst orientation residual",
         f"{math.degrees(rob['worst_orientation_residual_rad']):.3g} deg"],
        ["peak joint speed / limit at 30 frame/s", fmt(rob["peak_velocity_ratio"], 3)],
        ["velocity scale factor (time stretch)", fmt(rob["velocity_scale_factor"], 3)],
        ["duration (nominal → executed)", f"{fmt(rob['nominal_duration_s'])} s → "
                                          f"{fmt(rob['duration_s'])} s"],
        ["inside the joint limits", "yes" if rob["within_limits"] else "no"],
    ]


def _robot_section(heading: str, rob: Mapping[str, Any], rel: Mapping[str, str],
                   description: str, tool_path: str) -> list[Block]:
    """The robot section: what was executed (``description``), the numbers and the two
    figures (``tool_path`` captions the tool path's); or, when the robot did not run,
    why and how to run it."""
    if not rob.get("available"):
        return [Heading(heading),
                Paragraph(f"Not run: {rob.get('reason', 'unavailable')}. Install the robot "
                          "extra (`pip install \"rpdhmm[robot]\"`, Pinocchio) to execute the "
                          "trajectory on the PA-10.")]
    return [Heading(heading), Paragraph(description),
            Table(["quantity", "value"], _robot_rows(rob)),
            Image(rel["robot_joints"], "PA-10 joints",
                  "Joint angles over time with their limits (dashed)."),
            Image(rel["robot_tool_path"], "PA-10 tool path", tool_path)]


def _context(res: ExperimentResults, figs: Mapping[str, Path], out: Path,
             order: Sequence[str]) -> tuple[int, int, dict[str, Any], list[str], dict[str, str]]:
    """What the sections of a report use: the largest and smallest L, the reports at
    the largest, its verbs in ``order`` and the figures' paths relative to ``out``."""
    Lmax = max(res.sizes)
    reports = res.reports[Lmax]
    return (Lmax, min(res.sizes), reports, [v for v in order if v in reports],
            {k: p.relative_to(out).as_posix() for k, p in figs.items()})


def _document(res: ExperimentResults, exp: Experiment, s: Mapping[str, Any],
              figs: Mapping[str, Path], out: Path) -> list[Block]:
    Lmax, Lmin, reports, verbs, rel = _context(res, figs, out, VERBS)
    b: list[Block] = [
        Heading(_TITLE, 1),
        Paragraph(f"rpdhmm {__version__}, demonstrator seed {res.seed}. Reproduces the "
                  "experiment of Sugiura, Iwahashi and Kashioka, \"Motion Generation by "
                  "Reference-Point-Dependent Trajectory HMMs\" (IROS 2011), Sec. V-VI, with "
                  "the embedded demonstrator (`rpdhmm.experiments.demonstrator`) standing in "
                  "for the "
                  f"paper's Subject A: learn seven verbs from TA-{Lmin} ... TA-{Lmax}, "
                  "evaluate on RA-5. Every number below is computed by this run; the "
                  "paper's values are quoted beside them where it gives them. The same "
                  "numbers are in `results.json`."),
    ]

    # Table I
    rows = []
    for spec in TABLE_I:
        if spec.name.startswith("TA-"):
            L = int(spec.name[3:])
            if L not in res.sizes:
                continue
            demos = exp.training(L)
        else:
            demos = list(exp.test)
        n_obj = np.mean([len(d.scene.objects) for d in demos])
        frames = np.mean([d.T for d in demos])
        rows.append([spec.name, f"{spec.subject} (demonstrator)", str(spec.n_labels),
                     str(spec.n_per_label), str(len(demos)), f"{n_obj:.1f}", f"{frames:.0f}"])
    b += [Heading("Table I: training and test sets"),
          Table(["data set", "subject", "# motion labels", "# trajectories per label",
                 "trajectories", "objects per scene", "mean frames"], rows),
          Paragraph("TA-L is the first L demonstrations of every verb of TA-9 (so TA-2 is "
                    "part of TA-3 and so on); RA-5 holds five new placements per verb. The "
                    "paper's TA-9 has 3.1 objects per scene on average.")]

    # Table II and state counts
    by_type = {t: [v for v in verbs if reports[v].chosen_type == t] for t in FRAME_TYPES}
    pair_s = s["pairs"]
    for v, row in pair_s["verbs"].items():
        by_type[row["chosen_type"]].append(f"{v}*")
    paper_by_type = {t: [v for v in VERBS if NATURAL_FRAME[v] == t] for t in by_type}
    refs = s["reference_by_verb"]
    rows2 = [[t, ", ".join(by_type[t]) or "N.A.",
              ", ".join(paper_by_type[t]) or ("N.A. (two references: beyond the paper)"
                                               if FrameType(t).reference_count == 2 else "N.A.")]
             for t in by_type]
    rows3 = []
    for v in verbs:
        r = reports[v]
        ok = "yes" if r.chosen_type == NATURAL_FRAME[v] else "**no**"
        rr = f"{refs[v]['right']}/{refs[v]['total']}" if v in refs else "- (C3)"
        rows3.append([v, r.chosen_type, NATURAL_FRAME[v], ok, str(r.n_states),
                      str(PAPER_STATES[v]), rr, fmt(r.seconds)])
    n_match = sum(reports[v].chosen_type == NATURAL_FRAME[v] for v in verbs)
    counts, rows_cv = _cv_rows(reports, verbs)
    b += [Heading(f"Table II: selected type of intrinsic coordinate system (TA-{Lmax})"),
          Table(["type", "motion labels (this run)", "motion labels (paper)"], rows2),
          Paragraph(f"{n_match} of {len(verbs)} verbs get the paper's type. *: the "
                    "demonstrator's two verbs with two references (below), learned from "
                    "their own TA-9, "
                    + ", ".join(f"{v} {r['chosen_type']} (demonstrator: {r['natural']})"
                                for v, r in pair_s["verbs"].items()) + "."),
          Heading("Chosen type, state count, references and learning time per verb", 3),
          Table(["verb", "chosen type", "paper", "same", "states", "paper states",
                 "references right", "learn s"], rows3),
          Paragraph("State counts are chosen from {" + ", ".join(str(n) for n in counts)
                    + "} by leave-one-out cross-validation (held-out log-likelihood per "
                    "frame below; * = chosen). The paper found 18 states for every verb but "
                    "put-down (10). \"references right\": the learner's reference of each "
                    f"TA-{Lmax} demonstration against the demonstrator's true landmark."),
          Table(["verb"] + [f"N = {n}" for n in counts], rows_cv)]

    # two references
    b += _pair_blocks(pair_s, rel)

    # Fig. 5
    vm = res.models[Lmax]["place-on"]
    cov = vm._full_covars()
    first_var = float(np.trace(cov[0][:2, :2]))
    last_var = float(np.trace(cov[-1][:2, :2]))
    b += [Heading("Fig. 5: output densities of 'place-on'"),
          Image(rel["fig5"], "Fig. 5",
                f"Output densities of the TA-{Lmax} 'place-on' HMM ({vm.n_states} states, "
                f"{vm.type} frame) for the k = 0, 1, 2-th delta parameters: mean and 1-σ "
                "ellipse of every state, darker for later states."),
          Paragraph(f"Total position variance of the first state {fmt(first_var)} px², of the "
                    f"last {fmt(last_var)} px²: as in the paper, the motion starts anywhere "
                    "and converges to one point (resting on the landmark).")]

    # Fig. 6
    rows6 = _type_score_rows(reports, verbs)
    b += [Heading("Fig. 6: log-likelihood of the intrinsic coordinate systems"),
          Image(rel["fig6"], "Fig. 6",
                f"Average log-likelihood per frame of each type per verb (TA-{Lmax}), raw and "
                "after charging each estimated reference log |O_R| nats; hatched: the "
                "solution reduces to a simpler type (all references x0 or the centre)."),
          Table(["verb", f"{FRAME_TYPES[0]} raw / penalised", *FRAME_TYPES[1:]], rows6,
                caption="Nats per frame (bold: chosen)."),
          ]

    # Fig. 7
    f7 = s["fig7"]
    rows7 = [[f"TA-{L}", d["type"], fmt(d["D"]), fmt(d["end_distance"]),
              fmt(d["final_state_vertical_variance"]),
              fmt(PAPER_FINAL_VARIANCE[int(L)]) if int(L) in PAPER_FINAL_VARIANCE else "-"]
             for L, d in f7["by_L"].items()]
    b += [Heading("Fig. 7: 'place-on' generated from models trained on more samples"),
          Image(rel["fig7"], "Fig. 7",
                f"'place-on' of {f7['trajector']} onto {f7['landmark']} in the scene of RA-5 "
                f"demonstration {f7['demonstration']}, generated by the models of "
                + ", ".join(f"TA-{L}" for L in f7["by_L"]) + ", beside the demonstrator's "
                "own trajectory (black)."),
          Table(["model", "type", "D [px]", "end point off by [px]",
                 "last state vertical variance [px²]", "paper's variance"], rows7)]

    # Fig. 8
    b += [Heading("Fig. 8: several [verb, trajector, landmark] in one scene"),
          Image(rel["fig8"], "Fig. 8",
                f"Trajectories generated by the TA-{Lmax} models for the paper's five requests "
                + ", ".join(f"({chr(ord('a') + i)}) [{', '.join(x for x in req if x)}]"
                            for i, req in enumerate(FIG8_REQUESTS))
                + f", with 1-σ ellipses and {FIG8_SAMPLES} samples each. (a) and (b) come "
                "from the same HMM and end on opposite sides."),
          Paragraph("Scene: " + ", ".join(f"{k} at ({p[0]:g}, {p[1]:g})"
                                          for k, p in FIG8_SCENE.objects.items()) + ".")]

    # Fig. 9
    rows9 = [[v] + [fmt(res.D[v].get(L, math.nan)) for L in res.sizes] for v in verbs]
    b += [Heading("Fig. 9: generation error D against the number of training samples"),
          Image(rel["fig9"], "Fig. 9",
                "Generation error D (eq. 16, px, mean over the five RA-5 trajectories of each "
                "verb) against L, generating with the true trajector and landmark."),
          Table(["verb"] + [f"L={L}" for L in res.sizes], rows9,
                caption="D [px] on RA-5 by training-set size L (origin anchoring, frame pin):")]

    # recognition and references
    right, total = res.reference_counts
    misses = [f"{k}: {t} recognised as {p} (reference {r})"
              for k, (t, p, r) in res.recognition.items() if t != p]
    b += [Heading("References and recognition"),
          Bullets([
              f"References of the C1/C2 training demonstrations with L ≥ 4 that are the true "
              f"landmark: {right}/{total} ({_pct(res.reference_accuracy)}).",
              f"Verb recognition on RA-5 with the scene given (TA-{Lmax} models, best of all "
              f"(verb, reference) pairs): {_pct(res.recognition_accuracy)} "
              f"(paper: {_pct(PAPER_RECOGNITION)}, its ref. [9]).",
          ] + ([f"Misrecognised: {'; '.join(misses)}."] if misses else []))]

    b += _learning_time(res, verbs)

    # anchoring
    rows_a = _variant_rows(res, verbs)
    b += [Heading(f"Anchoring, start pin and start frame (TA-{Lmax}, D in px on RA-5)"),
          Table(["verb", "type", *list(_VARIANTS), "best"], rows_a),
          Paragraph("`origin`: the model's translation is anchored at the frame's origin "
                    "(the reference for C1/C2, the start for C3); `paper`: eq. 12's form, "
                    "relative to state 1's mean and the trajector's position, exact only "
                    "for C3. `exact`: the first frame is the trajector's position and the "
                    "second one learned first step on (docs/constraints.md); `frame`: only "
                    "the first feature frame is pinned to the trajector's position; "
                    "`state`: the whole first state (eq. 15). "
                    "`no start frame`: the states are not multiplied by their learned "
                    "positions relative to the start; origin/state/no start frame is the "
                    "paper's plain generation. The default is origin/exact with the start "
                    "frame; `results.json` has every variant as `D_variants` and origin vs "
                    "paper (exact start) as `D_anchoring`.")]

    # robot
    rob = s["robot"]
    b += _robot_section(
        "Robot: one generated 'place-on' on the PA-10", rob, rel,
        f"The TA-{Lmax} model's 'place-on' in the scene of Fig. 7, mapped to the "
        f"robot by the default calibration ({_calibration_text(rob)}), "
        "inverse kinematics along it with the gripper pointing down "
        "(`rpdhmm.robot.plan_trajectory`), joint speeds checked against the "
        "limits at 30 frame/s.",
        "Tool path (forward kinematics of the IK solution) against the target "
        "path in the two views the path lives in (first the plane of the motion: "
        "the front view for the vertical image plane), and the IK residual per "
        "waypoint.")

    b += _simulation_blocks(s.get("simulation", {}), rel)

    b += [Heading("Reproduce"),
          Paragraph(f"`rpdhmm demo --out DIR --seed {res.seed}` (this report); the data as "
                    f"files: `rpdhmm simulate --seed {res.seed} -o data`, then `rpdhmm train "
                    "data/TA-9 -o verbs.json` and `rpdhmm evaluate verbs.json data/RA-5`.")]
    return b


def _pair_blocks(p: Mapping[str, Any], rel: Mapping[str, str]) -> list[Block]:
    """The section of the verbs with two references (:mod:`rpdhmm.experiments.pairs`)."""
    rows = [[v, r["chosen_type"], r["natural"], f"{r['right']}/{r['total']}", str(r["n_states"]),
             fmt(r["D"]), f"{r['one_reference_type']}: {fmt(r['one_reference_D'])}"]
            for v, r in p["verbs"].items()]
    return [
        Heading("Verbs with two references (beyond the paper)"),
        Paragraph("The demonstrator's `place-between` (put down at the midpoint of two "
                  "landmarks, lifted up in the image on the way) and `pass-between` (slide "
                  "through the gap between two landmarks and stop beyond it), each learned "
                  "from its own TA-9 (3 to 5 objects per scene) with the default learner and "
                  "generated for the five new placements of its RA-5 "
                  f"(`python -m rpdhmm.experiments pairs --seed {p['seed']}`). The learner "
                  "searches every unordered pair of objects for the two references, charging "
                  "log |O_R| per reference, and takes a type with two references only where "
                  "it beats the best type with fewer on the held-out demonstrations too. C5 "
                  "stands at the pair's midpoint with the camera's axes, C6 at the midpoint "
                  "along the pair (docs/frames.md). \"both references right\": the pair of "
                  "each training demonstration against the demonstrator's, as a set (the "
                  "frames do not depend on the order). The last D is the learner limited to "
                  "one reference (types C1-C4), generated at the better of the pair's two "
                  "objects: what the second reference is worth."),
        Table(list(PAIR_COLUMNS[:-1]), rows),  # (the learning times are in timings.json)
        Image(rel["pairs"], "Two references",
              "Each RA-5 placement of the two verbs: the pair (blue, dotted line between them, "
              "+ at the midpoint), the demonstrator's trajectory (black) and the generated one "
              "with its 1-σ band."),
    ]


def _simulation_blocks(sim: Mapping[str, Any], rel: Mapping[str, str]) -> list[Block]:
    """The simulated part: the success table per verb over RA-5 (without and
    with clearance where a path touched another object), the failures and
    why, a keyframe strip per verb and the video (or one line saying how to
    get them)."""
    b: list[Block] = [Heading("Robot: every RA-5 request executed in a simulated world")]
    if not sim.get("available"):
        install = sim.get("install")
        b.append(Paragraph(f"Not run: {sim.get('reason', 'unavailable')}."
                           + (f" `{install}` adds the simulated world (MuJoCo): success per "
                              "verb, keyframe strips and a video." if install else "")))
        return b
    tol = sim["tolerance_px"]
    b.append(Paragraph(
        "Each RA-5 request is generated by the TA-9 model (true trajector and landmark), "
        "mapped by the default calibration (the image as a vertical plane in front of the "
        "arm), solved by IK with the tool point at the held object's centre (a simple "
        "gripper approaching the plane from the robot's side) and executed by kinematic "
        "playback at its timing among the scene's objects, 24 px (36 mm) cubes on shelves "
        "(`rpdhmm.robot.world`, `rpdhmm.robot.sim`). A verb succeeds when its end lies within "
        f"{tol:g} px of its target on each axis of the verb's own frame (move-away: 40-130 px "
        "farther along the line, twice the tolerance across it), nothing but the landmark is "
        "touched by the arm, the gripper or the carried object, and the joints stay within "
        "their position and velocity limits. \"demonstrated\": the demonstrator's own "
        "trajectory measured the same way, which tells a scene laid out tighter than the "
        "objects' size from a generated path that strays."))
    radius = sim.get("clearance_radius_px")
    with_clearance = radius is not None
    if with_clearance:
        b.append(Paragraph(
            "\"with clearance\": a request whose path touched another object (not the "
            "trajector, not the landmark, nor their shelves) is generated again keeping every "
            f"object other than those two {radius:.1f} px ({sim['clearance_radius_mm']:.1f} mm) "
            "away (`clearance=` of `Model.generate`, docs/constraints.md) and executed the same "
            "way; the other requests keep their run. The radius is "
            "`rpdhmm.robot.world.clearance_radius()`: the farthest centre-to-centre offset at "
            "which the carried cube or a finger comes within the contact distance of the "
            "other object's cube or shelf, so a path outside it touches no other object at "
            "its positions. An object whose radius holds the fixed start (the first two "
            "frames) cannot be kept clear and is left out."))
    rows = []
    for v, r in sim["by_verb"].items():
        clear = r["min_clearance_mm"]
        row = [v, r["frame"], r["goal"], f"{r['succeeded']}/{r['total']}"]
        if with_clearance:
            row += [f"{r['constrained_succeeded']}/{r['total']}",
                    f"{r['constrained_runs']} of {r['constrained_needed']}"]
        rows.append(row + [f"{r['demonstrated_succeeded']}/{r['total']}",
                           fmt(r["mean_end_error_px"], 1), fmt(r["worst_end_error_px"], 1),
                           "-" if clear is None else fmt(clear, 1)])
    caption = f"Success over RA-5: {sim['succeeded']}/{sim['total']} generated"
    if with_clearance:
        caption += (f", {sim['constrained_succeeded']}/{sim['total']} with clearance where a "
                    f"path touched another object ({sim['constrained_needed']} did, "
                    f"{sim['constrained_runs']} could be re-run)")
    caption += f", {sim['demonstrated_succeeded']}/{sim['total']} demonstrated. End errors " \
        "and clearance of the paths without clearance."
    b.append(Table(["verb", "frame", "target", "succeeded"]
                   + (["with clearance", "re-run of touching"] if with_clearance else [])
                   + ["demonstrated", "mean end error [px]", "worst [px]",
                      "min clearance [mm]"], rows, caption=caption))
    fails = [f"{k}: {'; '.join(why)}" for r in sim["by_verb"].values()
             for k, why in r["failures"].items()]
    if fails:
        b += [Paragraph("What failed without clearance and why (waypoints at 30 frame/s "
                        "from the start):"), Bullets(fails)]
    else:
        b.append(Paragraph("Every verb succeeded on every RA-5 placement."))
    if with_clearance:
        b += _still_failing(sim)
    first: dict[str, Mapping[str, Any]] = {}
    for r in sim.get("requests", []):
        first.setdefault(r["verb"], r)
    for v in sim.get("strips") or {}:
        key = f"robot_strip_{v}"
        if key in rel:
            used = v in (sim.get("strips_clearance") or {})
            c = first.get(v, {}).get("constrained")
            note = (", without clearance" if used else
                    ", without clearance: no path with clearance from its start"
                    if c is not None and not c["ran"] else "")
            b.append(Image(rel[key], f"{v} on the PA-10",
                           f"'{v}' (the first RA-5 request{note}): six keyframes evenly "
                           "spaced in time, rendered offscreen (like the paper's Fig. 10)."))
            if used and f"{key}_clearance" in rel:
                b.append(Image(rel[f"{key}_clearance"], f"{v} on the PA-10 with clearance",
                               f"'{v}', the same request generated with clearance "
                               f"{radius:.1f} px from the other objects (it touched one "
                               "without)."))
    if sim.get("video"):
        caption = ("The first RA-5 request of every verb, one after the other, at its "
                   "executed timing"
                   + (" (with clearance where it touched another object without)."
                      if sim.get("strips_clearance") else "."))
        b.append(Video(sim["video"], "the PA-10 executing every verb", caption)
                 if sim["video"].endswith(".mp4") else
                 Image(sim["video"], "the PA-10 executing every verb", caption))
    return b


def _still_failing(sim: Mapping[str, Any]) -> list[Block]:
    """What still fails with clearance, and why: the constrained runs that
    failed (their reasons, and a target within the radius of a kept object),
    the requests that could not be re-run, and the failures that touched no
    other object (not re-run)."""
    items = []
    for r in sim["requests"]:
        c = r.get("constrained")
        if c is None:
            if not r["success"]:
                own = f"touches {r['trajector']}/support"
                why = "; ".join(x.replace(own, f"{own} (its own shelf)") for x in r["reasons"])
                items.append(f"{r['id']}: not re-run, it touched no other object ({why})")
            continue
        if c["success"]:
            continue
        if not c["ran"]:
            items.append(f"{r['id']}: no path with clearance, {c['why_not']}")
            continue
        own = f"touches {r['trajector']}/support"
        why = "; ".join(x.replace(own, f"{own} (its own shelf)") for x in c["reasons"])
        near = [f"{k} ({d:.1f} px)" for k, d in c["target_within_px"].items()]
        if near and not c["in_goal"]:
            why += (f" (the target lies within the radius of {', '.join(near)}: the path ends "
                    "on its edge)")
        items.append(f"{r['id']}: with clearance from {', '.join(c['kept_clear'])}, {why}")
    if not items:
        return [Paragraph("With clearance every RA-5 request succeeds.")]
    return [Paragraph("What still fails with clearance where needed, and why (a shelf of "
                      "the trajector's own is not another object: clearance from the others "
                      "does not keep the fingers off it):"), Bullets(items)]
