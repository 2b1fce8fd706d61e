"""Learning one verb: rpdhmm against the same pipeline built from hmmlearn + numpy.

The full selection of the learner (every type, references by coordinate
ascent with leave-one-out polishing, state count by leave-one-out over
{6, 10, 14, 18}, refit) on TA-9 of the demonstrator, per verb and for all
seven verbs:

- rpdhmm in one process (``executor="serial"``) and with the default
  executor (a process pool, one worker per core);
- the same pipeline, the same decisions, with hmmlearn's GaussianHMM
  (``implementation="scaling"``, its faster one; left-to-right, initialised
  by uniform segmentation as rpdhmm does) for every fit and score, and numpy
  for the frame transforms: what a user would otherwise write. It runs in
  one process with BLAS pinned to one thread.

Run: ``python bench/bench_learner.py [--quick]`` or through ``bench/run.py``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

NAME = "learner"


def _hmmlearn_backend():
    """The learner's HMM fits, scores and frame transforms by hmmlearn and
    numpy (an :class:`rpdhmm.learner.HmmBackend`); every decision of the
    pipeline stays the learner's."""
    from hmmlearn.hmm import GaussianHMM

    from rpdhmm.learner import HmmBackend

    def init_params(X, lengths, n):
        D = X.shape[1]
        means = np.zeros((n, D))
        covars = np.zeros((n, D, D))
        seg = np.concatenate([np.floor(np.arange(T) * n / T).astype(int) for T in lengths])
        var = X.var(axis=0)
        for i in range(n):
            xs = X[seg == i]
            means[i] = xs.mean(axis=0)
            covars[i] = np.cov(xs.T, bias=True) + np.diag(1e-3 * var)
        d = np.bincount(seg, minlength=n) / len(lengths)
        trans = np.zeros((n, n))
        for i in range(n - 1):
            trans[i, i] = d[i] / (d[i] + 1)
            trans[i, i + 1] = 1 - trans[i, i]
        trans[-1, -1] = 1.0
        return means, covars, trans

    class Fitted:
        def __init__(self, m):
            self.m = m

        @property
        def means_(self):  # the end-point term weighs by the state count
            return self.m.means_

        def score_sequences(self, X, lengths):
            out, start = [], 0
            for T in lengths:
                try:
                    out.append(self.m.score(X[start:start + T]))
                except ValueError:  # hmmlearn's scaled pass underflowed: its log pass
                    self.m.implementation = "log"
                    out.append(self.m.score(X[start:start + T]))
                    self.m.implementation = "scaling"
                start += T
            return np.array(out)

        def predict_proba(self, X, lengths):  # for the refit's start-frame statistics
            return self.m.predict_proba(X, lengths)

    def fit(sequences, n_states, cfg, init=None, search=False, durations=None, n_iter=None):
        X = np.concatenate(sequences)
        lengths = [len(s) for s in sequences]
        if n_iter is None:
            n_iter = cfg.search_n_iter if search else cfg.n_iter
        m = GaussianHMM(n_states, "full", n_iter=n_iter,
                        tol=(cfg.search_tol if search else cfg.tol) * len(X),
                        init_params="", params="stmc", implementation="scaling",
                        min_covar=1e-6)
        if init is not None:
            m.startprob_, m.transmat_ = init.m.startprob_, init.m.transmat_
            m.means_, m.covars_ = init.m.means_, init.m.covars_
        else:
            means, covars, trans = init_params(X, lengths, n_states)
            start = np.zeros(n_states)
            start[0] = 1.0
            m.startprob_, m.transmat_, m.means_, m.covars_ = start, trans, means, covars
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                m.fit(X, lengths)
            except ValueError:  # scaled pass underflowed: what a user would retry with
                m.implementation = "log"
                m.fit(X, lengths)
                m.implementation = "scaling"
        return Fitted(m)

    def scores(model, sequences):
        return model.score_sequences(np.concatenate(sequences), [len(s) for s in sequences])

    def candidate_features(features, kind, x_first, candidates, center=None, windows=None):
        from types import SimpleNamespace

        m = len(x_first)
        out, valid = [], []
        for c in np.atleast_2d(candidates):
            if kind == "C1":
                o, R = c, np.eye(m)
                if x_first[0] - c[0] < 0:
                    R[0, 0] = -1.0
            elif kind == "C2":
                o = c
                e1 = x_first - c
                nrm = np.linalg.norm(e1)
                if nrm < 1e-9:
                    out.append(np.zeros_like(features))
                    valid.append(False)
                    continue
                e1 = e1 / nrm
                R = np.column_stack([e1, [-e1[1], e1[0]]])
            elif kind == "C3":
                o, R = x_first, np.eye(m)
            else:
                o, R = center, np.eye(m)
            f = features.copy()
            f[:, :m] -= o
            out.append(np.hstack([f[:, k * m:(k + 1) * m] @ R for k in range(3)]))
            valid.append(True)
        return SimpleNamespace(features=np.array(out), valid=np.array(valid))

    import logging

    logging.getLogger("hmmlearn").setLevel(logging.ERROR)

    def comparison_fit(sequences, n_states, cfg, floor, init=None):
        # hmmlearn has one scalar floor (min_covar): the type-scoring fit uses it too.
        return fit(sequences, n_states, cfg, init=init, durations=False)

    return HmmBackend(fit=fit, comparison_fit=comparison_fit, scores=scores,
                      candidate_features=candidate_features)


def _time(fn, repeat):
    best = np.inf
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def run(quick: bool = False) -> str:
    from threadpoolctl import threadpool_limits

    from rpdhmm.experiments.demonstrator import make_experiment
    from rpdhmm.learner import LearnerConfig, learn

    # hmmlearn has no way to remove one sequence's statistics from a model:
    # the peer refits every leave-one-out fold, as rpdhmm does with
    # polish_loo="exact" (timed too, for a like-for-like ratio).
    exact = LearnerConfig(polish_loo="exact")
    # the peer's frames are the paper's four (its candidate_features above); TA-9's
    # two-object scenes rule out rpdhmm's pair types at once
    peer = LearnerConfig(polish_loo="exact", backend=_hmmlearn_backend(),
                         types=("C1", "C2", "C3", "C4"))

    exp = make_experiment(0)
    ta9 = exp.training(9)
    by_verb = exp.by_verb(ta9)
    verbs = list(by_verb)[:2] if quick else list(by_verb)
    # The peer takes about a minute per verb: it runs on the first three.
    peer_verbs = set(verbs[:3])
    repeat = 1 if quick else 5
    rows = []
    tot = {"serial": 0.0, "exact": 0.0, "peer": 0.0, "serial_peer_verbs": 0.0,
           "exact_peer_verbs": 0.0}
    agree = True
    with threadpool_limits(1):
        for verb in verbs:
            demos = by_verb[verb]
            t_ours, (_, r_ours) = _time(lambda d=demos: learn(d, executor="serial"), repeat)
            t_exact, (_, r_exact) = _time(
                lambda d=demos: learn(d, exact, executor="serial"), repeat)
            tot["serial"] += t_ours
            tot["exact"] += t_exact
            same_exact = (r_ours[verb].chosen_type == r_exact[verb].chosen_type
                          and r_ours[verb].references == r_exact[verb].references)
            agree &= same_exact
            if verb not in peer_verbs:
                rows.append((verb, t_ours, t_exact, None, r_ours[verb].chosen_type, None,
                             same_exact))
                continue
            t_peer, (_, r_peer) = _time(lambda d=demos: learn(d, peer, executor="serial"), 1)
            same = same_exact and (r_ours[verb].chosen_type == r_peer[verb].chosen_type
                                   and r_ours[verb].references == r_peer[verb].references)
            agree &= same
            tot["serial_peer_verbs"] += t_ours
            tot["exact_peer_verbs"] += t_exact
            tot["peer"] += t_peer
            rows.append((verb, t_ours, t_exact, t_peer, r_ours[verb].chosen_type,
                         r_peer[verb].chosen_type, same))
        demos = [d for d in ta9 if d.verb in verbs]
        pool_runs = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            learn(demos)
            pool_runs.append(time.perf_counter() - t0)
        t_pool, pool_worst = min(pool_runs), max(pool_runs)
    lines = [
        "### Learning one verb from TA-9 (types, references, state count by leave-one-out, "
        "refit)",
        "",
        "Peer: the same pipeline with hmmlearn 'scaling' GaussianHMM fits and numpy frames, "
        "one process, BLAS pinned to 1 thread; it refits every leave-one-out fold "
        "(`polish_loo=\"exact\"`). rpdhmm 'serial' is one process with the default "
        "configuration (the reference polish removes the held-out statistics from a model of "
        "all), 'exact' the same with `polish_loo=\"exact\"`; 'pool' is the default executor "
        "(one process per core) learning all verbs at once.",
        "",
        "| verb | rpdhmm serial (s) | rpdhmm exact (s) | hmmlearn pipeline (s) | ratio | "
        "ratio to exact | type (rpdhmm / peer) |",
        "|---|---|---|---|---|---|---|",
    ]
    for verb, a, e, b, ka, kb, same in rows:
        if b is None:
            lines.append(f"| {verb} | {a:.3f} | {e:.3f} | not run | | | {ka} / - "
                         f"{'' if same else '(exact decides otherwise)'}|")
            continue
        lines.append(f"| {verb} | {a:.3f} | {e:.3f} | {b:.2f} | {b / a:.0f}x | {b / e:.0f}x | "
                     f"{ka} / {kb}{'' if same else ' (decisions differ)'} |")
    n = len(verbs)
    ours_p, exact_p = tot["serial_peer_verbs"], tot["exact_peer_verbs"]
    lines += [
        f"| {len(peer_verbs)} verbs run by both (sum) | {ours_p:.2f} | {exact_p:.2f} | "
        f"{tot['peer']:.1f} | {tot['peer'] / ours_p:.0f}x | {tot['peer'] / exact_p:.0f}x | |",
        f"| all {n} verbs, rpdhmm (sum) | {tot['serial']:.2f} | {tot['exact']:.2f} | | | | |",
        "",
        f"- rpdhmm per verb, one process: {tot['serial'] / n:.3f} s; with the default executor "
        f"(all {n} verbs in one call, {os.cpu_count()} cores): {t_pool:.2f} s, "
        f"{t_pool / n:.3f} s per verb. Target: <= 0.1 s per verb; paper: 9.8 s per verb "
        "(quad-core 2.66 GHz).",
        f"- All three made the same decisions (types, references): "
        f"{'yes' if agree else 'not everywhere: hmmlearn floors covariances only at '}"
        f"{'' if agree else 'initialisation and lets paths end in any state'}.",
        f"- Best of {repeat} runs for rpdhmm, 1 run for the peer; the slowest of the "
        f"{repeat} default-executor runs took {pool_worst:.2f} s. Load average at the end: "
        + " ".join(f"{x:.2f}" for x in os.getloadavg()) + ".",
    ]
    text = "\n".join(lines)
    print(text)
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two verbs, one repetition")
    args = ap.parse_args(argv)
    run(args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
