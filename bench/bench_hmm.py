"""Benchmark of the left-to-right Gaussian HMM (SPEC §3) against hmmlearn.

Both libraries run in the same process on identical data and identical
initial parameters, in the configuration where they compute the same thing:
full covariances, paths may end in any state, no covariance floor (hmmlearn:
``covars_prior=0``, ``init_params=""``, ``params="stmc"``, so the zeros of the
left-to-right transition matrix stay fixed), tolerance off. The printed
log-likelihoods of the fitted models must agree.

* Whole fit: 9 sequences of 90-110 frames of 6-D features (smooth 2-D
  trajectories with noise, ``[x, Δx, Δ²x]``), N ∈ {6, 10, 14, 18}, 20 EM
  iterations; rpdhmm's time includes its final likelihood pass and the
  Viterbi durations (eq. 9).
* Per EM iteration at 1e3, 1e4, 1e5 frames (100-frame sequences), N = 10:
  fit time divided by the number of iterations (rpdhmm: 20 at every length,
  so that the fixed cost of a fit, its final likelihood pass, the Viterbi
  durations and the checks, weighs the same at every length).
* Log space against the scaled recursion at 1e5 frames, N in {6, 10, 20}:
  posteriors and scores of a fitted model with every sequence in log space
  (what a fallback of the scaled recursion costs) and scaled, and hmmlearn's
  log-space ``score_samples`` and ``score``.
* The EM kernel's counted flops per frame and iteration
  (:func:`em_flops_per_frame`) against this core's measured flop bound
  (``roofline.py``).

hmmlearn runs both implementations ("scaling" and "log"); ratios are against
the faster one. BLAS/OpenMP threads are pinned to 1 (environment before numpy
is imported, and threadpoolctl). rpdhmm runs on 1 and on 2 threads (threads
over sequences). Times are wall-clock medians over repeats; the machine's load
average is printed with the results, since other processes share the cores.

Targets: >= 20x hmmlearn's faster implementation per EM iteration at 1e5
frames (N = 10) and on the whole 9 x 100 fit; <= 0.15 µs per frame per EM
iteration on one core at N = 10.

    python bench/bench_hmm.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import _setup  # noqa: F401  (one BLAS thread, the source checkout when not installed)
import numpy as np
from roofline import dense_peak_gflops, roofline_line

from rpdhmm import LeftToRightHMM, features

SEED = 20110925
TARGET_RATIO = 20.0
TARGET_US_PER_FRAME = 0.15


def em_flops_per_frame(n_states: int, dim: int) -> int:
    """Flops of one EM iteration per frame, full covariances, every state counted.

    Per frame and state i (exp counted as one flop):

    * emission log-density: z = W_i x - W_i mu_i with W_i = L_i^-1 lower
      triangular (the triangular solve with the Cholesky factor), row k has
      k + 1 multiply-adds and one subtraction: D(D + 1) + D; the squared norm
      |z|^2: 2D; log_norm_i - |z|^2 / 2: 2.
    * scaled forward on the left-to-right band: the predicted mass over
      stay, next and skip (3 multiplies, 2 adds), the offset subtraction and
      exp, the product with the emission, the scale sum, the normalisation: 10.
    * backward: B beta / c (2), beta over the band (3 multiplies, 2 adds),
      gamma = alpha beta (1), the three expected transition counts (3
      multiply-adds), the posterior sum check (1): 15.
    * M-step sums about the state's mean: the deviation d (D), gamma d (D),
      sum gamma d (D), sum gamma (1), and the symmetric scatter sum
      gamma d d^T, its lower triangle: D(D + 1) / 2 multiply-adds, D(D + 1).

    The per-state Cholesky factors and the M-step divisions are per iteration,
    not per frame, and are left out. The kernel skips the scatter sums of a
    state over frames where its posterior is negligible, so it does less than
    this count where states are far apart.
    """
    emission = dim * (dim + 1) + dim + 2 * dim + 2
    forward = 10
    backward = 15
    m_step = 3 * dim + 1 + dim * (dim + 1)
    return n_states * (emission + forward + backward + m_step)


def _data(rng: np.random.Generator, n_seq: int, length=(90, 111)):
    """Smooth 2-D trajectories (arcs with varied amplitude, timing and noise)
    turned into 6-D features."""
    xs, lengths = [], []
    for _ in range(n_seq):
        T = int(rng.integers(*length))
        s = np.linspace(0.0, 1.0, T + 2) ** rng.uniform(0.8, 1.25)
        end = np.array([120.0, 10.0]) + rng.normal(0.0, 8.0, 2)
        height = 60.0 + rng.normal(0.0, 6.0)
        traj = np.outer(s, end)
        traj[:, 1] += height * np.sin(np.pi * s)
        traj += rng.normal(0.0, 0.7, traj.shape)
        xs.append(features(traj))
        lengths.append(T)
    return np.concatenate(xs), np.array(lengths)


def _initial(X, lengths, n_states):
    """Uniform segmentation (rpdhmm's initialisation), no floor: the shared start."""
    return LeftToRightHMM(n_states, end_in_last_state=False, n_iter=0, covar_floor=0.0).fit(
        X, lengths)


def _ours(init, n_iter, n_threads):
    return LeftToRightHMM(init.n_states, end_in_last_state=False, n_iter=n_iter, tol=-np.inf,
                          covar_floor=0.0, n_threads=n_threads)


def _hmmlearn(init, n_iter, implementation):
    from hmmlearn import hmm

    h = hmm.GaussianHMM(init.n_states, "full", n_iter=n_iter, tol=-np.inf, init_params="",
                        params="stmc", covars_prior=0.0, covars_weight=1.0, min_covar=0.0,
                        implementation=implementation)
    h.startprob_ = init.startprob_.copy()
    h.transmat_ = init.transmat_.copy()
    h.means_ = init.means_.copy()
    h.covars_ = init.covars_.copy()
    return h


def _fit_ours(init, n_iter, n_threads, X, lengths):
    return _ours(init, n_iter, n_threads).fit(X, lengths, init=init)


def _fit_ref(init, n_iter, implementation, X, lengths):
    return _hmmlearn(init, n_iter, implementation).fit(X, lengths)


def _median_time(repeats, fn, *args):
    """Median wall-clock time of fn(*args) and its last result."""
    return _median_times(repeats, fn, *args)[0::2]


def _median_times(repeats, fn, *args):
    """Median wall-clock and process CPU times of fn(*args), and its last result."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn(*args)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu)), out


def _blas_limits():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    return threadpool_limits(1)


def run(quick: bool = False) -> str:
    """Run the benchmark; return a markdown section."""
    try:
        import hmmlearn
    except ImportError:
        return "## Left-to-right HMM\n\nhmmlearn is not installed; nothing to compare.\n"
    limits = _blas_limits()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return _run(quick, hmmlearn.__version__)
    finally:
        if limits is not None:
            limits.restore_original_limits()


def _run(quick: bool, hmmlearn_version: str) -> str:
    rng = np.random.default_rng(SEED)
    repeats = 3 if quick else 7
    lines = []
    out = lines.append

    # --- whole fit, 9 x ~100 frames -------------------------------------------------
    X, lengths = _data(rng, 9)
    n_iter = 20
    out(f"### Whole fit: 9 sequences, {len(X)} frames, D = 6, full, {n_iter} EM iterations\n")
    out("| N | hmmlearn scaling | hmmlearn log | rpdhmm 1 thread | rpdhmm 2 threads "
        "| ratio (1 thread) | log-likelihood rpdhmm | hmmlearn | rel. diff |")
    out("|---|---|---|---|---|---|---|---|---|")
    fit_ratios = {}
    for n in (6, 10, 14, 18):
        init = _initial(X, lengths, n)
        r_ref, r_ours = max(1, repeats // 2), repeats * 3
        t_sc, h_sc = _median_time(r_ref, _fit_ref, init, n_iter, "scaling", X, lengths)
        t_lg, _ = _median_time(r_ref, _fit_ref, init, n_iter, "log", X, lengths)
        t1, m1 = _median_time(r_ours, _fit_ours, init, n_iter, 1, X, lengths)
        t2, _ = _median_time(r_ours, _fit_ours, init, n_iter, 2, X, lengths)
        ll_ours, ll_ref = m1.score(X, lengths), h_sc.score(X, lengths)
        ratio = min(t_sc, t_lg) / t1
        fit_ratios[n] = ratio
        out(f"| {n} | {t_sc * 1e3:.1f} ms | {t_lg * 1e3:.1f} ms | {t1 * 1e3:.2f} ms "
            f"| {t2 * 1e3:.2f} ms | {ratio:.0f}x | {ll_ours:.6f} | {ll_ref:.6f} "
            f"| {abs(ll_ours - ll_ref) / abs(ll_ref):.1e} |")

    # --- per EM iteration ---------------------------------------------------------
    n = 10
    out(f"\n### Per EM iteration, N = {n}, full, 100-frame sequences\n")
    out("| frames | hmmlearn scaling | hmmlearn log | rpdhmm 1 thread | rpdhmm 2 threads "
        "| ratio (1 thread) | µs/frame/iter rpdhmm 1 thread, wall (CPU) "
        "| rel. diff of log-likelihood |")
    out("|---|---|---|---|---|---|---|---|")
    iter_ratio, us_per_frame = None, None
    for total in (1_000, 10_000, 100_000):
        Xs, ls = _data(rng, total // 100, length=(100, 101))
        init = _initial(Xs, ls, n)
        k_ref = 2 if total >= 100_000 else (3 if quick else 5)
        k_ours = 20
        reps = 1 if total >= 100_000 else max(1, repeats // 2)
        t_sc, h_sc = _median_time(reps, _fit_ref, init, k_ref, "scaling", Xs, ls)
        t_lg, _ = _median_time(reps, _fit_ref, init, k_ref, "log", Xs, ls)
        t1, c1, _ = _median_times(repeats, _fit_ours, init, k_ours, 1, Xs, ls)
        t2, _ = _median_time(repeats, _fit_ours, init, k_ours, 2, Xs, ls)
        same = _fit_ours(init, k_ref, 1, Xs, ls)
        ll_ours, ll_ref = same.score(Xs, ls), h_sc.score(Xs, ls)
        per_sc, per_lg = t_sc / k_ref, t_lg / k_ref
        per1, per2 = t1 / k_ours, t2 / k_ours
        ratio = min(per_sc, per_lg) / per1
        us, us_cpu = per1 / len(Xs) * 1e6, c1 / k_ours / len(Xs) * 1e6
        if total == 100_000:
            iter_ratio, us_per_frame = ratio, us_cpu
        out(f"| {len(Xs)} | {per_sc * 1e3:.2f} ms | {per_lg * 1e3:.2f} ms | {per1 * 1e3:.3f} ms "
            f"| {per2 * 1e3:.3f} ms | {ratio:.0f}x | {us:.3f} ({us_cpu:.3f} CPU) "
            f"| {abs(ll_ours - ll_ref) / abs(ll_ref):.1e} |")

    # --- log space against the scaled recursion ------------------------------------
    from rpdhmm import _core

    out("\n### Log space against the scaled recursion, 1e5 frames (100-frame sequences), "
        "one thread\n")
    out("Forward-backward posteriors and forward scores of a model fitted by 10 EM iterations, "
        "`ForwardAlgorithm.scaled` (the default; a sequence whose scaled result cannot stand "
        "is redone in log space) and `ForwardAlgorithm.log` (every sequence in log space: "
        "what a fallback costs), and hmmlearn's log-space `score_samples` (posteriors) and "
        "`score`. ns per frame.\n")
    out("| N | posteriors, scaled | posteriors, log | log / scaled | hmmlearn log "
        "| scores, scaled | scores, log | log / scaled | hmmlearn log | max rel. diff of "
        "log-likelihoods, log vs scaled |")
    out("|---|---|---|---|---|---|---|---|---|---|")
    Xs, ls = _data(rng, 1000, length=(100, 101))
    for n_log in (6, 10, 20):
        fitted = _fit_ours(_initial(Xs, ls, n_log), 10, 1, Xs, ls)
        args = fitted._model_args("bench")
        algs = (_core.ForwardAlgorithm.scaled, _core.ForwardAlgorithm.log)
        post = [_median_time(repeats, _core.hmm_posteriors, *args, Xs, ls, 1, a) for a in algs]
        score = [_median_time(repeats, _core.hmm_log_likelihoods, *args, Xs, ls, 1, a)
                 for a in algs]
        ref = _hmmlearn(fitted, 0, "log")  # the fitted model's parameters
        t_rp, _ = _median_time(max(1, repeats // 2), ref.score_samples, Xs, ls)
        t_rs, _ = _median_time(max(1, repeats // 2), ref.score, Xs, ls)
        a, b = np.asarray(score[0][1]), np.asarray(score[1][1])
        rel = float(np.max(np.abs(a - b) / np.abs(b)))
        ns = lambda t: t / len(Xs) * 1e9  # noqa: E731
        out(f"| {n_log} | {ns(post[0][0]):.0f} | {ns(post[1][0]):.0f} | "
            f"{post[1][0] / post[0][0]:.1f}x | {ns(t_rp):.0f} | {ns(score[0][0]):.0f} | "
            f"{ns(score[1][0]):.0f} | {score[1][0] / score[0][0]:.1f}x | {ns(t_rs):.0f} "
            f"| {rel:.1e} |")

    peak = dense_peak_gflops()
    roof = roofline_line(f"EM kernel (N = {n}, D = 6, full, 1e5 frames, one thread, CPU time)",
                         em_flops_per_frame(n, 6), us_per_frame * 1e-6, "frame per iteration",
                         peak)
    load = ""
    if hasattr(os, "getloadavg"):
        load = ", load average " + " ".join(f"{v:.1f}" for v in os.getloadavg())
    ok = lambda c: "met" if c else "NOT met"  # noqa: E731
    head = [
        "## Left-to-right HMM (EM) vs hmmlearn\n",
        f"hmmlearn {hmmlearn_version}, numpy {np.__version__}, Python "
        f"{platform.python_version()}, {os.cpu_count()} cores{load}. BLAS threads pinned to 1 "
        "(threadpoolctl). Same data, same initial parameters, floor off, paths ending anywhere, "
        f"tolerance off; medians of repeats. {'Quick run. ' if quick else ''}"
        "rpdhmm's fit time includes a final likelihood pass and the Viterbi durations; "
        "per-iteration times are fit time / iterations. The per-frame figure uses process CPU "
        "time (one thread), which waiting for a busy core does not inflate; wall times are in "
        "the table.\n",
        f"- Per EM iteration at 1e5 frames, N = 10: {iter_ratio:.0f}x the faster hmmlearn "
        f"(target >= {TARGET_RATIO:.0f}x: {ok(iter_ratio >= TARGET_RATIO)}); "
        f"{us_per_frame:.3f} µs per frame per iteration on one thread, process CPU time "
        f"(target <= {TARGET_US_PER_FRAME}: {ok(us_per_frame <= TARGET_US_PER_FRAME)}).",
        roof,
        "- Whole 9 x 100 fit: "
        + ", ".join(f"N = {k}: {v:.0f}x" for k, v in fit_ratios.items())
        + f" (target >= {TARGET_RATIO:.0f}x: {ok(min(fit_ratios.values()) >= TARGET_RATIO)}).\n",
    ]
    return "\n".join(head + lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description="Left-to-right HMM benchmark against hmmlearn")
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args()
    print(run(args.quick))


if __name__ == "__main__":
    main()
