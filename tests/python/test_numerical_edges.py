"""Numerical edges (docs/reliability.md, "Numerical edges"): a million frames,
coordinates in the millions, nearly singular covariances. Each either works to
the stated accuracy or is refused with a ValueError; none returns NaN."""

from __future__ import annotations

import numpy as np
import pytest

import rpdhmm
from rpdhmm.experiments.demonstrator import make_experiment


def test_a_million_frames_generate_and_score():
    F = 1_000_000
    sm = np.array([[5e5, -3e5, 0, 0, 0, 0], [5e5 + 10, -3e5, 0, 0, 0, 0]])
    sp = np.tile(np.r_[1.0, 1.0, 100.0, 100.0, 1000.0, 1000.0], (2, 1))
    q = np.repeat([0, 1], F // 2)
    dist = rpdhmm.TrajectoryDistribution.from_states(sm, sp, q)
    x = dist.mean
    assert x.shape == (F + 2, 2) and np.all(np.isfinite(x))
    # far from the switch the trajectory sits on the state means
    np.testing.assert_allclose(x[1000], sm[0, :2], rtol=0, atol=1e-6)
    np.testing.assert_allclose(x[-1000], sm[1, :2], rtol=0, atol=1e-6)
    assert np.all(np.isfinite(dist.covariance_blocks()[::1000]))
    hmm = rpdhmm.LeftToRightHMM.from_params(sm, 1.0 / sp, [[0.999999, 1e-6], [0.0, 1.0]],
                                            covariance_type="diag")
    xi = rpdhmm.features(x)
    ll = hmm.score_sequences(xi)
    assert ll.shape == (1,) and np.isfinite(ll[0])
    assert np.bincount(hmm.predict(xi), minlength=2).min() > 0.4 * F


@pytest.fixture(scope="module")
def place_on():
    experiment = make_experiment(seed=0)
    demos = [d for d in experiment.training(3) if d.verb == "place-on"]
    config = rpdhmm.LearnerConfig(state_counts=(6,), search_states=6)
    models, _ = rpdhmm.learn(demos, config=config, executor="serial")
    return rpdhmm.Model(models)


@pytest.mark.parametrize(("offset", "atol"), [(1e3, 1e-8), (1e6, 1e-5), (1e7, 1e-4)])
def test_coordinates_in_the_millions_translate_exactly_enough(place_on, offset, atol):
    """A C1 verb in a scene moved by `offset` pixels gives the same trajectory
    moved by `offset`, to `atol` pixels (about 1e-13 relative)."""
    def scene(o):
        return rpdhmm.Scene({"cup": [250.0 + o, 60.0 + o], "box": [110.0 + o, 75.0 + o]},
                            [160.0 + o, 120.0 + o])

    base = place_on.generate(scene(0.0), "place-on", "cup", "box")
    moved = place_on.generate(scene(offset), "place-on", "cup", "box")
    np.testing.assert_allclose(moved.trajectory - offset, base.trajectory, rtol=0, atol=atol)
    np.testing.assert_allclose(moved.covariance, base.covariance, rtol=1e-6,
                               atol=1e-9 * np.abs(base.covariance).max())
    ranked = place_on.recognize(scene(offset), moved.trajectory, trajector="cup")
    assert ranked[0].reference == "box"


def _covariance(cond: float) -> np.ndarray:
    r = np.linalg.qr(np.random.default_rng(0).normal(size=(6, 6)))[0]
    c = r @ np.diag(np.r_[1.0, 1.0 / cond, 1.0, 1.0, 1.0, 1.0]) @ r.T
    return 0.5 * (c + c.T)


@pytest.mark.parametrize("cond", [1e6, 1e10, 1e13])
def test_nearly_singular_covariances_are_inverted_or_refused(cond):
    c = _covariance(cond)
    p = rpdhmm.precisions_from_covariances(c[None])[0]
    # the inverse is as good as the conditioning allows
    assert np.abs(p @ c - np.eye(6)).max() < 1e-15 * cond * 100
    hmm = rpdhmm.LeftToRightHMM.from_params(np.zeros((1, 6)), c[None], [[1.0]])
    assert np.isfinite(hmm.score(np.random.default_rng(1).normal(size=(5, 6))))
    try:
        gi = rpdhmm.generation_input(np.zeros((2, 6)), np.stack([c, c]), [5, 5], "C3",
                                     [0.0, 0.0])
        x = rpdhmm.mlpg_states(gi.means, gi.precisions, gi.state_index)
    except ValueError as err:
        assert "positive definite" in str(err) and cond >= 1e10
    else:
        assert np.all(np.isfinite(x)) and cond < 1e10


@pytest.mark.parametrize("ulps", [0, 1, 2, 3, 5])
def test_singular_covariances_are_refused_everywhere(ulps):
    # Singular to working precision whatever its last bits are (numpy versions
    # round the QR of _covariance differently): Cholesky alone accepted some.
    c = _covariance(1e17)
    bump = np.zeros_like(c)
    bump[0, 0] = bump[1, 1] = ulps * np.spacing(1.0)
    c = c + bump
    with pytest.raises(ValueError, match="positive definite"):
        rpdhmm.precisions_from_covariances(c[None])
    with pytest.raises(ValueError, match="positive definite"):
        rpdhmm.LeftToRightHMM.from_params(np.zeros((1, 6)), c[None], [[1.0]])
    with pytest.raises(ValueError, match="positive definite"):
        rpdhmm.generation_input(np.zeros((2, 6)), np.stack([c, c]), [5, 5], "C3", [0.0, 0.0])


@pytest.mark.parametrize(("static", "ok"), [(1e-6, True), (1e-10, True), (1e-14, False),
                                            (1e-300, False)])
def test_a_weak_static_precision_is_solved_or_refused(static, ok):
    p = np.tile(np.r_[static, static, 1.0, 1.0, 1.0, 1.0], (50, 1))
    if ok:
        assert np.all(np.isfinite(rpdhmm.mlpg(np.zeros((50, 6)), p)))
    else:
        with pytest.raises(ValueError, match="singular"):
            rpdhmm.mlpg(np.zeros((50, 6)), p)
