"""Verbs with two references (SPEC §11): the demonstrator's ``place-between``
and ``pass-between`` (:class:`rpdhmm.experiments.demonstrator.PairDemonstrator`),
learned from their TA-9 with the default learner and generated for the new
placements of their RA-5.

For each verb: the type the learner chooses (the demonstrator carries both
in C5 or C6, the frames between two references), how many training
demonstrations get both references right (as a set: C5 and C6 are the
same for (A, B) and (B, A)), the state count, the generation error D on
RA-5 with the request's pair, and the same D for the model the learner
chooses when it may use one reference at most (types C1-C4, generated at
the better of the pair's two objects): what the second reference is worth.

``python -m rpdhmm.experiments pairs [--seed S]`` prints the table
(:func:`run_pairs`, :func:`format_pairs`); the demo report has it beside
Table II, with the RA-5 generations drawn (:func:`rpdhmm.experiments.figures.pair_placements`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..data import Demonstration, GenerationRequest
from ..evaluation import generation_error
from ..frames import FrameType, same_reference
from ..learner import LearnerConfig, VerbReport, learn
from ..model import Generated, Model
from .demonstrator import PAIR_NATURAL_FRAME, PAIR_VERBS, make_pair_experiment

__all__ = ["PairResults", "format_pairs", "format_pairs_over_seeds", "pairs_dict", "run_pairs"]

#: The types a learner limited to one reference may choose (all but C5 and C6).
ONE_REFERENCE_TYPES = tuple(t.value for t in FrameType if t.reference_count < 2)


@dataclasses.dataclass
class PairResults:
    """What :func:`run_pairs` measures, per verb of :data:`PAIR_VERBS`."""

    seed: int
    reports: dict[str, VerbReport]
    #: verb -> (training demonstrations whose two references are the true pair, all)
    references: dict[str, tuple[int, int]]
    #: verb -> mean D [px] over RA-5 with the request's pair
    D: dict[str, float]
    #: verb -> (the type chosen with one reference at most, its mean D over RA-5)
    one_reference: dict[str, tuple[str, float]]
    #: (RA-5 demonstration, its request, the trajectory generated for it), per verb
    generated: dict[str, list[tuple[Demonstration, GenerationRequest, Generated]]]
    #: verb -> seconds the default learner took for it
    seconds: dict[str, float]
    #: the whole run, seconds
    wall: float = 0.0


def _one_reference_D(model: Model, verb: str, demo: Demonstration,
                     req: GenerationRequest) -> float:
    """D of a model with one reference at most for the request: generated at
    the better of the pair's two objects (its type's fixed reference for C3
    and C4), the benefit of the doubt."""
    refs = [None] if FrameType(model[verb].type).fixed_reference is not None else req.reference
    return min(generation_error(demo.trajectory, model.generate(
        req.scene, verb, req.trajector, r).trajectory) for r in refs)


def run_pairs(seed: int = 0, config: LearnerConfig | None = None,
              executor: Any = None) -> PairResults:
    """Learn and generate the two-reference verbs of the demonstrator's ``seed``."""
    t0 = time.perf_counter()
    exp = make_pair_experiment(seed)
    cfg = config or LearnerConfig()
    models, reports = learn(list(exp.ta9), config=cfg, executor=executor)
    limited = [t for t in cfg.types if t in ONE_REFERENCE_TYPES] or list(ONE_REFERENCE_TYPES)
    one_models, one_reports = learn(list(exp.ta9),
                                    config=dataclasses.replace(cfg, types=tuple(limited)),
                                    executor=executor)
    model, one = Model(models), Model(one_models)
    references, D, one_reference, generated = {}, {}, {}, {}
    for verb in PAIR_VERBS:
        r = reports[verb]
        truth = [exp.truth[i].reference for i in r.demonstration_ids]  # type: ignore[index]
        references[verb] = (sum(same_reference(a, b) for a, b in zip(r.references, truth)),
                            len(truth))
        tests = [(d, q) for d, q in zip(exp.test, exp.requests) if d.verb == verb]
        generated[verb] = [(d, q, model.generate(q.scene, verb, q.trajector, q.reference))
                           for d, q in tests]
        D[verb] = float(np.mean([generation_error(d.trajectory, g.trajectory)
                                 for d, _, g in generated[verb]]))
        one_D = [_one_reference_D(one, verb, d, q) for d, q in tests]
        one_reference[verb] = (one_reports[verb].chosen_type, float(np.mean(one_D)))
    return PairResults(seed, {v: reports[v] for v in PAIR_VERBS}, references, D, one_reference,
                       generated, {v: reports[v].seconds for v in PAIR_VERBS},
                       time.perf_counter() - t0)


def pair_rows(res: PairResults) -> list[list[str]]:
    """One row per verb: verb, chosen type, the demonstrator's, references
    right, states, D, the one-reference model's type and D, learning time."""
    rows = []
    for v in PAIR_VERBS:
        r = res.reports[v]
        right, total = res.references[v]
        kind, d1 = res.one_reference[v]
        rows.append([v, r.chosen_type, PAIR_NATURAL_FRAME[v], f"{right}/{total}",
                     str(r.n_states), f"{res.D[v]:.2f}", f"{kind}: {d1:.2f}",
                     f"{res.seconds[v]:.2f}"])
    return rows


def format_pairs_over_seeds(results: Sequence[PairResults]) -> str:
    """Per verb over several seeds: how often the learner chose the
    demonstrator's type, both references right over all training
    demonstrations, and the mean D against the one-reference learner's."""
    seeds = [r.seed for r in results]
    lines = [f"Over demonstrator seeds {seeds[0]} .. {seeds[-1]} ({len(seeds)} seeds)"]
    for v in PAIR_VERBS:
        typed = sum(r.reports[v].chosen_type == PAIR_NATURAL_FRAME[v] for r in results)
        right = sum(r.references[v][0] for r in results)
        total = sum(r.references[v][1] for r in results)
        D = float(np.mean([r.D[v] for r in results]))
        one = float(np.mean([r.one_reference[v][1] for r in results]))
        lines.append(f"  {v}: type {PAIR_NATURAL_FRAME[v]} in {typed}/{len(results)}, both "
                     f"references right {right}/{total} ({100.0 * right / total:.1f} %), "
                     f"mean D {D:.2f} px (one reference at most: {one:.2f} px)")
    return "\n".join(lines)


def pairs_dict(res: PairResults) -> dict[str, Any]:
    """The numbers of :func:`run_pairs` as plain data (``results.json``: the
    same for a seed on every run, so without the learning times)."""
    return {"seed": res.seed, "verbs": {v: {
        "chosen_type": res.reports[v].chosen_type, "natural": PAIR_NATURAL_FRAME[v],
        "right": res.references[v][0], "total": res.references[v][1],
        "n_states": res.reports[v].n_states, "D": res.D[v],
        "one_reference_type": res.one_reference[v][0],
        "one_reference_D": res.one_reference[v][1]}
        for v in PAIR_VERBS}}


PAIR_COLUMNS: Sequence[str] = ("verb", "chosen type", "demonstrator", "both references right",
                               "states", "D [px]", "one reference at most: type, D [px]",
                               "learn s")


def format_pairs(res: PairResults) -> str:
    """The table of :func:`run_pairs` as text."""
    rows = pair_rows(res)
    widths = [max(len(c), *(len(r[i]) for r in rows)) for i, c in enumerate(PAIR_COLUMNS)]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()

    out = [f"Verbs with two references (demonstrator seed {res.seed}: TA-9 -> RA-5)",
           line(PAIR_COLUMNS), line(["-" * w for w in widths])]
    out += [line(r) for r in rows]
    out.append(f"({res.wall:.1f} s; D with the request's pair, eq. 16; the last D is the "
               "learner limited to types C1-C4, generated at the better of the pair's two "
               "objects)")
    return "\n".join(out)
