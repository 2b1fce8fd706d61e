"""Training at scale: many verbs, many and long demonstrations, memory.

- Throughput: K verbs (K = 7, 70, 700) learned with the default
  configuration, in one process (``executor="serial"``), with the default
  executor (a process pool, one worker per core), with a
  ``dask.distributed`` client of a LocalCluster (2 worker processes, 1 thread
  each) as the executor, and on the same cluster with the verbs in batches
  (``client.map`` of ``learn(batch, executor="serial")``). The verbs are
  TA-9 of the demonstrator (7 verbs x 9 demonstrations of 31-89 frames,
  2-D) for ceil(K / 7) seeds, each verb renamed per seed (``place-on-s3``),
  so that every verb is a learning problem of its own.
- Cost growth: one verb (place-on: C1, a landmark among 3 objects) learned
  from L demonstrations of 60 frames, and from 10 demonstrations of T frames.
  The demonstrator's trajectories are resampled to the length (linear
  interpolation along the path, 0.3 px of noise), same verb and scenes.
  Configuration: one state count (``state_counts=(10,)``, so the state
  count selection fits one count) and fast leave-one-out folds for it
  (``cv_loo="fast"``); the type and reference search runs in full. One
  process; each point in a fresh subprocess.
- Memory: the peak resident set (VmHWM) of each learning subprocess,
  minus that of a subprocess that imports rpdhmm and builds the same data,
  against the bytes of the input trajectories; and the same for generating
  a trajectory of 10^6 positions (``TrajectoryDistribution.from_states``,
  18 states, m = 2, then its mean and covariance blocks) against the bytes
  of the input arrays and of the output.

Run: ``python bench/bench_scale.py [--quick]`` or through ``bench/run.py``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

NAME = "scale"
HERE = Path(__file__).resolve().parent

#: The verb of the cost-growth points and its scenes' object count.
VERB, N_OBJECTS = "place-on", 3
#: Frames of each demonstration in the L points; demonstrations in the T points.
FIXED_T, FIXED_L = 60, 10
#: A point whose predicted time exceeds this is left out (seconds).
POINT_BUDGET = 300.0
#: Generation problem: states, dimension, positions.
GEN_STATES, GEN_M, GEN_T = 18, 2, 1_000_000
#: Delta windows of the generation problem (the learner's defaults).
WINDOWS = ((1.0,), (-0.5, 0.0, 0.5), (0.25, -0.5, 0.25))


# --------------------------------------------------------------------------- data


def many_verbs(K: int) -> list:
    """TA-9 of ceil(K / 7) demonstrator seeds, each verb renamed per seed
    ("raise-s2"); the first K verbs."""
    import rpdhmm
    from rpdhmm.experiments.demonstrator import make_experiment

    demos = []
    for seed in range(math.ceil(K / 7)):
        for d in make_experiment(seed).ta9:
            demos.append(rpdhmm.Demonstration(f"{d.verb}-s{seed}", d.trajector, d.trajectory,
                                              d.scene, f"{d.id}-s{seed}"))
    keep = set(list(dict.fromkeys(d.verb for d in demos))[:K])
    return [d for d in demos if d.verb in keep]


def resample(demo, T: int, rng: np.random.Generator, noise_px: float = 0.3):
    """``demo`` with its trajectory resampled to T frames along the path
    (linear interpolation in arc length) plus ``noise_px`` of white noise
    after the first frame; same verb, trajector and scene."""
    import rpdhmm

    x = demo.trajectory
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
    u = np.linspace(0.0, s[-1], T)
    y = np.column_stack([np.interp(u, s, x[:, j]) for j in range(x.shape[1])])
    y[1:] += rng.normal(scale=noise_px, size=(T - 1, x.shape[1]))
    return rpdhmm.Demonstration(demo.verb, demo.trajector, y, demo.scene, demo.id)


def one_verb(L: int, T: int, seed: int = 0) -> list:
    """L demonstrations of :data:`VERB` of T frames each."""
    from rpdhmm.experiments.demonstrator import Demonstrator

    person = Demonstrator(seed)
    rng = np.random.default_rng(seed)
    return [resample(person.sample(VERB, N_OBJECTS, id=f"{VERB}-{i:04d}").demonstration, T, rng)
            for i in range(L)]


def generation_problem(T: int, seed: int = 0):
    """bench_generator's problem: 18 state Gaussians with full 3m x 3m
    precisions and the state of each of the T - 2 feature frames (equal
    durations)."""
    from bench_generator import N_STATES, _problem

    assert N_STATES == GEN_STATES, (N_STATES, GEN_STATES)
    return _problem(GEN_M, T, seed)


def learner_config():
    from rpdhmm.learner import LearnerConfig

    return LearnerConfig(state_counts=(10,), cv_loo="fast")


# --------------------------------------------------------------------------- children


def _child(kind: str, args: list[int]) -> dict:
    """One measurement in this (fresh) process; the peak RSS at the end."""
    from threadpoolctl import threadpool_limits

    import rpdhmm
    import rpdhmm.learner
    import rpdhmm.model  # imported by learn: in the baseline too

    out: dict = {}
    with threadpool_limits(1):
        if kind in ("learn", "learn-base"):
            L, T = args
            demos = one_verb(L, T)
            out["data_bytes"] = int(sum(d.trajectory.nbytes for d in demos))
            if kind == "learn":
                with warnings.catch_warnings(), _counting_esteps() as esteps:
                    warnings.simplefilter("ignore")
                    t0 = time.perf_counter()
                    models, reports = rpdhmm.learn(demos, learner_config(), executor="serial")
                    out["seconds"] = time.perf_counter() - t0
                out["esteps"], out["log_space_esteps"] = esteps
                model = models[VERB]
                out["type"] = reports[VERB].chosen_type
                out["em_iter"] = int(model.hmm.em_result_.n_iter)
        else:
            (T,) = args
            means, prec, q = generation_problem(T)
            out["input_bytes"] = int(means.nbytes + prec.nbytes + q.nbytes)
            if kind == "generate":
                t0 = time.perf_counter()
                dist = rpdhmm.TrajectoryDistribution.from_states(means, prec, q)
                x = np.array(dist.mean)
                blocks = dist.covariance_blocks()
                out["seconds"] = time.perf_counter() - t0
                out["output_bytes"] = int(x.nbytes + blocks.nbytes)
                out["positions"] = int(x.shape[0])
    out["peak_rss_bytes"] = _peak_rss()
    return out


@contextlib.contextmanager
def _counting_esteps():
    """Within the block, the EM fits of this process (``executor="serial"``)
    count their sequence E-steps and those that took log space
    (``EmResult.log_space_esteps``) into the yielded list [all, log space]."""
    from rpdhmm import _core

    counts = [0, 0]
    fit, loo = _core.hmm_fit_em, _core.hmm_leave_one_out

    def add(r, n_sequences: int, extra_passes: int) -> None:
        counts[0] += n_sequences * (len(r.log_likelihoods) + extra_passes)
        counts[1] += r.log_space_esteps

    def counted_fit(start, X, lengths, options):
        r = fit(start, X, lengths, options)
        add(r, len(lengths), 0)
        return r

    def counted_loo(*args):
        out = loo(*args)
        lengths = args[-2]
        for r in out:  # the shared E-step's other sequences, then the fold's own fit
            add(r, len(lengths) - 1, 1)
        return out

    _core.hmm_fit_em, _core.hmm_leave_one_out = counted_fit, counted_loo
    try:
        yield counts
    finally:
        _core.hmm_fit_em, _core.hmm_leave_one_out = fit, loo


def _peak_rss() -> int:
    """This process's peak resident set in bytes: VmHWM of /proc/self/status.
    Not ``ru_maxrss``: Linux keeps that across execve, so a subprocess
    started by a larger process (subprocess's vfork) reports its parent's."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _in_child(kind: str, *args: int, timeout: float | None = None) -> dict | None:
    """:func:`_child` in a new interpreter; None if it did not end in ``timeout`` s."""
    env = dict(os.environ)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = "1"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", kind, *map(str, args)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout,
                              check=True)
    except subprocess.TimeoutExpired:
        return None
    except subprocess.CalledProcessError as err:
        raise RuntimeError(f"bench_scale child {kind} {args} failed:\n{err.stderr}") from err
    return json.loads(done.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------- throughput


def _decisions(reports) -> dict:
    return {v: (r.chosen_type, tuple(r.references)) for v, r in reports.items()}


def _dask_cluster():
    from dask.distributed import Client, LocalCluster

    # The workers are spawned interpreters; their logs would interleave with ours.
    for name in ("distributed", "distributed.nanny", "distributed.scheduler",
                 "distributed.worker"):
        logging.getLogger(name).setLevel(logging.ERROR)
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return cluster, Client(cluster)


def _in_batches(client, demos: list, n_batches: int):
    """``learn`` on the cluster with one task per batch of verbs (each batch
    learned in one process), the verbs dealt round-robin."""
    import functools

    import rpdhmm

    verbs = list(dict.fromkeys(d.verb for d in demos))
    n = min(n_batches, len(verbs))
    batches = [[d for d in demos if d.verb in set(verbs[i::n])] for i in range(n)]
    futures = client.map(functools.partial(rpdhmm.learn, executor="serial"), batches,
                         pure=False)
    models, reports = {}, {}
    for m, r in client.gather(futures):
        models.update(m)
        reports.update(r)
    return models, reports


def _counting_executor():
    """A :class:`rpdhmm.learner.SerialExecutor` that counts the jobs."""
    from rpdhmm.learner import SerialExecutor

    class Counting(SerialExecutor):
        jobs = 0

        def submit(self, fn, /, *args, **kwargs):
            self.jobs += 1
            return super().submit(fn, *args, **kwargs)

    return Counting()


def _throughput(quick: bool) -> tuple[list[str], dict]:
    import rpdhmm

    try:
        import dask
    except ImportError as err:  # dask is in the test extra, not the bench one
        dask, dask_error = None, f"{type(err).__name__}: {err}"
    sizes = (7, 14) if quick else (7, 70, 700)
    counting = _counting_executor()
    runs = {
        "serial": lambda d: rpdhmm.learn(d, executor=counting),
        "default": lambda d: rpdhmm.learn(d),
    }
    info: dict = {"dask": None if dask is None else dask.__version__, "workers": 0}
    per_worker = 4
    cluster = client = None
    if dask is not None:
        t0 = time.perf_counter()
        cluster, client = _dask_cluster()
        info["cluster_seconds"] = time.perf_counter() - t0
        n_workers = info["workers"] = len(client.scheduler_info()["workers"])
        runs["dask"] = lambda d: rpdhmm.learn(d, executor=client)
        runs["batches"] = lambda d: _in_batches(client, d, per_worker * n_workers)
    rows, same, jobs = [], True, {}
    try:
        if client is not None:
            t0 = time.perf_counter()
            runs["dask"](many_verbs(7))  # imports rpdhmm on the workers
            info["warm_seconds"] = time.perf_counter() - t0
        for K in sizes:
            demos = many_verbs(K)
            frames = sum(d.T for d in demos)
            repeat = 3 if K <= 14 else 1
            times: dict[str, float] = {}
            decided = {}
            for label, fn in runs.items():
                best = math.inf
                counting.jobs = 0
                for _ in range(repeat):
                    t = time.perf_counter()
                    _, reports = fn(demos)
                    best = min(best, time.perf_counter() - t)
                times[label] = best
                decided[label] = _decisions(reports)
                if label == "serial":
                    jobs[K] = counting.jobs // repeat
            same &= all(d == decided["serial"] for d in decided.values())
            rows.append((K, len(demos), frames, times))
            print(f"  K={K}: " + ", ".join(f"{k} {v:.2f} s" for k, v in times.items()),
                  flush=True)
    finally:
        if client is not None:
            client.close()
            cluster.close()

    pool_workers = max(1, min(os.cpu_count() or 1, 8))
    n_workers = info["workers"]
    text = (
        f"Verbs per second (K / wall time); efficiency: that throughput / (workers x the "
        f"serial throughput), 1.0 being perfect scaling. 'default': `rpdhmm.learn(demos)`, "
        f"a process pool of {pool_workers} workers made and shut down inside each call "
        "(included).")
    if dask is not None:
        text += (
            f" 'dask': `rpdhmm.learn(demos, executor=client)`, a `dask.distributed` "
            f"LocalCluster of {n_workers} worker processes, 1 thread each, made once before "
            f"the timings ({info['cluster_seconds']:.1f} s; its first call, 7 verbs, "
            f"{info['warm_seconds']:.1f} s; neither included). 'dask, batches': the same "
            f"cluster, the verbs dealt into {per_worker * n_workers} batches (at most one per "
            "verb), one task `rpdhmm.learn(batch, executor=\"serial\")` per batch "
            "(`client.map`).")
    text += " Best of 3 runs for K <= 14, one run above."
    head = ("| K verbs | demonstrations | frames | jobs | serial (s) | verbs/s | "
            "default (s) | verbs/s | efficiency |")
    if dask is not None:
        head += (" dask (s) | verbs/s | efficiency | dask, batches (s) | verbs/s | "
                 "efficiency |")
    lines = [
        "### Throughput: K verbs, default configuration",
        "",
        text,
        "",
        head,
        "|" + "---:|" * (head.count("|") - 1),
    ]
    parallel = [("default", pool_workers)]
    if dask is not None:
        parallel += [("dask", n_workers), ("batches", n_workers)]
    for K, n, frames, t in rows:
        s = K / t["serial"]
        cells = [f"{K}", f"{n:,}", f"{frames:,}", f"{jobs[K]:,}", f"{t['serial']:.2f}",
                 f"{s:.1f}"]
        for label, workers in parallel:
            v = K / t[label]
            cells += [f"{t[label]:.2f}", f"{v:.1f}", f"{v / (workers * s):.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    K, _, _, t = rows[-1]
    lines += [
        "",
        f"- Jobs: what `learn` submits to its executor (one per verb and type, per verb, "
        f"state count and fold, and per verb for the refit): {jobs[K] / K:.0f} per verb; in "
        f"one process a job takes {t['serial'] / jobs[K] * 1e3:.1f} ms on average (K = {K}).",
        f"- The {len(runs)} runs made the same decisions (type and references of every verb): "
        f"{'yes' if same else 'NO'}.",
    ]
    if dask is None:
        lines.append(f"- dask could not be imported ({dask_error}); its columns are left out.")
    return lines, info


# --------------------------------------------------------------------------- cost growth


def _slope(xs, ys) -> float:
    return float(np.polyfit(np.log(xs), np.log(ys), 1)[0]) if len(xs) >= 2 else float("nan")


def _growth(label: str, points: list[int], make_args, frames_of
            ) -> tuple[list[str], list[str]]:
    """Each point in a child; a point predicted (from the last two) to take
    more than POINT_BUDGET seconds is left out, one that runs longer is stopped."""
    done, rows, skipped, stopped = [], [], [], []
    for x in points:
        if len(done) >= 2:
            (x1, r1), (x2, r2) = done[-2], done[-1]
            local = math.log(r2["seconds"] / r1["seconds"]) / math.log(x2 / x1)
            predicted = r2["seconds"] * (x / x2) ** max(1.0, local)
            if predicted > POINT_BUDGET:
                skipped.append((x, predicted, local))
                continue
        r = _in_child("learn", *make_args(x), timeout=POINT_BUDGET)
        if r is None:
            stopped.append(x)
            print(f"  {label}={x}: stopped after {POINT_BUDGET:.0f} s", flush=True)
            continue
        base = _in_child("learn-base", *make_args(x))
        r["extra_bytes"] = r["peak_rss_bytes"] - base["peak_rss_bytes"]
        done.append((x, r))
        print(f"  {label}={x}: {r['seconds']:.2f} s, +{r['extra_bytes'] / 2**20:.0f} MiB",
              flush=True)
    xs = [x for x, _ in done]
    ys = [r["seconds"] for _, r in done]
    prev = None
    for x, r in done:
        frames = frames_of(x)
        local = ("" if prev is None else
                 f"{math.log(r['seconds'] / prev[1]) / math.log(x / prev[0]):.2f}")
        rows.append(
            f"| {x:,} | {frames:,} | {r['seconds']:.2f} | {r['seconds'] / frames * 1e6:.1f} | "
            f"{local} | {r['em_iter']} | {r['type']} | "
            f"{100 * r['log_space_esteps'] / max(r['esteps'], 1):.1f} | "
            f"{r['data_bytes'] / 2**20:.2f} | "
            f"{r['extra_bytes'] / 2**20:.1f} | {r['extra_bytes'] / r['data_bytes']:.0f} |")
        prev = (x, r["seconds"])
    notes = [f"- Fitted log-log slope of the time over all points: {_slope(xs, ys):.2f}; "
             f"over the last three: {_slope(xs[-3:], ys[-3:]):.2f}."]
    for x, predicted, local in skipped:
        notes.append(f"- {label} = {x:,}: left out, not run: from the last two points (slope "
                     f"{local:.2f}) it would take about {predicted:.0f} s, more than the "
                     f"{POINT_BUDGET:.0f} s budget of a point (an extrapolation, not a "
                     "measurement).")
    for x in stopped:
        notes.append(f"- {label} = {x:,}: left out, stopped after {POINT_BUDGET:.0f} s "
                     "(the budget of a point) before it ended.")
    return rows, notes


def _cost(quick: bool) -> list[str]:
    Ls = [10, 30, 100] if quick else [10, 30, 100, 300, 1000]
    Ts = [100, 1000] if quick else [100, 1000, 10_000, 100_000]
    head = ("| {} | frames | seconds | µs per frame | slope from the previous point | "
            "EM iterations (final fit) | type | E-steps in log space (%) | input (MiB) | "
            "peak RSS above baseline (MiB) | RSS / input |")
    sep = "|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|"
    l_rows, l_notes = _growth("L", Ls, lambda L: (L, FIXED_T), lambda L: L * FIXED_T)
    t_rows, t_notes = _growth("T", Ts, lambda T: (FIXED_L, T), lambda T: FIXED_L * T)
    return [
        f"### Cost growth: one verb ({VERB}), L demonstrations of T frames",
        "",
        "`LearnerConfig(state_counts=(10,), cv_loo=\"fast\")`: the state count selection "
        "fits one count with fast leave-one-out folds; the type and reference search "
        "(every type, coordinate ascent, leave-one-out polish) runs as by default. One "
        "process (`executor=\"serial\"`), each point in a fresh subprocess. Peak RSS: "
        "VmHWM of that subprocess minus that of one that imports rpdhmm and builds "
        "the same demonstrations. E-steps in log space: the share of the sequence "
        "E-steps of every EM fit of the call (one per sequence and pass) on which the "
        "scaled forward-backward did not stand, as the fits count them "
        "(`EmResult.log_space_esteps`: a leave-one-out model's shared E-step once per "
        "fold, for the fold's other sequences).",
        "",
        f"L demonstrations of T = {FIXED_T} frames:",
        "",
        head.format("L"),
        sep,
        *l_rows,
        "",
        *l_notes,
        "",
        f"L = {FIXED_L} demonstrations of T frames:",
        "",
        head.format("T"),
        sep,
        *t_rows,
        "",
        *t_notes,
    ]


def _generation() -> list[str]:
    r = _in_child("generate", GEN_T)
    base = _in_child("generate-base", GEN_T)
    extra = r["peak_rss_bytes"] - base["peak_rss_bytes"]
    data = r["input_bytes"] + r["output_bytes"]
    mib = 2**20
    return [
        "### Memory of generation",
        "",
        f"`TrajectoryDistribution.from_states` on {GEN_STATES} states (m = {GEN_M}, full "
        f"precisions) and {GEN_T - 2:,} feature frames, then its mean and covariance blocks "
        f"({r['positions']:,} positions): {r['seconds']:.2f} s. Input (state means, "
        f"precisions, state index) {r['input_bytes'] / mib:.1f} MiB, output (mean and "
        f"covariance blocks) {r['output_bytes'] / mib:.1f} MiB; peak RSS above a subprocess "
        f"that builds the same input: {extra / mib:.1f} MiB, {extra / data:.2f}x the input "
        f"and output, {extra / r['output_bytes']:.2f}x the output.",
    ]


# --------------------------------------------------------------------------- section


def run(quick: bool = False) -> str:
    load0 = " ".join(f"{x:.2f}" for x in os.getloadavg())
    t_lines, info = _throughput(quick)
    c_lines = _cost(quick)
    g_lines = _generation()
    load1 = " ".join(f"{x:.2f}" for x in os.getloadavg())
    lines = [
        "## Training at scale",
        "",
        f"{os.cpu_count()} logical cores; default executor: a process pool of "
        f"{max(1, min(os.cpu_count() or 1, 8))} workers; "
        + (f"dask and distributed {info['dask']}, LocalCluster of {info['workers']} worker "
           "processes x 1 thread" if info["dask"] else "dask not installed")
        + f". BLAS pinned to 1 thread in every process. Load average at the start {load0}, "
        f"at the end {load1}.",
        "",
        *t_lines,
        "",
        *c_lines,
        "",
        *g_lines,
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child[0], [int(a) for a in args.child[1:]])))
        return 0
    print(run(args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
