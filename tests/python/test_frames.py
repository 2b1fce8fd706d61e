"""Intrinsic coordinate frames (Sec. III-B) and the model's move to the world
(eq. 12-15), checked against the reference vectors, explicit numpy formulas and
an independent dense solve of eq. 24."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import rpdhmm
from rpdhmm import frames as fr
from rpdhmm.delta import STANDARD_WINDOWS

TYPES = ("C1", "C2", "C3", "C4")


# --- an independent generator: eq. 24 solved densely ---------------------------


def dense_w(T: int, m: int, windows=STANDARD_WINDOWS) -> np.ndarray:
    """W of eq. 22 as a dense (F*K*m, T*m) matrix, F = T - 2L'."""
    K = len(windows)
    Lp = max((len(w) - 1) // 2 for w in windows)
    F = T - 2 * Lp
    W = np.zeros((F * K * m, T * m))
    for i in range(F):
        t = i + Lp
        for k, w in enumerate(windows):
            L = (len(w) - 1) // 2
            for tau, c in zip(range(-L, L + 1), w):
                for j in range(m):
                    W[(i * K + k) * m + j, (t + tau) * m + j] += c
    return W


def dense_mlpg(frame_means: np.ndarray, frame_precisions: np.ndarray, m: int) -> np.ndarray:
    """Solve W^T P W x = W^T P mu (eq. 24) with dense numpy; returns (T, m)."""
    F, D = frame_means.shape
    T = F + 2
    W = dense_w(T, m)
    P = np.zeros((F * D, F * D))
    for i in range(F):
        P[i * D:(i + 1) * D, i * D:(i + 1) * D] = frame_precisions[i]
    A = W.T @ P @ W
    b = W.T @ P @ frame_means.reshape(-1)
    return np.linalg.solve(A, b).reshape(T, m)


def generate(g: fr.GenerationInput, m: int) -> np.ndarray:
    assert g.num_positions == g.num_feature_frames + 2
    return dense_mlpg(g.frame_means(), g.frame_precisions(), m)


def random_spd(rng, D: int, scale: float = 1.0) -> np.ndarray:
    A = rng.normal(size=(D, D))
    return scale * (A @ A.T / D + 0.5 * np.eye(D))


def random_model(rng, N: int, m: int):
    D = 3 * m
    means = np.zeros((N, D))
    means[:, :m] = np.cumsum(rng.normal(scale=20.0, size=(N, m)), axis=0)
    means[:, m:] = rng.normal(scale=2.0, size=(N, 2 * m))
    covars = np.stack([random_spd(rng, D) for _ in range(N)])
    covars[:, :m, :m] *= 25.0  # positions vary more than deltas
    covars = 0.5 * (covars + covars.transpose(0, 2, 1))
    durations = rng.integers(1, 5, size=N)
    return means, covars, durations


def scene(rng, m: int):
    x_traj = rng.uniform(0, 300, size=m)
    x_ref = rng.uniform(0, 300, size=m)
    center = rng.uniform(0, 300, size=m)
    return x_traj, x_ref, center


# --- reference vectors ------------------------------------------------------------


@pytest.mark.parametrize("case", ["C1_200", "C1_40", "C2_200", "C3_none", "C4_none"])
def test_frames_match_reference_vectors(vectors_dir, case):
    ref = np.load(vectors_dir / "frames.npz")
    traj, center = ref["traj"], ref["center"]
    type_, x = case.split("_")
    x_ref = {"200": [200.0, 50.0], "40": [40.0, 70.0], "none": None}[x]
    f = fr.make_frame(type_, traj[0], x_ref, center)
    assert f.valid and f.type == type_
    np.testing.assert_allclose(f.R, ref[case + "_R"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(f.origin, ref[case + "_o"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fr.to_intrinsic(traj, f), ref[case + "_intrinsic"], rtol=0,
                               atol=1e-10)


def test_generation_c1_reference(vectors_dir):
    """The independent implementation pinned every frame of state 1 (the paper's
    eq. 15, pin="state"), decided the C1 flip from x_traj and anchored as
    SPEC §6.2 says; both of its trajectories are reproduced."""
    d = np.load(vectors_dir / "generation_c1.npz")
    assert str(d["type"]) == "C1"
    args = (d["means"], d["covars"], d["durations"], "C1", d["x_traj"], d["x_ref"], d["center"])
    eps = float(d["eps"])
    for anchoring in ("origin", "paper"):
        g = fr.generation_input(*args, anchoring=anchoring, pin="state", eps=eps)
        np.testing.assert_array_equal(g.frame.R, np.diag([-1.0, 1.0]))  # x_traj left of x_ref
        x = generate(g, 2)
        np.testing.assert_allclose(x, d["traj_" + anchoring], rtol=0, atol=1e-8)
    # The default pin (first feature frame only) is a different trajectory: it
    # leaves x_traj during state 1 instead of being held there.
    g = fr.generation_input(*args, eps=eps)
    x = generate(g, 2)
    np.testing.assert_allclose(x[1], d["x_traj"], atol=1e-3)
    assert np.abs(x - d["traj_origin"]).max() > 1.0
    assert np.linalg.norm(x[3] - d["x_traj"]) > 1.0


# --- frames -------------------------------------------------------------------------


def test_frame_types_and_constants():
    assert fr.FRAME_TYPES == (*TYPES, "C5", "C6")
    assert fr.FrameType("C2") == "C2" and str(fr.FrameType.C3) == "C3"
    assert fr.FrameType.C1.needs_reference and not fr.FrameType.C4.needs_reference
    f = fr.make_frame(fr.FrameType.C4, [1.0, 2.0], center=[160.0, 120.0])
    assert f.type == "C4" and f.dim == 2
    np.testing.assert_array_equal(f.origin, [160.0, 120.0])


def test_each_frame_type_knows_its_reference():
    T = fr.FrameType
    assert [t.needs_reference for t in T] == [True, True, False, False, True, True]
    assert [t.reference_count for t in T] == [1, 1, 0, 0, 2, 2]
    assert [t.fixed_reference for t in T] == [None, None, "x0", "center", None, None]
    assert [t.accepts_start for t in T] == [True, False, True, True, False, False]
    assert [t.default_reference for t in list(T)[:4]] == ["x0", "center", "x0", "center"]
    for pair in (T.C5, T.C6):
        with pytest.raises(ValueError, match=f"{pair.value} frame has no default reference"):
            _ = pair.default_reference
    assert [rpdhmm._core.frame_reference_count(t.value) for t in T] == [1, 1, 0, 0, 2, 2]
    assert fr.RESERVED_REFERENCES == (fr.X0, fr.CENTER) == ("x0", "center")
    # the vocabulary has one home: the data model and the learner use it
    assert rpdhmm.data.FRAME_TYPES is fr.FRAME_TYPES
    assert rpdhmm.data.RESERVED_REFERENCES is fr.RESERVED_REFERENCES
    assert rpdhmm.learner.FRAME_TYPES == ("C3", "C4", "C1", "C2", "C5", "C6")


_SCENE = rpdhmm.Scene({"cup": [10.0, 20.0], "box": [100.0, 50.0]}, [160.0, 120.0])


@pytest.mark.parametrize("type_, reference, name, x_ref", [
    ("C1", "box", "box", [100.0, 50.0]),
    ("C1", "x0", "x0", [10.0, 20.0]),
    ("C1", "center", "center", [160.0, 120.0]),
    ("C2", "box", "box", [100.0, 50.0]),
    ("C2", "center", "center", [160.0, 120.0]),
    ("C3", None, "x0", None),
    ("C3", "box", "x0", None),
    ("C4", "x0", "center", None),
])
def test_resolve_reference(type_, reference, name, x_ref):
    got_name, got_ref = fr.resolve_reference(type_, _SCENE, "cup", reference)
    assert got_name == name
    if x_ref is None:
        assert got_ref is None
    else:
        np.testing.assert_array_equal(got_ref, x_ref)


@pytest.mark.parametrize("type_, reference, name", [
    ("C1", None, "x0"), ("C2", None, "center"), ("C2", "x0", "center"), ("C1", "x0", "x0"),
    ("C2", "box", "box"), ("C3", None, "x0"), ("C4", None, "center"),
])
def test_resolve_reference_fallback(type_, reference, name):
    assert fr.resolve_reference(type_, _SCENE, "cup", reference, fallback=True)[0] == name
    # without a scene: the name only
    assert fr.resolve_reference(type_, None, None, reference, fallback=True) == (name, None)


@pytest.mark.parametrize("type_, reference, words", [
    ("C1", None, r"a reference object id \(verb 'v' has type C1 and refers to a landmark\), "
                 r"got None"),
    ("C2", "x0", r"a C2 frame needs a reference away from the trajector"),
    ("C1", "cup", r"'x0' is the trajector's own start position\), got 'cup', the trajector"),
    ("C3", "cup", r"verb 'v' has type C3 and needs no reference: leave it out"),
    ("C1", "ghost", r"one of the scene's objects \['cup', 'box'\] or 'center', 'x0', "
                    r"got 'ghost'"),
    ("C4", "ghost", r"got 'ghost'"),
    ("C1", ["box"], r"got \['box'\]"),
])
def test_resolve_reference_refuses(type_, reference, words):
    with pytest.raises(ValueError, match=r"^rpdhmm\.f: argument 'reference': expected .*" + words):
        fr.resolve_reference(type_, _SCENE, "cup", reference, verb="v", function="f")


def test_resolve_reference_refuses_a_bad_type_or_trajector():
    with pytest.raises(ValueError, match=r"argument 'type': expected one of 'C1', 'C2'"):
        fr.resolve_reference("C9", _SCENE, "cup", "box")
    with pytest.raises(ValueError, match=r"argument 'trajector': expected one of the scene's "
                       r"objects \['cup', 'box'\], got 'mug'"):
        fr.resolve_reference("C1", _SCENE, "mug", "box")


def test_c1_flip_on_and_off():
    x1 = np.array([100.0, 60.0])
    on = fr.make_frame("C1", x1, [200.0, 50.0])
    off = fr.make_frame("C1", x1, [40.0, 70.0])
    np.testing.assert_array_equal(on.R, np.diag([-1.0, 1.0]))
    np.testing.assert_array_equal(off.R, np.eye(2))
    assert fr.to_intrinsic(x1, on)[0] > 0 and fr.to_intrinsic(x1, off)[0] > 0
    # A start straight above the reference is not flipped; C1 at x(0) is C3.
    same = fr.make_frame("C1", x1, x1)
    np.testing.assert_array_equal(same.R, np.eye(2))
    np.testing.assert_array_equal(same.origin, fr.make_frame("C3", x1).origin)
    f3 = fr.make_frame("C1", [0.0, 5.0, 1.0], [2.0, 0.0, 0.0])
    np.testing.assert_array_equal(f3.R, np.diag([-1.0, 1.0, 1.0]))


@pytest.mark.parametrize("m", [2, 3])
def test_c2_is_a_rotation_toward_the_start(rng, m):
    for _ in range(25):
        x1, xr = rng.normal(scale=50.0, size=(2, m))
        f = fr.make_frame("C2", x1, xr)
        assert f.valid
        assert np.linalg.det(f.R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(f.R.T @ f.R, np.eye(m), atol=1e-12)
        p = fr.to_intrinsic(x1, f)
        np.testing.assert_allclose(p, np.r_[np.linalg.norm(x1 - xr), np.zeros(m - 1)],
                                   atol=1e-10)
        if m == 3:
            # The second axis is the vertical (z) made orthogonal to the first.
            z = np.array([0.0, 0.0, 1.0])
            e1 = (x1 - xr) / np.linalg.norm(x1 - xr)
            v = z - (z @ e1) * e1
            np.testing.assert_allclose(f.R[:, 1], v / np.linalg.norm(v), atol=1e-12)


def test_degenerate_candidates_are_reported():
    f = fr.make_frame("C2", [3.0, 4.0], [3.0, 4.0])
    assert not f.valid and "coincides" in f.why
    assert np.all(np.isfinite(f.R))
    v = fr.make_frame("C2", [1.0, 2.0, 9.0], [1.0, 2.0, 0.5])
    assert not v.valid and "vertical" in v.why
    assert "valid=False" in repr(v)
    valid, why = fr.candidate_validity(
        "C2", [1.0, 2.0, 9.0], [[1.0, 2.0, 0.5], [4.0, 2.0, 0.5], [1.0, 2.0, 9.0]])
    np.testing.assert_array_equal(valid, [False, True, False])
    assert why[1] == "" and "coincides" in why[2]
    for fn in (fr.to_intrinsic, fr.to_world):
        with pytest.raises(ValueError, match="argument 'frame': expected a valid frame"):
            fn(np.zeros((3, 3)), v)
    means, covars, durations = random_model(np.random.default_rng(1), 3, 2)
    with pytest.raises(ValueError, match=r"argument 'x_ref'.*degenerate"):
        fr.generation_input(means, covars, durations, "C2", [5.0, 5.0], [5.0, 5.0])
    # C1 is defined whatever the reference.
    assert fr.make_frame("C1", [3.0, 4.0], [3.0, 4.0]).valid


@pytest.mark.parametrize("x1, xr, word", [
    ([0.0, 0.0], [1e200, 0.0], "overflows"),
    ([-1e160, 5.0], [1e160, 5.0], "overflows"),
    ([0.0, 0.0, 0.0], [1e200, 0.0, 0.0], "overflows"),
    ([1e-160, 1e-160], [0.0, 0.0], "underflows"),
    ([0.0, 0.0, 0.0], [3e-170, 2e-170, 0.0], "underflows"),
])
def test_c2_axis_that_cannot_be_normalised_is_invalid(x1, xr, word):
    """A first axis whose squared length leaves the double range (R was 0, or
    not orthogonal, and marked valid) defines no frame: recognition leaves the
    candidate out and generation refuses it, naming the reason."""
    f = fr.make_frame("C2", x1, xr)
    assert not f.valid
    assert word in f.why and "normalised" in f.why, f.why
    np.testing.assert_array_equal(f.R, np.eye(len(x1)))
    near = np.array(x1, dtype=float)
    near[0] += max(1.0, 1e-6 * np.abs(near).max())  # a reference whose axis normalises
    valid, why = fr.candidate_validity("C2", x1, [xr, near])
    np.testing.assert_array_equal(valid, [False, True])
    assert word in why[0]
    feats = np.zeros((4, 3 * len(x1)))
    cf = fr.candidate_features(feats, "C2", x1, [xr])
    assert not cf.valid[0] and word in cf.why[0]
    means, covars, durations = random_model(np.random.default_rng(2), 3, len(x1))
    with pytest.raises(ValueError, match=rf"argument 'x_ref'.*{word}.*normalised"):
        fr.generation_input(means, covars, durations, "C2", x1, xr)
    with pytest.raises(ValueError, match="argument 'frame': expected a valid frame"):
        fr.to_intrinsic(np.zeros((2, len(x1))), f)


def test_a_frame_whose_r_is_not_orthogonal_is_refused():
    """A Frame rebuilt from a pickle with R = 0 (what the overflow above gave)
    or NaN in R is refused by every transform."""
    means, covars, _ = random_model(np.random.default_rng(3), 2, 2)
    for R in (np.zeros((2, 2)), np.array([[np.nan, 0.0], [0.0, 1.0]]), 2.0 * np.eye(2)):
        f = fr.Frame.__new__(fr.Frame)
        f.__setstate__(("C2", R, np.zeros(2), True, ""))
        for call, args in ((fr.to_intrinsic, (np.zeros((3, 2)), f)),
                           (fr.to_world, (np.zeros((3, 2)), f)),
                           (fr.features_to_intrinsic, (np.zeros((3, 6)), f)),
                           (fr.model_to_world, (means, covars, f))):
            with pytest.raises(ValueError, match=r"argument 'frame'.*orthogonal"):
                call(*args)


@pytest.mark.parametrize("m", [2, 3])
@pytest.mark.parametrize("type_", TYPES)
def test_world_intrinsic_world_is_the_identity(rng, m, type_):
    x1, xr, c = scene(rng, m)
    f = fr.make_frame(type_, x1, xr, c)
    x = rng.normal(scale=80.0, size=(23, m))
    np.testing.assert_allclose(fr.to_world(fr.to_intrinsic(x, f), f), x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fr.to_intrinsic(x, f), (x - f.origin) @ f.R, atol=1e-10)
    np.testing.assert_allclose(fr.to_intrinsic(x[0], f), fr.to_intrinsic(x, f)[0])
    xi = rpdhmm.features(x)
    xi_c = fr.features_to_intrinsic(xi, f)
    np.testing.assert_allclose(xi_c, rpdhmm.features(fr.to_intrinsic(x, f)), atol=1e-9)
    np.testing.assert_allclose(fr.features_to_world(xi_c, f), xi, atol=1e-9)


def test_feature_transform_with_windows_that_do_not_sum_to_zero(rng):
    windows = [[1.0], [-0.5, 0.0, 0.5], [0.2, 0.6, 0.2]]
    x = rng.normal(scale=10.0, size=(15, 2))
    f = fr.make_frame("C2", x[0], [40.0, -3.0])
    expect = rpdhmm.features(fr.to_intrinsic(x, f), windows)
    got = fr.features_to_intrinsic(rpdhmm.features(x, windows), f, windows)
    np.testing.assert_allclose(got, expect, atol=1e-10)


@pytest.mark.parametrize("type_", TYPES)
def test_candidate_features_equal_one_frame_at_a_time(rng, type_):
    x = rng.normal(scale=40.0, size=(30, 3))
    cands = rng.normal(scale=40.0, size=(5, 3))
    cands[1] = x[0]
    center = np.array([160.0, 120.0, 0.0])
    xi = rpdhmm.features(x)
    cf = fr.candidate_features(xi, type_, x[0], cands, center)
    assert cf.features.shape == (5, 28, 9)
    for c in range(5):
        f = fr.make_frame(type_, x[0], cands[c], center)
        assert cf.valid[c] == f.valid and cf.why[c] == f.why
        if f.valid:
            np.testing.assert_allclose(cf.features[c], fr.features_to_intrinsic(xi, f),
                                       rtol=0, atol=1e-12)
        else:
            assert not np.any(cf.features[c])
    assert cf.valid.all() == (type_ != "C2")


# --- model to world and the start pin ---------------------------------------------


@pytest.mark.parametrize("m", [2, 3])
@pytest.mark.parametrize("type_", TYPES)
def test_model_to_world_matches_explicit_formulas(rng, m, type_):
    means, covars, _ = random_model(rng, 4, m)
    x_traj, x_ref, center = scene(rng, m)
    f = fr.make_frame(type_, x_traj, x_ref, center)
    B = np.kron(np.eye(3), f.R)
    mu_o, cv_o = fr.model_to_world(means, covars, f)
    mu_p, cv_p = fr.model_to_world(means, covars, f, anchoring="paper", x_traj=x_traj)
    expect_o = means @ B.T
    expect_o[:, :m] += f.origin
    expect_p = means @ B.T
    expect_p[:, :m] = (means[:, :m] - means[0, :m]) @ f.R.T + x_traj  # eq. 12
    np.testing.assert_allclose(mu_o, expect_o, atol=1e-10)
    np.testing.assert_allclose(mu_p, expect_p, atol=1e-10)
    np.testing.assert_allclose(cv_o, B @ covars @ B.T, atol=1e-10)  # eq. 14
    np.testing.assert_array_equal(cv_o, cv_p)
    origin = {"C1": x_ref, "C2": x_ref, "C3": x_traj, "C4": center}[type_]
    np.testing.assert_allclose(f.origin, origin)


def test_pin_frame_and_pin_state(rng):
    means, covars, _ = random_model(rng, 3, 2)
    durations = np.array([3, 2, 2])
    xt = np.array([12.0, -4.0])
    eps = 1e-3
    g = fr.pin_start(means, covars, durations, xt, pin="frame", eps=eps)
    np.testing.assert_array_equal(g.state_index, [3, 0, 0, 1, 1, 2, 2])
    assert g.num_positions == 9 and g.means.shape == (4, 6) and g.precisions.shape == (4, 6, 6)
    np.testing.assert_array_equal(g.means[:3], means)
    np.testing.assert_array_equal(g.covars[:3], covars)
    pinned_mean, pinned_cov = g.means[3], g.covars[3]
    np.testing.assert_array_equal(pinned_mean[:2], xt)
    np.testing.assert_array_equal(pinned_mean[2:], means[0, 2:])
    np.testing.assert_array_equal(pinned_cov[:2, :2], eps * np.eye(2))
    assert not pinned_cov[:2, 2:].any() and not pinned_cov[2:, :2].any()
    np.testing.assert_array_equal(pinned_cov[2:, 2:], covars[0, 2:, 2:])
    np.testing.assert_allclose(g.precisions @ g.covars, np.broadcast_to(np.eye(6), (4, 6, 6)),
                               atol=1e-8)

    s = fr.pin_start(means, covars, durations, xt, pin="state", eps=eps)
    np.testing.assert_array_equal(s.state_index, [0, 0, 0, 1, 1, 2, 2])
    np.testing.assert_array_equal(s.means[0], pinned_mean)
    np.testing.assert_array_equal(s.covars[0], pinned_cov)
    np.testing.assert_array_equal(s.means[1:], means[1:])

    n = fr.pin_start(means, covars, durations, xt, pin="none")
    np.testing.assert_array_equal(n.means, means)
    np.testing.assert_allclose(n.precisions, np.linalg.inv(covars), rtol=1e-10, atol=1e-12)

    # Generated: "frame" starts at x_traj and leaves it; "state" holds it for state 1.
    xf, xs = generate(g, 2), generate(s, 2)
    np.testing.assert_allclose(xf[1], xt, atol=0.05)
    np.testing.assert_allclose(xs[1:4], np.broadcast_to(xt, (3, 2)), atol=0.05)


@pytest.mark.parametrize("pin", ["frame", "state", "none"])
@pytest.mark.parametrize("m", [2, 3])
@pytest.mark.parametrize("type_", TYPES)
def test_generating_in_the_world_equals_generating_in_the_frame(rng, pin, m, type_):
    """Origin anchoring: generate from the moved model, or generate in the
    intrinsic frame (start pinned at the intrinsic x_traj) and move the result."""
    means, covars, durations = random_model(rng, 5, m)
    x_traj, x_ref, center = scene(rng, m)
    g = fr.generation_input(means, covars, durations, type_, x_traj, x_ref, center, pin=pin,
                            eps=1e-2)
    world = generate(g, m)
    f = g.frame
    gi = fr.pin_start(means, covars, durations, fr.to_intrinsic(x_traj, f), pin=pin, eps=1e-2)
    intrinsic = generate(gi, m)
    np.testing.assert_allclose(world, fr.to_world(intrinsic, f), rtol=0, atol=1e-7)
    np.testing.assert_array_equal(g.state_index, gi.state_index)


@pytest.mark.parametrize("m", [2, 3])
def test_paper_anchoring_is_origin_anchoring_moved(rng, m):
    """Eq. 12 equals the origin-anchored model shifted by x_traj - (R mu0(1) + o);
    so are the trajectories generated from them."""
    means, covars, durations = random_model(rng, 4, m)
    x_traj, x_ref, center = scene(rng, m)
    for type_ in TYPES:
        kw = dict(x_ref=x_ref, center=center, pin="none")
        go = fr.generation_input(means, covars, durations, type_, x_traj, **kw)
        gp = fr.generation_input(means, covars, durations, type_, x_traj, anchoring="paper",
                                 **kw)
        shift = x_traj - (go.frame.R @ means[0, :m] + go.frame.origin)
        np.testing.assert_allclose(generate(gp, m), generate(go, m) + shift, atol=1e-7)


# --- likelihoods under rigid motions of the scene ---------------------------------


def log_density(xi: np.ndarray, means, covars, state_index) -> float:
    diff = xi - means[state_index]
    C = covars[state_index]
    _, logdet = np.linalg.slogdet(C)
    maha = np.einsum("fi,fi->f", diff, np.linalg.solve(C, diff[..., None])[..., 0])
    return float(-0.5 * np.sum(maha + logdet + xi.shape[1] * np.log(2 * np.pi)))


def rotation(m: int, angle: float, tilt: float = 0.0) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    if m == 2:
        return np.array([[c, -s], [s, c]])
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    ct, st = np.cos(tilt), np.sin(tilt)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, ct, -st], [0.0, st, ct]])
    return Rx @ Rz


def scene_log_likelihood(type_, x, x_ref, center, model) -> float:
    means, covars, state_index = model
    f = fr.make_frame(type_, x[0], x_ref, center)
    xi = fr.features_to_intrinsic(rpdhmm.features(x), f)
    return log_density(xi, means, covars, state_index)


@pytest.mark.parametrize("m", [2, 3])
def test_log_likelihood_invariance_under_rigid_motions(rng, m):
    T = 20
    x = np.cumsum(rng.normal(scale=5.0, size=(T, m)), axis=0) + 100.0
    x_ref = rng.uniform(50, 250, size=m)
    center = np.full(m, 150.0)
    means, covars, _ = random_model(rng, 4, m)
    model = (means, covars, np.repeat(np.arange(4), [5, 5, 4, 4]))
    t = rng.normal(scale=30.0, size=m)
    Q = rotation(m, 0.7)  # about the vertical in 3-D
    tilt = rotation(m, 0.7, tilt=0.4) if m == 3 else None

    def ll(type_, motion):
        # The trajectory and the objects move; the camera (and its centre) stays.
        moved = x @ motion[0].T + motion[1]
        ref = x_ref @ motion[0].T + motion[1]
        return scene_log_likelihood(type_, moved, ref, center, model)

    ident = (np.eye(m), np.zeros(m))
    base = {k: ll(k, ident) for k in TYPES}
    assert all(np.isfinite(v) for v in base.values())
    # Translations: C1, C2, C3 do not see them; C4 does (the centre stays put).
    for k in ("C1", "C2", "C3"):
        assert ll(k, (np.eye(m), t)) == pytest.approx(base[k], rel=1e-10)
    assert abs(ll("C4", (np.eye(m), t)) - base["C4"]) > 0.1
    # Rotations (+ translation): only C2 turns with the scene.
    assert ll("C2", (Q, t)) == pytest.approx(base["C2"], rel=1e-10)
    for k in ("C1", "C3", "C4"):
        assert ll(k, (Q, t)) != pytest.approx(base[k], rel=1e-3)
    if m == 3:
        # C2's second axis is the world vertical, so tilting the scene changes it.
        assert abs(ll("C2", (tilt, t)) - base["C2"]) > 0.1


# --- argument checks -----------------------------------------------------------------


def test_frames_pickle():
    f = fr.make_frame("C2", [1.0, 2.0, 3.0], [4.0, 0.0, 1.0])
    g = pickle.loads(pickle.dumps(f))
    assert g.type == f.type and g.valid
    np.testing.assert_array_equal(g.R, f.R)
    np.testing.assert_array_equal(g.origin, f.origin)


def _model_args():
    means, covars, durations = random_model(np.random.default_rng(0), 3, 2)
    return means, covars, durations


@pytest.mark.parametrize(
    ("call", "exc", "argument", "words"),
    [
        (lambda: fr.make_frame("C9", [0, 0], [1, 1]), ValueError, "type", "one of 'C1'"),
        (lambda: fr.make_frame(1, [0, 0], [1, 1]), TypeError, "type", "one of 'C1'"),
        (lambda: fr.make_frame("C1", [0, np.nan], [1, 1]), ValueError, "x_first", "finite"),
        (lambda: fr.make_frame("C1", [0, 0, 0, 0], [1, 1]), ValueError, "x_first",
         "2 or 3 coordinates"),
        (lambda: fr.make_frame("C1", [0, 0], [1, 1, 1]), ValueError, "x_ref", "2 coordinates"),
        (lambda: fr.make_frame("C2", [0, 0]), ValueError, "x_ref", "reference point for C2"),
        (lambda: fr.make_frame("C4", [0, 0]), ValueError, "center", "workspace centre"),
        (lambda: fr.make_frame("C3", "ab"), TypeError, "x_first", "real numbers"),
        (lambda: fr.to_intrinsic(np.zeros((4, 3)), fr.make_frame("C3", [0, 0])), ValueError,
         "x", "(T, 2)"),
        (lambda: fr.to_intrinsic(np.zeros((4, 2)), "C3"), TypeError, "frame", "a Frame"),
        (lambda: fr.features_to_intrinsic(np.zeros((4, 4)), fr.make_frame("C3", [0, 0])),
         ValueError, "features", "(F, 6)"),
        (lambda: fr.candidate_features(np.zeros((4, 6)), "C1", [0, 0], np.zeros((3, 3))),
         ValueError, "candidates", "(C, 2)"),
        (lambda: fr.model_to_world(*_model_args()[:2], fr.make_frame("C3", [0, 0]),
                                   anchoring="first"), ValueError, "anchoring", "'origin'"),
        (lambda: fr.model_to_world(*_model_args()[:2], fr.make_frame("C3", [0, 0]),
                                   anchoring="paper"), ValueError, "x_traj", "trajector"),
        (lambda: fr.model_to_world(_model_args()[0][:, :5], _model_args()[1],
                                   fr.make_frame("C3", [0, 0])), ValueError, "means", "(N, 6)"),
        (lambda: fr.model_to_world(_model_args()[0], _model_args()[1][:2],
                                   fr.make_frame("C3", [0, 0])), ValueError, "covars",
         "(3, 6, 6)"),
        (lambda: fr.pin_start(*_model_args(), [0, 0], eps=0.0), ValueError, "eps", "> 0"),
        (lambda: fr.pin_start(*_model_args(), [0, 0], eps=-1e-3), ValueError, "eps", "> 0"),
        (lambda: fr.pin_start(*_model_args(), [0, 0], eps=np.inf), ValueError, "eps", "> 0"),
        (lambda: fr.pin_start(*_model_args(), [0, 0], eps=True), TypeError, "eps", "real"),
        (lambda: fr.pin_start(*_model_args(), [0, 0], pin="first"), ValueError, "pin",
         "'frame'"),
        (lambda: fr.pin_start(*_model_args()[:2], [2, 0, 1], [0, 0]), ValueError, "durations",
         ">= 1"),
        (lambda: fr.pin_start(*_model_args()[:2], [2, 1], [0, 0]), ValueError, "durations",
         "3 state durations"),
        (lambda: fr.pin_start(*_model_args()[:2], [2, 1.5, 1], [0, 0]), ValueError,
         "durations", "whole numbers"),
        (lambda: fr.pin_start(*_model_args()[:2], ["a", "b", "c"], [0, 0]), TypeError,
         "durations", "integers"),
        (lambda: fr.generation_input(*_model_args(), "C1", [0, np.nan], [1, 1]), ValueError,
         "x_traj", "finite"),
        (lambda: fr.generation_input(*_model_args(), "C9", [0, 0], [1, 1]), ValueError, "type",
         "one of"),
    ],
)
def test_bad_input_is_refused(call, exc, argument, words):
    with pytest.raises(exc) as info:
        call()
    msg = str(info.value)
    assert f"argument '{argument}'" in msg, msg
    assert words in msg, msg
    assert msg.startswith("rpdhmm."), msg


def test_covariances_must_be_symmetric_positive_definite():
    means, covars, durations = _model_args()
    bad = covars.copy()
    bad[1, 0, 0] = -5.0
    with pytest.raises(ValueError, match=r"argument 'covars'.*block 1 not positive definite"):
        fr.pin_start(means, bad, durations, [0.0, 0.0])
    asym = covars.copy()
    asym[2, 0, 1] += 1.0
    with pytest.raises(ValueError, match=r"argument 'covars'.*symmetric"):
        fr.generation_input(means, asym, durations, "C3", [0.0, 0.0])
    nan = covars.copy()
    nan[0, 3, 3] = np.nan
    with pytest.raises(ValueError, match=r"argument 'covars'.*finite"):
        fr.pin_start(means, nan, durations, [0.0, 0.0])


def _start_frame_model(rng, n: int, m: int):
    """(means, covars, start_means, start_covars) of n states over the standard
    windows' 3m features, drawn from ``rng``."""
    dim = 3 * m
    a = rng.normal(size=(n, dim, dim))
    covars = a @ a.transpose(0, 2, 1) + 0.5 * np.eye(dim)
    means = rng.normal(size=(n, dim))
    b = rng.normal(size=(n, m, m))
    s_covars = b @ b.transpose(0, 2, 1) + 0.3 * np.eye(m)
    return means, covars, rng.normal(size=(n, m)), s_covars


def test_with_start_frame_is_the_product_of_the_two_gaussians():
    """log N(x; μ, Σ) - log N(x; μ_i, Σ_i) - log N(x_pos; x_start + μ'_i, Σ'_i) is
    the same for every x: the result is the normalised product."""
    from scipy.stats import multivariate_normal as mvn

    from rpdhmm.frames import with_start_frame

    rng = np.random.default_rng(5)
    n, m, dim = 3, 2, 6
    means, covars, s_means, s_covars = _start_frame_model(rng, n, m)
    x_start = np.array([3.0, -1.0])
    mu, cv = with_start_frame(means, covars, s_means, s_covars, x_start)
    for i in range(n):
        xs = rng.normal(size=(5, dim))
        diff = (mvn(mu[i], cv[i]).logpdf(xs) - mvn(means[i], covars[i]).logpdf(xs)
                - mvn(x_start + s_means[i], s_covars[i]).logpdf(xs[:, :m]))
        np.testing.assert_allclose(diff, diff[0], atol=1e-9)
        np.testing.assert_allclose(cv[i], cv[i].T)
    with pytest.raises(ValueError, match="start_means"):
        with_start_frame(means, covars, s_means[:2], s_covars, x_start)
    with pytest.raises(ValueError, match="x_start"):
        with_start_frame(means, covars, s_means, s_covars, np.ones(4))
    with pytest.raises(ValueError, match=r"'start_covars': expected positive definite"):
        with_start_frame(means, covars, s_means, np.zeros((n, m, m)), x_start)


def test_generation_input_with_a_start_frame_is_one_call_into_the_kernels(monkeypatch):
    """The frame, the start-frame product, the move to the world and the pin are
    one crossing, and give what the steps give one at a time."""
    from rpdhmm import _core
    from rpdhmm.frames import with_start_frame

    means, covars, *start = _start_frame_model(np.random.default_rng(6), 3, 2)
    x_traj, x_ref = np.array([4.0, 1.0]), np.array([1.0, 2.0])
    calls = []
    for name in ("make_frame", "to_intrinsic", "with_start_frame", "generation_input"):
        real = getattr(_core, name)
        monkeypatch.setattr(_core, name, lambda *a, _f=real, _n=name, **k: (calls.append(_n),
                                                                           _f(*a, **k))[1])
    gi = fr.generation_input(means, covars, [2, 3, 2], "C2", x_traj, x_ref=x_ref,
                             start_frame=tuple(start))
    assert calls == ["generation_input"]
    monkeypatch.undo()
    frame = fr.make_frame("C2", x_traj, x_ref)
    mu, cv = with_start_frame(means, covars, *start, fr.to_intrinsic(x_traj, frame))
    steps = fr.generation_input(mu, cv, [2, 3, 2], "C2", x_traj, x_ref=x_ref)
    np.testing.assert_array_equal(gi.means, steps.means)
    np.testing.assert_array_equal(gi.precisions, steps.precisions)
    np.testing.assert_array_equal(gi.state_index, steps.state_index)
    np.testing.assert_array_equal(gi.frame.R, frame.R)


# --- C5 and C6: frames between two references (SPEC §11) -------------------------------


def test_c5_is_c1_at_the_midpoint_whatever_the_order():
    rng = np.random.default_rng(8)
    for m in (2, 3):
        for _ in range(10):
            x1, a, b = rng.normal(size=(3, m)) * 50
            f = fr.make_frame("C5", x1, [a, b])
            c1 = fr.make_frame("C1", x1, (a + b) / 2)
            np.testing.assert_array_equal(f.R, c1.R)
            np.testing.assert_allclose(f.origin, (a + b) / 2, atol=1e-12)
            np.testing.assert_array_equal(fr.make_frame("C5", x1, [b, a]).R, f.R)
            assert fr.to_intrinsic(x1, f)[0] >= 0.0


def _pair_frame_by_hand(x1, a, b):
    """The C6 frame from its definition, in NumPy: origin the midpoint, e1 along
    b - a for the pair in lexicographic order, e2 perpendicular (3-D: the
    vertical made orthogonal, e3 = e1 x e2), turned by 180 degrees (e1 and the
    last axis negated) when the start is on the negative side of the last axis."""
    x1, a, b = (np.asarray(v, dtype=float) for v in (x1, a, b))
    if tuple(b) < tuple(a):
        a, b = b, a
    o = (a + b) / 2
    e1 = (b - a) / np.linalg.norm(b - a)
    if len(x1) == 2:
        axes = [e1, np.array([-e1[1], e1[0]])]
    else:
        z = np.array([0.0, 0.0, 1.0])
        e2 = z - (z @ e1) * e1
        e2 /= np.linalg.norm(e2)
        axes = [e1, e2, np.cross(e1, e2)]
    if axes[-1] @ (x1 - o) < 0:
        axes[0], axes[-1] = -axes[0], -axes[-1]
    return o, np.stack(axes, axis=1)


@pytest.mark.parametrize("x1, a, b", [
    ([120.0, 150.0], [100.0, 50.0], [200.0, 80.0]),
    ([10.0, -40.0], [100.0, 50.0], [20.0, 80.0]),
    ([0.3, 1.0, 0.3], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.2]),
    ([-2.0, -1.0, 5.0], [0.0, 3.0, 1.0], [4.0, -1.0, 0.0]),
    # ties: on the bisector, on the line between them, right above the midpoint
    ([150.0, 40.0], [100.0, 100.0], [200.0, 100.0]),
    ([130.0, 100.0], [100.0, 100.0], [200.0, 100.0]),
    ([150.0, 100.0, 80.0], [100.0, 100.0, 0.0], [200.0, 100.0, 0.0]),
    ([150.0, 100.0, 0.0], [100.0, 100.0, 0.0], [200.0, 100.0, 0.0]),
])
def test_c6_frame_is_the_pair_frame_and_ignores_the_order(x1, a, b):
    o, R = _pair_frame_by_hand(x1, a, b)
    for pair in ([a, b], [b, a]):
        f = fr.make_frame("C6", x1, pair)
        assert f.valid and f.type == "C6"
        np.testing.assert_allclose(f.origin, o, atol=1e-12)
        np.testing.assert_allclose(f.R, R, atol=1e-12)
        assert np.linalg.det(f.R) == pytest.approx(1.0)
        inner = fr.to_intrinsic(np.asarray(x1), f)
        assert inner[-1] >= 0
    # the midpoint is the origin and the pair lies on the first axis
    ends = fr.to_intrinsic(np.array([a, b]), fr.make_frame("C6", x1, [a, b]))
    np.testing.assert_allclose(ends[:, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(ends[0, 0], -ends[1, 0], atol=1e-12)


def test_pair_frames_degenerate_pairs_and_bad_shapes_are_named():
    f = fr.make_frame("C6", [0.0, 0.0], [[1.0, 1.0], [1.0, 1.0]])
    assert not f.valid and "coincide" in f.why
    f = fr.make_frame("C6", [0.0, 0.0, 0.0], [[1.0, 1.0, 0.0], [1.0, 1.0, 2.0]])
    assert not f.valid and "vertical" in f.why
    with pytest.raises(ValueError, match=r"'x_ref': expected the two reference points of a C5 "
                       r"frame, shape \(2, 2\), got shape \(2,\)"):
        fr.make_frame("C5", [0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"'x_ref': expected the two reference points, shape "
                       r"\(2, m\) for C5, got None"):
        fr.make_frame("C5", [0.0, 0.0])
    with pytest.raises(ValueError, match=r"'candidates': expected a \(C, 2, 2\) array of "
                       r"reference pairs"):
        fr.candidate_frames("C5", [0.0, 0.0], np.ones((3, 2)))
    frames = fr.candidate_frames("C6", [0.0, 5.0], [[[1.0, 0.0], [3.0, 0.0]],
                                                     [[1.0, 0.0], [1.0, 0.0]]])
    assert [f.valid for f in frames] == [True, False]
    with pytest.raises(ValueError, match=r"'x_ref': expected the two references of a C5 "
                       r"frame, 4 entries \(x_a then x_b\), got 2 entries"):
        rpdhmm._core.make_frame("C5", np.zeros(2), np.ones(2), np.zeros(0))


@pytest.mark.parametrize("kind", ["C5", "C6"])
def test_pair_candidate_features_match_each_frame(kind):
    rng = np.random.default_rng(3)
    traj = np.cumsum(rng.normal(size=(30, 2)), 0) * 4 + 100
    xi = rpdhmm.features(traj)
    pairs = rng.uniform(0, 300, size=(5, 2, 2))
    cf = fr.candidate_features(xi, kind, traj[0], pairs)
    assert cf.features.shape == (5, len(xi), xi.shape[1]) and cf.valid.all()
    for c in range(5):
        f = fr.make_frame(kind, traj[0], pairs[c])
        np.testing.assert_array_equal(cf.features[c], fr.features_to_intrinsic(xi, f))


_PAIR_SCENE = rpdhmm.Scene({"cup": [0.0, 0.0], "box": [10.0, 0.0], "tray": [5.0, 5.0]},
                           [0.0, 0.0])


@pytest.mark.parametrize("kind", ["C5", "C6"])
def test_resolve_reference_takes_a_pair(kind):
    name, x_ref = fr.resolve_reference(kind, _PAIR_SCENE, "tray", ["cup", "box"])
    assert name == ("cup", "box")
    np.testing.assert_array_equal(x_ref, [[0.0, 0.0], [10.0, 0.0]])
    assert fr.reference_name(name) == "cup+box" and fr.reference_name("cup") == "cup"


@pytest.mark.parametrize("reference, exc, words", [
    ("cup", ValueError, r"a pair of two different object ids \(A, B\), the references of a "
                        r"C5 or C6 verb, got str 'cup'"),
    (("cup", "cup"), ValueError, r"got \('cup', 'cup'\), the same object twice"),
    (("cup", "tray"), ValueError, r"two landmarks other than the trajector, got \('cup', "
                                  r"'tray'\), which names the trajector 'tray'"),
    (("cup", "mug"), ValueError, r"two of the scene's objects \['cup', 'box', 'tray'\], got "
                                 r"\('cup', 'mug'\) \('mug' is not one\)"),
    (None, ValueError, r"a pair of object ids \(A, B\) \(type C5 and refers to two "
                       r"landmarks\), got None"),
    (("cup", "box", "tray"), ValueError, r"a pair of two different object ids"),
    (3, TypeError, r"a pair of two different object ids"),
])
def test_resolve_reference_refuses_a_bad_pair(reference, exc, words):
    with pytest.raises(exc, match=r"^rpdhmm\.resolve_reference: argument 'reference': "
                       r"expected .*" + words):
        fr.resolve_reference("C5", _PAIR_SCENE, "tray", reference)


def test_a_pair_is_refused_for_a_one_reference_type():
    with pytest.raises(ValueError, match=r"expected one object id \(type C1, one reference\), "
                       r"got \('cup', 'box'\)"):
        fr.resolve_reference("C1", _PAIR_SCENE, "tray", ("cup", "box"))
