"""Property-based tests (hypothesis) of the invariants the library promises:

* the banded generator (eq. 24) equals a dense solve of the same system, for
  random windows, dimensions, lengths and precisions, per frame and per state;
* frames: world -> intrinsic -> world is the identity, R is orthogonal, and the
  feature transform equals the features of the transformed trajectory;
* Baum-Welch never decreases the log-likelihood;
* Model.save -> Model.load, LeftToRightHMM.save -> load and the dataset files
  give back exactly the same numbers.

Every example runs a dense or brute-force reference, so the counts are kept
small; the inputs tried are recorded for docs/reliability.md
(``RPDHMM_RELIABILITY_STATS``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from reliability_stats import Counter

import rpdhmm

PROFILE = settings(max_examples=60, deadline=None, derandomize=True,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.fixture(scope="module")
def counters():
    made: dict[str, Counter] = {}

    def get(name: str) -> Counter:
        return made.setdefault(name, Counter("properties", name))

    yield get
    for c in made.values():
        c.write()


# --------------------------------------------------------------------------- generator


def _window(draw, half_width: int) -> list[float]:
    coefs = draw(st.lists(st.floats(-1.0, 1.0, allow_subnormal=False), min_size=2 * half_width + 1,
                          max_size=2 * half_width + 1))
    return [float(c) for c in coefs]


@st.composite
def generator_problems(draw):
    m = draw(st.integers(1, 3))
    n_delta = draw(st.integers(0, 2))
    windows = [[1.0]] + [_window(draw, draw(st.integers(1, 2))) for _ in range(n_delta)]
    K = len(windows)
    Lp = max((len(w) - 1) // 2 for w in windows)
    F = draw(st.integers(1, 14))
    full = draw(st.booleans())
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    scale = 10.0 ** draw(st.integers(-3, 6))  # coordinates up to the millions
    means = rng.normal(size=(F, K * m)) * scale
    if full:
        a = rng.normal(size=(F, K * m, K * m))
        ridge = draw(st.sampled_from([1e-3, 0.3, 2.0]))
        prec = a @ np.swapaxes(a, 1, 2) / (K * m) + ridge * np.eye(K * m)
    else:
        prec = rng.uniform(0.05, 3.0, size=(F, K * m))
    return windows, means, prec, F + 2 * Lp, m


def _dense_w(windows, T, m):
    K = len(windows)
    Lp = max((len(w) - 1) // 2 for w in windows)
    F = T - 2 * Lp
    W = np.zeros((F * K * m, T * m))
    for i in range(F):
        for k, win in enumerate(windows):
            L = (len(win) - 1) // 2
            for tau, c in zip(range(-L, L + 1), win):
                t = Lp + i + tau
                for d in range(m):
                    W[(i * K + k) * m + d, t * m + d] += c
    return W


@PROFILE
@given(generator_problems())
def test_generator_equals_dense_solve(counters, problem):
    counters("generator equals dense solve").tick()
    windows, means, prec, T, m = problem
    W = _dense_w(windows, T, m)
    P = np.zeros((W.shape[0], W.shape[0]))
    Km = prec.shape[1]
    for i in range(prec.shape[0]):
        block = prec[i] if prec.ndim == 3 else np.diag(prec[i])
        P[i * Km:(i + 1) * Km, i * Km:(i + 1) * Km] = block
    A = W.T @ P @ W
    b = W.T @ P @ means.ravel()
    assume(np.linalg.cond(A) < 1e10)
    ref = np.linalg.solve(A, b).reshape(T, m)
    x = rpdhmm.mlpg(means, prec, windows)
    tol = 1e-7 * max(1.0, np.abs(ref).max())
    np.testing.assert_allclose(x, ref, rtol=1e-7, atol=tol)
    dist = rpdhmm.TrajectoryDistribution.from_frames(means, prec, windows)
    cov = np.linalg.inv(A)
    expect = np.stack([cov[t * m:(t + 1) * m, t * m:(t + 1) * m] for t in range(T)])
    np.testing.assert_allclose(dist.covariance_blocks(), expect, rtol=1e-6,
                               atol=1e-9 * np.abs(expect).max())
    np.testing.assert_array_equal(dist.mean, x)


@PROFILE
@given(generator_problems(), st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_state_indexed_generator_equals_per_frame(counters, problem, n_states, seed):
    counters("state-indexed generator equals per-frame").tick()
    windows, means, prec, _, _ = problem
    rng = np.random.default_rng(seed)
    n = min(n_states, means.shape[0])
    q = np.sort(rng.integers(0, n, size=means.shape[0]))
    try:
        x_frames = rpdhmm.mlpg(means[:n][q], prec[:n][q], windows)
    except ValueError as err:  # an undetermined system: refused by both, in the same words
        with pytest.raises(ValueError) as info:
            rpdhmm.mlpg_states(means[:n], prec[:n], q, windows)
        assert "singular" in str(err) and "singular" in str(info.value)
        return
    x_states = rpdhmm.mlpg_states(means[:n], prec[:n], q, windows)
    np.testing.assert_allclose(x_states, x_frames, rtol=1e-10,
                               atol=1e-10 * max(1.0, np.abs(x_frames).max()))


# --------------------------------------------------------------------------- frames

coordinate = st.floats(-2e6, 2e6, allow_nan=False, allow_subnormal=False)


@st.composite
def frame_problems(draw):
    m = draw(st.sampled_from([2, 3]))
    kind = draw(st.sampled_from(rpdhmm.FRAME_TYPES))
    point = st.lists(coordinate, min_size=m, max_size=m)
    x_first, x_ref, center = draw(point), draw(point), draw(point)
    if kind in ("C5", "C6"):  # two references
        x_ref = [x_ref, draw(point)]
    T = draw(st.integers(3, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    traj = np.asarray(x_first) + np.random.default_rng(seed).normal(size=(T, m)).cumsum(0) * 10
    return kind, np.asarray(x_first), np.asarray(x_ref), np.asarray(center), traj


@PROFILE
@given(frame_problems())
def test_frame_round_trips(counters, problem):
    counters("frame round trips").tick()
    kind, x_first, x_ref, center, traj = problem
    frame = rpdhmm.make_frame(kind, x_first, x_ref, center)
    if not frame.valid:  # a degenerate C2 or C6 candidate: refused by every transform
        assert kind in ("C2", "C6")
        with pytest.raises(ValueError, match="degenerate"):
            rpdhmm.to_intrinsic(traj, frame)
        return
    R = frame.R
    np.testing.assert_allclose(R.T @ R, np.eye(len(x_first)), atol=1e-12)
    assert np.isclose(abs(np.linalg.det(R)), 1.0)
    scale = max(1.0, np.abs(traj).max(), np.abs(frame.origin).max())
    inner = rpdhmm.to_intrinsic(traj, frame)
    np.testing.assert_allclose(rpdhmm.to_world(inner, frame), traj, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(inner, (traj - frame.origin) @ R, rtol=0, atol=1e-12 * scale)
    xi = rpdhmm.features(traj)
    xi_in = rpdhmm.frames.features_to_intrinsic(xi, frame)
    np.testing.assert_allclose(xi_in, rpdhmm.features(inner), rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(rpdhmm.frames.features_to_world(xi_in, frame), xi, rtol=0,
                               atol=1e-9 * scale)
    one = rpdhmm.to_intrinsic(traj[0], frame)
    np.testing.assert_array_equal(one, inner[0])


# --------------------------------------------------------------------------- EM


@st.composite
def em_problems(draw):
    n = draw(st.integers(1, 6))
    d = draw(st.integers(1, 4))
    ctype = draw(st.sampled_from(["full", "diag"]))
    skip = draw(st.booleans())
    end = draw(st.booleans())
    n_seq = draw(st.integers(1, 3))
    lengths = [draw(st.integers(n + 1, n + 25)) for _ in range(n_seq)]
    seed = draw(st.integers(0, 2**32 - 1))
    scale = 10.0 ** draw(st.integers(-2, 6))
    rng = np.random.default_rng(seed)
    X = np.concatenate([np.cumsum(rng.normal(size=(T, d)), 0) for T in lengths]) * scale
    floor = draw(st.sampled_from([0.0, 1e-3, 1e-1]))
    return n, ctype, skip, end, X, lengths, floor


@PROFILE
@given(em_problems())
def test_em_never_decreases_the_likelihood(counters, problem):
    counters("EM never decreases the likelihood").tick()
    n, ctype, skip, end, X, lengths, floor = problem
    model = rpdhmm.LeftToRightHMM(n, ctype, allow_skip=skip, end_in_last_state=end, n_iter=12,
                                  tol=-np.inf, covar_floor=floor)
    try:
        model.fit(X, lengths)
    except ValueError as err:  # documented refusals only (e.g. a floor of 0 on flat data)
        assert str(err).startswith("rpdhmm."), err
        return
    ll = model.em_result_.log_likelihoods
    assert np.all(np.isfinite(ll))
    steps = np.diff(ll)
    assert np.all(steps >= -1e-8 * np.abs(ll[1:]).clip(1.0)), steps
    # the posteriors of the fitted model are a distribution per frame
    post = model.predict_proba(X, lengths)
    np.testing.assert_allclose(post.sum(axis=1), 1.0, atol=1e-9)


# --------------------------------------------------------------------------- files

awkward = st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=True,
                    min_value=-1e300, max_value=1e300)


@st.composite
def hmm_models(draw):
    n = draw(st.integers(1, 4))
    m = draw(st.sampled_from([2, 3]))
    ctype = draw(st.sampled_from(["full", "diag"]))
    skip = draw(st.booleans())
    D = 3 * m
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    means = np.array(draw(st.lists(awkward, min_size=n * D, max_size=n * D))).reshape(n, D)
    means = np.where(np.abs(means) > 1e12, means, means * rng.uniform(0.5, 2.0, size=means.shape))
    if ctype == "full":
        a = rng.normal(size=(n, D, D))
        covars = a @ np.swapaxes(a, 1, 2) / D + 0.1 * np.eye(D)
        covars = 0.5 * (covars + np.swapaxes(covars, 1, 2))
    else:
        covars = rng.uniform(1e-3, 1e3, size=(n, D))
    T = np.zeros((n, n))
    for i in range(n):
        if i == n - 1:
            T[i, i] = 1.0
        else:
            width = 3 if skip and i + 2 < n else 2
            p = rng.uniform(0.05, 1.0, size=width)
            T[i, i:i + width] = p / p.sum()
    T[:-1, :] /= T[:-1, :].sum(axis=1, keepdims=True)
    hmm = rpdhmm.LeftToRightHMM.from_params(means, covars, T, covariance_type=ctype,
                                            allow_skip=skip)
    hmm.durations_ = rng.uniform(1.0, 9.0, size=n)
    return hmm, draw(st.sampled_from(rpdhmm.FRAME_TYPES))


@PROFILE
@given(hmm_models(), st.dictionaries(st.text(min_size=1, max_size=8), awkward, max_size=3))
def test_model_save_load_is_exact(counters, tmp_path_factory, model_and_type, training):
    counters("Model.save -> load is exact").tick()
    hmm, kind = model_and_type
    verb = rpdhmm.VerbModel("verb", kind, hmm, rpdhmm.STANDARD_WINDOWS, {"scores": training})
    path = tmp_path_factory.mktemp("model") / "model.json"
    rpdhmm.Model([verb]).save(path)
    back = rpdhmm.Model.load(path)["verb"]
    assert back.type == kind and back.windows == verb.windows
    for name in ("means_", "covars_", "transmat_", "durations_"):
        got, want = getattr(back.hmm, name), getattr(hmm, name)
        assert got.dtype == want.dtype and got.shape == want.shape
        np.testing.assert_array_equal(got, want)
    assert back.hmm.get_params() == hmm.get_params()
    assert back.training == {"scores": training}
    npz = path.with_suffix(".npz")
    hmm.save(npz)
    again = rpdhmm.LeftToRightHMM.load(npz)
    for name in ("means_", "covars_", "transmat_", "durations_", "startprob_"):
        np.testing.assert_array_equal(getattr(again, name), getattr(hmm, name))


@PROFILE
@given(st.lists(st.lists(awkward, min_size=2, max_size=2), min_size=1, max_size=30),
       st.lists(st.lists(awkward, min_size=2, max_size=2), min_size=1, max_size=3))
def test_dataset_save_load_is_exact(counters, tmp_path_factory, traj, others):
    counters("dataset save -> load is exact").tick()
    objects = {f"o{i}": p for i, p in enumerate(others)}
    demo = rpdhmm.Demonstration("verb", "t", np.array(traj), rpdhmm.Scene(objects), id="d")
    root = tmp_path_factory.mktemp("ds") / "data"
    rpdhmm.save_dataset(root, [demo])
    (back,) = rpdhmm.load_dataset(root)
    assert back == demo
    np.testing.assert_array_equal(back.trajectory, demo.trajectory)
