"""Evaluation harness: leave-one-out on external data sets, the demonstrator's
experiment, and the baseline table.

Any method with the interface of :class:`rpdhmm.experiments.baselines.GivenFrameMethod`
plugs in:

* ``fit(demos, references)`` -- one verb's demonstrations and, for a
  given-frame peer, their true references.  A method whose class attribute
  ``estimates_references`` is true gets ``references=None`` (it must find
  them) and reports its choice, one name per training demonstration, through
  ``chosen_references()``; the harness scores the fraction equal to the truth.
* ``generate(scene, trajector, reference, n_frames)`` -- the world trajectory
  for a held-out scene.  The harness passes the true reference of the
  held-out demonstration (the paper's generation request names it, Sec. IV);
  with ``reference_at_generation="none"`` an estimating method gets ``None``
  and picks one itself.

A method is passed as a class or zero-argument factory (called once per fit)
or as an unfitted instance (deep-copied once per fit), so folds never share
state.

The error is the generation error D of eq. 16 (pixels), after resampling the
generated trajectory to the held-out one's length.
"""

from __future__ import annotations

import copy
import functools
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import _describe, fail
from ..data import Demonstration, GroundTruth
from ..evaluation import generation_error
from ..frames import resolve_reference
from ..learner import SerialExecutor, result_of, shared_fits
from .baselines import (
    CartesianDMPMethod,
    DMPMethod,
    MeanMethod,
    MissingDependencyError,
    Pose,
    TPGMMMethod,
)
from .demonstrator import VERBS, Experiment, make_experiment
from .external import DATA_SETS, PLACEMENTS, load_external
from .robottasks import TASKS, RoboTaskSet, load_robottask, orientation_error

__all__ = [
    "DEFAULT_PEERS",
    "DEFAULT_POSE_PEERS",
    "ROBOTTASKS",
    "EvaluationResult",
    "PoseResult",
    "baseline_table",
    "default_data_dir",
    "demonstrator_experiment",
    "external_leave_one_out",
    "leave_one_out",
    "pose_leave_one_out",
    "pose_table",
    "reference_counts",
    "reference_table",
    "train_and_test",
]

#: The given-frame peers of the table: column name -> class.
DEFAULT_PEERS: Mapping[str, Callable[[], Any]] = {
    "TP-GMM": TPGMMMethod,
    "DMP": DMPMethod,
    "mean": MeanMethod,
}
#: The given-frame peers of the 3-D pose table (RoboTasks).
DEFAULT_POSE_PEERS: Mapping[str, Callable[[], Any]] = {
    "TP-GMM": TPGMMMethod,
    "CartesianDMP": CartesianDMPMethod,
    "mean": MeanMethod,
}
#: The name that selects the clfd RoboTasks rows in :func:`baseline_table`.
ROBOTTASKS = "robottasks"
_GENERATION_REFERENCES = ("true", "none")


class RpdhmmMethod:
    """rpdhmm itself in the harness: it is given no references and estimates
    the type and every reference (eq. 8); at generation it gets the request's
    reference like the peers (the paper's request names the landmark).

    ``config``: a :class:`rpdhmm.learner.LearnerConfig`; ``anchoring``,
    ``pin``, ``start_frame`` and ``timing`` as for
    :meth:`rpdhmm.model.VerbModel.generate`.
    """

    name = "rpdhmm"
    estimates_references = True

    def __init__(self, config: Any = None, *, anchoring: str = "origin", pin: str = "exact",
                 start_frame: bool = True, timing: str = "scene"):
        self.config = config
        self.anchoring = anchoring
        self.pin = pin
        self.start_frame = start_frame
        self.timing = timing
        self._model = None
        self._report = None

    def fit(self, demos: Sequence[Demonstration], references: Sequence[str] | None = None):
        from ..learner import learn

        verbs = {d.verb for d in demos}
        if len(verbs) != 1:
            fail("RpdhmmMethod.fit", "demos", "demonstrations of one verb",
                 f"verbs {sorted(verbs)}")
        models, reports = learn(list(demos), config=self.config, executor="serial")
        (verb,) = verbs
        self._model, self._report = models[verb], reports[verb]
        return self

    def fit_key(self) -> Any:
        """What :meth:`fit` learns from besides the demonstrations: two
        methods with equal keys learn the same model (they differ in
        generation only, as ``rpdhmm`` and ``rpdhmm plain`` do), so the
        harness fits one of them and gives its fit to the other
        (:meth:`share_fit`)."""
        return (RpdhmmMethod, self.config)

    def share_fit(self, fitted: RpdhmmMethod) -> RpdhmmMethod:
        """Take the model and report of ``fitted``, a method with the same
        :meth:`fit_key` fitted on the same demonstrations, instead of
        learning them again (the model is not changed by generation)."""
        if not isinstance(fitted, RpdhmmMethod) or fitted._model is None \
                or fitted.fit_key() != self.fit_key():
            fail("RpdhmmMethod.share_fit", "fitted", "a fitted RpdhmmMethod with the same "
                 "fit_key()", _describe(fitted), TypeError)
        self._model, self._report = fitted._model, fitted._report
        return self

    def chosen_references(self) -> list[str]:
        if self._report is None:
            fail("RpdhmmMethod.chosen_references", "self", "a fitted method", "an unfitted one")
        return list(self._report.references)

    def _generated(self, scene, trajector: str, reference: str | None, fn: str,
                   orientation=None):
        if self._model is None:
            fail(fn, "self", "a fitted method", "an unfitted one")
        reference, _ = resolve_reference(self._model.type, scene, trajector, reference,
                                         fallback=True, verb=self._model.verb, function=fn)
        return self._model.generate(scene, trajector, reference, anchoring=self.anchoring,
                                    pin=self.pin, start_frame=self.start_frame,
                                    timing=self.timing, orientation=orientation)

    def generate(self, scene, trajector: str, reference: str | None, n_frames: int):
        return self._generated(scene, trajector, reference, "RpdhmmMethod.generate").trajectory

    def generate_pose(self, scene, trajector: str, reference: str | None, n_frames: int,
                      start_orientation=None) -> Pose:
        """The generated pose path: the positions and, when the model's
        generation result carries one, its ``orientation`` (T, 4); else
        ``None``.  ``start_orientation`` is the trajector's current orientation,
        which a pose verb (learned from demonstrations with orientations)
        starts from."""
        pose_verb = self._model is not None and self._model.has_orientation
        out = self._generated(scene, trajector, reference, "RpdhmmMethod.generate_pose",
                              start_orientation if pose_verb else None)
        return Pose(out.trajectory, getattr(out, "orientation", None))


@dataclass(frozen=True)
class EvaluationResult:
    """The errors of one method on one set of held-out demonstrations.

    ``errors[k]`` is D (eq. 16, pixels) of the held-out demonstration
    ``ids[k]``.  For a method that estimates references, ``chosen`` holds,
    per fit, the references it chose for its training demonstrations and
    ``reference_accuracy`` the fraction of them equal to the true reference
    (over all fits); both are ``None`` for a given-frame peer.  ``seconds``:
    the time of the jobs that computed it (with the other methods and
    placements computed in the same jobs).
    """

    method: str
    ids: tuple[str, ...]
    errors: np.ndarray
    chosen: tuple[tuple[str, ...], ...] | None
    reference_accuracy: float | None
    seconds: float

    @property
    def mean(self) -> float:
        """The mean D over the held-out demonstrations."""
        return float(np.mean(self.errors))


def _new_method(method: Any, fn: str = "leave_one_out") -> Any:
    if isinstance(method, type) or not hasattr(method, "fit"):
        if not callable(method):
            fail(
                fn,
                "method",
                "a method class, a factory or an unfitted method",
                _describe(method),
                TypeError,
            )
        return method()
    return copy.deepcopy(method)


def _method_name(method: Any) -> str:
    return str(getattr(method, "name", type(method).__name__))


def _truth_reference(truth: Mapping[str, Any], demo: Demonstration, fn: str) -> str:
    if demo.id not in truth:
        fail(fn, "truth", f"a ground truth for demonstration {demo.id!r}", "none")
    gt = truth[demo.id]
    if isinstance(gt, GroundTruth):
        return gt.reference
    if isinstance(gt, str):
        return gt
    fail(fn, f"truth[{demo.id!r}]", "a GroundTruth or a reference name", _describe(gt), TypeError)
    raise AssertionError  # unreachable: fail raises


def _check_demos(demos: Any, fn: str, argument: str, minimum: int) -> list[Demonstration]:
    if isinstance(demos, (str, bytes, Demonstration)) or not isinstance(demos, Sequence):
        fail(fn, argument, "a sequence of Demonstration", _describe(demos), TypeError)
    demos = list(demos)
    if len(demos) < minimum:
        fail(fn, argument, f"at least {minimum} demonstrations", str(len(demos)))
    for k, d in enumerate(demos):
        if not isinstance(d, Demonstration):
            fail(fn, f"{argument}[{k}]", "a Demonstration", _describe(d), TypeError)
        if d.id is None:
            fail(
                fn,
                f"{argument}[{k}]",
                "a demonstration with an id (to find its ground truth)",
                "id None",
            )
    return demos


def _fit_key(model: Any) -> Any:
    key = getattr(model, "fit_key", None)
    return key() if callable(key) else None


def _fit(methods: Sequence[Any], train: list[Demonstration], truth: Mapping[str, Any], fn: str):
    """A fresh copy of every method of ``methods`` fitted on ``train``:
    (model, chosen references or None, hits) each.  A method whose
    ``fit_key()`` equals that of a method before it takes that method's fit
    (``share_fit``) instead of learning the same model again."""
    true_refs = [_truth_reference(truth, d, fn) for d in train]
    out: list[tuple[Any, tuple[str, ...] | None, int]] = []
    for method in methods:
        model = _new_method(method, fn)
        key = _fit_key(model)
        twin = next((o for o in out if key is not None and _fit_key(o[0]) == key), None)
        if twin is not None:
            out.append((model.share_fit(twin[0]), twin[1], twin[2]))
        elif getattr(model, "estimates_references", False):
            model.fit(train, None)
            chosen = tuple(str(r) for r in model.chosen_references())
            if len(chosen) != len(train):
                fail(
                    fn,
                    "method",
                    f"chosen_references() with {len(train)} names (one per training "
                    "demonstration)",
                    f"{len(chosen)}",
                )
            out.append((model, chosen, sum(c == t for c, t in zip(chosen, true_refs))))
        else:
            model.fit(train, true_refs)
            out.append((model, None, 0))
    return out


def _generate(model: Any, demo: Demonstration, reference: str | None, fn: str) -> float:
    out = np.asarray(model.generate(demo.scene, demo.trajector, reference, demo.T))
    if out.ndim != 2 or out.shape[1] != demo.m:
        fail(
            fn,
            "method",
            f"generate() returning a (n_frames, {demo.m}) trajectory",
            f"shape {out.shape}",
        )
    return generation_error(demo.trajectory, out)


def _generation_reference(mode: str, model: Any, demo: Demonstration, truth, fn: str) -> str | None:
    if mode == "true" or not getattr(model, "estimates_references", False):
        return _truth_reference(truth, demo, fn)
    return None


def _timed_fold(fold: Callable[..., Any], *args: Any) -> tuple[Any, float]:
    """A job of the harness: ``fold(*args)`` with the learner's fits shared
    within it (:func:`rpdhmm.learner.shared_fits`), and the seconds it took."""
    start = time.perf_counter()
    with shared_fits():
        out = fold(*args)
    return out, time.perf_counter() - start


def _loo_fold(methods: Sequence[Any], cases: Sequence[tuple[list[Demonstration], dict]], l: int,
              reference_at_generation: str, fn: str):
    """Fold l of :func:`leave_one_out` for every case (demonstrations, truth)
    and method: per case, per method, (D, chosen references, hits, method name)."""
    out = []
    for demos, truth in cases:
        held = demos[l]
        train = demos[:l] + demos[l + 1 :]
        row = []
        for model, chosen, h in _fit(methods, train, truth, fn):
            ref = _generation_reference(reference_at_generation, model, held, truth, fn)
            row.append((_generate(model, held, ref, fn), chosen, h, _method_name(model)))
        out.append(row)
    return out


def _check_generation_reference(fn: str, value: Any) -> None:
    if value not in _GENERATION_REFERENCES:
        fail(fn, "reference_at_generation", f"one of {_GENERATION_REFERENCES}", repr(value))


def _evaluation(ids: Sequence[str], folds: Sequence[tuple[float, Any, int, str]],
                seconds: float) -> EvaluationResult:
    """One method's :class:`EvaluationResult` from its (D, chosen, hits, name) per fit."""
    chosen = [c for _, c, _, _ in folds if c is not None]
    total = sum(len(c) for c in chosen)
    return EvaluationResult(
        str(folds[-1][3]),
        tuple(ids),
        np.array([f[0] for f in folds]),  # type: ignore[misc]
        tuple(chosen) if chosen else None,
        sum(h for _, c, h, _ in folds if c is not None) / total if total else None,
        seconds,
    )


def _submit_leave_one_out(cases: Sequence[tuple[Sequence[Demonstration], Mapping[str, Any]]],
                          methods: Sequence[Any], executor: Any, *,
                          reference_at_generation: str = "true", fn: str = "leave_one_out"
                          ) -> Callable[[], list[list[EvaluationResult]]]:
    """Leave-one-out of every method on every case (demonstrations, truth;
    all of the same length, the placements of one data set), one job per
    fold on ``executor`` (all cases and methods of a fold in one job, so that
    the methods and the placements share what they learn alike).  Returns
    what waits for the jobs: the results per case, per method."""
    _check_generation_reference(fn, reference_at_generation)
    cases = [(_check_demos(demos, fn, "demos", 2), dict(truth)) for demos, truth in cases]
    n = len(cases[0][0])
    if any(len(demos) != n for demos, _ in cases):
        fail(fn, "cases", f"cases of {n} demonstrations each", "cases of different lengths")
    futures = [executor.submit(_timed_fold, _loo_fold, list(methods), cases, l,
                               reference_at_generation, fn) for l in range(n)]

    def results() -> list[list[EvaluationResult]]:
        folds = [result_of(f) for f in futures]
        seconds = sum(s for _, s in folds)
        return [[_evaluation([d.id for d in demos], [f[c][k] for f, _ in folds], seconds)
                 for k in range(len(methods))] for c, (demos, _) in enumerate(cases)]

    return results


def _executor(executor: Any) -> Any:
    """The executor of the harness's jobs: ``None`` runs them here, one after another."""
    return SerialExecutor() if executor is None else executor


def leave_one_out(
    demos: Sequence[Demonstration],
    truth: Mapping[str, Any],
    method: Any,
    *,
    reference_at_generation: str = "true",
    executor: Any = None,
) -> EvaluationResult:
    """For every demonstration l: fit ``method`` on the others, generate for
    l's scene and trajector, and measure D (eq. 16) against l's trajectory.

    ``truth`` maps demonstration ids to :class:`GroundTruth` (or reference
    names).  See the module docstring for ``method`` and
    ``reference_at_generation`` (``"true"`` or ``"none"``). ``executor``: a
    :class:`concurrent.futures.Executor` to run the folds on (``method`` and
    ``truth`` must then pickle); ``None`` runs them here, one after another.
    ``seconds`` of the result: the time of the fold jobs.
    """
    (res,), = _submit_leave_one_out([(demos, truth)], [method], _executor(executor),
                                    reference_at_generation=reference_at_generation)()
    return res


def _train_test_job(methods: Sequence[Any], train: list[Demonstration],
                    test: list[Demonstration], truth: dict, reference_at_generation: str,
                    fn: str):
    """Fit every method once on ``train`` and measure D on every ``test``
    demonstration: per method, (errors, chosen, hits, name)."""
    out = []
    for model, chosen, hits in _fit(methods, train, truth, fn):
        errors = [_generate(model, d, _generation_reference(reference_at_generation, model, d,
                                                            truth, fn), fn) for d in test]
        out.append((errors, chosen, hits, _method_name(model)))
    return out


def _submit_train_and_test(train: Sequence[Demonstration], test: Sequence[Demonstration],
                           truth: Mapping[str, Any], methods: Sequence[Any], executor: Any, *,
                           reference_at_generation: str = "true", fn: str = "train_and_test"
                           ) -> Callable[[], list[EvaluationResult]]:
    """:func:`train_and_test` of every method of ``methods`` as one job on
    ``executor``; returns what waits for it (the results per method)."""
    train = _check_demos(train, fn, "train", 1)
    test = _check_demos(test, fn, "test", 1)
    _check_generation_reference(fn, reference_at_generation)
    future = executor.submit(_timed_fold, _train_test_job, list(methods), train, test,
                             dict(truth), reference_at_generation, fn)

    def results() -> list[EvaluationResult]:
        out, seconds = result_of(future)
        return [EvaluationResult(name, tuple(d.id for d in test), np.array(errors),
                                 (chosen,) if chosen is not None else None,
                                 hits / len(chosen) if chosen is not None else None, seconds)
                for errors, chosen, hits, name in out]

    return results


def train_and_test(
    train: Sequence[Demonstration],
    test: Sequence[Demonstration],
    truth: Mapping[str, Any],
    method: Any,
    *,
    reference_at_generation: str = "true",
) -> EvaluationResult:
    """Fit ``method`` once on ``train`` and measure D on every ``test``
    demonstration (its scene, trajector and true reference)."""
    (res,) = _submit_train_and_test(train, test, truth, [method], SerialExecutor(),
                                    reference_at_generation=reference_at_generation)()
    return res


def _submit_demonstrator(methods: Sequence[Any], executor: Any, *,
                         experiment: Experiment | None = None, seed: int = 0, n_train: int = 9,
                         verbs: Sequence[str] = VERBS
                         ) -> Callable[[], dict[str, list[EvaluationResult]]]:
    """:func:`demonstrator_experiment` of every method of ``methods``, one job
    per verb on ``executor``; returns what waits for them (verb -> the
    results per method)."""
    exp = experiment if experiment is not None else make_experiment(seed)
    train = exp.by_verb(exp.training(n_train))
    test = exp.by_verb(exp.test)
    jobs = {}
    for verb in verbs:
        if verb not in train or not train[verb] or not test.get(verb):
            fail(
                "demonstrator_experiment",
                "verbs",
                f"verbs of the experiment {list(train)}",
                repr(verb),
            )
        jobs[verb] = _submit_train_and_test(train[verb], test[verb], exp.truth, methods,
                                            executor, fn="demonstrator_experiment")
    return lambda: {verb: results() for verb, results in jobs.items()}


def demonstrator_experiment(
    method: Any,
    *,
    experiment: Experiment | None = None,
    seed: int = 0,
    n_train: int = 9,
    verbs: Sequence[str] = VERBS,
) -> dict[str, EvaluationResult]:
    """The demonstrator's experiment (Sec. V-VI): per verb, train on TA-n
    (default TA-9) and generate on RA-5 with the true landmark (``"x0"`` for
    the C3 verbs).  ``experiment`` defaults to ``make_experiment(seed)``."""
    res = _submit_demonstrator([method], SerialExecutor(), experiment=experiment, seed=seed,
                               n_train=n_train, verbs=verbs)()
    return {verb: r for verb, (r,) in res.items()}


def external_leave_one_out(
    method: Any,
    data_dir: str | Path,
    *,
    names: Sequence[str] = DATA_SETS,
    placement: str = "easy",
    seed: int = 0,
    reference_at_generation: str = "true",
) -> dict[str, EvaluationResult]:
    """Leave-one-out on every external data set of ``names``
    (:func:`rpdhmm.experiments.external.load_external`)."""
    out = {}
    for name in names:
        es = load_external(name, data_dir, placement=placement, seed=seed)
        out[name] = leave_one_out(
            list(es.demonstrations),
            es.truth,
            method,
            reference_at_generation=reference_at_generation,
        )
    return out


# --------------------------------------------------------------------------- 3-D poses


@dataclass(frozen=True)
class PoseResult:
    """The errors of one method on one task, leave-one-out.

    ``position_errors[k]`` is D (eq. 16, mm) of held-out demonstration
    ``ids[k]``; ``orientation_errors`` the mean geodesic angles (degrees), or
    ``None`` when the method generates no orientation; ``reference_accuracy``
    the share of training demonstrations (over all folds) whose chosen
    reference is the true one, ``None`` for a given-frame peer; ``seconds``
    as for :class:`EvaluationResult`.
    """

    method: str
    ids: tuple[str, ...]
    position_errors: np.ndarray
    orientation_errors: np.ndarray | None
    reference_accuracy: float | None
    seconds: float

    @property
    def position(self) -> float:
        """The mean position error, mm."""
        return float(np.mean(self.position_errors))

    @property
    def orientation(self) -> float | None:
        """The mean orientation error, degrees, or ``None``."""
        if self.orientation_errors is None:
            return None
        return float(np.mean(self.orientation_errors))


def _generate_pose(model: Any, demo: Demonstration, reference: str, start: np.ndarray) -> Pose:
    if hasattr(model, "generate_pose"):
        out = model.generate_pose(demo.scene, demo.trajector, reference, demo.T, start)
    else:
        out = model.generate(demo.scene, demo.trajector, reference, demo.T)
    traj = getattr(out, "trajectory", out)
    return Pose(traj, getattr(out, "orientation", None))


def _pose_fold(methods: Sequence[Any], cases: Sequence[tuple[list[Demonstration], dict, dict]],
               l: int):
    """Fold l of :func:`pose_leave_one_out` for every case (demonstrations,
    truth, orientations) and method: per case, per method, (D, angle or None,
    chosen references or None, hits, method name)."""
    fn = "pose_leave_one_out"
    out = []
    for demos, truth, orientations in cases:
        held = demos[l]
        train = demos[:l] + demos[l + 1:]
        quats = orientations[held.id]
        # orientations the training demonstrations carry reach a method in fit
        carried = all(d.orientation is not None and np.array_equal(d.orientation,
                                                                   orientations[d.id])
                      for d in train)
        row = []
        for model, chosen, hits in _fit(methods, train, truth, fn):
            if hasattr(model, "fit_orientations") and not carried:
                model.fit_orientations([orientations[d.id] for d in train])
            pose = _generate_pose(model, held, _truth_reference(truth, held, fn), quats[0])
            if pose.trajectory.ndim != 2 or pose.trajectory.shape[1] != 3:
                fail(fn, "method", "generate() returning a (n_frames, 3) trajectory",
                     f"shape {pose.trajectory.shape}")
            d = generation_error(held.trajectory, pose.trajectory)
            theta = None if pose.orientation is None else orientation_error(quats,
                                                                             pose.orientation)
            row.append((d, theta, chosen, hits, _method_name(model)))
        out.append(row)
    return out


def _pose_result(ids: Sequence[str], folds: Sequence[tuple[float, Any, Any, int, str]],
                 seconds: float) -> PoseResult:
    """One method's :class:`PoseResult` from its fold results."""
    hits = sum(h for _, _, c, h, _ in folds if c is not None)
    total = sum(len(c) for _, _, c, _, _ in folds if c is not None)
    thetas = [f[1] for f in folds]
    return PoseResult(
        folds[-1][4],
        tuple(ids),
        np.array([f[0] for f in folds]),
        None if any(t is None for t in thetas) else np.array(thetas),
        hits / total if total else None,
        seconds,
    )


def _submit_pose_leave_one_out(tasks: Sequence[RoboTaskSet], methods: Sequence[Any],
                               executor: Any) -> Callable[[], list[list[PoseResult]]]:
    """:func:`pose_leave_one_out` of every method on every task set (the
    placements of one task), one job per fold as
    :func:`_submit_leave_one_out`; returns what waits for the jobs (the
    results per task set, per method)."""
    for task in tasks:
        if not isinstance(task, RoboTaskSet):
            fail("pose_leave_one_out", "task", "a RoboTaskSet", type(task).__name__, TypeError)
    cases = [(list(t.demonstrations), dict(t.truth), dict(t.orientations)) for t in tasks]
    n = len(cases[0][0])
    if any(len(demos) != n for demos, _, _ in cases):
        fail("pose_leave_one_out", "tasks", f"task sets of {n} demonstrations each",
             "task sets of different lengths")
    futures = [executor.submit(_timed_fold, _pose_fold, list(methods), cases, l)
               for l in range(n)]

    def results() -> list[list[PoseResult]]:
        folds = [result_of(f) for f in futures]
        seconds = sum(s for _, s in folds)
        return [[_pose_result([d.id for d in demos], [f[c][k] for f, _ in folds], seconds)
                 for k in range(len(methods))] for c, (demos, _, _) in enumerate(cases)]

    return results


def pose_leave_one_out(task: RoboTaskSet, method: Any, *, executor: Any = None) -> PoseResult:
    """For every demonstration of ``task``: fit ``method`` on the others,
    generate for its scene (true reference, first orientation) and measure the
    position and orientation errors (module docstring).  ``method`` as for
    :func:`leave_one_out`; a method with
    ``fit_orientations(quaternions)`` gets the training orientations after
    ``fit`` unless every training demonstration carries them
    (``Demonstration.orientation``), which ``fit`` sees.  ``executor`` runs
    the folds (``None``: here, in order).  The errors:
    :mod:`rpdhmm.experiments.robottasks` (Evaluation)."""
    (res,), = _submit_pose_leave_one_out([task], [method], _executor(executor))()
    return res


# --------------------------------------------------------------------------- the table


def default_data_dir() -> Path | None:
    """``$RPDHMM_SHARED/data`` if set, else ``../shared/data`` from the
    working directory, if it exists."""
    env = os.environ.get("RPDHMM_SHARED")
    for cand in ([Path(env) / "data"] if env else []) + [Path.cwd().parent / "shared" / "data"]:
        if cand.is_dir():
            return cand
    return None


def _cell(value: float | None, fmt: str = "{:.2f}") -> str:
    return "—" if value is None else fmt.format(value)


def _versus(ours: float | None, peers: Sequence[float]) -> str:
    """How far ``ours`` is below (-) or above (+) the best of ``peers``, in %."""
    finite = [p for p in peers if p is not None and math.isfinite(p)]
    if ours is None or not math.isfinite(ours) or not finite:
        return "—"
    best = min(finite)
    return f"{100.0 * (ours - best) / best:+.1f} %"


def _row_means(pairs: Sequence[tuple[float | None, Sequence[float]]], ours: str, unit: str
               ) -> str | None:
    """A note on the mean over the rows of ``ours``'s D and of each row's best
    peer's (the rows where both are finite), or None without such a row."""
    got = []
    for d, peers in pairs:
        finite = [p for p in peers if p is not None and math.isfinite(p)]
        if d is not None and math.isfinite(d) and finite:
            got.append((d, min(finite)))
    if not got:
        return None
    a, b = (float(np.mean([g[k] for g in got])) for k in (0, 1))
    return (f"Mean over the {len(got)} rows: {ours} {a:.2f} {unit}, the best peer of each row "
            f"{b:.2f} {unit} ({100.0 * (a - b) / b:+.1f} %).")


def _pct(value: float | None) -> str:
    return "—" if value is None else f"{100.0 * value:.1f} %"


#: The methods that estimate references themselves: rpdhmm as built (start
#: pinned on the first frame, states multiplied by their start-relative
#: positions, durations following the scene where the verb learned that) and
#: the paper's plain method (whole first state pinned, eq. 15, no start
#: frame, the training average durations, eq. 9).
DEFAULT_ESTIMATORS: Mapping[str, Callable[[], Any]] = {
    "rpdhmm": RpdhmmMethod,
    "rpdhmm plain": functools.partial(RpdhmmMethod, pin="state", start_frame=False,
                                      timing="average"),
}


def _usable(peers: Mapping[str, Any], notes: list[str]) -> dict[str, Any]:
    """The peers whose dependencies are installed; a note for each other."""
    usable = {}
    for col, method in peers.items():
        try:
            _new_method(method)
        except MissingDependencyError as err:
            notes.append(f"{col} not run: {err}")
            continue
        usable[col] = method
    return usable


def baseline_table(
    data_dir: str | Path | None = None,
    *,
    seed: int = 0,
    peers: Mapping[str, Any] | None = None,
    estimators: Mapping[str, Any] | None = None,
    names: Sequence[str] = DATA_SETS,
    include_demonstrator: bool = True,
    executor: Any = None,
    pose_peers: Mapping[str, Any] | None = None,
) -> str:
    """The baseline table as markdown: rows = external data set (leave-one-out)
    and demonstrator verb (TA-9 -> RA-5), columns = the given-frame ``peers``
    (default TP-GMM, DMP, mean; mean D in px) and, for every method of
    ``estimators`` (name -> method that estimates references, e.g. rpdhmm),
    D and the fraction of training demonstrations whose chosen reference is
    the true one, for the easy and the hard placement.  Without estimators
    an empty ``rpdhmm`` slot is printed.  External data sets are skipped when
    ``data_dir`` is None.  The name :data:`ROBOTTASKS` in ``names`` adds the
    3-D pose table of the clfd RoboTasks tasks below (:func:`pose_table`, with
    the same estimators and the peers ``pose_peers``, default
    :data:`DEFAULT_POSE_PEERS`).  ``executor`` runs the jobs (one per
    leave-one-out fold and per demonstrator verb, every job of both tables
    submitted before the first result is awaited; ``None``: here, in order).
    The first note gives the seconds until the 2-D rows were done, the 3-D
    table's those of the whole call.
    """
    start = time.perf_counter()
    ex = _executor(executor)
    notes: list[str] = []
    usable = _usable(DEFAULT_PEERS if peers is None else peers, notes)
    est = dict(DEFAULT_ESTIMATORS if estimators is None else estimators)
    slot_names = list(est) if est else ["rpdhmm"]
    header = ["data set / verb", "L", *usable]
    for e in slot_names:
        header += [f"{e} D (easy / hard)", f"{e} true ref. (easy / hard)"]
    header.append(f"{slot_names[0]} D vs best peer")

    def est_cells(results: Sequence[EvaluationResult | None]) -> list[str]:
        ds = " / ".join(_cell(r.mean if r else None) for r in results)
        acc = " / ".join(_pct(r.reference_accuracy if r else None) for r in results)
        return [ds, acc]

    pose = ROBOTTASKS in names
    names = [n for n in names if n != ROBOTTASKS]
    # Every job first (the estimators' before the peers' of each set), then the results.
    jobs2d = {}
    if data_dir is not None:
        for name in names:
            sets = [load_external(name, data_dir, placement=p, seed=seed) for p in PLACEMENTS]
            cases = [(s.demonstrations, s.truth) for s in sets]
            jobs2d[name] = (
                len(cases[0][0]),
                _submit_leave_one_out(cases, list(est.values()), ex) if est else None,
                _submit_leave_one_out(cases[:1], list(usable.values()), ex) if usable else None,
            )
    else:
        notes.append(
            "external data sets not run: no data folder (pass --data or set RPDHMM_SHARED)"
        )
    if include_demonstrator:
        exp = make_experiment(seed)
        demo_est = _submit_demonstrator(list(est.values()), ex, experiment=exp) if est else None
        demo_peers = (_submit_demonstrator(list(usable.values()), ex, experiment=exp)
                      if usable else None)
    table3d = None
    if pose and data_dir is not None:
        table3d = _submit_pose_table(data_dir, seed=seed, peers=pose_peers, estimators=est,
                                     executor=ex)
    rows = []
    versus: list[tuple[float | None, list[float]]] = []
    for name, (size, est_jobs, peer_jobs) in jobs2d.items():
        row = [name, str(size)]
        peer_d = [r.mean for r in peer_jobs()[0]] if peer_jobs else []
        row += [_cell(d) for d in peer_d]
        first = None
        if est_jobs:
            per_case = est_jobs()
            for k in range(len(est)):
                results = [per_case[c][k] for c in range(len(PLACEMENTS))]
                first = results[0].mean if first is None else first
                row += est_cells(results)
        else:
            row += ["—", "—"]
        rows.append(row + [_versus(first, peer_d)])
        versus.append((first, peer_d))
    if include_demonstrator:
        per_peer = demo_peers() if demo_peers else {}
        per_est = demo_est() if demo_est else {}
        for verb in VERBS:
            row = [f"demonstrator {verb}", str(len(exp.by_verb(exp.training(9))[verb]))]
            peer_d = [r.mean for r in per_peer.get(verb, [])]
            row += [_cell(d) for d in peer_d]
            if per_est:
                for r in per_est[verb]:
                    row += [_cell(r.mean), _pct(r.reference_accuracy)]
            else:
                row += ["—", "—"]
            first = per_est[verb][0].mean if per_est else None
            rows.append(row + [_versus(first, peer_d)])
            versus.append((first, peer_d))
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    notes.insert(
        0,
        "D = generation error (eq. 16), px, mean over held-out demonstrations. External data "
        "sets: leave-one-out (L = demonstrations), peers given the true reference (start frame + "
        "reference frame, C2 axes, or C1 turned with the reference's heading where the scene "
        "gives one: reach_target) on the easy placement (distractors do not enter a given-frame "
        "peer). Demonstrator: TA-9 -> RA-5 per verb, true landmark ('x0' for C3 verbs). "
        f"Seed {seed}; {time.perf_counter() - start:.1f} s. The last column: "
        f"{slot_names[0]}'s D (easy placement) relative to the best peer of the row.",
    )
    mean_note = _row_means(versus, slot_names[0], "px")
    if mean_note is not None:
        notes.insert(1, mean_note)
    text = "\n".join(lines) + "\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    if not pose:
        return text
    if table3d is None:
        return text + f"- {ROBOTTASKS} not run: no data folder\n"
    return table3d(start) if not rows else text + "\n" + table3d(start)


def _pose_cells(results: Sequence[Any], what: str, fmt: Callable[[Any], str]) -> str:
    return " / ".join(fmt(getattr(r, what)) for r in results)


def _submit_pose_table(
    data_dir: str | Path,
    *,
    seed: int = 0,
    peers: Mapping[str, Any] | None = None,
    estimators: Mapping[str, Any] | None = None,
    tasks: Sequence[str] | None = None,
    executor: Any,
) -> Callable[[float], str]:
    """:func:`pose_table`'s jobs on ``executor``; returns what waits for them
    and prints the table, its time counted from the ``perf_counter`` time
    it is given."""
    notes: list[str] = []
    usable = _usable(DEFAULT_POSE_PEERS if peers is None else peers, notes)
    est = dict(DEFAULT_ESTIMATORS if estimators is None else estimators)
    tasks = list(TASKS if tasks is None else tasks)
    jobs, sizes = {}, {}
    for task in tasks:
        sets = [load_robottask(task, data_dir, placement=p, seed=seed) for p in PLACEMENTS]
        sizes[task] = len(sets[0])
        jobs[task] = (_submit_pose_leave_one_out(sets, list(est.values()), executor) if est
                      else None,
                      _submit_pose_leave_one_out(sets[:1], list(usable.values()), executor)
                      if usable else None)

    def table(start: float) -> str:
        peer_res: dict[str, dict[str, Any]] = {}
        est_res: dict[str, dict[str, list[Any]]] = {}
        for task in tasks:
            est_jobs, peer_jobs = jobs[task]
            per_case = est_jobs() if est_jobs else []
            est_res[task] = {e: [per_case[c][k] for c in range(len(PLACEMENTS))]
                             for k, e in enumerate(est)}
            peer_res[task] = dict(zip(usable, peer_jobs()[0])) if peer_jobs else {}
        return _format_pose_table(tasks, sizes, usable, est, peer_res, est_res, notes, seed,
                                  time.perf_counter() - start)

    return table


def pose_table(
    data_dir: str | Path,
    *,
    seed: int = 0,
    peers: Mapping[str, Any] | None = None,
    estimators: Mapping[str, Any] | None = None,
    tasks: Sequence[str] | None = None,
    executor: Any = None,
) -> str:
    """The 3-D pose table as markdown: rows = clfd RoboTasks task
    (:mod:`rpdhmm.experiments.robottasks`, leave-one-out), columns = the
    given-frame ``peers`` (default :data:`DEFAULT_POSE_PEERS`; mean position
    error D in mm, and the mean orientation error θ in degrees for a peer that
    generates orientation) and, for every method of ``estimators`` (default
    :data:`DEFAULT_ESTIMATORS`), D, θ ("—" while it generates positions only)
    and the share of training demonstrations whose chosen reference is the
    true one, for the easy and the hard placement.  The last columns: the
    first estimator's D and θ (easy) relative to the best peer of the row."""
    start = time.perf_counter()
    return _submit_pose_table(data_dir, seed=seed, peers=peers, estimators=estimators,
                              tasks=tasks, executor=_executor(executor))(start)


def _format_pose_table(tasks: Sequence[str], sizes: Mapping[str, int], usable: Mapping[str, Any],
                       est: Mapping[str, Any], peer_res: Mapping[str, Mapping[str, Any]],
                       est_res: Mapping[str, Mapping[str, list[Any]]], notes: list[str],
                       seed: int, seconds: float) -> str:
    oriented = [col for col in usable
                if any(peer_res[t][col].orientation is not None for t in tasks)]
    header = ["task", "L"]
    for col in usable:
        header.append(f"{col} D")
        if col in oriented:
            header.append(f"{col} θ")
    for e in est:
        header += [f"{e} D (easy / hard)", f"{e} θ (easy / hard)",
                   f"{e} true ref. (easy / hard)"]
    first = next(iter(est), None)
    if first is not None:
        header += [f"{first} D vs best peer", f"{first} θ vs best peer"]
    rows = []
    versus: list[tuple[float | None, list[float]]] = []
    for task in tasks:
        row = [task, str(sizes[task])]
        for col in usable:
            r = peer_res[task][col]
            row.append(_cell(r.position))
            if col in oriented:
                row.append(_cell(r.orientation))
        for e in est:
            rs = est_res[task][e]
            row += [_pose_cells(rs, "position", _cell), _pose_cells(rs, "orientation", _cell),
                    _pose_cells(rs, "reference_accuracy", _pct)]
        if first is not None:
            ours = est_res[task][first][0]
            row += [_versus(ours.position, [r.position for r in peer_res[task].values()]),
                    _versus(ours.orientation,
                            [r.orientation for r in peer_res[task].values()])]
            versus.append((ours.position, [r.position for r in peer_res[task].values()]))
        rows.append(row)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    notes = [
        "clfd RoboTasks, 3-D: leave-one-out over the L demonstrations of each task (112 frames, "
        "mm). D = position error (eq. 16 in 3-D), mm; θ = mean geodesic orientation error, "
        "degrees; both the mean over held-out demonstrations. Peers given the true reference "
        "(start frame + reference frame, C2 axes; CartesianDMP also the start orientation) on "
        "the easy placement. — : the method generates no orientation. "
        f"Seed {seed}; {seconds:.1f} s.",
        *([] if first is None or _row_means(versus, first, "mm") is None
          else [_row_means(versus, first, "mm")]),
        *notes,
    ]
    return "\n".join(lines) + "\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"


def reference_counts(
    data_dir: str | Path, *, seed: int = 0, names: Sequence[str] = DATA_SETS,
    config: Any = None, executor: Any = "serial",
) -> dict[tuple[str, str], tuple[int, int]]:
    """(set, placement) -> (right, total): the references the learner finds
    when it learns each whole external data set (every demonstration)."""
    from ..learner import learn

    out = {}
    for name in names:
        for placement in PLACEMENTS:
            es = load_external(name, data_dir, placement=placement, seed=seed)
            _, reports = learn(list(es.demonstrations), config=config, executor=executor)
            (report,) = reports.values()
            truth = es.references()
            out[(name, placement)] = (sum(a == b for a, b in zip(report.references, truth)),
                                      len(truth))
    return out


def reference_table(counts: Mapping[tuple[str, str], tuple[int, int]]) -> str:
    """:func:`reference_counts` as markdown, with the totals per placement."""
    names = list(dict.fromkeys(n for n, _ in counts))
    lines = ["| data set | " + " | ".join(f"true ref. {p}" for p in PLACEMENTS) + " |",
             "|---|" + "---|" * len(PLACEMENTS)]
    for n in names:
        lines.append(f"| {n} | " + " | ".join(
            f"{counts[(n, p)][0]}/{counts[(n, p)][1]}" for p in PLACEMENTS) + " |")
    tot = {p: [sum(counts[(n, p)][k] for n in names) for k in (0, 1)] for p in PLACEMENTS}
    lines.append("| all | " + " | ".join(
        f"{tot[p][0]}/{tot[p][1]} ({100.0 * tot[p][0] / tot[p][1]:.1f} %)" for p in PLACEMENTS)
        + " |")
    return "\n".join(lines) + "\n"
