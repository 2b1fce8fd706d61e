"""Acceptance of the method on the embedded demonstrator (fixed seed)."""

import math
import signal
import time
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import rpdhmm
from rpdhmm.experiments.demonstrator import NATURAL_FRAME, make_experiment
from rpdhmm.experiments.paper import format_results, run_experiment
from rpdhmm.learner import LearnerConfig, LearningWarning, default_executor, learn, max_states

SEED = 0


@pytest.fixture(scope="module")
def experiment():
    return make_experiment(SEED)


@pytest.fixture(scope="module")
def results(experiment):
    return run_experiment(seed=SEED, experiment=experiment, executor="serial")


def test_table_ii_is_recovered_on_ta9(results):
    assert results.table2 == dict(NATURAL_FRAME)


def test_references_of_landmark_verbs_are_found(results):
    right, total = results.reference_counts
    assert total == 4 * sum(range(4, 10))  # 4 landmark verbs, L = 4 .. 9
    assert results.reference_accuracy >= 0.95, (right, total)


def test_generation_error_falls_with_more_demonstrations(results):
    for verb in ("place-on", "jump-over", "move-closer", "move-away"):
        assert results.D[verb][9] < results.D[verb][2], (verb, results.D[verb])


def test_recognition_on_ra5(results):
    assert results.recognition_accuracy >= 0.90


def test_every_variant_is_measured(results):
    for verb, d in results.D_variants.items():
        assert set(d) == {"origin/exact", "origin/frame", "origin/state", "paper/exact",
                          "paper/frame", "paper/state", "origin/exact/no start frame",
                          "origin/frame/no start frame", "origin/state/no start frame"}
        assert all(math.isfinite(v) and v >= 0 for v in d.values()), verb
    text = format_results(results)
    assert "| place-on |" in text and "L=9" in text


def test_report_carries_fig6_scores(results):
    rep = results.reports[9]["place-on"]
    assert set(rep.type_scores) == {"C1", "C2", "C3", "C4", "C5", "C6"}
    # TA-9 has scenes of the trajector and the landmark alone: no pair to refer to
    for pair in ("C5", "C6"):
        assert "fewer than two static objects" in rep.type_scores[pair].error
    for s in rep.type_scores.values():
        assert s.penalised_per_frame <= s.loglik_per_frame + 1e-12
    assert set(rep.cv_scores) <= {6, 10, 14, 18} and rep.n_states in rep.cv_scores
    assert len(rep.references) == 9


def test_c1_with_every_reference_at_x0_is_reported_as_c3(results):
    # SPEC §4: for a C3 verb, C1's best solution uses x(0) and is the same frame.
    for verb in ("raise", "put-down", "rotate"):
        s = results.reports[9][verb].type_scores["C1"]
        if all(r == "x0" for r in s.references):
            assert s.reduces_to == "C3"
        assert results.reports[9][verb].chosen_type == "C3"


def test_model_file_round_trips_exactly(results, tmp_path):
    model = results.models[9]
    path = tmp_path / "model.json"
    model.save(path)
    again = rpdhmm.Model.load(path)
    assert list(again) == list(model)
    for verb in model:
        a, b = model[verb], again[verb]
        assert a.type == b.type and a.windows == b.windows
        np.testing.assert_array_equal(a.hmm.means_, b.hmm.means_)
        np.testing.assert_array_equal(a.hmm.covars_, b.hmm.covars_)
        np.testing.assert_array_equal(a.hmm.transmat_, b.hmm.transmat_)
        np.testing.assert_array_equal(a.durations, b.durations)
        assert (a.start_frame is None) == (b.start_frame is None) == (a.type == "C3")
        if a.start_frame is not None:
            np.testing.assert_array_equal(a.start_frame[0], b.start_frame[0])
            np.testing.assert_array_equal(a.start_frame[1], b.start_frame[1])


def test_version_1_model_files_load_and_generate_without_a_start_frame(results, experiment,
                                                                       tmp_path):
    import json

    model = results.models[9]
    path = tmp_path / "model.json"
    model.save(path)
    doc = json.loads(path.read_text())
    doc["version"] = 1
    for v in doc["verbs"]:
        v.pop("start_frame", None)
    path.write_text(json.dumps(doc))
    old = rpdhmm.Model.load(path)
    req = next(r for r in experiment.requests if r.verb == "place-on")
    plain = model.generate(req.scene, "place-on", req.trajector, req.reference,
                           start_frame=False).trajectory
    np.testing.assert_allclose(
        old.generate(req.scene, "place-on", req.trajector, req.reference).trajectory, plain)
    with pytest.raises(TypeError, match="start_frame"):
        model.generate(req.scene, "place-on", req.trajector, req.reference, start_frame="yes")


def test_newer_or_foreign_model_files_are_refused(tmp_path):
    import json

    p = tmp_path / "m.json"
    p.write_text(json.dumps({"format": "rpdhmm-model", "version": 99, "verbs": []}))
    with pytest.raises(rpdhmm.ModelFormatError, match="version 99"):
        rpdhmm.Model.load(p)
    p.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(rpdhmm.ModelFormatError, match="format"):
        rpdhmm.Model.load(p)
    p.write_text("{ not json")
    with pytest.raises(rpdhmm.ModelFormatError, match="not a JSON"):
        rpdhmm.Model.load(p)


def test_generation_api(results, experiment):
    model = results.models[9]
    req = next(r for r in experiment.requests if r.verb == "place-on")
    g = model.generate(req.scene, "place-on", req.trajector, req.reference, samples=3, seed=1)
    T, m = g.trajectory.shape
    assert m == 2 and g.covariance.shape == (T, 2, 2) and g.samples.shape == (3, T, 2)
    np.testing.assert_allclose(g.trajectory[1], req.scene.objects[req.trajector], atol=0.5)
    for anchoring in ("origin", "paper"):
        for pin in ("frame", "state"):
            g2 = model.generate(req.scene, "place-on", req.trajector, req.reference,
                                anchoring=anchoring, pin=pin)
            assert np.all(np.isfinite(g2.trajectory))


def test_generation_errors_name_the_problem(results, experiment):
    model = results.models[9]
    req = next(r for r in experiment.requests if r.verb == "move-closer")
    with pytest.raises(ValueError, match="argument 'verb'"):
        model.generate(req.scene, "fly", req.trajector, req.reference)
    with pytest.raises(ValueError, match="argument 'trajector'"):
        model.generate(req.scene, "move-closer", "nobody", req.reference)
    with pytest.raises(ValueError, match="argument 'reference'"):
        model.generate(req.scene, "move-closer", req.trajector, "nothing")
    with pytest.raises(ValueError, match="argument 'reference'"):
        model.generate(req.scene, "move-closer", req.trajector, req.trajector)
    # a C2 reference on top of the trajector is a degenerate frame
    scene = req.scene.replace_object(req.reference, req.scene.objects[req.trajector])
    with pytest.raises(ValueError, match="degenerate"):
        model.generate(scene, "move-closer", req.trajector, req.reference)


def test_recognition_ranks_and_refuses_short_trajectories(results, experiment):
    model = results.models[9]
    demo = next(d for d in experiment.test if d.verb == "jump-over")
    ranked = model.recognize(demo.scene, demo.trajectory, demo.trajector)
    assert ranked[0].verb == "jump-over"
    scores = [r.loglik_per_frame for r in ranked]
    assert scores == sorted(scores, reverse=True)
    with pytest.raises(ValueError, match="frames"):
        model.recognize(demo.scene, demo.trajectory[:4], demo.trajector)


def test_any_executor_gives_the_same_model(experiment):
    demos = [d for d in experiment.training(4) if d.verb == "move-closer"]
    cfg = LearnerConfig(state_counts=(6, 10))
    m1, r1 = learn(demos, cfg, executor="serial")
    with ThreadPoolExecutor(2) as ex:
        m2, r2 = learn(demos, cfg, executor=ex)
    assert r1["move-closer"].references == r2["move-closer"].references
    np.testing.assert_array_equal(m1["move-closer"].hmm.means_, m2["move-closer"].hmm.means_)


def test_dask_client_works_as_executor(experiment):
    distributed = pytest.importorskip("dask.distributed")
    demos = [d for d in experiment.training(3) if d.verb == "raise"]
    cfg = LearnerConfig(state_counts=(6,))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        models, _ = learn(demos, cfg, executor=client)
    ref, _ = learn(demos, cfg, executor="serial")
    np.testing.assert_array_equal(models["raise"].hmm.means_, ref["raise"].hmm.means_)


def test_bad_learner_input():
    with pytest.raises(ValueError, match="at least one Demonstration"):
        learn([])
    with pytest.raises(TypeError, match="Demonstration objects"):
        learn([object()], executor="serial")
    with pytest.raises(ValueError, match="state_counts"):
        LearnerConfig(state_counts=())
    with pytest.raises(ValueError, match="types"):
        LearnerConfig(types=("C9",))
    with pytest.raises(ValueError, match=r"polish_loo.*'fast' or 'exact'"):
        LearnerConfig(polish_loo="approximate")
    with pytest.raises(ValueError, match="cv_loo"):
        LearnerConfig(cv_loo=None)
    with pytest.raises(ValueError, match=r"loo_refine.*integer >= 0"):
        LearnerConfig(loo_refine=-1)
    with pytest.raises(ValueError, match=r"cv_n_iter.*None or an integer >= 1"):
        LearnerConfig(cv_n_iter=0)


def test_fast_and_exact_leave_one_out_make_the_same_decisions(experiment):
    demos = [d for d in experiment.training(9) if d.verb in ("jump-over", "move-away")]
    _, fast = learn(demos, LearnerConfig(), executor="serial")
    _, exact = learn(demos, LearnerConfig(polish_loo="exact"), executor="serial")
    for verb in fast:
        assert fast[verb].chosen_type == exact[verb].chosen_type
        assert fast[verb].references == exact[verb].references
        assert fast[verb].n_states == exact[verb].n_states


def test_end_point_model_is_the_gaussian_of_the_last_positions():
    """The end-point term is the log-density of the last position under the
    Gaussian of the training sequences' last positions."""
    from rpdhmm.learner import _EndPoint

    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(20, 6)) + np.r_[k, 0, 0, 0, 0, 0] for k in range(5)]
    end = _EndPoint.fit(seqs, 2, 1e-3)
    ends = np.array([x[-1, :2] for x in seqs])
    np.testing.assert_allclose(end.mean, ends.mean(axis=0))
    x = seqs[0]
    d = x[-1, :2] - end.mean
    cov = np.linalg.inv(end.inv)
    want = -0.5 * (2 * np.log(2 * np.pi) + np.linalg.slogdet(cov)[1] + d @ end.inv @ d)
    assert end.log_density(x) == pytest.approx(want)
    # The floor keeps the covariance positive definite even for identical ends.
    same = [np.vstack([rng.normal(size=(19, 6)), np.zeros((1, 6))]) for _ in range(3)]
    assert np.isfinite(_EndPoint.fit(same, 2, 1e-3).log_density(same[0]))


# ----------------------------------------------------------------------------- degenerate requests


def _short_demos(frames: int, n: int = 3, verb: str = "raise") -> list:
    """``n`` noisy demonstrations of ``frames`` frames each (ids d0, d1, ...)."""
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 1.0, frames)
    demos = []
    for i in range(n):
        x = np.stack([100 + 80 * s, 50 + 30 * np.sin(np.pi * s)], 1)
        x += rng.normal(size=x.shape)
        demos.append(rpdhmm.Demonstration(verb, "cup", x, rpdhmm.Scene({"box": [110.0, 75.0]}),
                                          id=f"d{i}"))
    return demos


def test_state_counts_longer_than_the_shortest_demonstration_are_refused():
    """8 frames are 6 feature frames: a left-to-right model of more states
    cannot end in its last state on them. The refusal names the counts asked
    for and the limit (it used to fall back to 10 states without a word)."""
    demos = _short_demos(8)
    with pytest.raises(ValueError, match=r"state_counts.*at most 6 states for verb 'raise'"
                       r".*'d0', has 8 frames, 6 feature frames.*got 7, 1000000"):
        learn(demos, LearnerConfig(state_counts=(7, 1000000)), executor="serial")
    with pytest.raises(ValueError, match=r"at most 45 states.*got 1000000"):
        learn(_short_demos(47), LearnerConfig(state_counts=(1000000,)), executor="serial")


def test_state_counts_that_fit_are_used_and_the_others_named():
    demos = _short_demos(8)
    # the reference search's 10 states do not fit 6 feature frames: it uses 6
    with pytest.warns(LearningWarning, match=r"'raise': the reference search uses 6 states "
                      r"instead of 10: at most 6 states fit \(its shortest demonstration, 'd0'"):
        _, reports = learn(demos, LearnerConfig(state_counts=(3,)), executor="serial")
    assert reports["raise"].n_states == 3
    with pytest.warns(LearningWarning, match=r"state counts 7, 9 not tried: at most 6"):
        _, reports = learn(demos, LearnerConfig(state_counts=(2, 7, 9), search_states=4),
                           executor="serial")
    assert set(reports["raise"].cv_scores) == {2} and reports["raise"].n_states == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # counts that fit: no warning
        learn(demos, LearnerConfig(state_counts=(2, 3), search_states=4), executor="serial")


def test_max_states_is_one_per_feature_frame():
    assert [max_states(f) for f in (0, 1, 6, 38)] == [0, 1, 6, 38]
    assert [max_states(f, allow_skip=True) for f in (1, 6)] == [1, 11]


def test_a_verb_with_one_demonstration_is_learned_with_a_warning():
    with pytest.warns(LearningWarning, match=r"1 verb with a single demonstration \('raise'\): "
                      r"the state count cannot be cross-validated"):
        _, reports = learn(_short_demos(20, n=1), LearnerConfig(state_counts=(4, 6)),
                           executor="serial")
    assert reports["raise"].n_states == 4 and reports["raise"].cv_scores == {}


def test_the_trajector_is_not_its_own_reference(results, experiment):
    model = results.models[9]
    req = next(r for r in experiment.requests if r.verb == "place-on")
    hints = {"C1": "'x0' is the trajector's own start position",
             "C2": "a C2 frame needs a reference away from the trajector",
             "C3": "needs no reference: leave it out", "C4": "needs no reference: leave it out"}
    seen = set()
    for verb in model:
        kind = model[verb].type
        with pytest.raises(ValueError, match=rf"argument 'reference'.*{hints[kind]}.*got "
                           rf"'{req.trajector}', the trajector itself"):
            model.generate(req.scene, verb, req.trajector, req.trajector)
        seen.add(kind)
    assert {"C1", "C2", "C3"} <= seen
    c1 = next(v for v in model if model[v].type == "C1")
    assert model.generate(req.scene, c1, req.trajector, "x0").reference == "x0"


def test_recognition_says_how_many_frames_it_needs(results, experiment):
    model = results.models[9]
    demo = next(d for d in experiment.test if d.verb == "jump-over")
    most = max(model[v].n_states for v in model)
    need = most + 2
    assert max(model[v].min_frames for v in model) == need
    with pytest.raises(ValueError, match=rf"at least {need} frames \(verb '[a-z-]+' has {most} "
                       rf"states: .*delta windows take 2 more\), got {need - 1} frames"):
        model.recognize(demo.scene, demo.trajectory[: need - 1], demo.trajector)
    assert model.recognize(demo.scene, demo.trajectory[:need], demo.trajector)


# ----------------------------------------------------------------------------- the process pool


def test_the_serial_executor_keeps_errors_and_raises_interruptions_at_once():
    from rpdhmm.learner import SerialExecutor

    ran = []

    def job(k, exc=None):
        ran.append(k)
        if exc is not None:
            raise exc
        return k

    ex = SerialExecutor()
    failed = ex.submit(job, 0, ValueError("bad job"))
    assert isinstance(failed.exception(), ValueError)  # kept, as a pool keeps it
    with pytest.raises(KeyboardInterrupt):
        ex.submit(job, 1, KeyboardInterrupt())
    with pytest.raises(SystemExit):
        ex.submit(job, 2, SystemExit(3))
    assert ex.submit(job, 3).result() == 3
    assert ran == [0, 1, 2, 3]


def test_an_interrupted_serial_learn_runs_no_job_after_the_interruption(experiment, monkeypatch):
    """A job that is interrupted (Ctrl-C, or SIGTERM in ``rpdhmm train``) ends
    the serial learn there: the jobs after it were run before the interruption
    was seen."""
    from rpdhmm import learner

    calls = []
    real = learner.SerialExecutor.submit

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    def submit(self, fn, /, *args, **kwargs):
        calls.append(fn)
        return real(self, interrupted if len(calls) == 3 else fn, *args, **kwargs)

    monkeypatch.setattr(learner.SerialExecutor, "submit", submit)
    demos = [d for d in experiment.training(4) if d.verb == "move-closer"]
    with pytest.raises(KeyboardInterrupt):
        learn(demos, LearnerConfig(state_counts=(6,)), executor="serial")
    assert len(calls) == 3


def test_pool_workers_leave_interruptions_to_their_parent():
    with default_executor(1) as ex:
        got = [ex.submit(signal.getsignal, s).result(timeout=60)
               for s in (signal.SIGINT, signal.SIGTERM)]
    assert got == [signal.SIG_IGN, signal.SIG_IGN]


def test_kill_workers_stops_running_jobs_at_once():
    ex = default_executor(2)
    jobs = [ex.submit(time.sleep, 60) for _ in range(4)]
    workers = list(ex._processes.values())
    assert workers
    t0 = time.monotonic()
    ex.kill_workers()
    ex.shutdown()
    assert time.monotonic() - t0 < 20
    assert all(w.exitcode is not None for w in workers)
    assert all(j.done() for j in jobs)


def test_leaving_a_pool_by_an_exception_kills_its_workers():
    t0 = time.monotonic()
    with pytest.raises(KeyError), default_executor(1) as ex:
        ex.submit(time.sleep, 60)
        raise KeyError("stop")
    assert time.monotonic() - t0 < 20


# ------------------------------------------------------------------ noise-free demonstrations

_BOXES = ((150.0, 80.0), (120.0, 70.0), (200.0, 90.0), (110.0, 60.0), (90.0, 100.0))
#: Starts relative to the box that vary, all on its right.
_VARIED_STARTS = ((70.0, -20.0), (100.0, 10.0), (60.0, 30.0), (120.0, -10.0), (90.0, 40.0))


def _put_on_the_box(shape="arc", n=5, starts=None, distractor=False, noise=0.0, seed=0):
    """``n`` exact "put on the box" demonstrations: the cup moves in 60 frames
    (minimum-jerk timing, a straight line or an arc 40 px high) from its start
    to rest on top of the box, ``box + (0, 24)``. The box is somewhere else in
    every scene; ``starts`` are the starts relative to the box (default: the
    same one, so every demonstration has the same shape relative to the box).
    ``distractor`` adds a ball beside the box, ``noise`` white noise in px."""
    rng = np.random.default_rng(seed)
    tau = np.linspace(0.0, 1.0, 60)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    demos = []
    for i in range(n):
        box = np.array(_BOXES[i])
        start = box + (starts[i] if starts is not None else (80.0, 0.0))
        x = start + s[:, None] * (box + (0.0, 24.0) - start)
        if shape == "arc":
            x[:, 1] += 40.0 * np.sin(np.pi * s)
        x = x + rng.normal(scale=noise, size=x.shape) if noise else x
        objects = {"box": box}
        if distractor:
            objects["ball"] = box + (-60.0 if i % 2 else 55.0, 8.0)
        demos.append(rpdhmm.Demonstration("put-on", "cup", x, rpdhmm.Scene(objects),
                                          id=f"put-on-{i}"))
    return demos


@pytest.mark.parametrize("case", [
    dict(shape="arc", n=5),
    dict(shape="line", n=3, distractor=True),
    dict(shape="arc", n=5, starts=_VARIED_STARTS),
], ids=["arc-5-same-shape", "line-3-distractor-same-shape", "arc-5-varied-starts"])
def test_noise_free_demonstrations_are_learned_relative_to_the_box(case):
    """Exact demonstrations ending on the box are C1 with the box as reference.

    With the same shape relative to the box in every scene, C1 at the box and
    C3 fit equally well up to the covariance floor, which binds everywhere on
    noise-free data; only x(0) being a sample of the trajectory (its noise is
    in every C3 position) tells them apart, and 0.3 px of noise was enough to
    give C1. The types are now scored under one floor that counts x(0) as a
    sample; before, C3 won by the description length of the references."""
    demos = _put_on_the_box(**case)
    _, reports = learn(demos, executor="serial")
    rep = reports["put-on"]
    assert rep.chosen_type == "C1", {k: s.penalised_per_frame for k, s in rep.type_scores.items()}
    assert rep.references == ["box"] * len(demos)


def test_noisy_put_on_the_box_is_still_learned_relative_to_the_box():
    _, reports = learn(_put_on_the_box("arc", 5, noise=0.3), executor="serial")
    assert reports["put-on"].chosen_type == "C1"
    assert reports["put-on"].references == ["box"] * 5


def test_frames_that_differ_by_a_fixed_rigid_motion_score_alike():
    """With the start at a fixed offset (80, -20) from the box, C2 at the box
    is C1 at the box turned by a fixed angle: the same data, so the same
    score. A floor relative to each axis's variance in the frame scored the
    turned axes differently."""
    demos = _put_on_the_box("line", 5, starts=[(80.0, -20.0)] * 5)
    _, reports = learn(demos, LearnerConfig(types=("C1", "C2")), executor="serial")
    scores = reports["put-on"].type_scores
    assert scores["C2"].references == scores["C1"].references == ["box"] * 5
    assert scores["C2"].loglik_per_frame == pytest.approx(scores["C1"].loglik_per_frame,
                                                          abs=1e-3)


def test_comparison_floor_is_the_same_in_every_frame():
    """The floor the types are scored under depends on the demonstrations, not
    on the frame: rotating, mirroring and moving each demonstration leaves it
    unchanged, and an origin at x(0) adds the floor of one position to the
    static block only (the delta windows sum to 0)."""
    from rpdhmm.learner import _comparison_floor, _prepare

    cfg = LearnerConfig()
    demos = _put_on_the_box("arc", 3, starts=_VARIED_STARTS)
    moved = []
    for k, d in enumerate(demos):
        a = 0.7 * (k + 1)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ np.diag([(-1) ** k, 1])
        shift = np.array([10.0 * k, -5.0])
        moved.append(rpdhmm.Demonstration(
            d.verb, d.trajector, d.trajectory @ R.T + shift,
            rpdhmm.Scene({"box": R @ d.scene["box"] + shift}), id=d.id))
    prepared = [_prepare(d, cfg.windows) for d in demos]
    floor = _comparison_floor(prepared, cfg, 0.0)
    np.testing.assert_allclose(_comparison_floor([_prepare(d, cfg.windows) for d in moved],
                                                 cfg, 0.0), floor, rtol=1e-9)
    at_x0 = _comparison_floor(prepared, cfg, 1.0)
    positions = np.concatenate([d.trajectory - d.trajectory.mean(axis=0) for d in demos])
    np.testing.assert_allclose(at_x0[:2] - floor[:2], cfg.covar_floor * np.mean(positions**2))
    np.testing.assert_array_equal(at_x0[2:], floor[2:])
    assert np.all(floor[:2] == floor[0]) and np.all(floor[2:4] == floor[2])


def _counting_backend(counts):
    """rpdhmm's own backend, every call counted."""
    from rpdhmm.learner import RPDHMM_BACKEND, HmmBackend

    def counted(name):
        def call(*args, **kwargs):
            counts[name] = counts.get(name, 0) + 1
            return getattr(RPDHMM_BACKEND, name)(*args, **kwargs)
        return call

    return HmmBackend(**{name: counted(name) for name in
                         ("fit", "comparison_fit", "scores", "candidate_features")})


def test_the_learner_fits_and_scores_through_its_backend(experiment):
    """A backend that forwards to rpdhmm's own is asked for every fit, score and
    frame transform, and the learner decides exactly as without it."""
    demos = [d for d in experiment.training(3) if d.verb in ("place-on", "raise")]
    counts: dict[str, int] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LearningWarning)
        models, reports = learn(demos, executor="serial")
        seam_models, seam_reports = learn(
            demos, LearnerConfig(backend=_counting_backend(counts)), executor="serial")
    assert set(counts) == {"fit", "comparison_fit", "scores", "candidate_features"}
    assert all(n > 0 for n in counts.values())
    for verb in models:
        assert seam_reports[verb].chosen_type == reports[verb].chosen_type
        assert seam_reports[verb].references == reports[verb].references
        assert seam_reports[verb].n_states == reports[verb].n_states
        np.testing.assert_array_equal(seam_models[verb].hmm.means_, models[verb].hmm.means_)


def test_shared_fits_make_each_fit_once_and_change_nothing(experiment):
    """Within a shared_fits block a fit the block has made is not made again:
    learning the same verb twice fits nothing the second time, and both models
    are the ones learned outside a block; the block's fits end with it."""
    from rpdhmm.learner import shared_fits

    demos = [d for d in experiment.training(4) if d.verb == "move-closer"]
    counts: dict[str, int] = {}
    cfg = LearnerConfig(state_counts=(6, 10), backend=_counting_backend(counts))
    alone, _ = learn(demos, cfg, executor="serial")
    fits = counts["fit"]
    counts.clear()
    with shared_fits():
        first, _ = learn(demos, cfg, executor="serial")
        made = counts["fit"]
        with shared_fits():  # nested: the outer block's fits
            again, _ = learn(demos, cfg, executor="serial")
    assert made <= fits and counts["fit"] == made
    for models in (first, again):
        assert models["move-closer"].to_dict() == alone["move-closer"].to_dict()
    counts.clear()
    learn(demos, cfg, executor="serial")
    assert counts["fit"] == fits


def test_a_backend_must_be_an_hmm_backend():
    with pytest.raises(TypeError, match=r"'backend': expected None or an rpdhmm.learner"
                                        r".HmmBackend, got dict"):
        LearnerConfig(backend={"fit": None})


def test_fit_verb_and_with_config_are_deprecated(experiment):
    from rpdhmm.learner import fit_verb, with_config

    demos = [d for d in experiment.training(2) if d.verb == "raise"]
    with pytest.warns(DeprecationWarning, match="fit_verb is deprecated"):
        model, report = fit_verb(demos, LearnerConfig(state_counts=(6,)))
    assert model.verb == report.verb == "raise"
    with pytest.warns(DeprecationWarning, match="with_config is deprecated"):
        cfg = with_config(LearnerConfig(), search_states=6)
    assert cfg.search_states == 6


def test_a_motion_in_a_plane_still_generates_with_the_start_frame():
    """Relative to the start, a C2 verb's positions never leave the plane z = 0:
    the start frame's variance along z is floored relative to its largest, so
    its product with a state stays positive definite (it failed to generate)."""
    rng = np.random.default_rng(4)
    demos = []
    for k in range(6):
        start = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), 0.0])
        box = start + rng.uniform(150, 250) * np.array([math.cos(k), math.sin(k), 0.0])
        s = np.linspace(0.0, 1.0, 40)[:, None]
        path = start + (s * s * (3 - 2 * s)) * (box - start) * 0.8  # stops short of the box
        scene = rpdhmm.Scene({"cup": start, "box": box}, [0.0, 0.0, 0.0])
        demos.append(rpdhmm.Demonstration("approach", "cup", path, scene, id=f"a{k}"))
    models, _ = rpdhmm.learn(demos, executor="serial")
    vm = models["approach"]
    assert vm.type == "C2" and vm.start_frame is not None
    g = vm.generate(demos[0].scene, "cup", "box")
    assert np.all(np.isfinite(g.trajectory)) and np.allclose(g.trajectory[:, 2], 0.0, atol=1e-6)


_WAKE_SCRIPT = """
import concurrent.futures, signal, sys, threading, time
from rpdhmm.learner import result_of

class Stop(Exception):
    pass

def stop(signum, frame):
    raise Stop

signal.signal(signal.SIGUSR1, stop)
future = concurrent.futures.Future()  # a job that does not end

def other_thread():
    time.sleep(0.3)
    # the kernel may give a process-directed signal to any thread that does not
    # block it: here to this one, not to the main thread
    signal.pthread_kill(threading.get_ident(), signal.SIGUSR1)

threading.Thread(target=other_thread, daemon=True).start()
t0 = time.monotonic()
try:
    result_of(future)
except Stop:
    print(f"stopped after {time.monotonic() - t0:.2f} s")
"""


def test_waiting_for_a_job_handles_a_signal_another_thread_received():
    """The main thread waited for a job in one uninterruptible lock acquire: a
    SIGTERM that the kernel gave to one of the pool's threads was handled only
    when the job ended (``rpdhmm train`` then ran on after SIGTERM)."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _WAKE_SCRIPT], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("stopped after"), out.stdout
    assert float(out.stdout.split()[2]) < 2.0


def test_end_point_weight_is_a_state_by_default_and_checked():
    """end_point_weight="state" weighs the end's log-density K T_l / N times;
    a number w weighs it w times; anything else is refused."""
    from rpdhmm.learner import _end_term, _EndPoint

    rng = np.random.default_rng(1)
    seqs = [rng.normal(size=(30, 6)) for _ in range(4)]

    class Model:
        means_ = np.zeros((5, 6))
        end_point_ = _EndPoint.fit(seqs, 2, 1e-3)

    x = seqs[0]
    one = Model.end_point_.log_density(x)
    assert LearnerConfig().end_point_weight == "state"
    assert _end_term(Model(), x, LearnerConfig()) == pytest.approx(3 * 30 / 5 * one)
    assert _end_term(Model(), x, LearnerConfig(end_point_weight=1.0)) == pytest.approx(one)
    assert _end_term(Model(), x, LearnerConfig(end_point_weight=2)) == pytest.approx(2 * one)
    for bad in (0, -1.0, float("nan"), float("inf"), True, "frame", None):
        with pytest.raises(ValueError, match=r"end_point_weight.*'state' or a finite number > 0"):
            LearnerConfig(end_point_weight=bad)


@pytest.mark.parametrize("covariance_type", ["full", "diagonal"])
@pytest.mark.parametrize("tol", [1e-4, -math.inf])
def test_comparison_fit_skips_only_the_unused_final_pass(monkeypatch, covariance_type, tol):
    """Each one-step EM call of the comparison fit scores only its input
    (EmOptions(final_estep=False)); the model is bit for bit the one of calls
    that also score their M-step result (the default)."""
    from rpdhmm import _core, features
    from rpdhmm.learner import _comparison_fit

    rng = np.random.default_rng(7)
    sequences = []
    for k in range(4):
        s = np.linspace(0.0, 1.0, 40 + 5 * k)
        curve = np.stack([np.sin(3 * s), s * s], axis=1) + 0.02 * rng.normal(size=(len(s), 2))
        sequences.append(features(curve))
    cfg = LearnerConfig(covariance_type=covariance_type, n_iter=8, tol=tol)
    floor = cfg.covar_floor * np.concatenate(sequences).var(axis=0)
    calls = []
    fit_em, em_options = _core.hmm_fit_em, _core.EmOptions

    def counting(params, X, lengths, options):
        calls.append(options)
        return fit_em(params, X, lengths, options)

    def fit_twice():  # from uniform segmentation, then from that model
        first = _comparison_fit(sequences, 5, cfg, floor)
        return first, _comparison_fit(sequences, 5, cfg, floor, init=first)

    monkeypatch.setattr(_core, "hmm_fit_em", counting)
    skipping = fit_twice()
    n_calls = len(calls)
    assert n_calls > 4 and all(o.n_iter == 1 and o.final_estep is False for o in calls)
    monkeypatch.setattr(_core, "EmOptions",
                        lambda *args, final_estep=True, **kwargs: em_options(*args, **kwargs))
    scoring = fit_twice()
    assert len(calls) == 2 * n_calls and all(o.final_estep is True for o in calls[n_calls:])
    for a, b in zip(skipping, scoring):
        for name in ("means_", "covars_", "transmat_"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
