"""Timing that follows the scene (``LearnerConfig(scene_timing=True)``):
generation error D with the state durations learned as a function of the
start-to-reference distance, against the training average (eq. 9).

- External data sets (:mod:`rpdhmm.experiments.external`, easy placement,
  seed 0): leave-one-out; each fold learns the L - 1 others with
  ``scene_timing=True`` and generates the held-out scene with
  ``timing="scene"`` and ``timing="average"`` (the same model otherwise).
- Demonstrators, for seeds ``0 .. S-1``: TA-9 to RA-5 per verb, the
  request's landmark: the seven verbs, the two verbs with two references
  (:func:`rpdhmm.experiments.demonstrator.make_pair_experiment`) and the 3-D
  demonstrator's verbs (:mod:`rpdhmm.experiments.demonstrator3d`, D in mm),
  every test placement of every seed pooled.

``python -m rpdhmm.experiments timing [--data DIR] [--seeds S] [--jobs J]``
prints the table (:func:`run_timing`, :func:`format_timing`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["TimingResults", "format_timing", "run_timing"]


@dataclasses.dataclass
class TimingResults:
    #: row name -> dict(scene=D, average=D, learned=(models with timing, models))
    rows: dict[str, dict[str, Any]]
    seconds: float
    #: demonstrator seeds 0 .. seeds-1
    seeds: int = 1


def _fold(data_dir: str, name: str, held: int) -> tuple[float, float, bool]:
    from ..evaluation import generation_error
    from ..learner import LearnerConfig, learn
    from .external import TARGET, load_external

    es = load_external(name, data_dir, placement="easy", seed=0)
    demos = list(es.demonstrations)
    models, _ = learn(demos[:held] + demos[held + 1:], config=LearnerConfig(scene_timing=True),
                      executor="serial")
    (vm,) = models.values()
    d = demos[held]
    out = [generation_error(np.asarray(d.trajectory),
                            np.asarray(vm.generate(d.scene, d.trajector, TARGET,
                                                   timing=t).trajectory))
           for t in ("scene", "average")]
    return out[0], out[1], vm.timing is not None


#: the timings every test placement is generated with
_TIMINGS = ("scene", "average")


def _rows(models, tests, prefix: str) -> dict[str, dict[str, Any]]:
    """Per verb of ``models``: the D of every (demonstration, generated per
    timing) pair of ``tests(verb, timing)``, and whether it learned a timing."""
    from ..evaluation import generation_error

    rows = {}
    for v, vm in models.items():
        errors = {t: [float(generation_error(np.asarray(d.trajectory), np.asarray(g.trajectory)))
                      for d, g in tests(v, t)] for t in _TIMINGS}
        rows[f"{prefix} {v}"] = {**errors, "learned": (int(vm.timing is not None), 1)}
    return rows


def _demonstrators(seed: int) -> dict[str, dict[str, Any]]:
    """The rows of the three demonstrators for one seed (module docstring)."""
    from ..learner import LearnerConfig, learn
    from ..model import Model
    from .demonstrator import make_experiment, make_pair_experiment
    from .demonstrator3d import make_experiment3d
    from .paper import _test_generations, request_reference

    cfg = LearnerConfig(scene_timing=True)
    rows: dict[str, dict[str, Any]] = {}
    for prefix, exp, demos in (("demonstrator", make_experiment(seed), None),
                               ("two references", make_pair_experiment(seed), "ta9")):
        models, _ = learn(list(exp.ta9) if demos else exp.training(9), config=cfg,
                          executor="serial")

        def tests(v, t, exp=exp, models=models, pairs=demos is not None):
            for d, req in zip(exp.test, exp.requests):
                if req.verb == v:  # (a pair's request names both references)
                    ref = req.reference if pairs else request_reference(models, v, req.reference)
                    yield d, models[v].generate(req.scene, req.trajector, ref, timing=t)

        rows.update(_rows(models, tests, prefix))
    exp3 = make_experiment3d(seed)
    models3, _ = learn(exp3.training(9), config=cfg, executor="serial")
    model3 = Model(models3)
    rows.update(_rows(models3, lambda v, t: _test_generations(model3, exp3, v, timing=t),
                      "3-D demonstrator"))
    return rows


def run_timing(data_dir: str | Path | None, names: Sequence[str] | None = None,
               executor: Any = None, seeds: int = 1) -> TimingResults:
    """The rows of the module docstring (the external ones need ``data_dir``)."""
    from .external import DATA_SETS, load_external

    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"run_timing: expected seeds >= 1, got {seeds!r}")
    t0 = time.perf_counter()
    from ..learner import SerialExecutor

    submit = (executor if executor is not None else SerialExecutor()).submit
    folds = {}
    if data_dir is not None:
        for name in names if names is not None else DATA_SETS:
            n = len(load_external(name, data_dir, placement="easy", seed=0))
            folds[name] = [submit(_fold, str(data_dir), name, k) for k in range(n)]
    per_seed = [submit(_demonstrators, s) for s in range(seeds)]
    rows: dict[str, dict[str, Any]] = {}
    for name, futures in folds.items():
        res = [f.result() for f in futures]
        rows[name] = {"scene": [r[0] for r in res], "average": [r[1] for r in res],
                      "learned": (sum(r[2] for r in res), len(res))}
    for f in per_seed:
        for name, r in f.result().items():
            row = rows.setdefault(name, {"scene": [], "average": [], "learned": (0, 0)})
            row["scene"] += r["scene"]
            row["average"] += r["average"]
            row["learned"] = tuple(a + b for a, b in zip(row["learned"], r["learned"]))
    for r in rows.values():
        r["scene"], r["average"] = float(np.mean(r["scene"])), float(np.mean(r["average"]))
    return TimingResults(rows, time.perf_counter() - t0, seeds)


def format_timing(res: TimingResults) -> str:
    lines = ["Generation error D (eq. 16; px, 3-D: mm) with the state durations following the "
             "scene (scene_timing=True, timing='scene') and with the training average "
             "(timing='average'), the same models.", "",
             "| data set / verb | D, timing from the scene | D, average timing | change | "
             "models with timing |", "|---|---|---|---|---|"]
    for name, r in res.rows.items():
        change = 100.0 * (r["scene"] - r["average"]) / r["average"]
        lines.append(f"| {name} | {r['scene']:.2f} | {r['average']:.2f} | {change:+.1f} % | "
                     f"{r['learned'][0]}/{r['learned'][1]} |")
    seeds = "seed 0" if res.seeds == 1 else f"seeds 0-{res.seeds - 1}"
    lines += ["", f"External sets: leave-one-out, easy placement, seed 0 (px); demonstrators: "
              f"TA-9 -> RA-5, {seeds}, every test placement (px; 3-D: mm). Models with "
              f"timing: the models that learned one, of all. {res.seconds:.1f} s."]
    return "\n".join(lines)
