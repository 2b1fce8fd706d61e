"""Thread safety: the kernels called from several Python threads at once (the
GIL is released inside them) give exactly the results of serial calls, and the
learner gives the same models on a thread pool as serially."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import rpdhmm
from rpdhmm.experiments.demonstrator import make_experiment

THREADS = 4
ROUNDS = 3


def _parallel(jobs):
    """Run every job ROUNDS times on THREADS threads, interleaved."""
    with ThreadPoolExecutor(THREADS) as ex:
        futures = [ex.submit(job) for _ in range(ROUNDS) for job in jobs]
        return [f.result() for f in futures]


def _assert_same(parallel, serial):
    for i, got in enumerate(parallel):
        want = serial[i % len(serial)]
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(7)
    seqs = [rpdhmm.features(np.cumsum(rng.normal(size=(int(T), 2)), 0))
            for T in rng.integers(60, 120, size=6)]
    return np.concatenate(seqs), np.array([len(s) for s in seqs]), rng


def test_hmm_fit_and_score_from_threads(data):
    X, lengths, _ = data

    def job(n, ctype, threads):
        def run():
            m = rpdhmm.LeftToRightHMM(n, ctype, n_iter=8, n_threads=threads).fit(X, lengths)
            return (m.means_, m.covars_, m.transmat_, m.em_result_.log_likelihoods,
                    m.score_sequences(X, lengths), m.predict_proba(X, lengths),
                    m.predict(X, lengths))
        return run

    jobs = [job(n, c, t) for n in (3, 6) for c in ("full", "diag") for t in (1, 2)]
    serial = [j() for j in jobs]
    _assert_same(_parallel(jobs), serial)


def test_generator_from_threads(data):
    _, _, rng = data
    problems = []
    for F in (50, 400, 3000):
        a = rng.normal(size=(F, 6, 6)) * 0.3
        problems.append((rng.normal(size=(F, 6)) * 100, a @ a.transpose(0, 2, 1) + np.eye(6)))

    def job(means, prec, seed):
        def run():
            dist = rpdhmm.TrajectoryDistribution.from_frames(means, prec)
            return (rpdhmm.mlpg(means, prec), dist.mean, dist.covariance_blocks(),
                    dist.sample(3, seed=seed))
        return run

    jobs = [job(mu, p, s) for s, (mu, p) in enumerate(problems)]
    serial = [j() for j in jobs]
    _assert_same(_parallel(jobs), serial)


def test_frames_from_threads(data):
    _, _, rng = data
    traj = np.cumsum(rng.normal(size=(200, 2)), 0) * 5 + 100
    xi = rpdhmm.features(traj)
    cands = rng.uniform(0, 300, size=(8, 2))

    pairs = cands.reshape(4, 2, 2)

    def job(kind):
        c = pairs if kind in ("C5", "C6") else cands

        def run():
            cf = rpdhmm.candidate_features(xi, kind, traj[0], c, [160.0, 120.0])
            frame = rpdhmm.make_frame(kind, traj[0], c[0], [160.0, 120.0])
            return (cf.features, cf.valid, rpdhmm.to_intrinsic(traj, frame),
                    rpdhmm.frames.features_to_intrinsic(xi, frame))
        return run

    jobs = [job(k) for k in rpdhmm.FRAME_TYPES]
    serial = [j() for j in jobs]
    _assert_same(_parallel(jobs), serial)


def test_learner_on_a_thread_pool_equals_serial():
    experiment = make_experiment(seed=0)
    demos = [d for d in experiment.training(3) if d.verb in ("raise", "place-on")]
    config = rpdhmm.LearnerConfig(state_counts=(4, 6), search_states=4)
    serial, _ = rpdhmm.learn(demos, config=config, executor="serial")
    with ThreadPoolExecutor(THREADS) as ex:
        threaded, _ = rpdhmm.learn(demos, config=config, executor=ex)
    assert list(threaded) == list(serial)
    for verb in serial:
        a, b = serial[verb], threaded[verb]
        assert a.type == b.type
        drop = lambda t: {k: v for k, v in t.items() if k != "seconds"}  # noqa: E731
        assert drop(a.training) == drop(b.training)
        for name in ("means_", "covars_", "transmat_", "durations_"):
            np.testing.assert_array_equal(getattr(a.hmm, name), getattr(b.hmm, name))


def test_concurrent_saves_to_one_path_leave_a_whole_file(tmp_path, data):
    X, lengths, _ = data
    models = [rpdhmm.Model([rpdhmm.VerbModel("v", "C3", rpdhmm.LeftToRightHMM(
        n, n_iter=2).fit(X, lengths), rpdhmm.STANDARD_WINDOWS)]) for n in (2, 3, 4, 5)]
    path = tmp_path / "m.json"
    with ThreadPoolExecutor(THREADS) as ex:
        for f in [ex.submit(m.save, path) for _ in range(5) for m in models]:
            f.result()
    loaded = rpdhmm.Model.load(path)
    assert loaded["v"].n_states in (2, 3, 4, 5)
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]
