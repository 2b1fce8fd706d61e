"""Generation under conditions (docs/constraints.md) against independent answers:
hard via-points against a dense equality-constrained (KKT) solve, soft ones and
the conditioned distribution against dense Gaussian conditioning, and the
exact start of VerbModel.generate."""

import numpy as np
import pytest
import scipy.sparse as sp
from test_generator import LONG_WINDOWS, random_precisions, sparse_w

import rpdhmm
from rpdhmm import ViaPoint, _core
from rpdhmm.delta import STANDARD_WINDOWS, as_windows


def dense_problem(windows, means, precisions, T, m):
    W = sparse_w(windows, T, m)
    blocks = precisions if precisions.ndim == 3 else [np.diag(p) for p in precisions]
    P = sp.block_diag(blocks, format="csr")
    return (W.T @ P @ W).toarray(), W.T @ (P @ means.ravel())


def window_row(windows, t, k, i, T, m):
    """The functional (W^(k) x)_t[i] as a row over the T m entries of x."""
    win = windows[k]
    L = (len(win) - 1) // 2
    r = np.zeros(T * m)
    for tau, c in zip(range(-L, L + 1), win):
        r[(t + tau) * m + i] += c
    return r


def dense_conditioned(windows, means, precisions, T, m, via):
    """Mean and covariance of N(x̂, A⁻¹) with the soft terms as observations and
    conditioned on the hard ones, by dense linear algebra."""
    A, b = dense_problem(windows, means, precisions, T, m)
    C, d = [], []
    for v in via:
        t = v.time % T
        for k, vec, cov in ((0, v.position, v.covariance), (1, v.velocity,
                                                            v.velocity_covariance)):
            if vec is None:
                continue
            n = len(vec)
            H = np.stack([window_row(windows, t, k, i, T, m) for i in range(n)])
            if cov is None:
                C.extend(H)
                d.extend(vec)
            else:
                Pv = np.linalg.inv(cov)
                A = A + H.T @ Pv @ H
                b = b + H.T @ Pv @ vec
    S = np.linalg.inv(A)
    x = S @ b
    if C:
        C, d = np.array(C), np.array(d)
        G = S @ C.T
        M = C @ G
        x = x + G @ np.linalg.solve(M, d - C @ x)
        S = S - G @ np.linalg.solve(M, G.T)
    return x.reshape(T, m), S


def blocks_of(S, T, m):
    return np.stack([S[t * m:(t + 1) * m, t * m:(t + 1) * m] for t in range(T)])


def state_problem(rng, T, m, full, windows=STANDARD_WINDOWS, N=4):
    w = as_windows(windows)
    K, F = w.count, T - 2 * w.max_half_width
    mu = rng.normal(size=(N, K * m)) * 3
    p = random_precisions(rng, N, K * m, full)
    q = np.sort(rng.integers(0, N, size=F))
    return mu, p, q


VIA_SETS = {
    "hard positions": lambda T, m, rng: [ViaPoint(0, rng.normal(size=m)),
                                         ViaPoint(T // 2, rng.normal(size=m)),
                                         ViaPoint(-1, rng.normal(size=m))],
    "hard partial": lambda T, m, rng: [ViaPoint(3, rng.normal(size=max(1, m - 1)))],
    "hard velocity": lambda T, m, rng: [ViaPoint(T // 3, velocity=rng.normal(size=m)),
                                        ViaPoint(T - 4, rng.normal(size=m),
                                                 velocity=np.zeros(m))],
    "soft": lambda T, m, rng: [ViaPoint(T // 2, rng.normal(size=m), covariance=0.5),
                               ViaPoint(5, velocity=rng.normal(size=m),
                                        velocity_covariance=np.eye(m) * 0.1)],
    "mixed": lambda T, m, rng: [ViaPoint(1, rng.normal(size=m)),
                                ViaPoint(T // 2, rng.normal(size=m), covariance=2.0,
                                         velocity=rng.normal(size=m)),
                                ViaPoint(-3, velocity=rng.normal(size=m),
                                         velocity_covariance=0.3)],
}


@pytest.mark.parametrize("kind", list(VIA_SETS))
@pytest.mark.parametrize("m", [1, 2, 3, 6])
@pytest.mark.parametrize("full", [True, False], ids=["full", "diagonal"])
@pytest.mark.parametrize("indexed", [True, False], ids=["states", "frames"])
def test_conditioned_mean_and_covariance_equal_dense(kind, m, full, indexed, rng):
    T = 24
    mu, p, q = state_problem(rng, T, m, full)
    via = VIA_SETS[kind](T, m, rng)
    if indexed:
        dist = rpdhmm.TrajectoryDistribution.from_states(mu, p, q, via=via)
    else:
        dist = rpdhmm.TrajectoryDistribution.from_frames(mu[q], p[q], via=via)
    x_ref, S_ref = dense_conditioned(STANDARD_WINDOWS, mu[q], p[q], T, m, via)
    scale = np.abs(x_ref).max()
    np.testing.assert_allclose(dist.mean, x_ref, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(dist.covariance_blocks(), blocks_of(S_ref, T, m), rtol=0,
                               atol=1e-10 * np.abs(S_ref).max())
    # hard conditions hold to rounding (positions exactly: they are eliminated)
    for v in via:
        if v.position is not None and v.covariance is None:
            n = len(v.position)
            assert np.array_equal(dist.mean[v.time, :n], v.position)
        if v.velocity is not None and v.velocity_covariance is None:
            t = v.time % T
            vel = (dist.mean[t + 1] - dist.mean[t - 1]) / 2
            np.testing.assert_allclose(vel, v.velocity, rtol=0, atol=1e-9 * scale)


def test_long_windows(rng):
    T, m = 40, 2
    mu, p, q = state_problem(rng, T, m, True, LONG_WINDOWS)
    via = [ViaPoint(0, [1.0, 2.0]), ViaPoint(20, [0.5, -1.0], velocity=[0.1, 0.0]),
           ViaPoint(30, [3.0, 3.0], covariance=0.2)]
    dist = rpdhmm.TrajectoryDistribution.from_states(mu, p, q, LONG_WINDOWS, via=via)
    x_ref, S_ref = dense_conditioned(LONG_WINDOWS, mu[q], p[q], T, m, via)
    np.testing.assert_allclose(dist.mean, x_ref, rtol=0, atol=1e-9 * np.abs(x_ref).max())
    np.testing.assert_allclose(dist.covariance_blocks(), blocks_of(S_ref, T, m), rtol=0,
                               atol=1e-10 * np.abs(S_ref).max())


def test_samples_meet_the_hard_conditions_and_follow_the_conditioned_law(rng):
    T, m = 16, 2
    mu, p, q = state_problem(rng, T, m, True)
    via = [ViaPoint(0, [0.3, -0.2]), ViaPoint(6, [1.5, 0.0]), ViaPoint(9, velocity=[0.7, 0.0]),
           ViaPoint(12, [0.0, 1.0], covariance=0.5)]
    dist = rpdhmm.TrajectoryDistribution.from_states(mu, p, q, via=via)
    draws = dist.sample(20000, seed=3)
    assert np.array_equal(draws[:, 0], np.broadcast_to([0.3, -0.2], (20000, 2)))
    assert np.all(draws[:, 6] == [1.5, 0.0])
    np.testing.assert_allclose((draws[:, 10, 0] - draws[:, 8, 0]) / 2, 0.7, rtol=0, atol=1e-12)
    x_ref, S_ref = dense_conditioned(STANDARD_WINDOWS, mu[q], p[q], T, m, via)
    emp = np.cov(draws.reshape(len(draws), -1).T)
    sd = np.sqrt(np.diag(S_ref))
    assert np.abs(draws.mean(0) - x_ref).max() < 5 * sd.max() / np.sqrt(len(draws))
    assert np.abs(emp - S_ref).max() < 0.05 * np.abs(S_ref).max()
    # deterministic per seed
    assert np.array_equal(draws[:5], dist.sample(20000, seed=3)[:5])


def test_no_conditions_is_the_plain_system_bit_for_bit(rng):
    T, m = 50, 3
    mu, p, q = state_problem(rng, T, m, True)
    plain = rpdhmm.TrajectoryDistribution.from_states(mu, p, q)
    for via in (None, []):
        other = rpdhmm.TrajectoryDistribution.from_states(mu, p, q, via=via)
        assert np.array_equal(plain.mean, other.mean)
        assert np.array_equal(plain.covariance_blocks(), other.covariance_blocks())
        assert np.array_equal(plain.sample(3, seed=1), other.sample(3, seed=1))


def test_conditioning_is_deterministic_and_long_trajectories_stay_exact(rng):
    T, m = 20_000, 2
    mu, p, q = state_problem(rng, T, m, True)
    via = [ViaPoint(t, [float(t), -float(t)]) for t in range(0, T, 2000)]
    a = rpdhmm.TrajectoryDistribution.from_states(mu, p, q, via=via)
    b = rpdhmm.TrajectoryDistribution.from_states(mu, p, q, via=via)
    assert np.array_equal(a.mean, b.mean)
    for v in via:
        assert np.array_equal(a.mean[v.time], v.position)


@pytest.mark.parametrize("via, match", [
    ([ViaPoint(24, [0.0, 0.0])], r"frame indices in \[-24, 24\)"),
    ([ViaPoint(0, velocity=[0.0, 0.0])], r"velocity at a frame in \[1, 23\)"),
    ([ViaPoint(3, [0.0, 0.0, 0.0])], "at most 2 coordinates"),
    ([ViaPoint(3, [0.0, 0.0]), ViaPoint(3, [1.0, 0.0])], "fix each entry to one value"),
    ([ViaPoint(4, [0.0, 0.0]), ViaPoint(6, [1.0, 0.0]), ViaPoint(5, velocity=[1.0, 0.0])],
     "independent equalities"),
    ([ViaPoint(3, [0.0, 0.0], frame="verb")], "frame 'world'"),
    (3, "a ViaPoint or a list"),
    (["x"], "a list of rpdhmm.ViaPoint"),
])
def test_bad_conditions_are_refused(via, match, rng):
    mu, p, q = state_problem(rng, 24, 2, True)
    with pytest.raises((ValueError, TypeError), match=match):
        rpdhmm.TrajectoryDistribution.from_states(mu, p, q, via=via)


@pytest.mark.parametrize("kwargs, match", [
    (dict(time=1.0, position=[0.0]), "integer frame index"),
    (dict(time=True, position=[0.0]), "integer frame index"),
    (dict(time=1), "a position, a velocity or both"),
    (dict(time=1, position=[0.0], covariance=0.0), "variance > 0"),
    (dict(time=1, position=[0.0, 1.0], covariance=[[1.0, 2.0], [2.0, 1.0]]), "positive definite"),
    (dict(time=1, position=[0.0, 1.0], covariance=np.eye(3)), r"\(2, 2\) covariance"),
    (dict(time=1, velocity=[0.0], covariance=1.0), "there is no position"),
    (dict(time=1, position=[np.inf]), "finite"),
    (dict(time=1, position=np.zeros(7)), "1 to 6 coordinates"),
    (dict(time=1, position=[0.0], frame="robot"), r"one of \['world', 'verb'\]"),
])
def test_bad_via_points_are_refused(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        ViaPoint(**kwargs)


# ---------------------------------------------------------------- VerbModel.generate


@pytest.fixture(scope="module")
def jump_over():
    from rpdhmm.experiments import demonstrator

    exp = demonstrator.make_experiment(0)
    models, _ = rpdhmm.learn([d for d in exp.training(5) if d.verb in ("jump-over",
                                                                         "move-away")],
                             executor="serial")
    reqs = {d.verb: r for d, r in zip(exp.test, exp.requests)}
    return models, reqs


def test_start_step_is_the_demonstrations_mean_first_step(jump_over):
    models, _ = jump_over
    vm = models["move-away"]
    assert vm.start_step.shape == (2,) and np.all(np.isfinite(vm.start_step))
    d = vm.to_dict()
    assert d["start_step"] == vm.start_step.tolist()
    back = rpdhmm.VerbModel.from_dict(d)
    assert np.array_equal(back.start_step, vm.start_step)
    del d["start_step"]
    assert rpdhmm.VerbModel.from_dict(d).start_step is None  # older files: at rest
    d["start_step"] = [1.0, "x"]
    with pytest.raises(rpdhmm.ModelFormatError, match="field 'start_step': expected 2 finite"):
        rpdhmm.VerbModel.from_dict(d)


def test_generation_starts_exactly_on_the_trajector(jump_over):
    models, reqs = jump_over
    for verb in ("jump-over", "move-away"):
        vm, req = models[verb], reqs[verb]
        ref = req.reference if vm.type in ("C1", "C2") else None
        x0 = np.asarray(req.scene.objects[req.trajector])
        g = vm.generate(req.scene, req.trajector, ref, pin="exact")
        assert np.array_equal(g.trajectory[0], x0)
        # the second frame: one learned first step on, in this request's frame
        frame = rpdhmm.frames.make_frame(vm.type, x0, req.scene.objects.get(ref),
                                         req.scene.center)
        np.testing.assert_allclose(g.trajectory[1], x0 + np.asarray(frame.R) @ vm.start_step,
                                   atol=1e-12)
        assert np.all(g.covariance[:2] == 0)
        rest = vm.generate(req.scene, req.trajector, ref, start_velocity=[0.0, 0.0])
        assert np.array_equal(rest.trajectory[1], x0)
        old = vm.generate(req.scene, req.trajector, ref, pin="frame")
        assert not np.array_equal(old.trajectory[0], x0)
        v = np.array([1.5, -0.5])
        g = vm.generate(req.scene, req.trajector, ref, pin="exact", start_velocity=v)
        assert np.array_equal(g.trajectory[1], x0 + v)


def test_via_points_in_the_world_and_in_the_verbs_frame(jump_over):
    models, reqs = jump_over
    vm, req = models["jump-over"], reqs["jump-over"]
    T = vm.num_frames_in(req.scene, req.trajector, req.reference)
    free = vm.generate(req.scene, req.trajector, req.reference)
    assert free.trajectory.shape[0] == T
    target = free.trajectory[T // 2] + [0.0, 25.0]
    g = vm.generate(req.scene, req.trajector, req.reference, samples=4, seed=0,
                    via=[ViaPoint(T // 2, target)])
    assert np.array_equal(g.trajectory[T // 2], target)
    assert np.all(g.samples[:, T // 2] == target)
    # a soft via-point pulls less the larger its variance
    pulls = [np.linalg.norm(vm.generate(req.scene, req.trajector, req.reference,
                                        via=[ViaPoint(T // 2, target, covariance=c)])
                            .trajectory[T // 2] - free.trajectory[T // 2]) for c in (0.1, 10.0)]
    assert 25.0 > pulls[0] > pulls[1] > 0
    # the verb's frame: its origin is the landmark (C1/C2)
    g = vm.generate(req.scene, req.trajector, req.reference,
                    via=[ViaPoint(-1, [0.0, 0.0], frame="verb")])
    np.testing.assert_allclose(g.trajectory[-1], req.scene.objects[req.reference], atol=1e-9)


def test_generate_names_what_is_wrong(jump_over):
    models, reqs = jump_over
    vm, req = models["jump-over"], reqs["jump-over"]
    args = (req.scene, req.trajector, req.reference)
    with pytest.raises(ValueError, match="no position at frames 0 and 1"):
        vm.generate(*args, pin="exact", via=[ViaPoint(0, [0.0, 0.0])])
    g = vm.generate(*args, pin="frame", via=[ViaPoint(0, [0.0, 0.0])])
    assert np.array_equal(g.trajectory[0], [0.0, 0.0])
    with pytest.raises(ValueError, match="start velocity needs pin='exact'"):
        vm.generate(*args, pin="frame", start_velocity=[0.0, 0.0])
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        vm.generate(*args, pin="exact", start_velocity=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="can meet together"):
        vm.generate(*args, via=[ViaPoint(4, [0.0, 0.0]), ViaPoint(6, [1.0, 0.0]),
                                ViaPoint(5, velocity=[1.0, 0.0])])
    with pytest.raises(ValueError, match=r"one of \['exact', 'frame', 'state', 'none'\]"):
        vm.generate(*args, pin="first")


def test_pose_verb_via_points_address_the_position():
    from rpdhmm.experiments.demonstrator3d import make_experiment3d

    exp = make_experiment3d(0)
    models, _ = rpdhmm.learn([d for d in exp.training(4) if d.verb == "raise"],
                             executor="serial")
    vm = models["raise"]
    demo, req = next((d, r) for d, r in zip(exp.test, exp.requests) if d.verb == "raise")
    q0 = demo.orientation[0]
    ref, _ = rpdhmm.frames.resolve_reference(vm.type, req.scene, req.trajector, req.reference,
                                             fallback=True, verb="raise")
    g = vm.generate(req.scene, req.trajector, ref, orientation=q0, pin="exact")
    assert np.array_equal(g.trajectory[0], req.scene.objects[req.trajector])
    np.testing.assert_allclose(np.abs(g.orientation[0] @ q0), 1.0, atol=1e-12)
    T = vm.num_frames_in(req.scene, req.trajector, ref)
    target = g.trajectory[T // 2] + [0.0, 0.0, 40.0]
    h = vm.generate(req.scene, req.trajector, ref, orientation=q0,
                    via=[ViaPoint(T // 2, target)])
    assert np.array_equal(h.trajectory[T // 2], target)
    np.testing.assert_allclose(np.linalg.norm(h.orientation, axis=1), 1.0, atol=1e-12)


# ---------------------------------------------------------------- clearance


def dense_clearance(windows, means, precisions, T, m, via, obstacles, x_init):
    """The same problem by scipy's SLSQP on the dense objective, with every
    frame's distance to every obstacle as a constraint."""
    from scipy.optimize import minimize

    A, b = dense_problem(windows, means, precisions, T, m)
    cons = []
    for ob in obstacles:
        d = len(ob.center)
        for t in range(T):
            cons.append({"type": "ineq", "fun": lambda z, t=t, ob=ob, d=d:
                         np.sum((z.reshape(T, m)[t, :d] - ob.center) ** 2) - ob.radius ** 2})
    for v in via:
        cons.append({"type": "eq", "fun": lambda z, v=v: z.reshape(T, m)[v.time % T]
                     - v.position})
    res = minimize(lambda z: 0.5 * z @ A @ z - b @ z, x_init.ravel(), jac=lambda z: A @ z - b,
                   constraints=cons, method="SLSQP", options={"ftol": 1e-12, "maxiter": 1000})
    assert res.success, res.message
    return res.x.reshape(T, m), lambda z: 0.5 * z.ravel() @ A @ z.ravel() - b @ z.ravel()


@pytest.mark.parametrize("seed", range(4))
def test_clearance_equals_a_dense_solve(seed):
    rng = np.random.default_rng(seed)
    T, m = 40, 2
    mu, p, q = state_problem(rng, T, m, True)
    via = [ViaPoint(0, [0.0, 0.0])]
    free = rpdhmm.TrajectoryDistribution.from_states(mu, p, q, via=via).mean
    obstacles = [rpdhmm.Obstacle(free[20] + rng.normal(0, 0.1, 2), 1.0),
                 rpdhmm.Obstacle(free[30] + rng.normal(0, 0.3, 2), 0.5)]
    dist = rpdhmm.TrajectoryDistribution.from_states(mu, p, q, via=via, obstacles=obstacles)
    x = dist.mean
    for ob in obstacles:
        assert np.linalg.norm(x - ob.center, axis=1).min() >= ob.radius - 1e-9
    assert np.array_equal(x[0], [0.0, 0.0])
    ref, f = dense_clearance(STANDARD_WINDOWS, mu[q], p[q], T, m, via, obstacles, free)
    assert f(x) <= f(ref) + 1e-9 * abs(f(ref))  # at least as likely as scipy's
    np.testing.assert_allclose(x, ref, atol=1e-4 * np.abs(ref).max())
    assert 1 <= dist.clearance_rounds < 200


def test_clearance_changes_nothing_when_no_obstacle_is_in_the_way(rng):
    T, m = 40, 2
    mu, p, q = state_problem(rng, T, m, True)
    free = rpdhmm.TrajectoryDistribution.from_states(mu, p, q)
    far = rpdhmm.Obstacle(free.mean.max(0) + 100.0, 1.0)
    dist = rpdhmm.TrajectoryDistribution.from_states(mu, p, q, obstacles=[far])
    assert np.array_equal(dist.mean, free.mean)
    assert np.array_equal(dist.covariance_blocks(), free.covariance_blocks())
    assert dist.clearance_rounds == 0


def test_linear_conditions_equal_the_dense_kkt_solve(rng):
    from rpdhmm import _core

    T, m = 20, 3
    mu, p, q = state_problem(rng, T, m, True)
    w = as_windows(None)
    pos = np.array([3, 7, 7, 9], dtype=np.int64)
    coef = rng.normal(size=(4, m))
    val = rng.normal(size=4)
    sys_ = _core.TrajectorySystem.from_states(w, mu, p, q, False, np.array([[9, 0, 1]]),
                                              np.array([0.5]), lin_position=pos,
                                              lin_coef=coef, lin_value=val)
    A, b = dense_problem(STANDARD_WINDOWS, mu[q], p[q], T, m)
    C = np.zeros((5, T * m))
    for n, (t, a) in enumerate(zip(pos, coef)):
        C[n, t * m:(t + 1) * m] = a
    C[4, 9 * m + 1] = 1.0
    d = np.r_[val, 0.5]
    K = np.block([[A, C.T], [C, np.zeros((5, 5))]])
    x = np.linalg.solve(K, np.r_[b, d])[:T * m].reshape(T, m)
    np.testing.assert_allclose(sys_.mean, x, atol=1e-9 * np.abs(x).max())
    S = np.linalg.inv(A)
    G = S @ C.T
    Sc = S - G @ np.linalg.solve(C @ G, G.T)
    np.testing.assert_allclose(sys_.covariance_blocks(), blocks_of(Sc, T, m), atol=1e-10)
    draws = sys_.sample(4, 1)
    np.testing.assert_allclose(np.einsum("ni,kni->kn", coef, draws[:, pos]), np.tile(val, (4, 1)),
                               atol=1e-12)


def test_generate_keeps_clear_of_the_other_objects(jump_over):
    models, reqs = jump_over
    vm, req = models["jump-over"], reqs["jump-over"]
    free = vm.generate(req.scene, req.trajector, req.reference)
    T = len(free.trajectory)
    # a new object on the unconstrained path, half way
    blocker = free.trajectory[T // 2]
    scene = req.scene.replace_object("blocker", blocker) if hasattr(req.scene, "replace_object") \
        else None
    objects = dict(req.scene.objects)
    objects["blocker"] = blocker
    scene = rpdhmm.Scene(objects, center=req.scene.center)
    g = vm.generate(scene, req.trajector, req.reference, clearance={"blocker": 15.0})
    assert np.linalg.norm(g.trajectory - blocker, axis=1).min() >= 15.0 - 1e-6
    assert np.abs(g.trajectory - free.trajectory).max() > 1.0
    with pytest.raises(ValueError, match="object ids of the scene"):
        vm.generate(scene, req.trajector, req.reference, clearance={"nope": 1.0})
    with pytest.raises(ValueError, match="other than the trajector and the reference"):
        vm.generate(scene, req.trajector, req.reference, clearance={req.reference: 1.0})
    with pytest.raises(ValueError, match="a radius > 0"):
        vm.generate(scene, req.trajector, req.reference, clearance=-1.0)
    near = dict(objects)
    near["blocker"] = np.asarray(objects[req.trajector]) + [3.0, 0.0]
    with pytest.raises(ValueError, match="clear of the fixed frames"):
        vm.generate(rpdhmm.Scene(near, center=req.scene.center), req.trajector, req.reference,
                    pin="exact", clearance={"blocker": 10.0})


def test_replan_keeps_the_executed_part_and_follows_the_moved_landmark(jump_over):
    models, reqs = jump_over
    vm, req = models["jump-over"], reqs["jump-over"]
    g = vm.generate(req.scene, req.trajector, req.reference)
    k = 20
    # unchanged scene: re-planning from its own executed part changes nothing
    same = vm.replan(req.scene, req.trajector, req.reference, executed=g.trajectory[:k])
    np.testing.assert_allclose(same.trajectory, g.trajectory, atol=1e-9)
    objects = dict(req.scene.objects)
    objects[req.reference] = np.asarray(objects[req.reference]) + [30.0, 10.0]
    moved = rpdhmm.Scene(objects, center=req.scene.center)
    h = vm.replan(moved, req.trajector, req.reference, executed=g.trajectory[:k])
    assert np.array_equal(h.trajectory[:k], g.trajectory[:k])
    fresh = vm.generate(moved, req.trajector, req.reference)
    assert (np.linalg.norm(h.trajectory[-1] - fresh.trajectory[-1])
            < 0.2 * np.linalg.norm(g.trajectory[-1] - fresh.trajectory[-1]))
    # from the current state alone
    v = (g.trajectory[k + 1] - g.trajectory[k - 1]) / 2
    s = vm.replan(moved, req.trajector, req.reference, time=k, position=g.trajectory[k],
                  velocity=v)
    assert np.array_equal(s.trajectory[k], g.trajectory[k])
    np.testing.assert_allclose((s.trajectory[k + 1] - s.trajectory[k - 1]) / 2, v, atol=1e-9)
    with pytest.raises(ValueError, match="either executed or time"):
        vm.replan(moved, req.trajector, req.reference, executed=g.trajectory[:k], time=3)
    with pytest.raises(ValueError, match="current frame index and position"):
        vm.replan(moved, req.trajector, req.reference, time=3)
    with pytest.raises(ValueError, match="positions of 2 coordinates"):
        vm.replan(moved, req.trajector, req.reference, executed=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="via-points after the executed prefix"):
        vm.replan(moved, req.trajector, req.reference, executed=g.trajectory[:k],
                  via=[ViaPoint(5, [0.0, 0.0])])


def test_linear_conditions_with_a_curvature_term_equal_the_dense_solve(rng):
    from rpdhmm import _core

    T, m = 16, 2
    mu, p, q = state_problem(rng, T, m, True)
    w = as_windows(None)
    pos = np.array([5, 9], dtype=np.int64)
    coef = np.array([[0.6, 0.8], [1.0, 0.0]])
    val = np.array([0.3, -0.7])
    H = np.array([[[0.5, 0.1], [0.1, -0.2]], [[-0.3, 0.0], [0.0, -0.3]]])
    c = rng.normal(size=(2, m))
    sys_ = _core.TrajectorySystem.from_states(w, mu, p, q, False, lin_position=pos,
                                              lin_coef=coef, lin_value=val, lin_curvature=H,
                                              lin_center=c)
    A, b = dense_problem(STANDARD_WINDOWS, mu[q], p[q], T, m)
    C = np.zeros((2, T * m))
    for n, t in enumerate(pos):
        A[t * m:(t + 1) * m, t * m:(t + 1) * m] += H[n]
        b[t * m:(t + 1) * m] += H[n] @ c[n]
        C[n, t * m:(t + 1) * m] = coef[n]
    K = np.block([[A, C.T], [C, np.zeros((2, 2))]])
    x = np.linalg.solve(K, np.r_[b, val])[:T * m].reshape(T, m)
    np.testing.assert_allclose(sys_.mean, x, atol=1e-9 * np.abs(x).max())
    with pytest.raises(ValueError, match=r"with \(n, m\) centres, got shapes"):
        _core.TrajectorySystem.from_states(w, mu, p, q, False, lin_position=pos, lin_coef=coef,
                                           lin_value=val, lin_curvature=H,
                                           lin_center=np.zeros((2, 3)))


def test_start_hook():
    from rpdhmm.evaluation import start_hook

    line = np.stack([np.linspace(0, 10, 11), np.zeros(11)], axis=1)
    assert start_hook(line) == 0.0
    # a first step the wrong way, shorter than reach x the largest distance
    back = np.vstack([[[0.0, 0.0], [-0.5, 0.0], [-0.25, 0.0]], line[1:]])
    assert start_hook(back) == pytest.approx(0.5)
    side = line.copy()
    side[1, 1] = 0.5
    assert start_hook(side, reach=0.5) == pytest.approx(0.5)
    assert start_hook(np.zeros((5, 2))) == 0.0
    with pytest.raises(ValueError, match=r"a fraction in \(0, 1\]"):
        start_hook(line, reach=0)
    with pytest.raises(ValueError, match=r"a point of shape \(2,\)"):
        start_hook(line, start=[0.0, 0.0, 0.0])


def test_the_constraints_experiment_keeps_clearance_on_every_request():
    from rpdhmm.experiments.constraints import format_constraints, run_constraints

    res = run_constraints(0, 12.0, L=4, executor="serial")
    rows = [r for rows in res.rows.values() for r in rows]
    assert len(rows) == 35
    assert all(r["start_error_exact"] == 0.0 for r in rows)
    assert all(r["clearance_scene"] >= -1e-6 for r in rows)
    assert all(r["clearance_blocked"] >= -1e-6 for r in rows if r["clearance_blocked"] is not None)
    assert sum(r["D_blocked"] is not None for r in rows) >= 25
    assert all(r["identical"] for r in rows if not r["active_scene"])
    text = format_constraints(res)
    assert "Clearance met in 35/35 requests" in text


def test_multipliers_of_the_velocity_equalities_equal_the_dense_ones(rng):
    from rpdhmm import _core

    T, m = 20, 2
    mu, p, q = state_problem(rng, T, m, True)
    w = as_windows(None)
    idx = np.array([[6, 1, 0], [12, 1, 1]], dtype=np.int64)
    val = np.array([0.4, -0.3])
    sys_ = _core.TrajectorySystem.from_states(w, mu, p, q, False, idx, val)
    A, b = dense_problem(STANDARD_WINDOWS, mu[q], p[q], T, m)
    C = np.stack([window_row(STANDARD_WINDOWS, 6, 1, 0, T, m),
                  window_row(STANDARD_WINDOWS, 12, 1, 1, T, m)])
    x = np.linalg.solve(A, b)
    G = np.linalg.solve(A, C.T)
    lam = np.linalg.solve(C @ G, val - C @ x)
    np.testing.assert_allclose(sys_.multipliers, lam, rtol=1e-9, atol=1e-12)
    # stationarity: A x - b = Cᵀ λ
    np.testing.assert_allclose(A @ np.asarray(sys_.mean).ravel() - b, C.T @ lam, atol=1e-9)
    assert _core.TrajectorySystem.from_states(w, mu, p, q, False).multipliers.shape == (0,)


def _straight(F=40):
    t = np.linspace(0, 10, F + 2)
    mu = np.zeros((F, 6))
    mu[:, 0] = t[1:-1]
    mu[:, 2] = 10 / (F + 1)
    return mu, np.full((F, 6), 10.0)


def test_clearance_from_overlapping_balls_holds_or_names_the_obstacles():
    """Frames inside several overlapping balls (opposite normals, more balls
    than coordinates) keep at most m independent conditions per frame: the
    result keeps every radius (balls centred on a straight path exactly
    symmetrically, whose normals never point off it, end in "no
    convergence"), and the distribution is conditioned on the
    held tangent half-spaces alone (no curvature left from the last step)."""
    mu, p = _straight()
    free = rpdhmm.TrajectoryDistribution.from_frames(mu, p).mean
    c = free[20]
    for obs in ([rpdhmm.Obstacle(c + [0.1, 0.1], 0.5, "a"),
                 rpdhmm.Obstacle(c + [-0.1, 0.1], 0.5, "b"),
                 rpdhmm.Obstacle(c + [0.0, -0.12], 0.5, "c")],
                [rpdhmm.Obstacle(c + [0.3, 0.05], 0.5), rpdhmm.Obstacle(c - [0.3, 0.0], 0.5)]):
        d = rpdhmm.TrajectoryDistribution.from_frames(mu, p, obstacles=obs)
        for ob in obs:
            assert np.linalg.norm(d.mean - ob.center, axis=1).min() >= ob.radius - 1e-9
        held = d.clearance_held
        assert held.shape[1] == 2 and len(held) and not held.flags.writeable
        assert max(np.bincount(held[:, 1])) <= 2  # at most m per frame
        # the same held half-spaces as plain linear conditions give the same law
        n = np.array([(d.mean[t] - obs[j].center) / obs[j].radius for j, t in held])
        v = np.array([obs[j].radius + n[k] @ obs[j].center for k, (j, t) in enumerate(held)])
        plain = _core.TrajectorySystem.from_frames(as_windows(None), mu, p, True,
                                                   lin_position=held[:, 1].copy(),
                                                   lin_coef=n, lin_value=v)
        np.testing.assert_allclose(d.mean, plain.mean, atol=1e-8)
        np.testing.assert_allclose(d.covariance_blocks(), plain.covariance_blocks(), atol=1e-8)


def test_obstacle_errors_name_the_obstacle_and_the_argument():
    mu, p = _straight()
    free = rpdhmm.TrajectoryDistribution.from_frames(mu, p).mean
    start = [rpdhmm.ViaPoint(0, free[0])]
    with pytest.raises(ValueError, match=r"argument 'obstacles'.*obstacle 'vase'"):
        rpdhmm.TrajectoryDistribution.from_frames(
            mu, p, via=start, obstacles=[rpdhmm.Obstacle(free[0], 0.5, "vase")])
    with pytest.raises(ValueError, match=r"argument 'obstacles'.*obstacle 0 of radius"):
        rpdhmm.TrajectoryDistribution.from_frames(
            mu, p, via=start, obstacles=[rpdhmm.Obstacle(free[0], 0.5)])
    with pytest.raises(ValueError, match="obstacle centres of at most 2 coordinates"):
        rpdhmm.TrajectoryDistribution.from_frames(mu, p, obstacles=[rpdhmm.Obstacle([0, 0, 0], 1)])
    with pytest.raises(TypeError, match=r"a list of rpdhmm\.Obstacle"):
        rpdhmm.TrajectoryDistribution.from_frames(mu, p, obstacles=[(0.0, 1.0)])
    w = as_windows(None)
    with pytest.raises(ValueError, match=r"argument 'obstacles': expected obstacles as \(n, m\)"):
        _core.TrajectorySystem.keep_clear_frames(w, mu, p, True, np.zeros((2, 2)),
                                                 np.array([2], np.int64), np.ones(2))
    with pytest.raises(ValueError, match="obstacle centres of 1 to 2 coordinates, got 3"):
        _core.TrajectorySystem.keep_clear_frames(w, mu, p, True, np.zeros((1, 2)),
                                                 np.array([3], np.int64), np.ones(1))


def test_keep_clear_binding_checks_its_limits():
    mu, p = _straight()
    w = as_windows(None)
    args = (w, mu, p, True, np.zeros((1, 2)))
    ok = (np.array([2], np.int64), np.ones(1))
    for bad in (0, -1, 2**40):
        with pytest.raises(ValueError, match=r"argument 'max_rounds': expected an integer from 1"):
            _core.TrajectorySystem.keep_clear_frames(*args, *ok, max_rounds=bad)
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"argument 'tolerance': expected a finite number"):
            _core.TrajectorySystem.keep_clear_frames(*args, *ok, tolerance=bad)
    with pytest.raises(ValueError, match=r"integer numbers of coordinates \(obstacle_dim\)"):
        _core.TrajectorySystem.keep_clear_frames(*args, np.array([2.7]), np.ones(1))
