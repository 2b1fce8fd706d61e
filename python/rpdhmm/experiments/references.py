"""How often the learner finds the target among distractors, over many
placements, and what decides the misses.

For every 2-D external data set (:mod:`rpdhmm.experiments.external`), each
placement ("easy", "hard") and seeds 0 .. S-1 (each seed a new placement of
the distractors), the whole set is learned and its references compared with
the truth, by:

- *rpdhmm*: the learner's defaults (the end point weighing as much as a
  state, ``LearnerConfig.end_point_weight="state"``);
- *one-frame end*: the same with the end point weighing as one frame
  (``end_point_weight=1.0``);
- *end-offset oracle*: what the end tells given the truth for the others:
  each demonstration's candidate whose end offset (the last position in the
  data set's natural frame at that candidate) is most likely under the
  Gaussian of the other demonstrations' true offsets. No learner sees the
  truth; this shows how separable the target is at the end when the rest is
  known (a learner that also uses the rest of the motion may do better).
- *nearest the end*: the candidate nearest the last position.

``python -m rpdhmm.experiments references --data DIR [--seeds S] [--jobs J]``
prints the table (:func:`run_references`, :func:`format_references`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .external import DATA_SETS, NATURAL_FRAME, PLACEMENTS, TARGET, load_external

__all__ = ["METHODS", "ReferenceResults", "format_references", "run_references"]

#: The columns of the table, in order.
METHODS = ("rpdhmm", "one-frame end", "end-offset oracle", "nearest the end")


@dataclasses.dataclass
class ReferenceResults:
    seeds: int
    #: (data set, placement) -> method -> (right, total)
    counts: dict[tuple[str, str], dict[str, tuple[int, int]]]
    seconds: float


def _end_offsets(name: str, demos: Sequence[Any], candidates: Sequence[str]) -> np.ndarray:
    """(L, C, m) end offsets in the set's natural frame at each candidate (C1
    turned with the candidate's heading where the scene gives one)."""
    from ..frames import make_frame, reference_heading, to_intrinsic

    kind = NATURAL_FRAME[name]
    out = []
    for d in demos:
        x = np.asarray(d.trajectory)
        out.append([to_intrinsic(x[-1], make_frame(kind, x[0], np.asarray(d.scene.objects[c]),
                                                   np.asarray(d.scene.center),
                                                   heading=reference_heading(d.scene, c)))
                    for c in candidates])
    return np.asarray(out)


def _end_oracle(es) -> int:
    """Right answers of the end-offset oracle (module docstring)."""
    demos = list(es.demonstrations)
    true = _end_offsets(es.name, demos, [TARGET])[:, 0]
    right = 0
    for l, d in enumerate(demos):
        others = np.delete(true, l, axis=0)
        mu = others.mean(axis=0)
        inv = np.linalg.inv(np.cov(others.T) + 1e-9 * np.eye(others.shape[1]))
        names = [c for c in d.scene.objects if c != d.trajector]
        offs = _end_offsets(es.name, [d], names)[0]
        score = [-(o - mu) @ inv @ (o - mu) for o in offs]
        right += names[int(np.argmax(score))] == TARGET
    return right


def _nearest(es) -> int:
    right = 0
    for d in es.demonstrations:
        end = np.asarray(d.trajectory)[-1]
        names = [c for c in d.scene.objects if c != d.trajector]
        dist = [np.linalg.norm(end - np.asarray(d.scene.objects[c])) for c in names]
        right += names[int(np.argmin(dist))] == TARGET
    return right


def _one(data_dir: str, name: str, placement: str, seed: int) -> dict[str, tuple[int, int]]:
    from ..learner import LearnerConfig, learn

    es = load_external(name, data_dir, placement=placement, seed=seed)
    truth = es.references()
    out = {}
    for method, cfg in (("rpdhmm", LearnerConfig()),
                        ("one-frame end", LearnerConfig(end_point_weight=1.0))):
        _, reports = learn(list(es.demonstrations), config=cfg, executor="serial")
        (rep,) = reports.values()
        out[method] = (sum(a == b for a, b in zip(rep.references, truth)), len(truth))
    out["end-offset oracle"] = (_end_oracle(es), len(truth))
    out["nearest the end"] = (_nearest(es), len(truth))
    return out


def run_references(data_dir: str | Path, seeds: int = 10, names: Sequence[str] = DATA_SETS,
                   executor: Any = None) -> ReferenceResults:
    """Every (set, placement, seed) learned whole (module docstring); with an
    ``executor`` (e.g. :func:`rpdhmm.learner.default_executor`) in parallel."""
    t0 = time.perf_counter()
    jobs = [(n, p, s) for n in names for p in PLACEMENTS for s in range(seeds)]
    if executor is None:
        results = [_one(str(data_dir), n, p, s) for n, p, s in jobs]
    else:
        futures = [executor.submit(_one, str(data_dir), n, p, s) for n, p, s in jobs]
        results = [f.result() for f in futures]
    counts: dict[tuple[str, str], dict[str, tuple[int, int]]] = {}
    for (n, p, _), res in zip(jobs, results):
        row = counts.setdefault((n, p), {m: (0, 0) for m in METHODS})
        for m in METHODS:
            row[m] = (row[m][0] + res[m][0], row[m][1] + res[m][1])
    return ReferenceResults(seeds, counts, time.perf_counter() - t0)


def format_references(res: ReferenceResults) -> str:
    lines = [f"Reference accuracy, each external set learned whole, seeds 0-{res.seeds - 1} "
             f"(a new placement of the distractors each); right / demonstrations.", "",
             "| data set | placement | " + " | ".join(METHODS) + " |",
             "|---|---|" + "---|" * len(METHODS)]
    for (n, p), row in res.counts.items():
        cells = [f"{r}/{t} ({100.0 * r / t:.1f} %)" for r, t in (row[m] for m in METHODS)]
        lines.append(f"| {n} | {p} | " + " | ".join(cells) + " |")
    lines += ["", f"{res.seconds:.1f} s. The end-offset oracle knows the other demonstrations' "
              "true references; no learner does."]
    return "\n".join(lines)
