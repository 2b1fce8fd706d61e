"""Trajectory generation (eq. 24) against independent answers: a dense solve of
the same system built with scipy.sparse, CHOLMOD, the reference vectors and the
statistics of many samples."""

import re

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

import rpdhmm
from rpdhmm import _core
from rpdhmm.delta import STANDARD_WINDOWS

LONG_WINDOWS = [[1.0], [-0.2, -0.1, 0.0, 0.1, 0.2], [0.1, 0.0, -0.2, 0.0, 0.1]]
MIXED_WINDOWS = [[1.0], [-0.5, 0.0, 0.5], [0.1, -0.05, -0.1, -0.05, 0.1],
                 [0.1, 0.0, 0.0, -0.2, 0.0, 0.0, 0.1]]

needs_cholmod = pytest.mark.skipif(not _core.has_cholmod, reason="built without CHOLMOD")


@pytest.fixture(autouse=True, scope="module")
def _one_blas_thread():
    """The dense reference solves run on one BLAS thread: on a busy small machine
    threaded BLAS is oversubscribed and ten times slower."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def sparse_w(windows, T, m):
    """W of eq. 22 as a sparse (F·K·m, T·m) matrix, from the window coefficients."""
    K = len(windows)
    Lp = max((len(w) - 1) // 2 for w in windows)
    F = T - 2 * Lp
    W = sp.csr_matrix((F * K * m, T * m))
    for k, win in enumerate(windows):
        L = (len(win) - 1) // 2
        D = sp.lil_matrix((F, T))
        for i in range(F):
            for tau, c in zip(range(-L, L + 1), win):
                D[i, Lp + i + tau] = c
        E = np.zeros((K * m, m))
        E[k * m:(k + 1) * m] = np.eye(m)
        W = W + sp.kron(D.tocsr(), E)
    return W.tocsr()


def random_spd(rng, count, d):
    a = rng.normal(size=(count, d, d))
    return a @ np.swapaxes(a, 1, 2) / d + 0.3 * np.eye(d)


def random_precisions(rng, count, d, full):
    return random_spd(rng, count, d) if full else np.abs(rng.normal(size=(count, d))) + 0.2


def dense_reference(windows, means, precisions, T, m):
    """x̂ and (Wᵀ P W)⁻¹ by a dense solve."""
    W = sparse_w(windows, T, m)
    blocks = precisions if precisions.ndim == 3 else [np.diag(p) for p in precisions]
    P = sp.block_diag(blocks, format="csr")
    A = (W.T @ P @ W).toarray()
    b = W.T @ (P @ means.ravel())
    x = scipy.linalg.solve(A, b, assume_a="pos")
    return x.reshape(T, m), np.linalg.inv(A)


@pytest.mark.parametrize("m", [1, 2, 3, 6])  # 6: a 3-D pose [x, v], its own compiled kernel
@pytest.mark.parametrize("T", [3, 4, 17, 100, 500])
@pytest.mark.parametrize("full", [True, False], ids=["full", "diagonal"])
@pytest.mark.parametrize("indexed", [False, True], ids=["frames", "states"])
def test_banded_equals_dense_solve(m, T, full, indexed, rng):
    K, F = 3, T - 2
    if indexed:
        N = 5
        state_means = rng.normal(size=(N, K * m))
        state_prec = random_precisions(rng, N, K * m, full)
        q = np.sort(rng.integers(0, N, size=F))
        x = rpdhmm.mlpg_states(state_means, state_prec, q)
        means, precisions = state_means[q], state_prec[q]
    else:
        means = rng.normal(size=(F, K * m))
        precisions = random_precisions(rng, F, K * m, full)
        x = rpdhmm.mlpg(means, precisions)
    ref, cov = dense_reference(STANDARD_WINDOWS, means, precisions, T, m)
    assert x.shape == (T, m)
    np.testing.assert_allclose(x, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    if T <= 100:
        dist = (rpdhmm.TrajectoryDistribution.from_states(state_means, state_prec, q)
                if indexed else rpdhmm.TrajectoryDistribution.from_frames(means, precisions))
        blocks = dist.covariance_blocks()
        assert blocks.shape == (T, m, m)
        expect = np.stack([cov[t * m:(t + 1) * m, t * m:(t + 1) * m] for t in range(T)])
        np.testing.assert_allclose(blocks, expect, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(dist.mean, x, rtol=0, atol=1e-12)


@pytest.mark.parametrize("windows", [LONG_WINDOWS, MIXED_WINDOWS], ids=["len5", "mixed"])
@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("full", [True, False], ids=["full", "diagonal"])
def test_banded_equals_dense_solve_for_long_windows(windows, m, full, rng):
    T = 60
    Lp = max((len(w) - 1) // 2 for w in windows)
    F, Km = T - 2 * Lp, len(windows) * m
    means = rng.normal(size=(F, Km))
    precisions = random_precisions(rng, F, Km, full)
    ref, _ = dense_reference(windows, means, precisions, T, m)
    np.testing.assert_allclose(rpdhmm.mlpg(means, precisions, windows), ref, rtol=1e-9,
                               atol=1e-9 * np.abs(ref).max())


@needs_cholmod
@pytest.mark.parametrize("windows", [None, LONG_WINDOWS, MIXED_WINDOWS],
                         ids=["standard", "len5", "mixed"])
@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("full", [True, False], ids=["full", "diagonal"])
def test_banded_equals_cholmod(windows, m, full, rng):
    w = rpdhmm.delta.as_windows(windows)
    K, F = w.count, 400
    means = rng.normal(size=(F, K * m))
    precisions = random_precisions(rng, F, K * m, full)
    banded = rpdhmm.mlpg(means, precisions, windows)
    sparse = rpdhmm.mlpg(means, precisions, windows, solver="cholmod")
    np.testing.assert_allclose(banded, sparse, rtol=1e-9, atol=1e-9 * np.abs(sparse).max())
    N = 7
    q = np.repeat(np.arange(N), 60)
    sm, sprec = rng.normal(size=(N, K * m)), random_precisions(rng, N, K * m, full)
    np.testing.assert_allclose(rpdhmm.mlpg_states(sm, sprec, q, windows),
                               rpdhmm.mlpg_states(sm, sprec, q, windows, solver="cholmod"),
                               rtol=1e-9, atol=1e-9)


def test_state_indexed_equals_per_frame_input(rng):
    N, Km = 6, 9
    sm, sprec = rng.normal(size=(N, Km)), random_spd(rng, N, Km)
    q = rng.integers(0, N, size=1000)
    np.testing.assert_allclose(rpdhmm.mlpg_states(sm, sprec, q), rpdhmm.mlpg(sm[q], sprec[q]),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("m", [1, 2, 3, 6])
def test_per_frame_input_gives_the_state_indexed_answer_bit_for_bit(m, rng):
    # per-frame full input is checked and multiplied out several frames at a
    # time (m = 2, 3), the states one by one: the same operations per entry
    N, Km = 5, 3 * m
    a = rng.normal(size=(N, Km, Km))
    sprec = a @ np.swapaxes(a, 1, 2) / Km + 0.3 * np.eye(Km)
    # a state at the edge of what the quick definiteness bound accepts: its
    # frames take the exact Cholesky, beside frames that do not
    w, v = np.linalg.eigh(sprec[1])
    w[0] = 1e-12 * w[-1]
    sprec[1] = (v * w) @ v.T
    sprec[1] = (sprec[1] + sprec[1].T) / 2
    sm = rng.normal(size=(N, Km))
    for F in [*range(1, 20), 57, 1000]:
        q = rng.integers(0, N, size=F)
        if F < 8:  # alone it leaves the few positions of a short system undetermined
            q[q == 1] = 0
        else:
            q[F // 2] = 1
        np.testing.assert_array_equal(rpdhmm.mlpg(sm[q], sprec[q]),
                                      rpdhmm.mlpg_states(sm, sprec, q), err_msg=f"F = {F}")


@pytest.mark.parametrize("full", [True, False], ids=["full", "diagonal"])
def test_static_window_alone_gives_back_the_means(full, rng):
    means = rng.normal(size=(50, 3))
    precisions = random_precisions(rng, 50, 3, full)
    np.testing.assert_allclose(rpdhmm.mlpg(means, precisions, [[1.0]]), means, atol=1e-13)
    q = np.array([0, 0, 1, 2, 2, 2, 1])
    np.testing.assert_allclose(rpdhmm.mlpg_states(means[:3], precisions[:3], q, [[1.0]]),
                               means[q], atol=1e-13)


def test_reference_vectors_are_reproduced(vectors_dir):
    ref = np.load(vectors_dir / "mlpg_full.npz")
    x = rpdhmm.mlpg(ref["means"], ref["precisions"])
    np.testing.assert_allclose(x, ref["x"], rtol=1e-9, atol=1e-9)
    dist = rpdhmm.TrajectoryDistribution.from_frames(ref["means"], ref["precisions"])
    np.testing.assert_allclose(dist.covariance_blocks(), ref["cov_blocks"], rtol=1e-9,
                               atol=1e-12)
    if _core.has_cholmod:
        np.testing.assert_allclose(rpdhmm.mlpg(ref["means"], ref["precisions"], solver="cholmod"),
                                   ref["x"], rtol=1e-9, atol=1e-9)


def test_sample_statistics_match_mean_and_covariance_blocks(rng):
    N, m, n = 4, 2, 20000
    sm, sprec = rng.normal(size=(N, 3 * m)), random_spd(rng, N, 3 * m)
    q = np.repeat(np.arange(N), 7)
    dist = rpdhmm.TrajectoryDistribution.from_states(sm, sprec, q)
    cov = dist.covariance_blocks()
    seed = 20240611
    draws = dist.sample(n, seed=seed)
    assert draws.shape == (n, dist.num_positions, m)
    dev = draws - dist.mean
    # Mean: within 5 standard errors everywhere.
    se_mean = np.sqrt(np.einsum("tii->ti", cov) / n)
    assert np.all(np.abs(dev.mean(axis=0)) < 5 * se_mean), f"seed {seed}"
    # Covariance: Var(S_ij) = (Σ_ii Σ_jj + Σ_ij²) / n for Gaussian draws.
    S = np.einsum("nti,ntj->tij", dev, dev) / n
    d = np.einsum("tii->ti", cov)
    se_cov = np.sqrt((d[:, :, None] * d[:, None, :] + cov**2) / n)
    assert np.all(np.abs(S - cov) < 5 * se_cov), f"seed {seed}"
    # Whole-trajectory correlation between neighbours is reproduced too.
    W = sparse_w(STANDARD_WINDOWS, dist.num_positions, m)
    P = sp.block_diag(list(sprec[q]))
    full_cov = np.linalg.inv((W.T @ P @ W).toarray())
    c01 = np.mean(dev[:, 5, 0] * dev[:, 6, 0])
    se = np.sqrt((full_cov[10, 10] * full_cov[12, 12] + full_cov[10, 12] ** 2) / n)
    assert abs(c01 - full_cov[10, 12]) < 5 * se


def test_samples_are_deterministic_per_seed(rng):
    means, prec = rng.normal(size=(10, 6)), random_spd(rng, 10, 6)
    dist = rpdhmm.TrajectoryDistribution.from_frames(means, prec)
    a, b = dist.sample(3, seed=5), dist.sample(3, seed=5)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, dist.sample(3, seed=6))
    assert dist.sample(0, seed=1).shape == (0, 12, 2)
    assert dist.sample(2).shape == (2, 12, 2)
    assert dist.std().shape == (12, 2)
    assert not dist.mean.flags.writeable


def test_more_samples_than_memory_holds_are_refused(rng):
    means, prec = rng.normal(size=(10, 6)), random_spd(rng, 10, 6)
    dist = rpdhmm.TrajectoryDistribution.from_frames(means, prec)
    for n in (10**12, 2**63, 10**30):
        with pytest.raises(ValueError, match=r"sample: .*'n'.*at most \d+ trajectories"):
            dist.sample(n, seed=0)


def test_precisions_from_covariances(rng):
    c = random_spd(rng, 5, 4)
    np.testing.assert_allclose(rpdhmm.precisions_from_covariances(c), np.linalg.inv(c),
                               rtol=1e-10, atol=1e-12)
    d = np.abs(rng.normal(size=(5, 4))) + 0.1
    np.testing.assert_allclose(rpdhmm.precisions_from_covariances(d), 1.0 / d)
    bad = c.copy()
    bad[3] = -np.eye(4)
    with pytest.raises(ValueError, match=r"argument 'covariances'.*block 3, which is not pos"):
        rpdhmm.precisions_from_covariances(bad)
    with pytest.raises(ValueError, match="> 0"):
        rpdhmm.precisions_from_covariances(np.zeros((2, 3)))


def test_singular_system_is_reported(rng):
    # Delta windows without a static one leave the offset of x undetermined.
    windows = [[-0.5, 0.0, 0.5], [0.25, -0.5, 0.25]]
    for F in (3, 300, 30000):
        means, prec = rng.normal(size=(F, 4)), np.ones((F, 4))
        with pytest.raises(ValueError, match=r"rpdhmm.mlpg: argument 'precisions'.*singular"):
            rpdhmm.mlpg(means, prec, windows)
        if _core.has_cholmod:
            with pytest.raises(ValueError, match="argument 'precisions'"):
                rpdhmm.mlpg(means, prec, windows, solver="cholmod")
    # One feature frame of 5-tap windows: 3 equations for 5 positions.
    with pytest.raises(ValueError, match="singular"):
        rpdhmm.mlpg(np.zeros((1, 3)), np.ones((1, 3)), LONG_WINDOWS)


def _good(rng):
    return rng.normal(size=(10, 6)), random_spd(rng, 10, 6)


BAD_FRAME_INPUTS = [
    # (description, means, precisions, exception, argument, words)
    ("means 1-D", lambda mu, p: (mu.ravel(), p), ValueError, "means", "2-D"),
    ("means wrong width", lambda mu, p: (mu[:, :5], p), ValueError, "means", "K = 3 windows"),
    ("means empty", lambda mu, p: (mu[:0], p[:0]), ValueError, "means", "F >= 1"),
    ("means NaN", lambda mu, p: (np.where(mu > 1e9, 0, mu) * [[1, 1, np.nan, 1, 1, 1]], p),
     ValueError, "means", "finite"),
    ("means strings", lambda mu, p: (mu.astype(str), p), TypeError, "means", "real numbers"),
    ("precisions 4-D", lambda mu, p: (mu, p[None]), ValueError, "precisions", "2-D or 3-D"),
    ("precisions wrong count", lambda mu, p: (mu, p[:9]), ValueError, "precisions", "(10, 6, 6)"),
    ("diag wrong count", lambda mu, p: (mu, np.ones((9, 6))), ValueError, "precisions",
     "(10, 6)"),
    ("precisions not PD", lambda mu, p: (mu, np.concatenate([p[:4], -p[4:5], p[5:]])),
     ValueError, "precisions", "block 4, which is not positive definite"),
    ("precisions asymmetric", lambda mu, p: (mu, p + np.triu(np.ones((6, 6)), 1)), ValueError,
     "precisions", "symmetric"),
    ("precisions inf", lambda mu, p: (mu, np.where(p == p[2, 1, 1], np.inf, p)), ValueError,
     "precisions", "finite"),
    ("diag zero", lambda mu, p: (mu, np.eye(10, 6)), ValueError, "precisions", "> 0"),
    ("precisions complex", lambda mu, p: (mu, p + 0j), TypeError, "precisions", "real numbers"),
]


@pytest.mark.parametrize(("make", "exc", "argument", "words"),
                         [case[1:] for case in BAD_FRAME_INPUTS],
                         ids=[case[0] for case in BAD_FRAME_INPUTS])
def test_bad_per_frame_input_names_the_argument(make, exc, argument, words, rng):
    means, prec = make(*_good(rng))
    with pytest.raises(exc, match=re.escape(words)) as info:
        rpdhmm.mlpg(means, prec)
    assert f"argument '{argument}'" in str(info.value)
    if exc is ValueError and _core.has_cholmod:
        with pytest.raises(exc, match=f"argument '{argument}'"):
            rpdhmm.mlpg(means, prec, solver="cholmod")
    with pytest.raises(exc, match=f"argument '{argument}'"):
        rpdhmm.TrajectoryDistribution.from_frames(means, prec)


# A 6 x 6 precision whose scaled smallest eigenvalue is 9e-17: floating-point
# Cholesky succeeds or fails on it depending on how its products are rounded.
EDGE_BLOCK = np.array([
    [2.9184379546165737, -4.151198471875187, -1.0442176613452503, 1.6652981944948668,
     -2.0902451391646655, 0.4329072943744001],
    [-4.151198472001063, 15.698757144496202, 0.27703449742618835, 0.7736202153741157,
     4.108878744172662, -0.26800215582254067],
    [-1.0442176614095877, 0.2770344976880972, 2.4940134567461443, -0.20719396984379804,
     -0.2540729834773039, -1.0072666551529392],
    [1.665298194693679, 0.7736202155002818, -0.2071939697744024, 2.4526542270088925,
     -0.3329165347442781, -0.29154700951758494],
    [-2.0902451392364276, 4.10887874413852, -0.2540729831224659, -0.3329165345068142,
     5.702684333640287, -1.3833863297280231],
    [0.4329072948541086, -0.268002155941291, -1.0072666553365892, -0.29154700945471484,
     -1.3833863298072706, 0.991485342902553]])


def test_a_block_at_the_edge_of_definiteness_is_judged_alone():
    """Whether a block is refused does not depend on its neighbours: with a
    refused block after it in the same group of frames, the error names the
    edge block only if it is refused among good blocks too (one Cholesky
    decides both; a scalar one for the error had named the edge block)."""
    good, bad = np.eye(6), np.diag([-1.0, 1, 1, 1, 1, 1])
    try:
        rpdhmm.mlpg(np.zeros((8, 6)), np.stack([good] * 7 + [EDGE_BLOCK]))
        refused_alone = False
    except ValueError as e:
        assert "block 7, which is not positive definite" in str(e)
        refused_alone = True
    with pytest.raises(ValueError, match=r"block ([01]), which is not positive definite") as info:
        rpdhmm.mlpg(np.zeros((2, 6)), np.stack([EDGE_BLOCK, bad]))
    named = int(str(info.value).split("block ")[1].split(",")[0])
    assert named == (0 if refused_alone else 1)


@pytest.mark.parametrize(
    ("q", "exc", "words"),
    [
        (np.array([0, 1, 3]), ValueError, r"in \[0, 3\), got 3 at frame 2"),
        (np.array([0, -1]), ValueError, "-1 at frame 1"),
        (np.array([], dtype=int), ValueError, "at least one"),
        (np.array([[0, 1]]), ValueError, "1-D"),
        (np.array([0.0, 1.0]), TypeError, "integers"),
        ("01", TypeError, "integers"),
    ],
)
def test_bad_state_index_is_refused(q, exc, words, rng):
    sm, sprec = rng.normal(size=(3, 6)), random_spd(rng, 3, 6)
    with pytest.raises(exc, match=words) as info:
        rpdhmm.mlpg_states(sm, sprec, q)
    assert "argument 'state_index'" in str(info.value)


def test_bad_state_parameters_and_options_are_refused(rng):
    sm, sprec = rng.normal(size=(3, 6)), random_spd(rng, 3, 6)
    q = np.array([0, 1, 2])
    with pytest.raises(ValueError, match=r"argument 'state_precisions'.*\(3, 6, 6\)"):
        rpdhmm.mlpg_states(sm, sprec[:2], q)
    with pytest.raises(ValueError, match="argument 'state_means'"):
        rpdhmm.mlpg_states(sm[:, :4], sprec, q)
    with pytest.raises(ValueError, match=r"argument 'state_precisions'.*block 1"):
        rpdhmm.mlpg_states(sm, sprec * [[[1]], [[-1]], [[1]]], q)
    with pytest.raises(ValueError, match="argument 'solver'"):
        rpdhmm.mlpg_states(sm, sprec, q, solver="dense")
    with pytest.raises(ValueError, match="odd length"):
        rpdhmm.mlpg_states(sm, sprec, q, windows=[[1.0], [0.5, 0.5], [1.0]])
    dist = rpdhmm.TrajectoryDistribution.from_states(sm, sprec, q)
    with pytest.raises(ValueError, match="argument 'n'"):
        dist.sample(-1, seed=0)
    with pytest.raises(TypeError, match="argument 'seed'"):
        dist.sample(1, seed=1.5)
    with pytest.raises(ValueError, match="argument 'seed'"):
        dist.sample(1, seed=-3)
    with pytest.raises(TypeError, match="argument 'system'"):
        rpdhmm.TrajectoryDistribution(None, None)
