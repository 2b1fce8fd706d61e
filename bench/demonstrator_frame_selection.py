"""Can a trajectory HMM recover Table II from the embedded demonstrator's TA-9?

An independent check of the demonstrator with hmmlearn (not with rpdhmm's own
learner): for every verb and frame type C1..C4, fit a left-to-right
GaussianHMM on ``[x, dx, d2x]`` features (windows (-1/2, 0, 1/2) and
(1/4, -1/2, 1/4), frames where the whole window fits) of the TA-9
demonstrations expressed in that frame, and report the average
log-likelihood per frame.  Two settings:

* ``true``: C1/C2 use each demonstration's true reference (for C3 verbs,
  whose truth is x(0), C1/C2 use the best static object found by search);
* ``search``: C1/C2 pick one reference per demonstration among
  ``O_R = O_S + {x(0), center}`` by coordinate ascent (fit, re-pick every
  reference by likelihood, repeat until none changes; three starts), then a
  leave-one-out polish (re-pick each reference under a model fitted on the
  other demonstrations).

Selection rule (SPEC §4): a C1/C2 solution whose references are all x(0) or
all the centre is reported as the simpler type; each estimated reference is
charged log|O_R| nats; ties go to the type with fewer estimated parameters.

Run (4-6 minutes per seed on two cores):
  PYTHONPATH=python OPENBLAS_NUM_THREADS=1 python bench/demonstrator_frame_selection.py [--seeds 0 1]
Seeds 0 and 1: Table II recovered 7/7 with true references and 7/7 with reference search,
every C1/C2 reference found.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np
from hmmlearn.hmm import GaussianHMM

from rpdhmm.experiments.demonstrator import NATURAL_FRAME, VERBS, make_experiment

TYPES = ("C1", "C2", "C3", "C4")
W1 = np.array([-0.5, 0.0, 0.5])
W2 = np.array([0.25, -0.5, 0.25])
FLOOR = np.diag([1.0, 1.0, 0.05, 0.05, 0.02, 0.02])  # isotropic per block: rotation invariant


def transform(kind, demo, ref):
    """Trajectory of ``demo`` in frame ``kind`` with reference name ``ref`` (p' = R^T (p - o))."""
    x0 = demo.x0
    if kind == "C3":
        R, o = np.eye(2), x0
    elif kind == "C4":
        R, o = np.eye(2), demo.center
    else:
        o = demo.reference_point(ref)
        if kind == "C1":
            R = np.diag([-1.0, 1.0]) if x0[0] - o[0] < 0 else np.eye(2)
        else:
            e = x0 - o
            n = np.linalg.norm(e)
            if n < 1e-9:
                return None
            e = e / n
            R = np.array([[e[0], -e[1]], [e[1], e[0]]])
    return (demo.trajectory - o) @ R


def features(x):
    d1 = sum(w * x[k : len(x) - 2 + k] for k, w in enumerate(W1))
    d2 = sum(w * x[k : len(x) - 2 + k] for k, w in enumerate(W2))
    return np.hstack([x[1:-1], d1, d2])


def fit(seqs, n_states):
    X = np.vstack(seqs)
    lengths = [len(s) for s in seqs]
    model = GaussianHMM(
        n_states,
        covariance_type="full",
        init_params="",
        params="tmc",
        n_iter=25,
        tol=1e-3,
        implementation="scaling",
    )
    model.startprob_ = np.eye(n_states)[0]
    A = np.zeros((n_states, n_states))
    for i in range(n_states - 1):
        A[i, i] = A[i, i + 1] = 0.5
    A[-1, -1] = 1.0
    model.transmat_ = A
    # Uniform temporal segmentation for the first means and covariances.
    seg = np.concatenate(
        [np.minimum((np.arange(n) * n_states) // n, n_states - 1) for n in lengths]
    )
    model.means_ = np.stack([X[seg == s].mean(axis=0) for s in range(n_states)])
    model.covars_ = np.stack([np.cov(X[seg == s].T) + FLOOR for s in range(n_states)])
    model.covars_prior = np.broadcast_to(FLOOR, (n_states, 6, 6)).copy()
    model.covars_weight = 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(X, lengths)
    model.implementation = "log"  # scoring far-off references underflows with scaling
    return model


def score(model, seqs):
    return [model.score(s) for s in seqs]


def polish(kind, demos, cands, refs, n_states, rounds=3):
    """Re-pick each reference under a model fitted without that demonstration.

    A model fitted on all demonstrations absorbs one with a wrong reference
    (its states widen), so plain coordinate ascent can stop there.
    """
    refs = list(refs)
    for _ in range(rounds):
        changed = False
        for l, (d, c) in enumerate(zip(demos, cands)):
            others = [
                features(transform(kind, dd, r))
                for j, (dd, r) in enumerate(zip(demos, refs))
                if j != l
            ]
            model = fit(others, n_states)
            s = {
                r: model.score(features(transform(kind, d, r)))
                for r in c
                if transform(kind, d, r) is not None
            }
            best = max(s, key=s.get)
            if best != refs[l]:
                refs[l] = best
                changed = True
        if not changed:
            break
    return refs


def search(kind, demos, n_states, rng, starts=3):
    """Coordinate ascent over one reference per demonstration."""
    cands = []
    for d in demos:
        names = list(d.static_objects) + ["x0", "center"]
        if kind == "C2":
            names.remove("x0")
        cands.append(names)
    best = None
    for start in range(starts):
        refs = [c[rng.integers(len(c))] if start else c[0] for c in cands]
        for _ in range(8):
            seqs = [features(transform(kind, d, r)) for d, r in zip(demos, refs)]
            model = fit(seqs, n_states)
            new = []
            for d, c in zip(demos, cands):
                s = {
                    r: model.score(features(transform(kind, d, r)))
                    for r in c
                    if transform(kind, d, r) is not None
                }
                new.append(max(s, key=s.get))
            if new == refs:
                break
            refs = new
        refs = polish(kind, demos, cands, refs, n_states)
        seqs = [features(transform(kind, d, r)) for d, r in zip(demos, refs)]
        model = fit(seqs, n_states)
        total = sum(score(model, seqs))
        if best is None or total > best[0]:
            best = (total, refs, sum(len(s) for s in seqs), [len(c) for c in cands])
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--states", type=int, default=10)
    args = ap.parse_args()
    for seed in args.seeds:
        t0 = time.perf_counter()
        ex = make_experiment(seed)
        rng = np.random.default_rng(seed)
        agree_true = agree_search = 0
        print(f"seed {seed}, N = {args.states} states, TA-9, average log-likelihood per frame")
        print(
            f"{'verb':12s} {'set':6s} "
            + " ".join(f"{t:>7s}" for t in TYPES)
            + "  pick  (penalised C1 C2)  Table II  refs right"
        )
        for verb in VERBS:
            demos = [d for d in ex.ta9 if d.verb == verb]
            truth = [ex.truth[d.id].reference for d in demos]
            n_frames = sum(d.T - 2 for d in demos)
            raw_true, raw_search, pen_search = {}, {}, {}
            refs_found = {}
            for kind in ("C3", "C4"):
                seqs = [features(transform(kind, d, None)) for d in demos]
                raw_true[kind] = raw_search[kind] = pen_search[kind] = (
                    sum(score(fit(seqs, args.states), seqs)) / n_frames
                )
            for kind in ("C1", "C2"):
                if NATURAL_FRAME[verb] in ("C1", "C2"):
                    seqs = [features(transform(kind, d, r)) for d, r in zip(demos, truth)]
                    raw_true[kind] = sum(score(fit(seqs, args.states), seqs)) / n_frames
                total, refs, _, sizes = search(kind, demos, args.states, rng)
                refs_found[kind] = refs
                raw_search[kind] = total / n_frames
                penalty = sum(math.log(k) for k in sizes)
                reduced = None
                if all(r == "x0" for r in refs):
                    reduced = "C3"
                elif all(r == "center" for r in refs) and kind == "C1":
                    reduced = "C4"
                pen_search[kind] = -math.inf if reduced else (total - penalty) / n_frames
                if NATURAL_FRAME[verb] not in ("C1", "C2"):
                    raw_true[kind] = raw_search[kind]
            order = ("C3", "C4", "C1", "C2")  # fewer estimated parameters first on ties
            pick_true = max(order, key=lambda k: raw_true[k])
            pick_search = max(order, key=lambda k: pen_search[k])
            nat = NATURAL_FRAME[verb]
            agree_true += pick_true == nat
            agree_search += pick_search == nat
            right = (
                sum(r == t for r, t in zip(refs_found.get(nat, truth), truth))
                if nat in ("C1", "C2")
                else "-"
            )
            print(
                f"{verb:12s} {'true':6s} "
                + " ".join(f"{raw_true[t]:7.2f}" for t in TYPES)
                + f"  {pick_true}"
            )
            print(
                f"{'':12s} {'search':6s} "
                + " ".join(f"{raw_search[t]:7.2f}" for t in TYPES)
                + f"  {pick_search}   ({pen_search['C1']:6.2f} {pen_search['C2']:6.2f})   {nat}      {right}"
            )
        print(
            f"Table II recovered: true references {agree_true}/7, reference search {agree_search}/7 "
            f"({time.perf_counter() - t0:.1f} s)"
        )


if __name__ == "__main__":
    main()
