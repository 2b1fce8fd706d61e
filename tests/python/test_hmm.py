import itertools
import pickle

import numpy as np
import pytest

from rpdhmm import LeftToRightHMM
from rpdhmm.hmm import FORMAT_VERSION


def _trajectories(rng, n_seq, length_range=(40, 80), dim=6, noise=0.05):
    """Smooth curves with noise, features [x, Δx, Δ²x] like the paper's."""
    from rpdhmm import features

    xs, lengths = [], []
    for _ in range(n_seq):
        T = int(rng.integers(*length_range))
        s = np.linspace(0.0, 1.0, T + 2)
        m = dim // 3
        curve = np.stack([np.sin(np.pi * s * (1 + 0.3 * k)) * (1 + 0.1 * rng.normal())
                          + (k + 1) * s for k in range(m)], axis=1)
        curve += noise * rng.normal(size=curve.shape)
        xs.append(features(curve))
        lengths.append(T)
    return np.concatenate(xs), np.array(lengths)


def _random_model(rng, n, d, covariance_type, allow_skip, end_in_last_state=True):
    means = rng.normal(size=(n, d))
    if covariance_type == "full":
        a = rng.normal(size=(n, d, d)) * 0.5
        covars = a @ a.transpose(0, 2, 1) + 0.3 * np.eye(d)
    else:
        covars = rng.uniform(0.3, 1.5, size=(n, d))
    transmat = np.zeros((n, n))
    for i in range(n):
        if i == n - 1:
            transmat[i, i] = 1.0
        elif allow_skip and i + 2 < n:
            p = rng.uniform(0.2, 1.0, size=3)
            transmat[i, i:i + 3] = p / p.sum()
        else:
            a = rng.uniform(0.2, 0.8)
            transmat[i, i:i + 2] = (a, 1 - a)
    return LeftToRightHMM.from_params(means, covars, transmat, covariance_type=covariance_type,
                                      allow_skip=allow_skip,
                                      end_in_last_state=end_in_last_state)


def _log_gauss(x, mean, cov):
    d = x - mean
    cov = np.diag(cov) if cov.ndim == 1 else cov
    _, logdet = np.linalg.slogdet(cov)
    return -0.5 * (len(x) * np.log(2 * np.pi) + logdet + d @ np.linalg.solve(cov, d))


def _brute_force(model, X):
    """log-sum and max over every state path, and the best path."""
    n, T = model.n_states, len(X)
    logb = np.array([[_log_gauss(X[t], model.means_[i], model.covars_[i]) for i in range(n)]
                     for t in range(T)])
    with np.errstate(divide="ignore"):
        loga = np.log(model.transmat_)
    scores, paths = [], []
    for rest in itertools.product(range(n), repeat=T - 1):
        q = (0, *rest)
        if model.end_in_last_state and q[-1] != n - 1:
            continue
        lp = logb[0, 0] + sum(loga[q[t - 1], q[t]] + logb[t, q[t]] for t in range(1, T))
        if np.isfinite(lp):
            scores.append(lp)
            paths.append(q)
    scores = np.array(scores)
    best = int(np.argmax(scores))
    return np.logaddexp.reduce(scores), scores[best], np.array(paths[best])


@pytest.mark.parametrize("covariance_type", ["full", "diag"])
@pytest.mark.parametrize("allow_skip", [False, True])
@pytest.mark.parametrize("end_in_last_state", [True, False])
def test_forward_and_viterbi_equal_brute_force(rng, covariance_type, allow_skip,
                                               end_in_last_state):
    for n in range(1, 5):
        model = _random_model(rng, n, 2, covariance_type, allow_skip, end_in_last_state)
        for T in range(model._min_length(), 8, 2):
            X = rng.normal(size=(T, 2))
            total, best, path = _brute_force(model, X)
            for algorithm in ("forward", "forward-log"):
                ll = model.score_sequences(X, algorithm=algorithm)
                np.testing.assert_allclose(ll, [total], rtol=1e-10)
            logp, states = model.decode(X)
            np.testing.assert_allclose(logp, best, rtol=1e-10)
            np.testing.assert_array_equal(states, path)
            np.testing.assert_allclose(model.score_sequences(X, algorithm="viterbi"), [best],
                                       rtol=1e-10)
            post = model.predict_proba(X)
            np.testing.assert_allclose(post.sum(axis=1), 1.0, atol=1e-12)


def test_posteriors_equal_brute_force_marginals(rng):
    model = _random_model(rng, 3, 2, "full", True)
    X = rng.normal(size=(6, 2))
    n, T = 3, 6
    logb = np.array([[_log_gauss(X[t], model.means_[i], model.covars_[i]) for i in range(n)]
                     for t in range(T)])
    with np.errstate(divide="ignore"):
        loga = np.log(model.transmat_)
    marg = np.zeros((T, n))
    for rest in itertools.product(range(n), repeat=T - 1):
        q = (0, *rest)
        if q[-1] != n - 1:
            continue
        lp = logb[0, 0] + sum(loga[q[t - 1], q[t]] + logb[t, q[t]] for t in range(1, T))
        for t in range(T):
            marg[t, q[t]] += np.exp(lp)
    marg /= marg.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(model.predict_proba(X), marg, atol=1e-12)


@pytest.mark.parametrize("covariance_type", ["full", "diag"])
def test_em_never_decreases_and_posteriors_sum_to_one(rng, covariance_type):
    X, lengths = _trajectories(rng, 6)
    model = LeftToRightHMM(8, covariance_type, allow_skip=True, n_iter=30, tol=-np.inf)
    model.fit(X, lengths)
    h = model.em_result_.log_likelihoods
    assert h.shape == (31,) and model.em_result_.n_iter == 30
    assert not model.em_result_.converged
    assert np.all(np.diff(h) >= -1e-9 * np.abs(h[:-1]))
    assert h[-1] > h[0]
    np.testing.assert_allclose(model.score(X, lengths), h[-1], rtol=1e-12)
    post = model.predict_proba(X, lengths)
    np.testing.assert_allclose(post.sum(axis=1), 1.0, atol=1e-10)


def test_convergence_is_reported(rng):
    X, lengths = _trajectories(rng, 4)
    model = LeftToRightHMM(5, n_iter=500, tol=1e-3).fit(X, lengths)
    r = model.em_result_
    assert r.converged and 0 < r.n_iter < 500
    assert len(r.log_likelihoods) == r.n_iter + 1
    assert (r.log_likelihoods[-1] - r.log_likelihoods[-2]) / len(X) < 1e-3


def test_matches_hmmlearn_after_1_and_10_iterations(rng):
    hmm = pytest.importorskip("hmmlearn.hmm")
    X, lengths = _trajectories(rng, 9, (90, 110))
    n = 6
    # Left-to-right initial parameters from a uniform segmentation, floor off.
    init = LeftToRightHMM(n, end_in_last_state=False, n_iter=0, covar_floor=0.0)
    init.fit(X, lengths)
    for n_iter in (1, 10):
        ref = hmm.GaussianHMM(n, "full", n_iter=n_iter, tol=-np.inf, init_params="",
                              params="stmc", covars_prior=0.0, covars_weight=1.0,
                              min_covar=0.0, implementation="scaling")
        ref.startprob_ = init.startprob_.copy()
        ref.transmat_ = init.transmat_.copy()
        ref.means_ = init.means_.copy()
        ref.covars_ = init.covars_.copy()
        ref.fit(X, lengths)
        ours = LeftToRightHMM(n, end_in_last_state=False, n_iter=n_iter, tol=-np.inf,
                              covar_floor=0.0).fit(X, lengths, init=init)
        np.testing.assert_allclose(ours.score(X, lengths), ref.score(X, lengths), rtol=1e-6)
        np.testing.assert_allclose(ours.means_, ref.means_, rtol=1e-5, atol=1e-8)
        np.testing.assert_allclose(ours.transmat_, ref.transmat_, rtol=1e-5, atol=1e-10)
        np.testing.assert_allclose(ours.covars_, ref.covars_, rtol=1e-5, atol=1e-8)
        # hmmlearn's history holds the likelihoods before each M-step, as ours does.
        np.testing.assert_allclose(ours.em_result_.log_likelihoods[:-1], ref.monitor_.history,
                                   rtol=1e-6)


def _falls_back(model, X, lengths):
    """Per sequence: whether its E-step took log space, as the result reports
    it (``Posteriors.recursions``), checked against what it computed: the
    scaled posteriors of such a sequence equal log space's bit for bit, of
    any other they do not."""
    from rpdhmm import _core

    args = model._model_args("test")
    algs = (_core.ForwardAlgorithm.scaled, _core.ForwardAlgorithm.log)
    ra, rb = (_core.hmm_posteriors(*args, X, lengths, 1, g) for g in algs)
    a, b = np.asarray(ra.posteriors), np.asarray(rb.posteriors)
    assert np.asarray(rb.recursions).tolist() == [1] * len(lengths)
    ends = np.cumsum(lengths)
    same = [bool((a[e - n:e] == b[e - n:e]).all()) for n, e in zip(lengths, ends)]
    assert np.asarray(ra.recursions).tolist() == [int(s) for s in same]
    return same


def _long_place_on(frames=3000, count=4):
    """``count`` place-on demonstrations resampled to ``frames`` frames, 0.3
    px of noise: their features and lengths."""
    from rpdhmm import features
    from rpdhmm.experiments.demonstrator import Demonstrator

    person, rng = Demonstrator(0), np.random.default_rng(0)
    xs = []
    for i in range(count):
        x = person.sample("place-on", 3, id=f"p{i}").demonstration.trajectory
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
        u = np.linspace(0.0, s[-1], frames)
        y = np.column_stack([np.interp(u, s, x[:, j]) for j in range(2)])
        y[1:] += rng.normal(scale=0.3, size=(frames - 1, 2))
        xs.append(features(y))
    return np.concatenate(xs), np.array([len(f) for f in xs])


def test_matches_hmmlearn_where_the_e_step_falls_back_to_log_space():
    """Long demonstrations (3,000 frames, a fraction of a pixel apart): after
    a few iterations the scaled forward-backward no longer stands on one of
    them, and EM takes that sequence's posteriors and transition counts from
    log space. Those iterations agree with hmmlearn's log-space
    implementation to rounding."""
    hmm = pytest.importorskip("hmmlearn.hmm")
    X, lengths = _long_place_on()
    n = 10
    kw = dict(end_in_last_state=False, tol=-np.inf, covar_floor=0.0)
    init = LeftToRightHMM(n, n_iter=0, **kw).fit(X, lengths)
    before_last = LeftToRightHMM(n, n_iter=9, **kw).fit(X, lengths, init=init)
    assert any(_falls_back(before_last, X, lengths))  # the 10th E-step's log space
    ref = hmm.GaussianHMM(n, "full", n_iter=10, tol=-np.inf, init_params="", params="stmc",
                          covars_prior=0.0, covars_weight=1.0, min_covar=0.0,
                          implementation="log")
    ref.startprob_ = init.startprob_.copy()
    ref.transmat_ = init.transmat_.copy()
    ref.means_ = init.means_.copy()
    ref.covars_ = init.covars_.copy()
    ref.fit(X, lengths)
    ours = LeftToRightHMM(n, n_iter=10, **kw).fit(X, lengths, init=init)
    np.testing.assert_allclose(ours.em_result_.log_likelihoods[:-1], ref.monitor_.history,
                               rtol=1e-12)
    np.testing.assert_allclose(ours.transmat_, ref.transmat_, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours.means_, ref.means_, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(ours.covars_, ref.covars_, rtol=1e-10,
                               atol=1e-10 * np.abs(ref.covars_).max())


def _log_forward_extended(model, X):
    """log P(X | model) (paths ending anywhere) by a log-space forward pass in
    numpy's long double from the double log-densities: a reference whose
    own rounding is far below double's."""
    ld = np.longdouble
    N, D = model.means_.shape
    lb = np.empty((len(X), N))
    for i in range(N):
        chol = np.linalg.cholesky(model.covars_[i])
        z = np.linalg.solve(chol, (X - model.means_[i]).T)
        lb[:, i] = (-0.5 * (z ** 2).sum(0) - np.log(np.diag(chol)).sum()
                    - 0.5 * D * np.log(2 * np.pi))
    with np.errstate(divide="ignore"):
        log_a = np.log(model.transmat_).astype(ld)
    lb = lb.astype(ld)
    la = np.full(N, -np.inf, dtype=ld)
    la[0] = lb[0, 0]
    for t in range(1, len(X)):
        M = la[:, None] + log_a
        mx = M.max(0)
        live = np.isfinite(mx)
        mx = np.where(live, mx, 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            la = np.where(live, mx + np.log(np.exp(M - mx).sum(0)), -np.inf) + lb[t]
    mx = la.max()
    return mx + np.log(np.exp(la - mx).sum())


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="no extended long double")
def test_log_space_scores_keep_their_precision_on_long_sequences():
    """The streaming log-space score of one 30,000-frame demonstration (log P
    about -6e4) agrees with an extended-precision reference to 1e-14, as
    the scaled recursion and the normalised log-space forward pass do: each
    row is taken less its maximum, so its sums do not carry |log P|."""
    from rpdhmm import _core

    X, lengths = _long_place_on(frames=30_000, count=1)
    model = LeftToRightHMM(10, n_iter=3, end_in_last_state=False).fit(X, lengths)
    (p,) = model._model_args("test")
    ref = _log_forward_extended(model, X)
    log, scaled = _core.ForwardAlgorithm.log, _core.ForwardAlgorithm.scaled
    for ll in (_core.hmm_log_likelihoods(p, X, lengths, 1, log)[0],
               _core.hmm_posteriors(p, X, lengths, 1, log).log_likelihoods[0],
               _core.hmm_log_likelihoods(p, X, lengths, 1, scaled)[0]):
        assert abs(float((ll - ref) / ref)) < 1e-14


def test_scores_of_sequences_held_apart_equal_those_of_their_concatenation(rng):
    """_core.hmm_log_likelihoods_of (the learner's scoring, no concatenation):
    the values of hmm_log_likelihoods bit for bit, for views and copies, both
    algorithms, 3,000-frame sequences among them; every bad element named."""
    from rpdhmm import _core

    problems = ((*_trajectories(rng, 7, (40, 80)), 5),
                (*_long_place_on(frames=3000, count=2), 10))
    for X, lengths, n in problems:
        model = LeftToRightHMM(n, n_iter=4, end_in_last_state=False).fit(X, lengths)
        (p,) = model._model_args("test")
        views = np.split(X, np.cumsum(lengths)[:-1])
        strided = [np.repeat(v, 2, axis=0)[::2] for v in views]  # not C-contiguous
        assert not strided[0].flags.c_contiguous
        for alg in (_core.ForwardAlgorithm.scaled, _core.ForwardAlgorithm.log):
            whole = _core.hmm_log_likelihoods(p, X, lengths, 1, alg)
            for seqs, threads in ((views, 1), (strided, 2), ([v.copy() for v in views], 3)):
                np.testing.assert_array_equal(
                    _core.hmm_log_likelihoods_of(p, seqs, threads, alg), whole)
    X, lengths = _trajectories(rng, 3, (40, 80))
    (p,) = LeftToRightHMM(5).fit(X, lengths)._model_args("test")  # paths end in state 5
    views = np.split(X, np.cumsum(lengths)[:-1])
    class Interrupting:  # an interrupt while converting goes on as it came
        def __array__(self, *args, **kwargs):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _core.hmm_log_likelihoods_of(p, [views[0], Interrupting()])
    for bad, words in (([], "at least one sequence"),
                       ([views[0], views[1][:, :3]], "for sequence 1"),
                       ([views[0][:3]], "3 frames in sequence 0"),
                       ([views[0], np.full((50, 6), np.nan)], "row 0 of sequence 1"),
                       ([views[0], "x"], "str at position 1"),
                       ("ab", "got str"),
                       ([views[0], np.full((50, 6), "a")], "ndarray of dtype <U1 at position 1"),
                       ([views[0].ravel()], r"ndarray of shape \(\d+,\) at position 0"),
                       ([[1.0] * 6], r"list of shape \(6,\) as an array, at position 0"),
                       ([views[0], None], "NoneType of shape"),
                       ([np.full((50, 6), "x")], r"position 0 \(could not convert")):
        with pytest.raises(ValueError, match=words):
            _core.hmm_log_likelihoods_of(p, bad)


def test_em_counts_the_sequences_it_computed_in_log_space(rng, tmp_path):
    """EmResult.log_space_esteps: the sequence E-steps of a fit (and of each
    leave-one-out fold) that took log space; none on short sequences close to
    the model, some on the long demonstrations where the scaled recursion
    does not stand."""
    from rpdhmm import _core

    def fit(X, lengths, n_iter, **kw):
        init = LeftToRightHMM(10, n_iter=0, **kw).fit(X, lengths)
        args = init._model_args("test")
        options = _core.EmOptions(n_iter=n_iter, tol=-np.inf, covar_floor=0.0, n_threads=1)
        return (_core.hmm_fit_em(*args, X, lengths, options),
                _core.hmm_leave_one_out(*args, X, lengths, options))

    kw = dict(end_in_last_state=False, tol=-np.inf, covar_floor=0.0)
    X, lengths = _long_place_on()
    r, folds = fit(X, lengths, 9, **kw)
    passes = len(r.log_likelihoods)
    assert 1 <= r.log_space_esteps <= passes * len(lengths)
    assert sum(f.log_space_esteps for f in folds) >= 1
    # The passes under the models after 0, 1 and 2 M-steps keep every
    # sequence scaled; some pass of a five-step fit does not.
    assert fit(X, lengths, 2, **kw)[0].log_space_esteps == 0
    assert fit(X, lengths, 5, **kw)[0].log_space_esteps >= 1

    # The model's em_result_ carries it, through save and load.
    model = LeftToRightHMM(10, n_iter=9, **kw).fit(
        X, lengths, init=LeftToRightHMM(10, n_iter=0, **kw).fit(X, lengths))
    assert model.em_result_.log_space_esteps == r.log_space_esteps
    path = tmp_path / "m.npz"
    model.save(path)
    assert LeftToRightHMM.load(path).em_result_.log_space_esteps == r.log_space_esteps

    Xs, ls = _trajectories(rng, 6, (60, 90))
    r, folds = fit(Xs, ls, 5)
    assert r.log_space_esteps == 0
    assert [f.log_space_esteps for f in folds] == [0] * len(ls)


def test_eighteen_states_from_two_sequences_stay_positive_definite(rng):
    X, lengths = _trajectories(rng, 2, (95, 105))
    model = LeftToRightHMM(18).fit(X, lengths)
    assert np.all(np.linalg.eigvalsh(model.covars_) > 0)
    assert np.all(model.durations_ >= 1)
    assert np.isfinite(model.score(X, lengths))


def test_covariance_floor_is_relative_to_feature_variance(rng):
    X, lengths = _trajectories(rng, 2, (95, 105))
    floor = 1e-2
    model = LeftToRightHMM(18, covar_floor=floor).fit(X, lengths)
    s = 1.0 / np.sqrt(X.var(axis=0))
    scaled = s[None, :, None] * model.covars_ * s[None, None, :]
    assert np.linalg.eigvalsh(scaled).min() >= floor * (1 - 1e-9)
    diag = LeftToRightHMM(18, "diag", covar_floor=floor).fit(X, lengths)
    assert np.all(diag.covars_ >= floor * X.var(axis=0) * (1 - 1e-12))


def test_one_million_frames_have_a_finite_likelihood(rng):
    T = 1_000_000
    X = np.repeat(rng.normal(size=(10, 6)), T // 10, axis=0) + rng.normal(size=(T, 6))
    model = LeftToRightHMM(10, n_iter=2, tol=-np.inf).fit(X)
    ll = model.score_sequences(X)
    assert ll.shape == (1,) and np.isfinite(ll[0])
    np.testing.assert_allclose(ll[0], model.em_result_.log_likelihoods[-1], rtol=1e-12)
    assert np.isfinite(model.score_sequences(X, algorithm="viterbi")[0])


def _scaled_and_log(model, X, lengths):
    """Forward scores and E-step log-likelihoods, scaled and in log space."""
    from rpdhmm import _core

    args = model._model_args("test")
    algs = (_core.ForwardAlgorithm.scaled, _core.ForwardAlgorithm.log)
    scores = [_core.hmm_log_likelihoods(*args, X, lengths, 1, a) for a in algs]
    esteps = [_core.hmm_posteriors(*args, X, lengths, 1, a).log_likelihoods for a in algs]
    return scores, esteps


def _assert_same_as_log_space(model, X, lengths, what):
    (s, s_log), (e, e_log) = _scaled_and_log(model, X, lengths)
    for name, a, b in (("score", s, s_log), ("E-step", e, e_log)):
        rel = np.abs(a - b) / np.maximum(1.0, np.abs(b))
        assert rel.max() <= 1e-12, f"{what}: scaled {name} {a[rel.argmax()]} vs log space " \
                                   f"{b[rel.argmax()]}"


def test_scaled_recursion_equals_log_space_on_data_far_from_the_model():
    """Models fitted to smooth data, scored on that data with noise up to 6x its
    spread: paths whose scaled values underflow and that later dominate must
    send the sequence to log space (the weak-node bound), never lose or invent
    mass. The kernel without that bound was off on about 1 % of these
    sequences, by up to 290 % of the log-likelihood."""
    rng = np.random.default_rng(11)
    fitted = 0
    for _ in range(150):
        n = int(rng.integers(1, 25))  # above 20 states, the kernel without AVX2's recursions
        d = int(rng.choice([1, 2, 3, 6]))
        skip, end = bool(rng.random() < 0.5), bool(rng.random() < 0.5)
        minlen = (1 + n // 2) if skip else n
        lengths = rng.integers(minlen + 2, minlen + 60, 2)
        X = rng.standard_normal((lengths.sum(), d)) + np.linspace(0, 5, lengths.sum())[:, None]
        m = LeftToRightHMM(n_states=n, covariance_type="full", allow_skip=skip,
                           end_in_last_state=end, n_iter=3, n_threads=1)
        try:
            m.fit(X, lengths)
        except ValueError:  # too few frames per state for a covariance
            continue
        fitted += 1
        for noise in (0.0, 0.5, 2.0, 6.0):
            Y = np.ascontiguousarray(X + rng.standard_normal(X.shape) * noise)
            _assert_same_as_log_space(m, Y, lengths, f"N={n} D={d} noise={noise}")
    assert fitted > 100


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_scaled_recursion_equals_log_space_around_outlying_frames(seed):
    """Two outlying frames mid-sequence, which only the last state explains
    well: the lost paths of the states the data return to must not come back
    with the mass of a flushed exponential (seeds 1 and 2 were 2,069 and 3,003
    nats too high without the weak-node bound)."""
    rng = np.random.default_rng(seed)
    n, d = 6, 3
    means = rng.standard_normal((n, d))
    means[:, 0] = 10.0 * np.arange(n)
    a = rng.standard_normal((n, d, d)) * 0.5
    covars = a @ a.transpose(0, 2, 1) + 0.3 * np.eye(d)
    transmat = np.zeros((n, n))
    for i in range(n):
        if i == n - 1:
            transmat[i, i] = 1.0
        else:
            stay = rng.uniform(0.2, 0.8)
            transmat[i, i], transmat[i, i + 1] = stay, 1.0 - stay
    m = LeftToRightHMM.from_params(means=means, covars=covars, transmat=transmat,
                                   covariance_type="full", end_in_last_state=True,
                                   allow_skip=False)
    X = rng.standard_normal((60, d))
    X[:, 0] += 10.0 * (np.arange(60) // 10)
    X[30, 0], X[31, 1] = 1e4, -3e3
    _assert_same_as_log_space(m, X, np.array([60]), f"seed {seed}")


@pytest.mark.parametrize(("var", "far"), [(1e-4, 100.0), (1e-6, 1e3), (1e-6, 1e5)])
def test_log_space_posteriors_keep_their_precision_far_from_the_model(var, far):
    """Ten frames far from every state (log P down to -5e16) send the sequence
    to log space; its posteriors still sum to one and stay in [0, 1] (the
    unnormalised recursion lost |log P| eps: rows summing to 1.13)."""
    means = np.array([[0.0], [1.0], [2.0]])
    A = np.array([[0.9, 0.1, 0], [0, 0.9, 0.1], [0, 0, 1.0]])
    m = LeftToRightHMM.from_params(means=means, covars=np.full((3, 1), var), transmat=A,
                                   covariance_type="diag")
    rng = np.random.default_rng(0)
    X = means[np.repeat([0, 1, 2], 20)] + np.sqrt(var) * rng.normal(size=(60, 1))
    X[30:40] = -far
    p = m.predict_proba(X)
    assert np.abs(p.sum(axis=1) - 1).max() <= 1e-12
    assert p.min() >= 0 and p.max() <= 1 + 1e-15
    # frames 30-39 are closest to state 0: the likely paths stay there from
    # frame 0 (state 0 on frames 20-29 costs far less than state 1 on the far
    # frames), then pass through state 1 to state 2
    assert (p[20:40].argmax(axis=1) == 0).all() and (p[41:].argmax(axis=1) == 2).all()


def test_durations_are_mean_viterbi_durations(rng):
    means = np.array([[0.0], [10.0], [20.0]])
    model = LeftToRightHMM.from_params(means, np.ones((3, 1)),
                                       [[0.8, 0.2, 0], [0, 0.8, 0.2], [0, 0, 1]],
                                       covariance_type="diag")
    X = np.array([0, 0, 0, 10, 10, 20, 0, 0, 10, 10, 10, 20, 0, 10, 20, 20], float)[:, None]
    lengths = [6, 6, 4]
    np.testing.assert_array_equal(model.viterbi_durations(X, lengths),
                                  [[3, 2, 1], [2, 3, 1], [1, 1, 2]])
    fitted = LeftToRightHMM(3, "diag", n_iter=0).fit(X, lengths, init=model)
    np.testing.assert_allclose(fitted.durations_, [2.0, 2.0, 4 / 3])
    np.testing.assert_array_equal(fitted.generation_durations(), [2, 2, 1])
    np.testing.assert_array_equal(fitted.state_sequence(), [0, 0, 1, 1, 2])


def test_result_does_not_depend_on_threads(rng):
    X, lengths = _trajectories(rng, 13)
    a = LeftToRightHMM(7, n_iter=15, tol=-np.inf, n_threads=1).fit(X, lengths)
    b = LeftToRightHMM(7, n_iter=15, tol=-np.inf, n_threads=3).fit(X, lengths)
    np.testing.assert_allclose(a.em_result_.log_likelihoods, b.em_result_.log_likelihoods,
                               rtol=1e-12)
    np.testing.assert_allclose(a.means_, b.means_, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.covars_, b.covars_, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.transmat_, b.transmat_, rtol=1e-12, atol=1e-12)
    b.n_threads = -1
    np.testing.assert_allclose(a.score_sequences(X, lengths), b.score_sequences(X, lengths),
                               rtol=1e-12)


def test_warm_start_and_init_continue_em(rng):
    X, lengths = _trajectories(rng, 5)
    full = LeftToRightHMM(6, n_iter=10, tol=-np.inf).fit(X, lengths)
    half = LeftToRightHMM(6, n_iter=5, tol=-np.inf, warm_start=True).fit(X, lengths)
    half.fit(X, lengths)
    np.testing.assert_allclose(half.means_, full.means_, rtol=1e-10, atol=1e-12)
    again = LeftToRightHMM(6, n_iter=5, tol=-np.inf).fit(X, lengths)
    again = LeftToRightHMM(6, n_iter=5, tol=-np.inf).fit(X, lengths, init=again)
    np.testing.assert_allclose(again.covars_, full.covars_, rtol=1e-10, atol=1e-12)


def test_leave_one_out_is_the_m_step_of_the_other_sequences(rng):
    """Model l equals a numpy M-step on the others' posteriors under the full model."""
    X, lengths = _trajectories(rng, 5)
    full = LeftToRightHMM(4, n_iter=20, covar_floor=0.0).fit(X, lengths)
    folds = full.leave_one_out(X, lengths)
    assert len(folds) == 5
    starts = np.concatenate([[0], np.cumsum(lengths)])
    for l, fold in enumerate(folds):
        keep = np.concatenate([np.arange(starts[j], starts[j + 1]) for j in range(5) if j != l])
        Xo, lo = X[keep], np.delete(lengths, l)
        gamma = full.predict_proba(Xo, lo)
        occ = gamma.sum(axis=0)
        means = gamma.T @ Xo / occ[:, None]
        np.testing.assert_allclose(fold.means_, means, rtol=1e-8, atol=1e-8)
        for i in range(4):
            d = Xo - means[i]
            np.testing.assert_allclose(fold.covars_[i], (gamma[:, i, None] * d).T @ d / occ[i],
                                       rtol=1e-7, atol=1e-9)
        # Without skips every path leaves states 1..N-1 exactly once per sequence.
        stay = (occ[:-1] - len(lo)) / occ[:-1]
        np.testing.assert_allclose(np.diag(fold.transmat_)[:-1], stay, rtol=1e-9)
        assert fold.em_result_.n_iter == 1 and not hasattr(fold, "durations_")
    # Refinement: n_iter more EM iterations on the others, as fit() from the full model.
    refined = full.leave_one_out(X, lengths, n_iter=3, tol=-np.inf)[2]
    keep = np.concatenate([np.arange(starts[j], starts[j + 1]) for j in range(5) if j != 2])
    direct = LeftToRightHMM(4, n_iter=4, tol=-np.inf, covar_floor=0.0).fit(
        X[keep], np.delete(lengths, 2), init=full)
    np.testing.assert_allclose(refined.means_, direct.means_, rtol=1e-8, atol=1e-8)
    assert refined.em_result_.n_iter == 4


def test_leave_one_out_refuses_one_sequence_and_bad_options(rng):
    X, lengths = _trajectories(rng, 3)
    model = LeftToRightHMM(3, n_iter=3).fit(X, lengths)
    with pytest.raises(ValueError, match="at least 2 sequences"):
        model.leave_one_out(X[: lengths[0]])
    with pytest.raises(ValueError, match="n_iter"):
        model.leave_one_out(X, lengths, n_iter=-1)
    with pytest.raises(ValueError, match="tol"):
        model.leave_one_out(X, lengths, tol=float("nan"))
    with pytest.raises(AttributeError, match="not fitted"):
        LeftToRightHMM(3).leave_one_out(X, lengths)


def test_sklearn_clone_and_params():
    base = pytest.importorskip("sklearn.base")
    model = LeftToRightHMM(14, "diag", allow_skip=True, n_iter=7, covar_floor=1e-2)
    clone = base.clone(model)
    assert clone.get_params() == model.get_params()
    assert clone is not model
    clone.set_params(n_states=6)
    assert clone.n_states == 6 and model.n_states == 14
    assert "n_states" in repr(model) or "14" in repr(model)
    with pytest.raises(ValueError, match="unknown parameter"):
        model.set_params(n_components=3)


def test_pickle_and_save_load_round_trip(rng, tmp_path):
    X, lengths = _trajectories(rng, 3)
    model = LeftToRightHMM(5, allow_skip=True, n_iter=5).fit(X, lengths)
    for other in (pickle.loads(pickle.dumps(model)), None):
        if other is None:
            path = tmp_path / "model.npz"
            model.save(path)
            other = LeftToRightHMM.load(path)
        assert other.get_params() == model.get_params()
        for name in ("startprob_", "transmat_", "means_", "covars_", "durations_"):
            np.testing.assert_array_equal(getattr(other, name), getattr(model, name))
        np.testing.assert_array_equal(other.em_result_.log_likelihoods,
                                      model.em_result_.log_likelihoods)
        assert other.score(X, lengths) == model.score(X, lengths)


def test_load_refuses_newer_or_foreign_files(tmp_path, rng):
    X, lengths = _trajectories(rng, 2)
    model = LeftToRightHMM(4, n_iter=2).fit(X, lengths)
    path = tmp_path / "m.npz"
    model.save(path)
    data = dict(np.load(path))
    data["format_version"] = np.array(FORMAT_VERSION + 1)
    np.savez(tmp_path / "newer.npz", **data)
    with pytest.raises(ValueError, match="newer rpdhmm"):
        LeftToRightHMM.load(tmp_path / "newer.npz")
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match=r"written by LeftToRightHMM\.save"):
        LeftToRightHMM.load(tmp_path / "foreign.npz")


@pytest.mark.parametrize(
    ("make", "exc", "words"),
    [
        (lambda X, L: LeftToRightHMM(0).fit(X, L), ValueError,
         "'n_states': expected an integer >= 1"),
        (lambda X, L: LeftToRightHMM(2.5).fit(X, L), TypeError, "'n_states'"),
        (lambda X, L: LeftToRightHMM(4, "spherical").fit(X, L), ValueError, "'full' or 'diag'"),
        (lambda X, L: LeftToRightHMM(4).fit(X, [10, 10]), ValueError, r"sum to len\(X\) = 30"),
        (lambda X, L: LeftToRightHMM(4).fit(X, [27, 3]), ValueError,
         "at least 4 frames .* 3 frames in sequence 1"),
        (lambda X, L: LeftToRightHMM(4).fit(X, [30, 0]), ValueError, "positive lengths"),
        (lambda X, L: LeftToRightHMM(4).fit(X, [[15, 15]]), ValueError, "1-D array"),
        (lambda X, L: LeftToRightHMM(4).fit(X, [15.5, 14.5]), TypeError, "integer sequence"),
        (lambda X, L: LeftToRightHMM(4).fit(X[:, 0], L), ValueError, "2-D array"),
        (lambda X, L: LeftToRightHMM(4).fit(np.where(np.arange(30)[:, None] == 7, np.nan, X), L),
         ValueError, "finite values"),
        (lambda X, L: LeftToRightHMM(4).fit(X.astype(str), L), TypeError, "real numbers"),
        (lambda X, L: LeftToRightHMM(4, covar_floor=-1).fit(X, L), ValueError, "covar_floor"),
        (lambda X, L: LeftToRightHMM(4, tol=np.nan).fit(X, L), ValueError, "'tol'"),
        (lambda X, L: LeftToRightHMM(4, n_threads=0).fit(X, L), ValueError, "'n_threads'"),
        (lambda X, L: LeftToRightHMM(4, n_iter=-1).fit(X, L), ValueError, "'n_iter'"),
        (lambda X, L: LeftToRightHMM(4).fit(np.ones((30, 2)), L), ValueError,
         "feature that varies"),
    ],
)
def test_bad_input_is_refused_with_clear_messages(rng, make, exc, words):
    X = rng.normal(size=(30, 2))
    with pytest.raises(exc, match=words) as info:
        make(X, [15, 15])
    assert str(info.value).startswith("rpdhmm.")


def test_bad_models_and_scoring_input_are_refused(rng):
    model = _random_model(rng, 4, 2, "full", False)
    X = rng.normal(size=(10, 2))
    with pytest.raises(ValueError, match=r"'X': expected a \(T, 2\) array"):
        model.score(rng.normal(size=(10, 3)))
    with pytest.raises(ValueError, match="at least 4 frames"):
        model.score(X[:3])
    with pytest.raises(ValueError, match="'algorithm'"):
        model.score_sequences(X, algorithm="backward")
    bad = model.covars_.copy()
    bad[2] = [[1.0, 2.0], [2.0, 1.0]]
    with pytest.raises(ValueError, match="not positive definite for state 2"):
        LeftToRightHMM.from_params(model.means_, bad, model.transmat_)
    tm = model.transmat_.copy()
    tm[0, 2], tm[0, 0] = 0.1, tm[0, 0] - 0.1
    with pytest.raises(ValueError, match=r"transmat\[0, 2\]"):
        LeftToRightHMM.from_params(model.means_, model.covars_, tm)
    tm = model.transmat_.copy()
    tm[1, 1] += 0.3
    with pytest.raises(ValueError, match="sum to 1"):
        LeftToRightHMM.from_params(model.means_, model.covars_, tm)
    with pytest.raises(ValueError, match=r"shape \(4, 2, 2\)"):
        LeftToRightHMM.from_params(model.means_, model.covars_[:3], model.transmat_)
    with pytest.raises(AttributeError, match="not fitted"):
        LeftToRightHMM(3).score(X)
    skip = _random_model(rng, 4, 2, "full", True)
    assert np.isfinite(skip.score(X[:3]))  # 1 -> 3 -> 4


def test_fit_without_durations_skips_only_the_viterbi_pass():
    rng = np.random.default_rng(3)
    X = np.cumsum(rng.normal(size=(120, 2)), axis=0)
    a = LeftToRightHMM(4, n_iter=5).fit(X, [60, 60])
    b = LeftToRightHMM(4, n_iter=5).fit(X, [60, 60], durations=False)
    np.testing.assert_array_equal(a.means_, b.means_)
    assert hasattr(a, "durations_") and not hasattr(b, "durations_")
    with pytest.raises(AttributeError, match="durations_"):
        b.generation_durations()


def test_lengths_whose_sum_overflows_are_refused(rng):
    # (2^62, 2^62, 2^62, 2^62 + 10) sums to 10 in int64: it used to pass the
    # check, and the kernels then read far past the end of X (a segfault).
    model = _random_model(rng, 2, 2, "full", False)
    X = rng.normal(size=(10, 2))
    big = 2**62
    with pytest.raises(ValueError, match=r"'lengths': expected lengths that sum to len\(X\) = 10"):
        model.score(X, [big, big, big, big + 10])
    with pytest.raises(TypeError, match="'lengths'"):
        model.score(X, [np.inf, 5.0])


def test_kernel_refuses_lengths_whose_sum_overflows(tmp_path):
    """The compiled kernel checks too (in a subprocess: a regression would crash)."""
    import subprocess
    import sys

    script = (
        "import numpy as np, rpdhmm\n"
        "from rpdhmm import _core\n"
        "m = rpdhmm.LeftToRightHMM.from_params(np.zeros((2, 2)), np.stack([np.eye(2)] * 2),\n"
        "                                      [[0.5, 0.5], [0.0, 1.0]])\n"
        "big = 2**62\n"
        "try:\n"
        "    _core.hmm_log_likelihoods(*m._model_args('t'), np.zeros((10, 2)),\n"
        "                              np.array([big, big, big, big + 10]), 1,\n"
        "                              _core.ForwardAlgorithm.scaled)\n"
        "except ValueError as e:\n"
        "    print('refused:', e)\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "refused:" in proc.stdout and "sum to len(X) = 10" in proc.stdout


def test_from_params_names_empty_means():
    with pytest.raises(ValueError, match=r"'means': expected an \(N, D\) array with N >= 1"):
        LeftToRightHMM.from_params(np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros((0, 0)))


@pytest.mark.parametrize(
    ("damage", "words"),
    [
        (lambda b: b[: len(b) // 2], "cannot be read"),
        (lambda b: b[:10], "cannot be read"),
        (lambda b: b"", "cannot be read"),
        (lambda b: b"not an archive\n", "cannot be read"),
        (lambda b: b[:200] + bytes(x ^ 0xA5 for x in b[200:260]) + b[260:], "'path'"),
    ],
    ids=["half", "10-bytes", "empty", "text", "corrupted"],
)
def test_load_refuses_damaged_files(rng, tmp_path, damage, words):
    X, lengths = _trajectories(rng, 2)
    path = tmp_path / "m.npz"
    LeftToRightHMM(3, n_iter=2).fit(X, lengths).save(path)
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(ValueError, match=words) as info:
        LeftToRightHMM.load(path)
    assert str(info.value).startswith("rpdhmm.LeftToRightHMM.load:")


def test_load_refuses_missing_and_malformed_arrays(rng, tmp_path):
    X, lengths = _trajectories(rng, 2)
    path = tmp_path / "m.npz"
    LeftToRightHMM(3, n_iter=2).fit(X, lengths).save(path)
    good = dict(np.load(path))
    for key in ("format_version", "params", "means", "covars", "transmat", "startprob"):
        arrays = {k: v for k, v in good.items() if k != key}
        np.savez(tmp_path / "x.npz", **arrays)
        with pytest.raises(ValueError, match=f"without {key}"):
            LeftToRightHMM.load(tmp_path / "x.npz")
    for key, value, words in [("params", np.array("[1, 2]"), "'params'"),
                              ("params", np.array("{bad"), "'params'"),
                              ("format_version", np.array("1"), "'format_version'"),
                              ("durations", np.array([1.0, np.nan, 2.0]), "'durations'"),
                              ("durations", np.ones(5), "'durations'"),
                              ("em_n_iter", np.array("x"), "'em_n_iter'"),
                              ("em_log_space_esteps", np.array(-1), "'em_log_space_esteps'"),
                              ("em_log_space_esteps", np.array(2.5), "'em_log_space_esteps'")]:
        np.savez(tmp_path / "x.npz", **dict(good, **{key: value}))
        with pytest.raises(ValueError, match=words):
            LeftToRightHMM.load(tmp_path / "x.npz")
    np.save(tmp_path / "a.npy", np.zeros(3))
    with pytest.raises(ValueError, match=r"\.npy array"):
        LeftToRightHMM.load(tmp_path / "a.npy")
    with pytest.raises(FileNotFoundError):
        LeftToRightHMM.load(tmp_path / "none.npz")


@pytest.mark.parametrize("n_iter", [0, 1, 3])
def test_em_without_the_final_estep(rng, n_iter):
    """EmOptions(final_estep=False) gives the same parameters and drops only
    the score of the returned model (the last entry of the history) when the
    run reaches n_iter M-steps; with n_iter = 0 nothing is dropped."""
    from rpdhmm import _core

    X, lengths = _trajectories(rng, 5)
    init = _core.hmm_uniform_segmentation(X, lengths, 4, _core.CovarianceType.full, False, True,
                                          1e-3)
    runs = {}
    for final in (True, False):
        options = _core.EmOptions(n_iter=n_iter, tol=-np.inf, final_estep=final)
        assert options.final_estep is final and f"final_estep={final}" in repr(options)
        runs[final] = _core.hmm_fit_em(init, X, lengths, options)
    a, b = runs[True], runs[False]
    for name in ("means", "covars", "transitions"):
        np.testing.assert_array_equal(getattr(a.params, name), getattr(b.params, name))
    assert a.n_iter == b.n_iter == n_iter and not a.converged and not b.converged
    assert a.log_likelihoods.shape == (n_iter + 1,)
    assert b.log_likelihoods.shape == (max(n_iter, 1),)
    np.testing.assert_array_equal(b.log_likelihoods, a.log_likelihoods[:max(n_iter, 1)])
    assert _core.EmOptions().final_estep is True


@pytest.mark.parametrize("bad", [0, 1, None, "no"])
def test_em_final_estep_takes_only_a_bool(bad):
    from rpdhmm import _core

    with pytest.raises(TypeError, match="final_estep"):
        _core.EmOptions(n_iter=1, final_estep=bad)
    options = _core.EmOptions()
    with pytest.raises(TypeError, match="final_estep"):
        options.final_estep = bad
    assert options.final_estep is True
    with pytest.raises(TypeError):
        _core.EmOptions(1, 1e-4, 1e-3, 1, False)  # keyword only
    options.final_estep = np.bool_(False)
    assert options.final_estep is False
