import numpy as np
import pytest

import rpdhmm
from rpdhmm.delta import STANDARD_WINDOWS, as_windows, features


def test_features_match_reference_vectors(vectors_dir):
    ref = np.load(vectors_dir / "delta_features.npz")
    np.testing.assert_allclose(features(ref["x"]), ref["xi"], rtol=0, atol=1e-12)


def test_standard_windows_are_the_papers():
    w = rpdhmm.DeltaWindows.standard()
    assert w.windows == [list(v) for v in STANDARD_WINDOWS]
    assert w.max_half_width == 1 and w.count == 3


def test_features_equal_explicit_banded_operator(rng):
    windows = [[1.0], [-0.5, 0.0, 0.5], [0.1, -0.2, 0.3, -0.2, 0.1]]
    T, m = 13, 2
    x = rng.normal(size=(T, m))
    w = as_windows(windows)
    xi = features(x, windows)
    assert xi.shape == (T - 4, 3 * m)
    for i in range(T - 4):
        t = i + 2
        for k, win in enumerate(windows):
            L = (len(win) - 1) // 2
            expect = sum(c * x[t + tau] for tau, c in zip(range(-L, L + 1), win))
            np.testing.assert_allclose(xi[i, k * m:(k + 1) * m], expect, atol=1e-12)
    g = rng.normal(size=xi.shape)
    assert np.isclose(np.sum(xi * g), np.sum(x * w.transpose_apply(g)), rtol=1e-12)


def test_windows_pickle_and_repr():
    import pickle

    w = as_windows([[1.0], [-0.5, 0.0, 0.5]])
    w2 = pickle.loads(pickle.dumps(w))
    assert w2.windows == w.windows
    assert "DeltaWindows" in repr(w)


@pytest.mark.parametrize(
    ("x", "exc", "words"),
    [
        (np.zeros((2, 2)), ValueError, "at least 3 frames"),
        (np.zeros(5), ValueError, "2-D array"),
        (np.array([[0.0, np.nan]] * 4), ValueError, "finite"),
        (np.array([["a", "b"]] * 4), TypeError, "real numbers"),
        (np.zeros((4, 0)), ValueError, "m >= 1"),
    ],
)
def test_bad_trajectories_are_refused(x, exc, words):
    with pytest.raises(exc, match=words) as info:
        features(x)
    assert "argument 'x'" in str(info.value)


def test_bad_windows_are_refused():
    with pytest.raises(ValueError, match="odd length"):
        as_windows([[1.0], [0.5, 0.5]])
    with pytest.raises(ValueError, match="at least one window"):
        as_windows([])
