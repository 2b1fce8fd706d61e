"""Save the HMM kernels' results on a fixed set of problems, or compare two saves bit for bit.

    python tools/hmm_fingerprint.py save before.npz     # with the build before a change
    python tools/hmm_fingerprint.py save after.npz      # with the build after it
    python tools/hmm_fingerprint.py compare after.npz before.npz

An optimisation of the HMM kernels that should not change a result is checked
with it: posteriors, log-likelihoods and scores in both algorithms
(`ForwardAlgorithm.scaled` and `.log`) for N = 1, 3, 6, 10, 16 and 20 states
(every packet count of the packet recursions) with skips and
end state on and off, five-iteration fits (also of data with outlier frames,
whose E-steps take log space), and long demonstrations (3,000
frames) whose E-steps take log space: fitted parameters, log-likelihood
traces, posteriors and which recursion each sequence took (where the build
reports it). `compare` prints how many arrays differ (exit status 1 if any
do) and, for each, the largest difference relative to the array's largest
magnitude; arrays in one file only (a build without a field) are listed and
not compared.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def _short_problems(out: dict) -> None:
    from rpdhmm import LeftToRightHMM, _core

    rng = np.random.default_rng(3)
    n_seq = 6
    lengths = rng.integers(60, 90, size=n_seq)
    D = 3
    for n in (1, 3, 6, 10, 16, 20):
        # Sequences that walk through n means, 3 apart, with unit noise.
        means = 3.0 * np.arange(n)[:, None] * np.ones((1, D))
        xs = [means[np.minimum(n - 1, np.arange(T) * n // T)] + rng.normal(size=(T, D))
              for T in lengths]
        X = np.concatenate(xs)
        for skip in (False, True):
            for end in (False, True):
                model = LeftToRightHMM(n, allow_skip=skip, end_in_last_state=end,
                                       n_iter=5).fit(X, lengths)
                key = f"n{n}-skip{int(skip)}-end{int(end)}"
                # Outlier frames under the fitted model: E-steps in log space,
                # with the M-step's sums.
                Y = X.copy()
                Y[5::37] += 60.0
                outliers = LeftToRightHMM(n, allow_skip=skip, end_in_last_state=end,
                                          n_iter=2).fit(Y, lengths, init=model)
                out[f"{key}-outliers-means"] = np.asarray(outliers.means_)
                out[f"{key}-outliers-transmat"] = np.asarray(outliers.transmat_)
                out[f"{key}-outliers-em-ll"] = np.asarray(outliers.em_result_.log_likelihoods)
                if hasattr(outliers.em_result_, "log_space_esteps"):
                    out[f"{key}-outliers-em-log-space"] = np.array(
                        outliers.em_result_.log_space_esteps)
                out[f"{key}-means"] = np.asarray(model.means_)
                out[f"{key}-covars"] = np.asarray(model.covars_)
                out[f"{key}-transmat"] = np.asarray(model.transmat_)
                (params,) = model._model_args("fingerprint")
                for name, alg in (("scaled", _core.ForwardAlgorithm.scaled),
                                  ("log", _core.ForwardAlgorithm.log)):
                    r = _core.hmm_posteriors(params, X * 1.5, lengths, 1, alg)
                    out[f"{key}-{name}-posteriors"] = np.asarray(r.posteriors)
                    out[f"{key}-{name}-ll"] = np.asarray(r.log_likelihoods)
                    if hasattr(r, "recursions"):  # builds before it have no such field
                        out[f"{key}-{name}-recursions"] = np.asarray(r.recursions)
                    out[f"{key}-{name}-scores"] = np.asarray(
                        _core.hmm_log_likelihoods(params, X * 1.5, lengths, 1, alg))


def _long_problems(out: dict) -> None:
    from rpdhmm import LeftToRightHMM, _core, features
    from rpdhmm.experiments.demonstrator import Demonstrator

    person, rng = Demonstrator(0), np.random.default_rng(0)
    xs = []
    for i in range(4):
        x = person.sample("place-on", 3, id=f"p{i}").demonstration.trajectory
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
        u = np.linspace(0.0, s[-1], 3000)
        y = np.column_stack([np.interp(u, s, x[:, j]) for j in range(2)])
        y[1:] += rng.normal(scale=0.3, size=(2999, 2))
        xs.append(features(y))
    X, lengths = np.concatenate(xs), np.array([len(f) for f in xs])
    for skip in (False, True):
        kw = dict(end_in_last_state=False, tol=-np.inf, covar_floor=0.0, allow_skip=skip)
        init = LeftToRightHMM(10, n_iter=0, **kw).fit(X, lengths)
        model = LeftToRightHMM(10, n_iter=9, **kw).fit(X, lengths, init=init)
        key = f"long-skip{int(skip)}"
        out[f"{key}-means"] = np.asarray(model.means_)
        out[f"{key}-covars"] = np.asarray(model.covars_)
        out[f"{key}-transmat"] = np.asarray(model.transmat_)
        out[f"{key}-em-ll"] = np.asarray(model.em_result_.log_likelihoods)
        if hasattr(model.em_result_, "log_space_esteps"):
            out[f"{key}-em-log-space"] = np.array(model.em_result_.log_space_esteps)
        (params,) = model._model_args("fingerprint")
        r = _core.hmm_posteriors(params, X, lengths, 1, _core.ForwardAlgorithm.scaled)
        out[f"{key}-posteriors"] = np.asarray(r.posteriors)
        if hasattr(r, "recursions"):
            out[f"{key}-recursions"] = np.asarray(r.recursions)
        out[f"{key}-scores"] = np.asarray(
            _core.hmm_log_likelihoods(params, X, lengths, 1, _core.ForwardAlgorithm.scaled))


def save(path: str) -> int:
    out: dict = {}
    _short_problems(out)
    _long_problems(out)
    np.savez(path, **out)
    print(f"wrote {len(out)} arrays to {path}")
    return 0


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    keys = sorted(set(a.files) | set(b.files))
    missing = [k for k in keys if k not in a.files or k not in b.files]
    differ = [k for k in keys if k not in missing and not np.array_equal(a[k], b[k])]
    print(f"{len(keys) - len(missing)} arrays compared, {len(differ)} differ, "
          f"{len(missing)} in one file only")
    for k in differ:
        x, y = a[k].astype(np.float64), b[k].astype(np.float64)
        if x.shape != y.shape:
            print(f"  {k}: shape {x.shape} vs {y.shape}")
            continue
        scale = max(float(np.max(np.abs(y[np.isfinite(y)]), initial=0.0)), 1e-300)
        with np.errstate(invalid="ignore"):
            d = float(np.nanmax(np.abs(x - y)))
        print(f"  {k}: largest difference {d:.3e} ({d / scale:.1e} of the largest magnitude)")
    for k in missing[:5]:
        print(f"  {k}: only in {a_path if k in a.files else b_path}")
    if len(missing) > 5:
        print(f"  ... and {len(missing) - 5} more in one file only")
    return 1 if differ else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    s = sub.add_parser("save", help="compute the results and write them to an .npz file")
    s.add_argument("path")
    c = sub.add_parser("compare", help="compare two saved files bit for bit")
    c.add_argument("a")
    c.add_argument("b")
    args = ap.parse_args(argv)
    return save(args.path) if args.command == "save" else compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
