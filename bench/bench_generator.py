"""Trajectory generation (eq. 24): rpdhmm against scipy and nnmnkwii.

The problem is the one the model layer poses: N = 18 HMM states with full
(rotated) 3m x 3m precisions, equal durations, the paper's windows, T positions.
m = 2 is the image plane, m = 3 a 3-D position, m = 6 a 3-D pose (position
and orientation tangent vector, docs/orientation.md), solved by the same
banded system with 6 x 6 blocks.
Each row times one call, building included:

- rpdhmm full, state-indexed: ``mlpg_states`` on the 18 state Gaussians and
  the (F,) state index (the generator's real input; the target).
- rpdhmm full / diagonal, per frame: ``mlpg`` on per-frame arrays (expanded
  from the states beforehand, not timed).
- scipy: the same full-covariance system built with NumPy from the same
  state-indexed input (per-state window products gathered per frame and
  written into LAPACK band storage) and solved by
  ``scipy.linalg.solveh_banded``.
- nnmnkwii ``paramgen.mlpg`` (its vendored bandmat): diagonal covariances only,
  one static dimension at a time; given per-frame means and variances. It
  defines features at all T frames (windows cut at the edges), so it solves a
  problem of the same size and structure, not the same numbers.

The solves reuse their band storage from call to call on a thread (the row
"first call on a new thread" below times one without it).
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np
import scipy.linalg

import rpdhmm

#: A reference file of another build's outputs (write one with
#: ``python bench/bench_generator.py --write-reference FILE`` under that build):
#: the section then states how far this build's outputs are from it.
REFERENCE_ENV = "RPDHMM_GENERATOR_REFERENCE"

WINDOWS = ((1.0,), (-0.5, 0.0, 0.5), (0.25, -0.5, 0.25))
N_STATES = 18

try:
    from nnmnkwii import paramgen as _nnmnkwii_paramgen

    NNMNKWII_ERROR = None
except Exception as err:  # not installed or failed to build
    _nnmnkwii_paramgen = None
    NNMNKWII_ERROR = f"{type(err).__name__}: {err}"


def _problem(m: int, T: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    km = 3 * m
    a = rng.normal(size=(N_STATES, km, km))
    prec = a @ np.swapaxes(a, 1, 2) / km + 0.3 * np.eye(km)
    means = rng.normal(size=(N_STATES, km))
    F = T - 2
    q = np.minimum(np.arange(F) * N_STATES // F, N_STATES - 1).astype(np.int64)
    return means, prec, q


def scipy_mlpg_states(means, prec, q, m):
    """Eq. 24 with NumPy assembly and scipy.linalg.solveh_banded (lower band)."""
    K, Lp = 3, 1
    F = q.size
    T = F + 2 * Lp
    span = 2 * Lp + 1
    coef = np.zeros((span, K))  # coef[a, k] = w^(k)(a - L')
    for k, w in enumerate(WINDOWS):
        L = (len(w) - 1) // 2
        for tau in range(-L, L + 1):
            coef[tau + Lp, k] = w[tau + L]
    P = prec.reshape(-1, K, m, K, m)
    # Per state: G[a, c] = sum_{k,l} c_a[k] c_c[l] P^{kl}, h[a] = sum_k c_a[k] (P mu)^k.
    G = np.einsum("ak,cl,skilj->sacij", coef, coef, P)
    pmu = np.einsum("sij,sj->si", prec, means).reshape(-1, K, m)
    H = np.einsum("ak,ski->sai", coef, pmu)
    n = T * m
    bw = span * m - 1  # scalar lower bandwidth
    ab = np.zeros((bw + 1, n))
    b = np.zeros(n)
    Gq = G[q]  # (F, span, span, m, m)
    Hq = H[q]  # (F, span, m)
    frames = np.arange(F)
    for a in range(span):
        for i in range(m):
            b[(frames + a) * m + i] += Hq[:, a, i]
        for c in range(a + 1):
            for i in range(m):
                for j in range(m):
                    row = (frames + a) * m + i
                    col = (frames + c) * m + j
                    if a == c and j > i:
                        continue
                    ab[row - col, col] += Gq[:, a, c, i, j]
    return scipy.linalg.solveh_banded(ab, b, lower=True).reshape(T, m)


def mlpg_states_flops_per_frame_m2() -> int:
    """Floating-point operations per frame of ``mlpg_states``, m = 2, the paper's windows.

    Counted on the kernel's steady-state row (banded_kernels.hpp, m = 2, block
    bandwidth 2), each +, -, *, / one flop; additions to zero not counted. The
    per-state window products are formed once per state (18 states), not per
    frame, and left out.

    - building row t: block (t, t) sums 3 frames' 2 x 2 blocks (2 additions of 4
      entries), block (t, t - 1) sums 2 (1 addition), block (t, t - 2) is one
      frame's; the right-hand side sums 3 vectors of 2 (2 additions): 8 + 4 + 4 = 16
    - Cholesky (LDL^T) row: U_t,t-1 -= U_t,t-2 L_t-1,t-2^T, 4 entries of 2 mul,
      1 add, 1 sub: 16; L_t,t-2 = U_t,t-2 D_t-2^-1 and L_t,t-1 = U_t,t-1 D_t-1^-1,
      4 entries of 2 mul and 1 add each: 2 x 12; D_t -= U L^T for both blocks on
      the 3 entries of the symmetric D_t, 4 each: 2 x 12; D_t^-1: determinant 3,
      reciprocal 1, 3 scalings; pivot tolerances 3: 16 + 24 + 24 + 10 = 74
    - forward solve z_t = r_t - L_t,t-1 z_t-1 - L_t,t-2 z_t-2: 2 blocks x 2 entries
      x (2 mul, 1 add, 1 sub): 16
    - back substitution x_t = D_t^-1 z_t - L_t+1,t^T x_t+1 - L_t+2,t^T x_t+2:
      2 x 3 + 2 x 2 x 4: 22
    """
    build = 2 * 4 + 1 * 4 + 2 * 2
    factor = 4 * 4 + 2 * 4 * 3 + 2 * 3 * 4 + (3 + 1 + 3) + 3
    forward = 2 * 2 * 4
    backward = 2 * 3 + 2 * 2 * 4
    return build + factor + forward + backward


def _reference_outputs(m: int, T: int, means, prec, q, fm, fp) -> dict[str, np.ndarray]:
    """This build's outputs for one problem, keyed as in a reference file."""
    out = {f"states_m{m}_T{T}": rpdhmm.mlpg_states(means, prec, q)}
    if fm is not None:
        out[f"frames_m{m}_T{T}"] = rpdhmm.mlpg(fm, fp)
    return out


def write_reference(path: Path, quick: bool) -> int:
    """Write this build's outputs on the bench's problems to ``path`` (.npz)."""
    arrays = {}
    for m in (2, 3, 6):
        for T in _sizes(quick):
            means, prec, q = _problem(m, T)
            fm, fp = (means[q], prec[q]) if _per_frame_fits(m, T) else (None, None)
            arrays.update(_reference_outputs(m, T, means, prec, q, fm, fp))
            del fm, fp
    np.savez(path, build=repr(rpdhmm.build_info()), **arrays)
    return len(arrays)


def _sizes(quick: bool) -> list[int]:
    return [100, 10_000, 100_000] if quick else [100, 1_000, 10_000, 100_000, 1_000_000]


def _per_frame_fits(m: int, T: int) -> bool:
    """Whether the per-frame arrays (T (3m)^2 doubles) are built: up to 1 GB."""
    return T * (3 * m) ** 2 * 8 <= 1e9


def _reference_line(outputs: dict[str, np.ndarray]) -> str:
    path = os.environ.get(REFERENCE_ENV)
    if not path:
        return (f"No reference build's outputs given (set {REFERENCE_ENV} to a file written "
                "by `python bench/bench_generator.py --write-reference FILE`).")
    ref = np.load(path)
    keys = [k for k in outputs if k in ref.files]
    if not keys:
        return f"The reference file {Path(path).name} holds none of these outputs."
    same = sum(np.array_equal(outputs[k], ref[k]) for k in keys)
    worst = max(float(np.max(np.abs(outputs[k] - ref[k])) / np.max(np.abs(ref[k])))
                for k in keys)
    verdict = "bit-identical" if same == len(keys) else (
        "within 1e-12 relative" if worst <= 1e-12 else "NOT within 1e-12 relative")
    return (f"Against the reference build's outputs ({Path(path).name}, "
            f"{ref['build'].item()}): {same} of {len(keys)} outputs (state-indexed and per "
            f"frame, every size above) bit-identical, max relative difference {worst:.1e} "
            f"({verdict}).")


def _first_call_ns(m: int, T: int) -> float:
    """ns per frame of one mlpg_states call on a new thread (fresh band storage)."""
    means, prec, q = _problem(m, T)
    result = []

    def call():
        t0 = time.thread_time()
        rpdhmm.mlpg_states(means, prec, q)
        result.append(time.thread_time() - t0)

    th = threading.Thread(target=call)
    th.start()
    th.join()
    return result[0] / T * 1e9


def _nnmnkwii_windows():
    return [(0, 0, np.array(WINDOWS[0])), (1, 1, np.array(WINDOWS[1])),
            (1, 1, np.array(WINDOWS[2]))]


def _median_time(fn, budget: float, min_repeats: int, max_repeats: int,
                 clock=time.thread_time) -> float:
    """Median time of ``fn()``: by default the calling thread's CPU time.

    Every timed solver (rpdhmm, scipy with one BLAS thread, nnmnkwii) runs on
    the calling thread, so its CPU time is its time on one core, without the
    time it waited for a core on a shared machine (kernel time such as page
    clearing is included).
    """
    times = []
    start = time.perf_counter()
    while len(times) < max_repeats:
        t0 = clock()
        fn()
        times.append(clock() - t0)
        if len(times) >= min_repeats and time.perf_counter() - start > budget:
            break
    return statistics.median(times)


def _fmt_ns(seconds: float, frames: int) -> str:
    return f"{seconds / frames * 1e9:,.0f}"


def _threads_section(quick: bool) -> str:
    """Two threads calling mlpg_states at once: the GIL is released in the kernel."""
    m, T = 2, 200_000 if quick else 1_000_000
    means, prec, q = _problem(m, T)
    fn = lambda: rpdhmm.mlpg_states(means, prec, q)  # noqa: E731
    fn()
    seq = _median_time(lambda: (fn(), fn()), 1.0, 3, 7, clock=time.perf_counter)

    def both():
        ts = [threading.Thread(target=fn) for _ in range(2)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()

    par = _median_time(both, 1.0, 3, 7, clock=time.perf_counter)
    return (f"GIL release: two `mlpg_states` calls (m = 2, T = {T:,}) one after the other "
            f"took {seq * 1e3:.1f} ms, on two threads at once {par * 1e3:.1f} ms "
            f"(speed-up {seq / par:.2f}x on {__import__('os').cpu_count()} logical cores, "
            "shared with other work).")


def run(quick: bool) -> str:
    from roofline import dense_peak_gflops, roofline_line

    sizes = _sizes(quick)
    budget = 0.2 if quick else 1.0
    rows = []
    checks = []
    outputs = {}
    target = None
    for m in (2, 3, 6):
        for T in sizes:
            means, prec, q = _problem(m, T)
            diag = np.ascontiguousarray(np.einsum("sii->si", prec))
            fm, fp, fd = means[q], prec[q], diag[q]
            reps = (3, 50) if T <= 10_000 else (3, 10)
            t_states = _median_time(functools.partial(rpdhmm.mlpg_states, means, prec, q), budget,
                                    *reps)
            t_frames = _median_time(functools.partial(rpdhmm.mlpg, fm, fp), budget, *reps)
            t_diag = _median_time(functools.partial(rpdhmm.mlpg, fm, fd), budget, *reps)
            outputs.update(_reference_outputs(m, T, means, prec, q,
                                              *((fm, fp) if _per_frame_fits(m, T) else
                                                (None, None))))
            t_scipy = _median_time(functools.partial(scipy_mlpg_states, means, prec, q, m), budget,
                                   3, 10)
            x = rpdhmm.mlpg_states(means, prec, q)
            xs = scipy_mlpg_states(means, prec, q, m)
            checks.append(np.max(np.abs(x - xs)) / np.max(np.abs(xs)))
            if _nnmnkwii_paramgen is not None:
                var = 1.0 / np.concatenate([fd[:1], fd, fd[-1:]])
                mu_n = np.concatenate([fm[:1], fm, fm[-1:]])
                wins = _nnmnkwii_windows()
                t_nn = _median_time(functools.partial(_nnmnkwii_paramgen.mlpg, mu_n, var, wins),
                                    budget, 3, 10)
            else:
                t_nn = float("nan")
            rows.append((T, m, t_states, t_frames, t_diag, t_scipy, t_nn))
            if m == 2 and T == max(sizes):
                target = (T, t_states, t_frames, t_scipy, t_nn)
            print(f"  m={m} T={T}: states {t_states * 1e3:.2f} ms, scipy {t_scipy * 1e3:.2f} ms, "
                  f"nnmnkwii {t_nn * 1e3:.2f} ms", flush=True)

    out = [
        "## Trajectory generation (eq. 24)",
        "",
        __doc__.split("\n\n", 1)[1].strip(),
        "",
        "Time per call in ns per frame (T positions; the median of the calling thread's CPU "
        "time over repeated calls), and the peers' time divided by "
        "rpdhmm's state-indexed full-covariance time (> 1: rpdhmm is faster).",
        "",
        "| T | m | rpdhmm full, states | rpdhmm full, frames | frames / states "
        "| rpdhmm diagonal, frames "
        "| scipy solveh_banded (full) | nnmnkwii (diagonal) | scipy / rpdhmm | "
        "nnmnkwii / rpdhmm |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for T, m, ts, tf, td, tsc, tnn in rows:
        nn = _fmt_ns(tnn, T) if np.isfinite(tnn) else "n/a"
        nn_ratio = f"{tnn / ts:.1f}x" if np.isfinite(tnn) else "n/a"
        out.append(f"| {T:,} | {m} | {_fmt_ns(ts, T)} | {_fmt_ns(tf, T)} | {tf / ts:.2f}x | "
                   f"{_fmt_ns(td, T)} | {_fmt_ns(tsc, T)} | {nn} | {tsc / ts:.1f}x | {nn_ratio} |")
    out.append("")
    out.append(f"rpdhmm and the scipy path agree to {max(checks):.1e} (max relative difference "
               "over all sizes).")
    out.append(_reference_line(outputs))
    if NNMNKWII_ERROR:
        out.append(f"nnmnkwii could not be imported ({NNMNKWII_ERROR}); its column is n/a.")
    out.append("")
    if target is not None:
        T, ts, tf, tsc, tnn = target
        ns = ts / T * 1e9
        lines = [
            f"Targets (full covariance, m = 2, T = {T:,}, state-indexed input, building "
            "included):",
            "",
            f"- <= 35 ns per frame on one core: {ns:.0f} ns ({'met' if ns <= 35 else 'not met'})",
            f"- per-frame input (`mlpg`) <= 2x the state-indexed time: {tf / ts:.2f}x "
            f"({'met' if tf / ts <= 2 else 'not met'})",
            f"- >= 3x faster than the scipy path: {tsc / ts:.1f}x "
            f"({'met' if tsc / ts >= 3 else 'not met'})",
        ]
        if np.isfinite(tnn):
            lines.append(f"- no slower than nnmnkwii's diagonal-only path: {tnn / ts:.1f}x "
                         f"({'met' if tnn >= ts else 'not met'})")
        first = _first_call_ns(2, T)
        lines += [
            "",
            f"First call on a new thread (band storage not yet reused), m = 2, T = {T:,}: "
            f"{first:,.0f} ns per frame.",
            "",
            "Roofline (flops counted in `mlpg_states_flops_per_frame_m2`):",
            "",
            roofline_line(f"mlpg_states, m = 2, T = {T:,} (build, factor, both solves)",
                          mlpg_states_flops_per_frame_m2(), ts / T, "frame",
                          dense_peak_gflops()),
            "",
            "The factorisation is a serial recurrence (row t waits for D_t-1^-1 through a few "
            "dependent multiply-adds and one division), so the kernel is bound by that chain's "
            "latency, not by the core's flop rate.",
        ]
        out += [*lines, ""]
    out.append(_threads_section(quick))
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short sizes, fewer repeats")
    ap.add_argument("--write-reference", type=Path, metavar="FILE",
                    help=f"write this build's outputs to FILE (.npz) for {REFERENCE_ENV}")
    args = ap.parse_args(argv)
    if args.write_reference:
        n = write_reference(args.write_reference, args.quick)
        print(f"wrote {n} outputs of {rpdhmm.__file__} to {args.write_reference}")
        return 0
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    print(run(args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
