"""Timing that follows the scene (``LearnerConfig(scene_timing=True)``):
generation error D with the state durations learned as a function of the
start-to-reference distance, against the training average (eq. 9).

- External data sets (:mod:`rpdhmm.experiments.external`, easy placement,
  seed 0): leave-one-out; each fold learns the L - 1 others with
  ``scene_timing=True`` and generates the held-out scene with
  ``timing="scene"`` and ``timing="average"`` (the same model otherwise).
- Demonstrator: TA-9 to RA-5 per verb, the request's landmark.

``python -m rpdhmm.experiments timing [--data DIR] [--jobs J]`` prints the
table (:func:`run_timing`, :func:`format_timing`).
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
    #: row name -> dict(scene=D, average=D, learned=(folds with timing, folds))
    rows: dict[str, dict[str, Any]]
    seconds: float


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


def _demonstrator() -> dict[str, dict[str, Any]]:
    from ..evaluation import generation_error
    from ..learner import LearnerConfig, learn
    from .demonstrator import VERBS, make_experiment
    from .paper import request_reference

    exp = make_experiment(0)
    models, _ = learn(exp.training(9), config=LearnerConfig(scene_timing=True),
                      executor="serial")
    rows = {}
    for v in VERBS:
        vm = models[v]
        ds = {"scene": [], "average": []}
        for demo, req in zip(exp.test, exp.requests):
            if req.verb != v:
                continue
            ref = request_reference(models, v, req.reference)
            for t in ds:
                g = vm.generate(req.scene, req.trajector, ref, timing=t)
                ds[t].append(generation_error(np.asarray(demo.trajectory),
                                              np.asarray(g.trajectory)))
        rows[f"demonstrator {v}"] = {"scene": float(np.mean(ds["scene"])),
                                     "average": float(np.mean(ds["average"])),
                                     "learned": (int(vm.timing is not None), 1)}
    return rows


def run_timing(data_dir: str | Path | None, names: Sequence[str] | None = None,
               executor: Any = None) -> TimingResults:
    """The rows of the module docstring (the external ones need ``data_dir``)."""
    from .external import DATA_SETS, load_external

    t0 = time.perf_counter()
    rows: dict[str, dict[str, Any]] = {}
    if data_dir is not None:
        for name in names if names is not None else DATA_SETS:
            n = len(load_external(name, data_dir, placement="easy", seed=0))
            if executor is None:
                res = [_fold(str(data_dir), name, k) for k in range(n)]
            else:
                res = [f.result() for f in [executor.submit(_fold, str(data_dir), name, k)
                                            for k in range(n)]]
            rows[name] = {"scene": float(np.mean([r[0] for r in res])),
                          "average": float(np.mean([r[1] for r in res])),
                          "learned": (sum(r[2] for r in res), n)}
    rows.update(_demonstrator())
    return TimingResults(rows, time.perf_counter() - t0)


def format_timing(res: TimingResults) -> str:
    lines = ["Generation error D (eq. 16, px) with the state durations following the scene "
             "(scene_timing=True, timing='scene') and with the training average "
             "(timing='average'), the same models.", "",
             "| data set / verb | D, timing from the scene | D, average timing | change | "
             "models with timing |", "|---|---|---|---|---|"]
    for name, r in res.rows.items():
        change = 100.0 * (r["scene"] - r["average"]) / r["average"]
        lines.append(f"| {name} | {r['scene']:.2f} | {r['average']:.2f} | {change:+.1f} % | "
                     f"{r['learned'][0]}/{r['learned'][1]} |")
    lines += ["", f"External sets: leave-one-out, easy placement, seed 0; demonstrator: TA-9 "
              f"-> RA-5. {res.seconds:.1f} s."]
    return "\n".join(lines)
