"""The paper's experiment (Sec. V-VI) on the embedded demonstrator.

Learn every verb from TA-2 ... TA-9 (Table I), then on the test set RA-5
(new object placements):

- generation error D (eq. 16) of every verb for every training-set size L
  (the paper's Fig. 9), generating with the true trajector and landmark of
  each test demonstration;
- the chosen type per verb (Table II) and state count, the reference chosen
  for each training demonstration against the truth, learning time per verb;
- verb recognition on RA-5 with the scene given (the paper reports 90 %);
- the two anchorings (SPEC §6.2), the two start pins (SPEC §6.3) and the
  start frame on and off (:meth:`rpdhmm.model.VerbModel.generate`) at L = 9;
  anchoring "origin", pin "state" and no start frame is the paper's plain
  generation.

``python -m rpdhmm.experiments paper`` prints the tables.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..data import Demonstration
from ..evaluation import generation_error
from ..frames import FrameType, resolve_reference, same_reference
from ..learner import LearnerConfig, VerbReport, learn
from ..model import Generated, Model
from .demonstrator import NATURAL_FRAME, VERBS, Experiment, make_experiment

__all__ = ["ExperimentResults", "format_results", "run_experiment"]

#: Verbs that refer to a landmark (their reference is estimated).
LANDMARK_TYPES = tuple(t.value for t in FrameType if t.needs_reference)
#: For a request without a landmark: the non-object candidate of eq. 7 a
#: C1 or C2 model can still use (:attr:`rpdhmm.frames.FrameType.default_reference`).
REFERENCE_FREE_FALLBACK = {t: FrameType(t).default_reference for t in LANDMARK_TYPES
                           if FrameType(t).reference_count == 1}


@dataclass
class ExperimentResults:
    """Everything the paper's experiment measures, as plain numbers."""

    seed: int
    sizes: list[int]
    #: L -> verb -> report of the learner
    reports: dict[int, dict[str, VerbReport]]
    #: verb -> L -> mean D over RA-5 (origin anchoring, frame pin)
    D: dict[str, dict[int, float]]
    #: verb -> "anchoring/pin" -> mean D at the largest L
    D_variants: dict[str, dict[str, float]]
    #: fraction of C1/C2 training demonstrations (L >= 4) whose reference is the true one
    reference_accuracy: float
    reference_counts: tuple[int, int]
    #: fraction of RA-5 demonstrations whose best-ranked verb is right (largest L)
    recognition_accuracy: float
    #: RA-5 demo id -> (true verb, recognised verb, recognised reference)
    recognition: dict[str, tuple[str, str, str]]
    #: verb -> seconds to learn it at the largest L (its share of the jobs)
    learn_seconds: dict[str, float]
    total_seconds: float
    models: dict[int, Model] = field(default_factory=dict, repr=False)

    @property
    def table2(self) -> dict[str, str]:
        """verb -> chosen type at the largest L."""
        return {v: r.chosen_type for v, r in self.reports[max(self.sizes)].items()}

    @property
    def states(self) -> dict[str, int]:
        """verb -> chosen state count at the largest L."""
        return {v: r.n_states for v, r in self.reports[max(self.sizes)].items()}


def request_reference(model: Model, verb: str, reference: str | None) -> str:
    """The reference to generate with: the request's landmark; for a request
    without one (a C3 verb) whose model nevertheless learned C1 or C2 (small L),
    the non-object candidate of eq. 7 that type can use (x(0) for C1, the
    centre for C2); for a model of type C3 or C4 its fixed candidate
    (:func:`rpdhmm.frames.resolve_reference` with ``fallback``)."""
    return resolve_reference(model[verb].type, None, None, reference, fallback=True,
                             verb=verb, function="request_reference")[0]


def _test_generations(model: Model, exp: Experiment, verb: str,
                      **kwargs: Any) -> Iterator[tuple[Demonstration, Generated]]:
    """(test demonstration, trajectory generated for its request) for every RA-5
    demonstration of ``verb``, with the true trajector and landmark; a pose verb
    starts from the demonstration's first orientation (the trajector's current one,
    as the scene gives its position)."""
    pose = model[verb].has_orientation
    for demo, req in zip(exp.test, exp.requests):
        if demo.verb != verb:
            continue
        ref, _ = resolve_reference(model[verb].type, req.scene, req.trajector, req.reference,
                                   fallback=True, verb=verb, function="run_experiment")
        start = {"orientation": demo.orientation[0]} if pose else {}
        yield demo, model.generate(req.scene, verb, req.trajector, ref, **start, **kwargs)


def _mean_D(model: Model, exp: Experiment, verb: str, **kwargs: Any) -> float:
    errs = [generation_error(demo.trajectory, g.trajectory)
            for demo, g in _test_generations(model, exp, verb, **kwargs)]
    return float(np.mean(errs)) if errs else math.nan


def run_experiment(seed: int = 0, sizes: Sequence[int] = tuple(range(2, 10)),
                   config: LearnerConfig | None = None, executor: Any = None,
                   experiment: Experiment | None = None, progress: Any = None
                   ) -> ExperimentResults:
    """Run the whole experiment; ``executor`` as for :func:`rpdhmm.learn`.

    ``progress``: an optional callable ``progress(done, total, message)``.
    """
    t_start = time.perf_counter()
    exp = experiment if experiment is not None else make_experiment(seed)
    sizes = sorted(int(L) for L in sizes)
    reports: dict[int, dict[str, VerbReport]] = {}
    models: dict[int, Model] = {}
    D: dict[str, dict[int, float]] = {v: {} for v in exp.verbs}
    steps = len(sizes) + 2
    for i, L in enumerate(sizes):
        if progress:
            progress(i, steps, f"learning TA-{L}")
        m, r = learn(exp.training(L), config=config, executor=executor)
        reports[L], models[L] = r, Model(m)
        for v in exp.verbs:
            if v in models[L]:
                D[v][L] = _mean_D(models[L], exp, v)
    Lmax = sizes[-1]
    if progress:
        progress(len(sizes), steps, "anchoring and pin variants")
    variants = {}
    for v in exp.verbs:
        if v not in models[Lmax]:
            continue
        variants[v] = {
            f"{a}/{p}": _mean_D(models[Lmax], exp, v, anchoring=a, pin=p)
            for a in ("origin", "paper") for p in ("exact", "frame", "state")
        }
        for p in ("exact", "frame", "state"):
            variants[v][f"origin/{p}/no start frame"] = _mean_D(
                models[Lmax], exp, v, anchoring="origin", pin=p, start_frame=False)
    right = total = 0
    for L in sizes:
        if L < 4:
            continue
        for v, r in reports[L].items():
            if (r.chosen_type not in LANDMARK_TYPES
                    and exp.natural_frame.get(v) not in LANDMARK_TYPES):
                continue
            for demo_id, ref in zip(r.demonstration_ids, r.references):
                total += 1
                right += same_reference(exp.truth[demo_id].reference, ref)
    if progress:
        progress(len(sizes) + 1, steps, "recognition")
    recognition = {}
    # a model of pose verbs scores the observed orientations too
    pose = any(vm.has_orientation for vm in models[Lmax].verbs.values())
    for demo in exp.test:
        ranked = models[Lmax].recognize(demo.scene, demo.trajectory, demo.trajector,
                                        orientation=demo.orientation if pose else None)
        recognition[demo.id] = (demo.verb, ranked[0].verb, ranked[0].reference)
    rec_acc = sum(t == p for t, p, _ in recognition.values()) / max(1, len(recognition))
    if progress:
        progress(steps, steps, "done")
    return ExperimentResults(
        seed=exp.seed, sizes=sizes, reports=reports, D=D, D_variants=variants,
        reference_accuracy=right / total if total else math.nan,
        reference_counts=(right, total), recognition_accuracy=rec_acc,
        recognition=recognition,
        learn_seconds={v: r.seconds for v, r in reports[Lmax].items()},
        total_seconds=time.perf_counter() - t_start, models=models,
    )


def format_results(res: ExperimentResults) -> str:
    """The experiment's tables as Markdown."""
    Lmax = max(res.sizes)
    lines = [f"Demonstrator seed {res.seed}; training sets TA-{min(res.sizes)} .. TA-{Lmax}, "
             f"test set RA-5.", ""]
    lines += [f"| verb | chosen type (TA-{Lmax}) | paper (Table II) | states | learn s |",
              "|---|---|---|---|---|"]
    for v in VERBS:
        r = res.reports[Lmax].get(v)
        if r is None:
            continue
        lines.append(f"| {v} | {r.chosen_type} | {NATURAL_FRAME[v]} | {r.n_states} | "
                     f"{r.seconds:.2f} |")
    lines += ["", "Generation error D (eq. 16, px) on RA-5 by training-set size L:", "",
              "| verb | " + " | ".join(f"L={L}" for L in res.sizes) + " |",
              "|---|" + "---|" * len(res.sizes)]
    for v in VERBS:
        if v in res.D:
            lines.append(f"| {v} | " + " | ".join(
                f"{res.D[v].get(L, math.nan):.2f}" for L in res.sizes) + " |")
    keys = ["origin/exact", "origin/frame", "origin/state", "paper/exact", "paper/frame",
            "paper/state", "origin/exact/no start frame", "origin/frame/no start frame",
            "origin/state/no start frame"]
    lines += ["", f"Anchoring (SPEC §6.2), start pin (§6.3) and start frame at L = {Lmax}, D in "
              "px (the last column: the paper's plain generation):", "",
              "| verb | " + " | ".join(keys) + " | best |", "|---|" + "---|" * (len(keys) + 1)]
    for v, d in res.D_variants.items():
        best = min(keys, key=lambda k: d[k])
        lines.append(f"| {v} | " + " | ".join(f"{d[k]:.2f}" for k in keys) + f" | {best} |")
    right, total = res.reference_counts
    lines += ["",
              f"References of C1/C2 training demonstrations (L >= 4) right: {right}/{total} "
              f"({100 * res.reference_accuracy:.1f} %).",
              f"Verb recognition on RA-5 (scene given, TA-{Lmax} models): "
              f"{100 * res.recognition_accuracy:.1f} %.",
              f"Total time: {res.total_seconds:.1f} s."]
    return "\n".join(lines)
