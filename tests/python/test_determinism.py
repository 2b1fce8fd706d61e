"""Bit-identical results in the build that is installed (scripts/setup.sh builds
for this machine's CPU): whatever the heap holds, whatever runs the work
(serial, threads, processes, dask), the same inputs and seed give the same bits.

The other halves of this promise are in test_threads.py (kernels from several
threads), test_report.py (two demo runs write the same results.json) and
test_cli.py (the CLI learns what the API learns)."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

import rpdhmm
from rpdhmm.experiments.demonstrator import make_experiment


def test_build_info_names_the_build():
    info = rpdhmm.build_info()
    assert info["version"] == rpdhmm.__version__
    assert isinstance(info["native"], bool) and isinstance(info["fma"], bool)
    assert "SSE2" in info["simd"] or info["simd"] == "None"  # x86-64 always has SSE2
    assert info["eigen"].count(".") == 2


def _hmm_data():
    rng = np.random.default_rng(7)
    seqs = [rpdhmm.features(np.cumsum(rng.normal(size=(int(T), 2)), 0))
            for T in rng.integers(60, 120, size=6)]
    return np.concatenate(seqs), np.array([len(s) for s in seqs])


def _hmm_bits(X, lengths, n_threads=1):
    m = rpdhmm.LeftToRightHMM(6, "full", n_iter=8, n_threads=n_threads).fit(X, lengths)
    return (m.means_.tobytes(), m.covars_.tobytes(), m.transmat_.tobytes(),
            m.score_sequences(X, lengths).tobytes(), m.predict_proba(X, lengths).tobytes())


def test_hmm_results_do_not_depend_on_the_heap():
    # Each fit sees its input and its scratch buffers at other addresses (the
    # small arrays kept alive shift the allocator). With AVX, Eigen's vectorised
    # loops used to split at an address-dependent place, and about half of these
    # fits differed in the last bits.
    X, lengths = _hmm_data()
    want = _hmm_bits(X, lengths)
    keep = []
    rng = np.random.default_rng(0)
    for _ in range(24):
        keep.append(np.empty(int(rng.integers(1, 64))))
        # a copy offset by 8 bytes inside a larger buffer: another alignment
        buf = np.empty(X.size + 1)
        Xs = buf[1:].reshape(X.shape)
        Xs[...] = X
        assert _hmm_bits(Xs, lengths) == want
        assert _hmm_bits(np.array(X, copy=True), lengths) == want


@pytest.mark.parametrize("m, windows", [
    (4, None), (5, None),  # blocks of a run-time size
    (6, None),  # a pose [x, v]: its compiled kernel
    (6, ((1.0,), (-0.2, -0.1, 0.0, 0.1, 0.2), (1.0, -2.0, 1.0))),  # and a run-time bandwidth
], ids=["m4", "m5", "pose", "pose-long-window"])
def test_generation_does_not_depend_on_the_heap(m, windows):
    # The banded factor's blocks were at whatever address malloc gave; for a block
    # size known only at run time Eigen's vectorised products split their sums at
    # an address-dependent place, and most calls differed in the last bits.
    w = rpdhmm.delta.as_windows(windows)
    rng = np.random.default_rng(m)
    K, T = w.count, 60  # a band below malloc's mmap threshold: any 16-byte address
    F = T - 2 * w.max_half_width
    N = 12
    means = rng.normal(size=(N, K * m))
    a = rng.normal(size=(N, K * m, K * m))
    prec = a @ a.transpose(0, 2, 1) + K * m * np.eye(K * m)
    q = np.minimum(np.arange(F) * N // F, N - 1).astype(np.int64)
    want = rpdhmm.mlpg_states(means, prec, q, windows).tobytes()
    keep = []
    for size in rng.integers(1, 4096, size=24):
        keep.append(np.empty(int(size)))
        assert rpdhmm.mlpg_states(means.copy(), prec.copy(), q.copy(), windows).tobytes() == want


@pytest.mark.parametrize("n_threads", [2, 3, -1])
def test_hmm_results_do_not_depend_on_n_threads(n_threads):
    X, lengths = _hmm_data()
    assert _hmm_bits(X, lengths, n_threads) == _hmm_bits(X, lengths, 1)


def _learn_bytes(executor):
    experiment = make_experiment(seed=0)
    demos = [d for d in experiment.training(3) if d.verb in ("raise", "place-on", "move-closer")]
    config = rpdhmm.LearnerConfig(state_counts=(4, 6), search_states=4)
    models, _ = rpdhmm.learn(demos, config=config, executor=executor)
    return rpdhmm.Model(models).to_dict()


def test_learning_is_the_same_on_every_executor():
    want = _learn_bytes("serial")
    with ThreadPoolExecutor(3) as ex:
        assert _learn_bytes(ex) == want
    with ProcessPoolExecutor(2) as ex:
        assert _learn_bytes(ex) == want
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        assert _learn_bytes(client) == want


def test_two_train_runs_write_the_same_model_file(tmp_path):
    cli = [sys.executable, "-m", "rpdhmm"]
    subprocess.run(cli + ["simulate", "-o", str(tmp_path / "sim")], check=True,
                   capture_output=True)
    files = []
    for k in range(2):
        out = tmp_path / f"m{k}.json"
        subprocess.run(cli + ["train", str(tmp_path / "sim" / "TA-9"), "-o", str(out),
                              "--take", "3", "--states", "4,6", "-q"],
                       check=True, capture_output=True)
        files.append(out.read_bytes())
    assert files[0] == files[1]


def test_the_hmm_fingerprint_of_two_processes_is_the_same_and_a_change_shows(tmp_path):
    """tools/hmm_fingerprint.py: two saves in fresh processes compare equal bit
    for bit (exit 0); one changed array makes compare fail (exit 1) and name it."""
    from pathlib import Path

    tool = Path(__file__).resolve().parents[2] / "tools" / "hmm_fingerprint.py"
    run = lambda *a: subprocess.run([sys.executable, str(tool), *a],  # noqa: E731
                                    capture_output=True, text=True, timeout=300)
    for name in ("a.npz", "b.npz"):
        proc = run("save", str(tmp_path / name))
        assert proc.returncode == 0, proc.stderr
    proc = run("compare", str(tmp_path / "a.npz"), str(tmp_path / "b.npz"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert " 0 differ" in proc.stdout
    arrays = dict(np.load(tmp_path / "a.npz"))
    arrays["long-skip0-means"] = np.nextafter(arrays["long-skip0-means"], np.inf)
    np.savez(tmp_path / "c.npz", **arrays)
    proc = run("compare", str(tmp_path / "c.npz"), str(tmp_path / "b.npz"))
    assert proc.returncode == 1
    assert "1 differ" in proc.stdout and "long-skip0-means" in proc.stdout
