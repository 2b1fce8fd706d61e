"""Tests for the given-frame peers: TP-GMM + GMR, DMP and the mean baseline."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from rpdhmm.data import Demonstration, Scene
from rpdhmm.evaluation import generation_error
from rpdhmm.experiments.baselines import (
    TPGMM,
    DMPMethod,
    GivenFrameMethod,
    MeanMethod,
    MissingDependencyError,
    TPGMMMethod,
    gmr,
    peer_frames,
    product_of_gaussians,
    reference_position,
)
from rpdhmm.experiments.demonstrator import make_experiment


def _spd(rng, d):
    a = rng.normal(size=(d, d))
    return a @ a.T + 0.5 * np.eye(d)


def _rot(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


@pytest.fixture(scope="module")
def experiment():
    return make_experiment(0)


def _verb(experiment, verb, n=9):
    demos = experiment.by_verb(experiment.training(n))[verb]
    return demos, [experiment.truth[d.id].reference for d in demos]


# --------------------------------------------------------------------------- Gaussians


def test_product_of_gaussians_matches_the_product_of_densities(rng):
    D = 3
    means = rng.normal(size=(3, D)) * 2
    covs = np.array([_spd(rng, D) for _ in range(3)])
    mu, cov = product_of_gaussians(means, covs)
    # the product density is proportional to N(mu, cov): the log ratio is constant in x
    pts = rng.normal(size=(20, D)) * 3
    prod = sum(multivariate_normal(means[j], covs[j]).logpdf(pts) for j in range(3))
    ratio = prod - multivariate_normal(mu, cov).logpdf(pts)
    np.testing.assert_allclose(ratio, ratio[0], atol=1e-9)
    np.testing.assert_allclose(cov, cov.T)


def test_product_of_gaussians_special_cases_and_batches(rng):
    D = 2
    m1, c1 = rng.normal(size=D), _spd(rng, D)
    mu, cov = product_of_gaussians(m1[None], c1[None])
    np.testing.assert_allclose(mu, m1)
    np.testing.assert_allclose(cov, c1)
    # equal covariances: the mean of the means, covariance / P
    means = rng.normal(size=(4, D))
    mu, cov = product_of_gaussians(means, np.repeat(c1[None], 4, axis=0))
    np.testing.assert_allclose(mu, means.mean(axis=0))
    np.testing.assert_allclose(cov, c1 / 4)
    # a batch of K products equals K single products
    bm = rng.normal(size=(5, 2, D))
    bc = np.array([[_spd(rng, D) for _ in range(2)] for _ in range(5)])
    mu, cov = product_of_gaussians(bm, bc)
    for k in range(5):
        mk, ck = product_of_gaussians(bm[k], bc[k])
        np.testing.assert_allclose(mu[k], mk)
        np.testing.assert_allclose(cov[k], ck)


def test_product_of_gaussians_rejects_bad_shapes():
    with pytest.raises(ValueError, match="'covariances'"):
        product_of_gaussians(np.zeros((2, 2)), np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="'means'"):
        product_of_gaussians(np.zeros(2), np.zeros((2, 2)))


def test_gmr_with_one_component_is_the_gaussian_conditional(rng):
    D = 3
    mu = rng.normal(size=D)
    cov = _spd(rng, D)
    t = np.linspace(-1, 1, 7)
    out, out_cov = gmr([1.0], mu[None], cov[None], t)
    gain = cov[1:, :1] / cov[0, 0]
    expect = mu[1:] + (t[:, None] - mu[0]) * gain[:, 0]
    np.testing.assert_allclose(out, expect)
    schur = cov[1:, 1:] - gain @ cov[:1, 1:]
    np.testing.assert_allclose(out_cov, np.repeat(schur[None], 7, axis=0), atol=1e-12)


def test_gmr_follows_the_component_of_the_input():
    means = np.array([[0.0, 10.0, -3.0], [1.0, -5.0, 7.0]])
    covs = np.repeat(np.diag([0.001, 1.0, 1.0])[None], 2, axis=0)
    out, out_cov = gmr([0.5, 0.5], means, covs, [0.0, 0.5, 1.0])
    assert out.shape == (3, 2) and out_cov.shape == (3, 2, 2)
    np.testing.assert_allclose(out[0], [10.0, -3.0], atol=1e-9)
    np.testing.assert_allclose(out[2], [-5.0, 7.0], atol=1e-9)
    np.testing.assert_allclose(out[1], [2.5, 2.0], atol=1e-9)  # equal weights at the midpoint
    assert np.all(np.linalg.eigvalsh(out_cov) > 0)
    with pytest.raises(ValueError, match="'in_dims'"):
        gmr([1.0], means[:1], covs[:1], [0.0], in_dims=(0, 1, 2))
    with pytest.raises(ValueError, match="'priors'"):
        gmr([1.0, 2.0, 3.0], means, covs, [0.0])


# --------------------------------------------------------------------------- TP-GMM


def _frames_of(d, ref):
    return [(f.R, f.origin) for f in peer_frames(d.x0, d.reference_point(ref))]


def test_tpgmm_reproduces_a_training_demo_given_its_own_frames(experiment):
    demos, refs = _verb(experiment, "move-closer", 3)
    model = TPGMM(8).fit(
        [d.trajectory for d in demos], [_frames_of(d, r) for d, r in zip(demos, refs)]
    )
    assert model.priors_.shape == (8,) and np.isclose(model.priors_.sum(), 1.0)
    assert model.means_.shape == (2, 8, 3) and model.covariances_.shape == (2, 8, 3, 3)
    single = TPGMM(8).fit([demos[0].trajectory], [_frames_of(demos[0], refs[0])])
    out = single.predict(_frames_of(demos[0], refs[0]), demos[0].T)
    assert out.shape == (demos[0].T, 2)
    assert generation_error(demos[0].trajectory, out) < 1.5
    for d, r in zip(demos, refs):
        assert generation_error(d.trajectory, model.predict(_frames_of(d, r), d.T)) < 12.0


def test_tpgmm_prediction_shape_time_and_covariance(experiment):
    demos, refs = _verb(experiment, "raise", 3)
    frames = [_frames_of(d, r) for d, r in zip(demos, refs)]
    model = TPGMM(5).fit([d.trajectory for d in demos], frames)
    out, cov = model.predict(frames[0], 57, return_covariance=True)
    assert out.shape == (57, 2) and cov.shape == (57, 2, 2)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    # the phase runs 0..1: the first output is near the start, the last near the end
    assert np.linalg.norm(out[0] - demos[0].x0) < 6.0
    assert np.linalg.norm(out[-1] - demos[0].trajectory[-1]) < 10.0
    mu, _ = model.world_gaussians(frames[0])
    assert (
        np.all(np.diff(mu[np.argsort(mu[:, 0]), 0]) > 0)
        and 0 <= mu[:, 0].min() < mu[:, 0].max() <= 1
    )


def test_tpgmm_is_equivariant_to_moving_everything(experiment):
    demos, refs = _verb(experiment, "jump-over", 4)
    frames = [_frames_of(d, r) for d, r in zip(demos, refs)]
    model = TPGMM(6).fit([d.trajectory for d in demos], frames)
    R, t = _rot(0.7), np.array([30.0, -12.0])
    moved = [[(R @ A, R @ b + t) for A, b in fl] for fl in frames]
    out = model.predict(frames[1], 40)
    out_moved = model.predict(moved[1], 40)
    np.testing.assert_allclose(out_moved, out @ R.T + t, atol=1e-8)
    # and fitting on moved data gives the same model in the frames
    model2 = TPGMM(6).fit([d.trajectory @ R.T + t for d in demos], moved)
    np.testing.assert_allclose(model2.means_, model.means_, atol=1e-6)


def test_tpgmm_rejects_bad_input(experiment):
    demos, refs = _verb(experiment, "raise", 2)
    frames = [_frames_of(d, r) for d, r in zip(demos, refs)]
    trajs = [d.trajectory for d in demos]
    with pytest.raises(ValueError, match="'n_components'"):
        TPGMM(0)
    with pytest.raises(ValueError, match="'reg'"):
        TPGMM(reg=-1.0)
    with pytest.raises(ValueError, match="'frames'"):
        TPGMM().fit(trajs, frames[:1])
    with pytest.raises(ValueError, match=r"'frames\[1\]'"):
        TPGMM().fit(trajs, [frames[0], frames[1][:1]])
    with pytest.raises(ValueError, match=r"'frames\[0\]\[0\]"):
        TPGMM().fit(trajs, [[(np.eye(3), np.zeros(3)), frames[0][1]], frames[1]])
    with pytest.raises(ValueError, match=r"'trajectories\[1\]'"):
        TPGMM().fit([trajs[0], trajs[1][:1]], frames)
    with pytest.raises(ValueError, match="'self'"):
        TPGMM().predict(frames[0], 10)
    with pytest.raises(ValueError, match="'n_frames'"):
        TPGMM(3).fit(trajs, frames).predict(frames[0], 1)


# --------------------------------------------------------------------------- the peers


def test_peer_frames_start_reference_and_the_c3_fallback():
    start, ref = peer_frames([100.0, 50.0], [40.0, 50.0])
    np.testing.assert_allclose(start.R, np.eye(2))
    np.testing.assert_allclose(start.origin, [100.0, 50.0])
    np.testing.assert_allclose(ref.origin, [40.0, 50.0])
    np.testing.assert_allclose(ref.R[:, 0], [1.0, 0.0])  # x axis toward the start
    start, ref = peer_frames([100.0, 50.0], [100.0, 50.0])
    np.testing.assert_allclose(ref.R, np.eye(2))
    np.testing.assert_allclose(ref.origin, [100.0, 50.0])
    with pytest.raises(ValueError, match="'reference_type'"):
        peer_frames([0.0, 0.0], [1.0, 1.0], "C3")


def test_mean_method_moves_one_demo_with_its_reference_frame():
    traj = np.column_stack([np.linspace(100, 60, 30), 50 + 10 * np.sin(np.linspace(0, np.pi, 30))])
    demo = Demonstration("v", "a", traj, Scene({"a": traj[0].tolist(), "lm": [40.0, 50.0]}), id="d")
    model = MeanMethod().fit([demo], ["lm"])
    np.testing.assert_allclose(model.generate(demo.scene, "a", "lm", 30), traj, atol=1e-9)
    # a new scene: the landmark moved and turned by 90 degrees around it
    R, lm = _rot(np.pi / 2), np.array([200.0, 100.0])
    new = Scene(
        {
            "a": (lm + R @ (traj[0] - [40.0, 50.0])).tolist(),
            "lm": lm.tolist(),
            "other": [10.0, 10.0],
        }
    )
    out = model.generate(new, "a", "lm", 30)
    np.testing.assert_allclose(out, (traj - [40.0, 50.0]) @ R.T + lm, atol=1e-9)
    assert isinstance(model, GivenFrameMethod)


def test_tpgmm_method_generates_its_training_demo(experiment):
    demos, refs = _verb(experiment, "move-closer", 1)
    model = TPGMMMethod().fit(demos, refs)
    d = demos[0]
    assert generation_error(d.trajectory, model.generate(d.scene, d.trajector, refs[0], d.T)) < 1.5
    assert model.name == "TP-GMM" and not model.estimates_references


def test_given_frame_peers_reject_bad_arguments(experiment):
    demos, refs = _verb(experiment, "move-closer", 2)
    with pytest.raises(ValueError, match="'references'"):
        MeanMethod().fit(demos, None)
    with pytest.raises(ValueError, match="'references'"):
        MeanMethod().fit(demos, refs[:1])
    with pytest.raises(ValueError, match=r"'references\[1\]'"):
        MeanMethod().fit(demos, [refs[0], "nowhere"])
    with pytest.raises(ValueError, match="'demos'"):
        MeanMethod().fit([], [])
    other, other_refs = _verb(experiment, "raise", 1)
    with pytest.raises(ValueError, match=r"'demos\[1\]'"):
        MeanMethod().fit([demos[0], other[0]], [refs[0], other_refs[0]])
    with pytest.raises(ValueError, match="'self'"):
        MeanMethod().generate(demos[0].scene, demos[0].trajector, refs[0], 10)
    model = MeanMethod().fit(demos, refs)
    with pytest.raises(ValueError, match="'reference'"):
        model.generate(demos[0].scene, demos[0].trajector, None, 10)
    with pytest.raises(ValueError, match="'reference'"):
        model.generate(demos[0].scene, demos[0].trajector, "nowhere", 10)
    with pytest.raises(ValueError, match="'trajector'"):
        model.generate(demos[0].scene, "nobody", refs[0], 10)
    with pytest.raises(ValueError, match="'n_frames'"):
        model.generate(demos[0].scene, demos[0].trajector, refs[0], 0)
    with pytest.raises(ValueError, match="'reference_type'"):
        TPGMMMethod(reference_type="C4")


def test_reference_position_names_candidates():
    scene = Scene({"a": [1.0, 2.0], "b": [5.0, 6.0]})
    np.testing.assert_allclose(reference_position(scene, "a", "b"), [5.0, 6.0])
    np.testing.assert_allclose(reference_position(scene, "a", "x0"), [1.0, 2.0])
    np.testing.assert_allclose(reference_position(scene, "a", "center"), [160.0, 120.0])
    with pytest.raises(ValueError, match="'reference'"):
        reference_position(scene, "a", "a")


def test_dmp_missing_dependency_is_an_import_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "movement_primitives.dmp", None)
    with pytest.raises(
        MissingDependencyError, match="pip install movement_primitives pytransform3d"
    ):
        DMPMethod()
    assert issubclass(MissingDependencyError, ImportError)


def test_dmp_starts_at_the_trajector_and_ends_at_the_mean_goal(experiment):
    pytest.importorskip("movement_primitives.dmp")
    demos, refs = _verb(experiment, "move-closer", 4)
    model = DMPMethod().fit(demos, refs)
    assert model.n_weights == 50 and model.name == "DMP"
    single = DMPMethod().fit(demos[:1], refs[:1])
    d = demos[0]
    assert generation_error(d.trajectory, single.generate(d.scene, d.trajector, refs[0], d.T)) < 5.0
    test = experiment.by_verb(experiment.test)["move-closer"][0]
    ref = experiment.truth[test.id].reference
    out = model.generate(test.scene, test.trajector, ref, 45)
    assert out.shape == (45, 2)
    np.testing.assert_allclose(out[0], test.x0, atol=1e-6)
    # the goal: the training demos' mean end, in the C2 frame at the new landmark
    frame = peer_frames(test.x0, test.reference_point(ref))[1]
    ends = [peer_frames(dd.x0, dd.reference_point(r))[1] for dd, r in zip(demos, refs)]
    goal_local = np.mean(
        [f.R.T @ (dd.trajectory[-1] - f.origin) for f, dd in zip(ends, demos)], axis=0
    )
    assert np.linalg.norm(out[-1] - (frame.R @ goal_local + frame.origin)) < 3.0


def test_estimators_that_learn_alike_share_one_fit(experiment, monkeypatch):
    """rpdhmm and rpdhmm plain differ in generation only: one fold learns once
    for both, and each gets what it gets alone."""
    from rpdhmm.experiments.harness import (
        DEFAULT_ESTIMATORS,
        RpdhmmMethod,
        _submit_leave_one_out,
        leave_one_out,
    )
    from rpdhmm.learner import SerialExecutor

    demos = [d for d in experiment.ta9 if d.verb == "move-closer"][:4]
    methods = list(DEFAULT_ESTIMATORS.values())
    alone = [leave_one_out(demos, experiment.truth, m) for m in methods]
    fits = []
    fit = RpdhmmMethod.fit
    monkeypatch.setattr(RpdhmmMethod, "fit", lambda self, *a: fits.append(1) or fit(self, *a))
    (together,) = _submit_leave_one_out([(demos, experiment.truth)], methods, SerialExecutor())()
    assert len(fits) == len(demos)
    for a, b in zip(alone, together):
        np.testing.assert_array_equal(a.errors, b.errors)
        assert a.chosen == b.chosen and a.method == b.method
    assert alone[0].mean != alone[1].mean  # the generation differs
    with pytest.raises(TypeError, match=r"RpdhmmMethod.share_fit: argument 'fitted': expected "
                                        r"a fitted RpdhmmMethod with the same fit_key\(\)"):
        RpdhmmMethod(pin="state").share_fit(RpdhmmMethod())
    with pytest.raises(TypeError, match="leave_one_out: argument 'method': expected a method "
                                        "class"):
        leave_one_out(demos, experiment.truth, 42)


def test_leave_one_out_on_an_executor_equals_the_serial_run(experiment):
    from concurrent.futures import ThreadPoolExecutor

    from rpdhmm.experiments.baselines import MeanMethod
    from rpdhmm.experiments.harness import RpdhmmMethod, leave_one_out

    demos = [d for d in experiment.ta9 if d.verb == "move-closer"][:4]
    for method in (MeanMethod, RpdhmmMethod()):
        serial = leave_one_out(demos, experiment.truth, method)
        with ThreadPoolExecutor(2) as ex:
            pooled = leave_one_out(demos, experiment.truth, method, executor=ex)
        np.testing.assert_array_equal(serial.errors, pooled.errors)
        assert serial.chosen == pooled.chosen
        assert serial.reference_accuracy == pooled.reference_accuracy
