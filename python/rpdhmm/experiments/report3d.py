"""The 3-D report: the paper's experiment on the 3-D demonstrator, with orientation.

:func:`run_demo3d` is :func:`rpdhmm.experiments.report.run_demo` for the 3-D
demonstrator (:mod:`rpdhmm.experiments.demonstrator3d`): eight verbs (Table I's
seven and ``pour``) on a table in millimetres, every demonstration with the
trajector's orientation, so that every verb is learned as a pose verb
(position and orientation, docs/orientation.md). It learns TA-L for every L
of ``sizes`` and evaluates on RA-5 (:func:`rpdhmm.experiments.paper.run_experiment`),
draws its figures from the models it learned, executes the generated
``pour`` of one RA-5 request with its orientation on the PA-10
(:mod:`rpdhmm.robot`, when Pinocchio is installed) and writes, with the 2-D
report's writers (:func:`rpdhmm.experiments.report.write_report`) and in its
section order, into one directory

- ``report.md`` and ``report.html`` (the same document),
- ``results.json`` (the numbers) and ``timings.json`` (the wall-clock times),
- ``type_scores.png``, ``views_<verb>.png`` (a generated trajectory beside
  the demonstration, per verb), ``error_vs_size.png``,
  ``orientation_error_vs_size.png`` and ``robot_*.png``.

Table II is compared with the demonstrator's natural frames
(:data:`rpdhmm.experiments.demonstrator3d.NATURAL_FRAME3D`); the report says
what it finds. D is eq. 16 in 3-D (mm); the orientation error is the mean
geodesic angle ``2 acos |<q, q̂>|`` (degrees, SPEC §9) between the held-out
demonstration's orientations and the generated ones resampled to its frames
(:func:`rpdhmm.evaluation.orientation_error`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._core import __version__
from ..evaluation import generation_error, orientation_error
from ..frames import FRAME_TYPES
from ..learner import LearnerConfig
from ..orientation import angle_between
from .demonstrator import VERBS
from .demonstrator3d import (
    NATURAL_FRAME3D,
    OBJECT_HEIGHT,
    OBJECT_RADIUS,
    VERBS3D,
    Experiment3D,
    make_experiment3d,
)
from .paper import ExperimentResults, _test_generations
from .report import (
    Block,
    Bullets,
    Demo,
    Heading,
    Image,
    Paragraph,
    Progress,
    Table,
    _collect_figures,
    _context,
    _cv_rows,
    _fig7_demo,
    _learning_time,
    _num,
    _pct,
    _reference_table,
    _render,
    _robot_job,
    _robot_section,
    _run_report,
    _type_score_rows,
    _variant_rows,
    fmt,
    results_dict,
)

__all__ = ["ROBOT_VERB", "TOOL_IN_OBJECT", "run_demo3d", "table_to_robot"]

#: The verb the PA-10 executes, with its orientation.
ROBOT_VERB = "pour"
#: Where the middle of the executed motion goes: this far in front of the PA-10's
#: base (m), centred left-right, on a table top this high above the base (m).
ROBOT_REACH_M = 0.60
TABLE_HEIGHT_M = 0.10
#: The table's axes in the robot's base frame: table +x to the robot's right (-y),
#: +y away from it (+x), z up; as the 2-D report's image.
TABLE_AXES = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
#: How the gripper holds the object (the tool's axes in the object's): by the handle,
#: the tool's z axis along the object's x axis (the jug's spout) and its x axis
#: pointing down the object.
TOOL_IN_OBJECT = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])

_TITLE = "rpdhmm: the paper's experiment on the 3-D demonstrator, with orientation"


def table_to_robot(points: np.ndarray) -> np.ndarray:
    """The 4 x 4 calibration from the table (mm) to the PA-10's base (m) for a
    motion ``points`` (T x 3, mm): a similarity (scale 0.001 and the rotation
    :data:`TABLE_AXES`) that puts the middle of the motion's horizontal extent
    :data:`ROBOT_REACH_M` in front of the base and the table top
    :data:`TABLE_HEIGHT_M` above it. The table (1.2 m x 0.8 m) is larger than
    the arm's reach, so it is placed for the motion the arm executes."""
    pts = np.asarray(points, dtype=float)
    middle = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    m = np.eye(4)
    m[:3, :3] = 0.001 * TABLE_AXES
    m[:3, 3] = (np.array([ROBOT_REACH_M, 0.0, TABLE_HEIGHT_M])
                - 0.001 * TABLE_AXES @ np.array([middle[0], middle[1], 0.0]))
    return m


def run_demo3d(out_dir: str | Path, seed: int = 0, sizes: Sequence[int] = tuple(range(2, 10)),
               config: LearnerConfig | None = None, executor: Any = None,
               progress: Progress | None = None, robot: bool = True) -> Demo:
    """Run the experiment on the 3-D demonstrator with orientations and write
    the report into ``out_dir``; the arguments as for
    :func:`rpdhmm.experiments.report.run_demo` (``seed``: the 3-D
    demonstrator's). Returns a :class:`rpdhmm.experiments.report.Demo` whose
    ``experiment`` is the :class:`Experiment3D`."""
    return _run_report("run_demo3d", out_dir, seed, sizes, config, executor, progress,
                       make_experiment3d, functools.partial(_pose_figures, robot=robot), _TITLE)


def _mean_orientation_error(model: Any, exp: Experiment3D, verb: str) -> float:
    errs = [orientation_error(demo.orientation, g.orientation)
            for demo, g in _test_generations(model, exp, verb)]
    return float(np.mean(errs)) if errs else math.nan


def _pose_figures(out: Path, res: ExperimentResults, exp: Experiment3D, ex: Any,
                  step: Callable[[int, str], None], robot: bool
                  ) -> tuple[dict[str, Any], list[Block], dict[str, Path]]:
    step(0, "orientation errors, figures and robot")
    Lmax = max(res.sizes)
    model, reports = res.models[Lmax], res.reports[Lmax]
    verbs = [v for v in VERBS3D if v in reports]
    theta = {v: {L: _mean_orientation_error(m, exp, v) for L, m in res.models.items()
                 if v in m} for v in verbs}

    # One RA-5 request per verb: generated beside demonstrated.
    examples: dict[str, dict[str, Any]] = {}
    generated: dict[str, Any] = {}
    for v in verbs:
        demo, req = _fig7_demo(exp, v)
        g = next(g for d, g in _test_generations(model, exp, v) if d.id == demo.id)
        generated[v] = (demo, req, g)
        examples[v] = {"demonstration": demo.id, "trajector": req.trajector,
                       "landmark": req.reference, "reference": g.reference,
                       "D": generation_error(demo.trajectory, g.trajectory),
                       "orientation_error": orientation_error(demo.orientation, g.orientation)}
    names = {"type_scores": "type_scores.png", "D": "error_vs_size.png",
             "theta": "orientation_error_vs_size.png",
             **{f"views_{v}": f"views_{v}.png" for v in verbs}}
    payloads: dict[str, tuple[str, dict[str, Any]]] = {
        "type_scores": ("fig6", {
            "scores": {v: reports[v].type_scores for v in verbs},
            "chosen": {v: reports[v].chosen_type for v in verbs},
            "title": "Average log-likelihood per frame of the intrinsic coordinate systems, "
                     f"3-D poses (TA-{Lmax})"}),
        "D": ("fig9", {"D": {v: res.D[v] for v in verbs if res.D.get(v)},
                       "ylabel": "generation error D [mm] on RA-5",
                       "title": "3-D generation error against the number of training "
                                "samples"}),
        "theta": ("fig9", {"D": {v: theta[v] for v in verbs if theta.get(v)},
                           "ylabel": "orientation error θ [deg] on RA-5",
                           "title": "Orientation error (mean geodesic angle) against the "
                                    "number of training samples"}),
    }
    for v, (demo, req, g) in generated.items():
        payloads[f"views_{v}"] = ("pose_views", {
            "scene": req.scene.to_dict(), "trajector": req.trajector,
            "landmark": req.reference, "demonstrated": np.array(demo.trajectory),
            "generated": g, "demonstrated_orientation": np.array(demo.orientation),
            "object_size": (OBJECT_RADIUS, OBJECT_HEIGHT), "verb": v,
            "demonstration": demo.id,
            "title": f"'{v}' ({reports[v].chosen_type}) of {req.trajector}"
                     + (f" relative to {req.reference}" if req.reference else "")
                     + f": RA-5 demonstration {demo.id} and the TA-{Lmax} model's; "
                     f"D {examples[v]['D']:.1f} mm, θ {examples[v]['orientation_error']:.1f}°"})
    jobs = {k: ex.submit(_render, kind, str(out / names[k]), kw)
            for k, (kind, kw) in payloads.items()}
    robot_job = None
    if robot and ROBOT_VERB in generated:
        _, _, g = generated[ROBOT_VERB]
        robot_job = ex.submit(_robot_job, np.array(g.trajectory), str(out),
                              orientation=np.array(g.orientation),
                              calibration=table_to_robot(g.trajectory),
                              tool_offset=TOOL_IN_OBJECT)
    figs, rob = _collect_figures(out, jobs, names, robot_job, step,
                                "robot (IK on the PA-10 with orientation)",
                                "skipped (robot=False)" if not robot
                                else f"no '{ROBOT_VERB}' verb")
    if robot_job is not None:
        rob.update(verb=ROBOT_VERB, demonstration=examples[ROBOT_VERB]["demonstration"],
                   tool_in_object=TOOL_IN_OBJECT.tolist())
    by_verb = _reference_table(res, exp)
    right = sum(r["right"] for r in by_verb.values())
    counted = sum(r["total"] for r in by_verb.values())
    summary = results_dict(
        res, natural_frame={v: NATURAL_FRAME3D[v] for v in verbs},
        orientation_error={v: {str(L): _num(x) for L, x in sorted(per.items())}
                           for v, per in theta.items()},
        reference_by_verb=by_verb,
        reference_at_largest={"L": Lmax, "right": right, "total": counted,
                              "accuracy": _num(right / counted if counted else math.nan)},
        examples={v: {k: (_num(x) if isinstance(x, float) else x) for k, x in e.items()}
                  for v, e in examples.items()},
        robot=rob)
    return summary, _document(res, exp, summary, figs, out), figs, {}


# ----------------------------------------------------------------------------- the document


def _by_type(chosen: Mapping[str, str], verbs: Sequence[str]) -> dict[str, str]:
    return {t: ", ".join(v for v in verbs if chosen[v] == t) or "N.A." for t in FRAME_TYPES}


def _document(res: ExperimentResults, exp: Experiment3D, s: Mapping[str, Any],
              figs: Mapping[str, Path], out: Path) -> list[Block]:
    Lmax, _, reports, verbs, rel = _context(res, figs, out, VERBS3D)
    b: list[Block] = [Heading(_TITLE, 1), Paragraph(_introduction(res, len(verbs)))]

    # Table I
    rows = []
    for name, demos, per in ([(f"TA-{L}", exp.training(L), L) for L in res.sizes]
                             + [("RA-5", list(exp.test), 5)]):
        turn = np.mean([math.degrees(float(np.max(_turned(d.orientation)))) for d in demos])
        rows.append([name, str(len(verbs)), str(per), str(len(demos)),
                     f"{np.mean([len(d.scene.objects) for d in demos]):.1f}",
                     f"{np.mean([d.T for d in demos]):.0f}", f"{turn:.0f}"])
    b += [Heading("Table I: training and test sets"),
          Table(["data set", "# motion labels", "# trajectories per label", "trajectories",
                 "objects per scene", "mean frames", "mean largest turn [deg]"], rows),
          Paragraph("TA-L is the first L demonstrations of every verb of TA-9; RA-5 holds "
                    "five new placements per verb. \"largest turn\": the largest geodesic "
                    "angle of a demonstration's orientation from its first one (rotate "
                    "turns a quarter turn, pour tilts 90° and back; the others sway by a "
                    "few degrees).")]

    # Table II
    chosen = {v: reports[v].chosen_type for v in verbs}
    this, natural = _by_type(chosen, verbs), _by_type(NATURAL_FRAME3D, verbs)
    seven = [v for v in VERBS if v in reports]
    n_match = sum(chosen[v] == NATURAL_FRAME3D[v] for v in seven)
    refs = s["reference_by_verb"]
    rows3 = []
    for v in verbs:
        r = reports[v]
        ok = "yes" if r.chosen_type == NATURAL_FRAME3D[v] else "**no**"
        rr = f"{refs[v]['right']}/{refs[v]['total']}" if v in refs else "- (C3)"
        rows3.append([v, r.chosen_type, NATURAL_FRAME3D[v], ok, str(r.n_states), rr,
                      fmt(r.seconds)])
    counts, rows_cv = _cv_rows(reports, verbs)
    pour = (f" `pour`: {chosen['pour']} (natural {NATURAL_FRAME3D['pour']})."
            if "pour" in chosen else "")
    b += [Heading(f"Table II: selected type of intrinsic coordinate system (TA-{Lmax})"),
          Table(["type", "motion labels (this run)", "motion labels (natural frame)"],
                [[t, this[t], natural[t]] for t in FRAME_TYPES]),
          Paragraph(f"Table II: {n_match}/{len(seven)} of Table I's verbs get their natural "
                    f"type (the paper's Table II).{pour} The natural frame is the one the "
                    "3-D demonstrator puts each verb's invariant in; the learner does not "
                    "see it."),
          Heading("Chosen type, state count, references and learning time per verb", 3),
          Table(["verb", "chosen type", "natural", "same", "states", "references right",
                 "learn s"], rows3),
          Paragraph("State counts are chosen from {" + ", ".join(str(n) for n in counts)
                    + "} by leave-one-out cross-validation (held-out log-likelihood per "
                    "frame below; * = chosen). \"references right\": the learner's "
                    f"reference of each TA-{Lmax} demonstration against the demonstrator's "
                    "true landmark (verbs whose natural frame has one)."),
          Table(["verb"] + [f"N = {n}" for n in counts], rows_cv)]

    # type scores
    b += [Heading("Fig. 6: log-likelihood of the intrinsic coordinate systems"),
          Image(rel["type_scores"], "type scores",
                f"Average log-likelihood per frame of each type per verb (TA-{Lmax}, "
                "position and orientation features), raw and after charging each "
                "estimated reference log |O_R| nats; hatched: the solution reduces to a "
                "simpler type."),
          Table(["verb", "C1 raw / penalised", "C2", "C3", "C4"],
                _type_score_rows(reports, verbs), caption="Nats per frame (bold: chosen).")]

    # generated beside demonstrated
    ex = s["examples"]
    b.append(Heading("Generated beside demonstrated, one RA-5 request per verb"))
    b.append(Paragraph(f"For each verb the TA-{Lmax} model generates the request of one RA-5 "
                       "demonstration (its scene, its true trajector and landmark, the "
                       "trajector's orientation at the demonstration's first frame), drawn "
                       "beside the demonstration in three orthographic views with the "
                       "objects at their size (80 mm across, 100 mm tall; the trajector at "
                       "its start) and, last panel, how far each orientation has turned "
                       "from its start and the angle between the two."))
    for v in verbs:
        e = ex[v]
        b.append(Image(rel[f"views_{v}"], f"{v}: generated and demonstrated",
                       f"'{v}' of {e['trajector']}"
                       + (f" relative to {e['landmark']}" if e["landmark"] else "")
                       + f", RA-5 demonstration {e['demonstration']}: D {fmt(e['D'], 1)} mm, "
                       f"orientation error {fmt(e['orientation_error'], 1)}°."))

    # D
    rows9 = [[v] + [fmt(res.D[v].get(L, math.nan), 1) for L in res.sizes] for v in verbs]
    mean_D = float(np.mean([res.D[v][Lmax] for v in verbs]))
    b += [Heading("Fig. 9: generation error D against the number of training samples"),
          Image(rel["D"], "D against L",
                "Generation error D (eq. 16 in 3-D, mm, mean over the five RA-5 "
                "trajectories of each verb) against L, generating with the true trajector "
                "and landmark from the demonstration's first orientation."),
          Table(["verb"] + [f"L={L}" for L in res.sizes], rows9,
                caption="D [mm] on RA-5 by training-set size L (origin anchoring, frame pin):"),
          Paragraph(f"Mean over the verbs at L = {Lmax}: {fmt(mean_D, 1)} mm.")]

    # orientation error
    theta = s["orientation_error"]
    rows_t = [[v] + [fmt(_float(theta[v].get(str(L))), 1) for L in res.sizes] for v in verbs]
    mean_t = float(np.mean([_float(theta[v][str(Lmax)]) for v in verbs]))
    b += [Heading("Orientation error against the number of training samples"),
          Image(rel["theta"], "orientation error against L",
                "Orientation error θ (degrees, mean over the five RA-5 trajectories of each "
                "verb) against L."),
          Table(["verb"] + [f"L={L}" for L in res.sizes], rows_t,
                caption="θ [deg] on RA-5 by training-set size L:"),
          Paragraph("θ is the mean geodesic angle 2·acos|⟨q, q̂⟩| between the held-out "
                    "demonstration's orientation q and the generated one q̂ at every frame, "
                    "the generated orientations resampled to the demonstration's frames by "
                    "slerp on normalised time (SPEC §9). Mean over the verbs at "
                    f"L = {Lmax}: {fmt(mean_t, 1)}°.")]

    # references and recognition
    at = s["reference_at_largest"]
    rows_r = [[v, NATURAL_FRAME3D[v], reports[v].chosen_type,
               f"{refs[v]['right']}/{refs[v]['total']}"] for v in verbs if v in refs]
    rows_r.append(["total", "", "",
                   f"{at['right']}/{at['total']} ({_pct(_float(at['accuracy']))})"])
    right, total = res.reference_counts
    misses = [f"{k}: {t} recognised as {p} (reference {r})"
              for k, (t, p, r) in res.recognition.items() if t != p]
    b += [Heading("References and recognition"),
          Table(["verb", "natural", "chosen type", "reference found = true landmark"], rows_r,
                caption=f"The reference the learner found for each TA-{Lmax} demonstration of "
                        "the verbs whose natural frame has a landmark (C1, C2), against the "
                        "truth:"),
          Bullets([
              f"References of the C1/C2 training demonstrations with L ≥ 4 that are the true "
              f"landmark, over every training set: {right}/{total} "
              f"({_pct(res.reference_accuracy)}).",
              f"Verb recognition on RA-5 with the scene given (TA-{Lmax} models, position "
              "and orientation scored, best of all (verb, reference) pairs): "
              f"{_pct(res.recognition_accuracy)}.",
          ] + ([f"Misrecognised: {'; '.join(misses)}."] if misses else []))]

    # learning time and anchoring
    b += _learning_time(res, verbs)
    b += [Heading(f"Anchoring, start pin and start frame (TA-{Lmax}, D in mm on RA-5)"),
          Table(["verb", "type", "origin/exact", "origin/frame", "origin/state", "paper/exact",
                 "paper/frame", "paper/state", "origin/exact/no start frame",
                 "origin/frame/no start frame", "origin/state/no start frame", "best"],
                _variant_rows(res, verbs)),
          Paragraph("As in the 2-D report: `origin` or `paper` anchoring (SPEC §6.2), the "
                    "start exactly on the trajector, the first feature frame or the whole "
                    "first state pinned to the start (§6.3), with or without the start "
                    "frame; the default is origin/exact with the start frame.")]

    # robot
    rob = s["robot"]
    e = ex.get(ROBOT_VERB, {})
    b += _robot_section(
        f"Robot: the generated '{ROBOT_VERB}' on the PA-10, with its orientation", rob, rel,
        f"The TA-{Lmax} model's '{ROBOT_VERB}' for RA-5 demonstration "
        f"{e.get('demonstration')} (the one drawn above: {e.get('trajector')} to "
        f"{e.get('landmark')}), positions and orientations. The table (mm) is "
        "mapped to the PA-10's base by a similarity: 1 mm to 1 mm, the "
        "table's +x to the arm's right and +y away from it, the table top "
        f"{TABLE_HEIGHT_M:.2f} m above the base and the middle of the motion "
        f"{ROBOT_REACH_M:.2f} m in front of it (the 1.2 m table is wider "
        "than the arm's reach). The gripper holds the jug by its handle, the "
        "tool's z axis along the spout; at every waypoint inverse kinematics "
        "solves for the position and the generated orientation "
        "(`rpdhmm.robot.plan_trajectory` with `orientation=`), so the tool "
        "follows the jug's tilt; joint speeds are checked against the "
        "limits at 30 frame/s. The residuals are the tracking errors: the "
        "reached tool pose (forward kinematics) against the generated one.",
        "Tool path (forward kinematics of the IK solution) against the target "
        "path, top and side view, with the reached tool axes at six waypoints "
        "(the tilt of the pour), and the position and orientation residual per "
        "waypoint.")

    b += [Heading("Reproduce"),
          Paragraph(f"`rpdhmm demo --3d --out DIR --seed {res.seed}` (this report); in "
                    "Python, `rpdhmm.experiments.report3d.run_demo3d(DIR, seed="
                    f"{res.seed})`.")]
    return b


def _introduction(res: ExperimentResults, n_verbs: int) -> str:
    return (f"rpdhmm {__version__}, 3-D demonstrator seed {res.seed} "
            "(`rpdhmm.experiments.demonstrator3d`). The experiment of the paper's "
            "Sec. V-VI in 3-D: a person moves objects on a table (mm, z up, 30 "
            "frame/s) and every demonstration carries the trajector's orientation "
            f"at every frame. Learn the {n_verbs} verbs (Table I's seven and "
            "`pour`, whose orientation matters) as pose verbs from "
            f"TA-{min(res.sizes)} ... TA-{max(res.sizes)}, evaluate on RA-5. Every number "
            "below is computed by this run; the same numbers are in `results.json`.")


def _turned(q: np.ndarray) -> np.ndarray:
    return angle_between(q[0], q)


def _float(x: Any) -> float:
    return math.nan if x is None else float(x)
