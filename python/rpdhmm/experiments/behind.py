"""Where rpdhmm stays behind a given-frame peer in docs/baselines.md, and why.

- **The demonstrator's rows over many seeds.** The table's demonstrator rows
  train on TA-9 and test on RA-5 of seed 0: five placements per verb, too few
  to tell differences of a few per cent. Here every seed ``0 .. S-1`` is one
  more such experiment (its own TA-9 and RA-5); per verb, the D (eq. 16) of
  all ``5 S`` test placements for rpdhmm (the defaults) and each peer of
  :data:`rpdhmm.experiments.harness.DEFAULT_PEERS`, their means and standard
  errors, and rpdhmm's paired difference to the best peer (the peer of the
  lowest mean): per placement rpdhmm's D minus the peer's, its mean and
  standard error. A difference within about two standard errors of 0 is a
  tie that seed 0's five placements cannot break.
- **reach_target's leave-one-out folds** (with the external data): per fold
  the type rpdhmm learns, its start frame's axes and its D beside TP-GMM's
  (given the true frame), on the easy placement of seed 0, and a figure of
  every fold (:func:`rpdhmm.experiments.figures.held_out_generations`).
- **The clfd RoboTasks rows, fold by fold** (with the external data): the
  leave-one-out D (eq. 16 in 3-D, mm) of every held-out demonstration for
  rpdhmm and each peer of
  :data:`rpdhmm.experiments.harness.DEFAULT_POSE_PEERS` on the easy placement
  of seed 0 (the 3-D table's), their means and standard errors, and rpdhmm's
  paired difference to the best peer, fold by fold (:func:`run_robottasks`).

``python -m rpdhmm.experiments behind [--data DIR] [--seeds S] [--jobs J]
[--figures DIR]`` prints all three (:func:`run_seeds`, :func:`format_seeds`,
:func:`reach_target_folds`, :func:`format_folds`, :func:`run_robottasks`,
:func:`format_robottasks`) and, with ``--figures``, writes
``behind_seeds.png``, ``behind_reach_target.png`` and
``behind_robottasks.png`` there.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .demonstrator import VERBS

__all__ = [
    "FoldResult",
    "SeedResults",
    "best_peer",
    "format_folds",
    "format_robottasks",
    "format_seeds",
    "reach_target_folds",
    "run_robottasks",
    "run_seeds",
]

#: the column of rpdhmm (the defaults) in the results
RPDHMM = "rpdhmm"


@dataclasses.dataclass
class SeedResults:
    seeds: int
    #: verb -> method -> D of every test placement, seed after seed
    rows: dict[str, dict[str, list[float]]]
    seconds: float


def _seed(seed: int, verbs: Sequence[str]) -> dict[str, dict[str, list[float]]]:
    from .harness import DEFAULT_PEERS, RpdhmmMethod, demonstrator_experiment

    out: dict[str, dict[str, list[float]]] = {v: {} for v in verbs}
    for name, method in {RPDHMM: RpdhmmMethod, **DEFAULT_PEERS}.items():
        for verb, res in demonstrator_experiment(method, seed=seed, verbs=verbs).items():
            out[verb][name] = [float(e) for e in res.errors]
    return out


def run_seeds(seeds: int = 10, verbs: Sequence[str] = VERBS, executor: Any = None
              ) -> SeedResults:
    """The demonstrator's TA-9 -> RA-5 for seeds ``0 .. seeds-1`` (module
    docstring); with an ``executor`` one seed per job."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"run_seeds: expected seeds >= 1, got {seeds!r}")
    t0 = time.perf_counter()
    if executor is None:
        per_seed = [_seed(s, verbs) for s in range(seeds)]
    else:
        futures = [executor.submit(_seed, s, tuple(verbs)) for s in range(seeds)]
        per_seed = [f.result() for f in futures]
    rows: dict[str, dict[str, list[float]]] = {v: {} for v in verbs}
    for res in per_seed:
        for v in verbs:
            for method, errors in res[v].items():
                rows[v].setdefault(method, []).extend(errors)
    return SeedResults(seeds, rows, time.perf_counter() - t0)


def _mean_se(x: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(x, dtype=float)
    return float(a.mean()), float(a.std(ddof=1) / math.sqrt(len(a))) if len(a) > 1 else math.nan


def best_peer(methods: Mapping[str, Sequence[float]]) -> str:
    """The peer (not rpdhmm) of the lowest mean D."""
    peers = {m: float(np.mean(e)) for m, e in methods.items() if m != RPDHMM}
    return min(peers, key=peers.get)  # type: ignore[arg-type]


def _paired_text(intro: str, rows: Mapping[str, Mapping[str, Sequence[float]]], row: str,
                 unit: str, seconds: float) -> str:
    """``intro``, then a table with, per row, every method's mean ± standard
    error, the best peer, and rpdhmm's paired difference to it (mean ±
    standard error, and in standard errors), then the seconds."""
    names = list(rows)
    methods = list(rows[names[0]])
    lines = ["| " + row + " | " + " | ".join(methods) + f" | best peer | rpdhmm − best peer "
             f"({unit}) | in s.e. |", "|---|" + "---|" * len(methods) + "---|---|---|"]
    for name in names:
        cells = [f"{m:.2f} ± {s:.2f}" for m, s in (_mean_se(rows[name][k]) for k in methods)]
        best = best_peer(rows[name])
        diff = np.asarray(rows[name][RPDHMM]) - np.asarray(rows[name][best])
        dm, ds = _mean_se(diff)
        ratio = f"{dm / ds:+.1f}" if ds > 0 else "—"  # (one value, or all the same)
        lines.append(f"| {name} | " + " | ".join(cells)
                     + f" | {best} | {dm:+.2f} ± {ds:.2f} | {ratio} |")
    return "\n".join([intro, "", *lines, "", f"{seconds:.1f} s."])


def format_seeds(res: SeedResults) -> str:
    verbs = list(res.rows)
    n = len(res.rows[verbs[0]][RPDHMM])
    return _paired_text(
        f"Demonstrator, TA-9 -> RA-5 for seeds 0-{res.seeds - 1}: {n} test placements per "
        "verb. D (px): mean ± standard error over the placements; the last columns: rpdhmm's D "
        "minus the best peer's, placement by placement (mean ± standard error), and that "
        "difference in standard errors.", res.rows, "verb", "px", res.seconds)


@dataclasses.dataclass
class RoboTaskFolds:
    #: task -> method -> D (mm) of every held-out demonstration, in order
    rows: dict[str, dict[str, list[float]]]
    seconds: float


def run_robottasks(data_dir: str | Path, tasks: Sequence[str] | None = None,
                   executor: Any = None) -> RoboTaskFolds:
    """The leave-one-out D of every fold of the clfd RoboTasks ``tasks``
    (default: all four), for rpdhmm and the pose peers (module docstring);
    ``executor`` runs the folds."""
    from .harness import DEFAULT_POSE_PEERS, RpdhmmMethod, _submit_pose_leave_one_out
    from .robottasks import TASKS, load_robottask

    t0 = time.perf_counter()
    methods = {RPDHMM: RpdhmmMethod, **DEFAULT_POSE_PEERS}
    if executor is None:
        from ..learner import SerialExecutor

        executor = SerialExecutor()
    waits = {task: _submit_pose_leave_one_out(
        [load_robottask(task, data_dir, placement="easy", seed=0)], list(methods.values()),
        executor) for task in (TASKS if tasks is None else tasks)}
    rows = {}
    for task, wait in waits.items():
        (results,) = wait()
        rows[task] = {name: [float(e) for e in r.position_errors]
                      for name, r in zip(methods, results)}
    return RoboTaskFolds(rows, time.perf_counter() - t0)


def format_robottasks(res: RoboTaskFolds) -> str:
    n = len(next(iter(res.rows.values()))[RPDHMM])
    return _paired_text(
        f"clfd RoboTasks, leave-one-out (easy placement, seed 0): {n} folds per task. D (mm): "
        "mean ± standard error over the held-out demonstrations; the last columns: rpdhmm's D "
        "minus the best peer's, fold by fold (mean ± standard error), and that difference in "
        "standard errors.", res.rows, "task", "mm", res.seconds)


@dataclasses.dataclass
class FoldResult:
    """One leave-one-out fold of reach_target."""

    held_out: str
    type: str
    start_frame_axes: str
    #: method -> D (px)
    D: dict[str, float]
    #: C1 and C2 -> (penalised log-likelihood per frame, held-out log-likelihood
    #: per frame) of the learner's search (:class:`rpdhmm.learner.TypeScore`)
    scores: dict[str, tuple[float, float]]
    #: the panel of :func:`rpdhmm.experiments.figures.held_out_generations`
    panel: dict[str, Any]


def _fold(data_dir: str, k: int, placement: str, seed: int) -> FoldResult:
    from ..evaluation import generation_error
    from .baselines import TPGMMMethod
    from .external import TARGET, load_external
    from .harness import RpdhmmMethod

    demos = list(load_external("reach_target", data_dir, placement=placement,
                               seed=seed).demonstrations)
    train, d = demos[:k] + demos[k + 1:], demos[k]
    x = np.asarray(d.trajectory)
    rp = RpdhmmMethod().fit(train)
    tp = TPGMMMethod().fit(train, [TARGET] * len(train))
    generated = {RPDHMM: np.asarray(rp.generate(d.scene, d.trajector, TARGET, len(x))),
                 "TP-GMM": np.asarray(tp.generate(d.scene, d.trajector, TARGET, len(x)))}
    D = {m: float(generation_error(x, g)) for m, g in generated.items()}
    vm = rp._model
    panel = {"scene": d.scene, "trajector": d.trajector, "reference": TARGET,
             "demonstrated": x, "generated": generated, "D": D,
             "title": f"{d.id} held out: {vm.type}{' (heading)' if vm.object_heading else ''}, "
                      f"start frame: {vm.start_frame_axes}"}
    scores = {t: (float(rp._report.type_scores[t].penalised_per_frame),
                  float(rp._report.type_scores[t].held_out_per_frame)) for t in ("C1", "C2")}
    return FoldResult(str(d.id), vm.type, vm.start_frame_axes, D, scores, panel)


def reach_target_folds(data_dir: str | Path, placement: str = "easy", seed: int = 0,
                       executor: Any = None) -> list[FoldResult]:
    """Every leave-one-out fold of reach_target (module docstring)."""
    from .external import load_external

    n = len(load_external("reach_target", data_dir, placement=placement, seed=seed))
    if executor is None:
        return [_fold(str(data_dir), k, placement, seed) for k in range(n)]
    futures = [executor.submit(_fold, str(data_dir), k, placement, seed) for k in range(n)]
    return [f.result() for f in futures]


def format_folds(folds: Sequence[FoldResult]) -> str:
    lines = ["reach_target, leave-one-out (easy placement, seed 0): what rpdhmm learns from "
             "the other 8 and D (px) on the held-out one, beside TP-GMM given the true frame; "
             "C1 and C2 scored by the learner (nats per frame): the penalised training "
             "log-likelihood, which chooses the type, and the held-out one.",
             "", "| held out | type | start frame axes | rpdhmm D | TP-GMM D | "
             "penalised C1 / C2 | held-out C1 / C2 |",
             "|---|---|---|---|---|---|---|"]
    for f in folds:
        (p1, h1), (p2, h2) = f.scores["C1"], f.scores["C2"]
        lines.append(f"| {f.held_out} | {f.type} | {f.start_frame_axes} | "
                     f"{f.D[RPDHMM]:.2f} | {f.D['TP-GMM']:.2f} | {p1:.3f} / {p2:.3f} | "
                     f"{h1:.3f} / {h2:.3f} |")
    mean = {m: float(np.mean([f.D[m] for f in folds])) for m in (RPDHMM, "TP-GMM")}
    lines.append(f"| mean | | | {mean[RPDHMM]:.2f} | {mean['TP-GMM']:.2f} | | |")
    return "\n".join(lines)
