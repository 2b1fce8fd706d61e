"""Generation under conditions (docs/constraints.md): via-points against the
unconstrained banded solve, a general sparse KKT solve and ProMP conditioning.

The problem is bench_generator's (m = 2, N = 18 states with full precisions,
the paper's windows). Each row times one call, building included:

- rpdhmm unconstrained: ``TrajectoryDistribution.from_states`` (assembly,
  factor and mean; the factor is kept for covariances and samples).
- rpdhmm 10 hard via-points: the same with 10 exact positions spread over the
  trajectory (eliminated from the banded system), ``via=[ViaPoint, ...]``.
- rpdhmm 10 soft via-points: 10 positions with a covariance (Gaussian terms).
- rpdhmm 1 hard velocity: one exact velocity (the Lagrange correction: one
  extra banded solve).
- sparse KKT: the same 10 hard via-points as the saddle-point system
  [[A, Cᵀ], [C, 0]] solved by ``scipy.sparse.linalg.spsolve`` (SuperLU), A =
  Wᵀ P W assembled by scipy.sparse from the same Gaussians (assembly not
  timed: the peer's cost is the solve alone).
- ProMP (movement_primitives): conditioning a learned ProMP on one via-point
  and its mean trajectory, per via-point, at T = 100 (its weights do not grow
  with T: 10 basis functions per dimension).

Clearance: one obstacle (radius 1, in the problem's units) on the
unconstrained path half way, ``from_states(obstacles=[...])`` with the start
fixed; the held frames and rounds are reported. Re-planning: the first half
of the unconstrained trajectory as the executed prefix (``prefix=``), alone
and with an obstacle on the rest of the path; through ``_core`` (the C++
solve of the conditioned system, C++ ``TrajectorySystem::keep_clear``) and
through ``TrajectoryDistribution.from_states`` (Python).
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from bench_generator import _median_time, _problem

import rpdhmm
from rpdhmm import _core
from rpdhmm.delta import as_windows
from rpdhmm.generator import conditions_arrays

WINDOWS = ((1.0,), (-0.5, 0.0, 0.5), (0.25, -0.5, 0.25))


def _via(T: int, m: int, n: int, soft: bool, rng) -> list:
    times = np.linspace(2, T - 1, n).astype(int)
    return [rpdhmm.ViaPoint(int(t), rng.normal(size=m), covariance=0.1 if soft else None)
            for t in times]


def _sparse_system(means, prec, q, m, T):
    K, Lp = 3, 1
    F = q.size
    rows = []
    for k, w in enumerate(WINDOWS):
        L = (len(w) - 1) // 2
        D = sp.lil_matrix((F, T))
        for tau, c in zip(range(-L, L + 1), w):
            D.setdiag(c, Lp + tau)
        E = np.zeros((K * m, m))
        E[k * m:(k + 1) * m] = np.eye(m)
        rows.append(sp.kron(D.tocsr()[:, :T], E))
    W = sum(rows).tocsr()
    P = sp.block_diag([prec[s] for s in q], format="csr")
    return (W.T @ P @ W).tocsc(), W.T @ (P @ means[q].ravel())


def _kkt(A, b, via, m, T):
    C = sp.lil_matrix((len(via) * m, T * m))
    d = np.zeros(len(via) * m)
    for n, v in enumerate(via):
        for i in range(m):
            C[n * m + i, v.time * m + i] = 1.0
            d[n * m + i] = v.position[i]
    C = C.tocsr()
    K = sp.bmat([[A, C.T], [C, None]], format="csc")
    rhs = np.concatenate([b, d])
    return lambda: spla.spsolve(K, rhs)


def _promp_row(budget: float):
    try:
        from movement_primitives.promp import ProMP
    except Exception as err:  # not installed
        return None, f"{type(err).__name__}: {err}"
    T = 100
    t = np.linspace(0, 1, T)
    rng = np.random.default_rng(0)
    demos = np.stack([np.stack([np.sin(2 * t + rng.normal(0, 0.1)),
                                np.cos(2 * t) + rng.normal(0, 0.05, T)], axis=1)
                      for _ in range(9)])
    promp = ProMP(n_dims=2, n_weights_per_dim=10)
    promp.imitate(np.tile(t, (9, 1)), demos)
    y = np.array([0.5, 0.2])
    cond = lambda: promp.condition_position(y, t=0.5, t_max=1.0)  # noqa: E731
    t_cond = _median_time(cond, budget, 5, 200)
    c = cond()
    t_mean = _median_time(lambda: c.mean_trajectory(t), budget, 5, 200)
    return (t_cond, t_mean), None


def run(quick: bool) -> str:
    sizes = [100, 1_000, 10_000] if quick else [100, 1_000, 100_000]
    budget = 0.2 if quick else 1.0
    m = 2
    rng = np.random.default_rng(0)
    rows, checks = [], []
    w = as_windows(None)
    for T in sizes:
        means, prec, q = _problem(m, T)
        hard, soft = _via(T, m, 10, False, rng), _via(T, m, 10, True, rng)
        vel = [rpdhmm.ViaPoint(T // 2, velocity=[0.5, -0.5])]
        mk = rpdhmm.TrajectoryDistribution.from_states
        reps = (3, 50) if T <= 10_000 else (3, 10)
        t_free = _median_time(functools.partial(mk, means, prec, q), budget, *reps)
        t_hard = _median_time(functools.partial(mk, means, prec, q, via=hard), budget, *reps)
        t_soft = _median_time(functools.partial(mk, means, prec, q, via=soft), budget, *reps)
        t_vel = _median_time(functools.partial(mk, means, prec, q, via=vel), budget, *reps)
        A, b = _sparse_system(means, prec, q, m, T)
        kkt = _kkt(A, b, hard, m, T)
        t_kkt = _median_time(kkt, budget, 3, 10)
        x = mk(means, prec, q, via=hard).mean
        xk = kkt()[:T * m].reshape(T, m)
        checks.append(float(np.max(np.abs(x - xk)) / np.max(np.abs(xk))))
        # the same two through the C++ API (_core), the conditions compiled once
        cond = conditions_arrays(hard, T, m, w, "bench")
        core = _core.TrajectorySystem.from_states
        c_free = _median_time(functools.partial(core, w, means, prec, q, False), budget, *reps)
        c_hard = _median_time(functools.partial(core, w, means, prec, q, False, **cond), budget,
                              *reps)
        rows.append((T, t_free, t_hard, t_soft, t_vel, t_kkt, c_free, c_hard))
    promp, promp_err = _promp_row(budget)
    clear_rows = []
    for T in (100, 1_000):
        means, prec, q = _problem(m, T)
        start = [rpdhmm.ViaPoint(0, np.zeros(m))]
        mk = rpdhmm.TrajectoryDistribution.from_states
        free = mk(means, prec, q, via=start).mean
        ob = [rpdhmm.Obstacle(free[T // 2] + 0.1, 1.0)]
        t_free = _median_time(functools.partial(mk, means, prec, q, via=start), budget, 3, 50)
        t_clear = _median_time(functools.partial(mk, means, prec, q, via=start, obstacles=ob),
                               budget, 3, 20)
        d = mk(means, prec, q, via=start, obstacles=ob)
        dist = float(np.linalg.norm(d.mean - ob[0].center, axis=1).min())
        held = int(np.sum(np.abs(np.linalg.norm(d.mean - ob[0].center, axis=1) - 1.0) < 1e-9))
        clear_rows.append((T, t_free, t_clear, d.clearance_rounds, held, dist))
    replan_rows = []
    for T in (100, 1_000):
        means, prec, q = _problem(m, T)
        free = rpdhmm.TrajectoryDistribution.from_states(means, prec, q).mean
        prefix = free[: T // 2]
        idx = np.stack([np.repeat(np.arange(T // 2), m), np.zeros(T // 2 * m, np.int64),
                        np.tile(np.arange(m), T // 2)], axis=1).astype(np.int64)
        val = prefix.ravel().copy()
        t_core = _median_time(functools.partial(_core.TrajectorySystem.from_states, w, means,
                                                prec, q, False, idx, val), budget, 5, 200)
        t_py = _median_time(functools.partial(rpdhmm.TrajectoryDistribution.from_states, means,
                                              prec, q, prefix=prefix), budget, 5, 200)
        t_plain = _median_time(functools.partial(_core.TrajectorySystem.from_states, w, means,
                                                 prec, q, False), budget, 5, 200)
        # with an obstacle on the rest of the path (the landmark moved: the end
        # shifted), C++ keep_clear through _core and from_states (Python)
        # (radius 1, or less where the executed frames come nearer)
        c = free[3 * T // 4] + 0.1
        ob = rpdhmm.Obstacle(c, min(1.0, 0.9 * float(np.linalg.norm(prefix - c, axis=1).min())))
        centre, dims, radii = c[None, :], np.array([m], np.int64), np.array([ob.radius])
        t_core_ob = _median_time(functools.partial(
            _core.TrajectorySystem.keep_clear_states, w, means, prec, q, False, centre, dims,
            radii, idx, val), budget, 3, 50)
        t_py_ob = _median_time(functools.partial(
            rpdhmm.TrajectoryDistribution.from_states, means, prec, q, prefix=prefix,
            obstacles=[ob]), budget, 3, 50)
        held = len(rpdhmm.TrajectoryDistribution.from_states(
            means, prec, q, prefix=prefix, obstacles=[ob]).clearance_held)
        replan_rows.append((T, t_plain, t_core, t_py, t_core_ob, t_py_ob, ob.radius, held))

    lines = [
        "## Generation under conditions (via-points)",
        "",
        "m = 2, 18 states with full precisions, the paper's windows; ms per call "
        "(median). Ratios: to the unconstrained solve of the same run (target: hard "
        "via-points <= 2x at every T) and to the sparse KKT solve (scipy SuperLU). "
        "The first columns are Python calls (TrajectoryDistribution.from_states, the "
        "ViaPoints compiled in each call); the last three the C++ solve alone (_core, the "
        "conditions compiled once).",
        "",
        "| T | unconstrained | 10 hard via-points | ratio | 10 soft | ratio | 1 hard velocity "
        "| ratio | sparse KKT, 10 hard | rpdhmm vs KKT | C++: unconstrained | C++: 10 hard | "
        "ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for T, f, h, s, v, k, cf, ch in rows:
        lines.append(f"| {T:,} | {f * 1e3:.3f} | {h * 1e3:.3f} | {h / f:.2f}x | {s * 1e3:.3f} | "
                     f"{s / f:.2f}x | {v * 1e3:.3f} | {v / f:.2f}x | {k * 1e3:.3f} | "
                     f"{k / h:.1f}x faster | {cf * 1e3:.3f} | {ch * 1e3:.3f} | {ch / cf:.2f}x |")
    lines += ["", f"- The hard via-point mean agrees with the sparse KKT solve to "
              f"{max(checks):.1e} (relative, largest over T)."]
    if promp is not None:
        lines.append(f"- ProMP (movement_primitives, T = 100, 10 weights per dimension): "
                     f"conditioning on one via-point {promp[0] * 1e3:.3f} ms, its mean "
                     f"trajectory {promp[1] * 1e3:.3f} ms; rpdhmm's 10 hard via-points with the "
                     f"whole distribution at T = 100: {rows[0][2] * 1e3:.3f} ms.")
    else:
        lines.append(f"- ProMP not run: {promp_err}.")
    lines += ["", "Clearance from one obstacle on the path (radius 1; the start fixed):", "",
              "| T | unconstrained | with clearance | ratio | rounds | frames held | "
              "smallest distance |", "|---|---|---|---|---|---|---|"]
    for T, f, c, r, h, dmin in clear_rows:
        lines.append(f"| {T:,} | {f * 1e3:.3f} ms | {c * 1e3:.3f} ms | {c / f:.0f}x | {r} | {h} | "
                     f"{dmin:.12f} |")
    lines += ["", "Re-planning with the first half executed (prefix fixed), then also "
              "with an obstacle on the rest of the path (radius 1, or 0.9 of its distance to the "
              "executed frames; targets at T = 100: "
              "<= 0.2 ms with the prefix, <= 2 ms with the obstacle):", "",
              "| T | plain solve (C++) | with the prefix (C++, _core) | ratio | "
              "from_states(prefix=) (Python) | prefix + obstacle (C++, _core) | "
              "prefix + obstacle (Python) | radius | frames held |",
              "|---|---|---|---|---|---|---|---|---|"]
    for T, pl, co, py, cob, pyob, rad, held in replan_rows:
        lines.append(f"| {T:,} | {pl * 1e3:.3f} ms | {co * 1e3:.3f} ms | {co / pl:.2f}x | "
                     f"{py * 1e3:.3f} ms | {cob * 1e3:.3f} ms | {pyob * 1e3:.3f} ms | "
                     f"{rad:.3f} | {held} |")
    return "\n".join(lines)
