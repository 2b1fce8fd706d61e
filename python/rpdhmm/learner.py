"""Learning reference-point-dependent trajectory HMMs (paper Sec. III-C, eq. 8-9).

For one verb with demonstrations ``V_1 .. V_L`` the learner solves eq. 8,

    (λ, k, r) = argmax_{λ,k,r} Σ_l log P(C_k(x_{r_l}) Ξ_l ; λ),

over the frame type ``k`` (C1-C4, :mod:`rpdhmm.frames`), one reference point
``r_l`` per demonstration among ``O_R = O_S ∪ {x(0)} ∪ {x_center}`` (eq. 7)
and the HMM ``λ`` (:mod:`rpdhmm.hmm`). The pair types C5 and C6 (SPEC §11)
take a pair of static objects per demonstration instead, every unordered
pair a candidate, charged log |O_R| per reference; one is chosen only where
it also predicts held-out demonstrations better than the best type with
fewer references, and only from ``min_pair_demonstrations`` on
(:func:`_choose`):

1. **References, per type** (coordinate ascent). C3 and C4 have no reference
   to estimate. For C1 and C2, from each of several deterministic starts
   (per demonstration: the object nearest the end point; nearest the path;
   nearest the start), fit λ for the current references, re-pick every
   ``r_l`` as the candidate whose intrinsic trajectory λ scores best, and
   repeat until no ``r_l`` changes (an ascent that reaches references an
   earlier one fitted stops: it would retrace it). The ``polish_starts``
   most likely ascents are polished by leave-one-out: every ``r_l`` is
   re-picked under a model that has not seen demonstration l (with
   ``polish_loo="fast"`` the model of all with l's sufficient statistics
   removed, :meth:`rpdhmm.hmm.LeftToRightHMM.leave_one_out`), until none
   changes; the polished start with the highest likelihood is kept. The
   search uses ``search_states`` states, or as many as the verb's shortest
   demonstration allows when that is fewer (with a :class:`LearningWarning`).

   "Scores best" is the HMM log-likelihood plus, with ``end_point`` (the
   default), the log-density of the trajectory's last position under a
   Gaussian of the training demonstrations' last positions in their frames.
   The HMM spreads the end over its last state, whose covariance also holds
   the motion within it; the last frame alone says more sharply where
   demonstrations end relative to the reference, which separates a target
   from a distractor next to it. The end weighs as much as a state does
   (``end_point_weight="state"``: K T_l / N times its log-density). At one
   frame's weight, the HMM's gain from a distractor that shifts a whole
   trajectory a little (the early frames, far from any object, are as
   likely either way and the shift can fit their spread) outweighs the end:
   on the external sets' hard placement that picked the distractor in about
   a fifth of the demonstrations (``python -m rpdhmm.experiments references``).
2. **Type.** Types are compared by average log-likelihood per frame, each
   of an HMM fitted at the type's references. Three rules keep the
   comparison honest (SPEC §4):

   - *one floor*: these fits share a covariance floor (see
     :func:`_comparison_floor`) that is the same in every frame, a fraction
     ``covar_floor`` of the demonstrations' own spread, plus, where the
     origin is the trajectory's first sample ``x(0)``, the floor of that
     sample. The fitting floor of :mod:`rpdhmm.hmm` is relative to each
     feature's variance in the frame: where it binds (everywhere on
     noise-free demonstrations) a frame would win by the floor it gets, and
     C3 would tie with a landmark at a fixed offset from the start, which
     noise sets apart only because ``x(0)`` carries it into every C3
     position;
   - *equivalence*: C1 with every reference at ``x(0)`` *is* C3 (the flip
     never fires), and a C1/C2 solution whose references are all ``x(0)`` or
     all ``x_center`` reduces to the simpler type; it is reported as that
     type and not as a candidate of its own;
   - *description length*: each estimated reference costs ``log |O_R_l|``
     nats, subtracted from the total log-likelihood before dividing by the
     number of frames (the *penalised* score). Ties go to the type with
     fewer estimated parameters (C3, C4, then C1, C2).

   Both the raw and the penalised scores are reported (the paper's Fig. 6).
3. **State count** by leave-one-out cross-validation over ``state_counts``
   ({6, 10, 14, 18} as in the paper): train on L-1 demonstrations with their
   chosen references, score the held-out one at its best reference, average
   per frame (the HMM's score; the best reference as in step 1). Every fold
   is fitted from uniform segmentation (``cv_loo="exact"``): removing the
   held-out statistics from a model of all (``"fast"``) keeps that model's
   state layout and flatters large counts. A left-to-right model of N
   states spends at least one feature frame in each state, so a count larger
   than the verb's shortest demonstration allows (:func:`max_states`) is not
   tried, with a :class:`LearningWarning` naming it; when none of
   ``state_counts`` fits, the request is refused. With L = 1 nothing can be
   cross-validated and the smallest count is used; a verb with a single
   demonstration is learned (C3 and C4 need no reference) but warned about
   (:class:`LearningWarning`): its references and its type rest on one
   example and can be wrong, and the paper's training sets start at L = 2.
   The folds of the chosen
   count have re-picked every demonstration's reference under a model that
   has not seen it: those become the final references (a last leave-one-out
   polish at the chosen count, for free).
4. **Refit** on all L demonstrations with the chosen count; Viterbi durations
   averaged over the demonstrations give the generation state sequence
   (eq. 9).

**Pose verbs** (SPEC §9, docs/orientation.md): when a verb's demonstrations
carry orientations, the static vector is ``[x, v]``, ``v = Log(μ⁻¹ q_rel)``
the orientation relative to each candidate's frame in the tangent space about
the verb's tangent point μ, and every step above runs on those 6-D static
vectors (18-D features). μ is a Karcher mean: in step 1, of the relative
orientations in *every* candidate frame of every demonstration (one μ per
type, so that all the candidates a type compares are scored in the same
coordinates); from step 3 on, of the relative orientations at the chosen
references (those of step 1 for the folds, the final ones for the refit),
and the refit's μ is the model's. A verb whose demonstrations mix with and
without orientation is refused.

**Object headings** (docs/frames.md): where a demonstration's scene gives a
candidate object's orientation, C1 at that candidate has the object's heading
(:func:`rpdhmm.frames.object_heading`), in every step above; the other
candidates, and every scene without orientations, keep the world's C1. A C1
verb learned so records it (:attr:`rpdhmm.model.VerbModel.object_heading`).

Every (verb, type) search and every (verb, state count, fold) fit is an
independent job submitted to a :class:`concurrent.futures.Executor`
(anything with ``submit(fn, *args)`` returning futures with ``result()``, so
a ``dask.distributed.Client`` works too). The default is a process pool
with one worker per core, each worker's kernels single-threaded
(:func:`default_executor`); its workers end with the process that made it,
even when that process is killed.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import copy
import hashlib
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
import weakref
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ._validation import fail
from .data import Demonstration
from .delta import STANDARD_WINDOWS, as_windows
from .frames import CENTER, ORIENTATION_RELATIVE_TO, START_FRAME_AXES, X0, FrameType
from .frames import FRAME_TYPES as _TYPE_NAMES

__all__ = [
    "FRAME_TYPES",
    "RPDHMM_BACKEND",
    "HmmBackend",
    "LearnerConfig",
    "LearningWarning",
    "SerialExecutor",
    "TypeScore",
    "VerbReport",
    "WorkerPool",
    "default_executor",
    "fit_verb",
    "kill_workers",
    "learn",
    "max_states",
    "result_of",
    "running",
]

#: The intrinsic coordinate system types (Sec. III-B), in tie-break order:
#: those at a fixed candidate (fewer estimated parameters) first.
FRAME_TYPES = tuple(t.value for t in sorted(FrameType, key=lambda t: t.reference_count))
_ESTIMATES_REFERENCE = {t.value: t.needs_reference for t in FrameType}


class LearningWarning(UserWarning):
    """The learner did less than it was asked: state counts that the
    demonstrations are too short for were not tried, or a verb has a single
    demonstration (nothing to cross-validate, references and type from one
    example)."""


@dataclass(frozen=True)
class LearnerConfig:
    """Settings of the learner (defaults follow the paper where it says)."""

    #: Candidate state counts for leave-one-out selection (Sec. V-A).
    state_counts: tuple[int, ...] = (6, 10, 14, 18)
    #: State count used while searching references and types.
    search_states: int = 10
    #: Types to consider.
    types: tuple[str, ...] = _TYPE_NAMES
    #: Delta windows (eq. 4-6).
    windows: tuple[tuple[float, ...], ...] = STANDARD_WINDOWS
    #: "full" or "diagonal" state covariances.
    covariance_type: str = "full"
    #: Allow the left-to-right HMM to skip one state.
    allow_skip: bool = False
    #: Relative covariance floor (see rpdhmm.hmm).
    covar_floor: float = 1e-3
    #: EM iterations and tolerance (nats per frame) of the final fit.
    n_iter: int = 30
    tol: float = 1e-4
    #: The same for the fits of the reference search and the cross-validation
    #: folds (steps 1-3), which only rank candidates and state counts. Folds
    #: always start from uniform segmentation, never from a model that has
    #: seen the held-out demonstration.
    search_n_iter: int = 15
    search_tol: float = 1e-3
    #: EM iterations of the state-count folds (step 3); None: ``search_n_iter``.
    cv_n_iter: int | None = None
    #: Maximum rounds of the reference coordinate ascent per start.
    max_ascent: int = 10
    #: How many of the best distinct ascents get the leave-one-out polish.
    polish_starts: int = 2
    #: Leave-one-out models of the reference polish (step 1) and of the
    #: state-count selection (step 3): "fast" removes the held-out
    #: demonstration's sufficient statistics from a model of all of them
    #: (:meth:`rpdhmm.hmm.LeftToRightHMM.leave_one_out`) and refines with
    #: ``loo_refine`` EM iterations on the others; "exact" refits every fold
    #: (for the state count from uniform segmentation). The fast folds keep
    #: the state layout of the model of all demonstrations, which flatters
    #: large state counts, so the state count is selected exactly by default.
    polish_loo: str = "fast"
    cv_loo: str = "exact"
    loo_refine: int = 0
    #: Charge log |O_R| nats per estimated reference (SPEC §4).
    description_length: bool = True
    #: Score references with the end-point model too (see :class:`_EndPoint`).
    end_point: bool = True
    #: Learn how the state durations follow the scene (the distance from the
    #: trajector's start to the reference: the whole duration and each
    #: state's share of it, :func:`_scene_timing`); a verb whose durations do
    #: not follow it keeps the training average. False (default): the
    #: training average whatever the scene, as in the paper (eq. 9). Off by
    #: default: on the external sets' leave-one-out it lowers D on both
    #: klTPGMM sets and changes no other row, but on the demonstrators, whose
    #: motions slow down about evenly with the distance, 5 of 170 models
    #: learned a timing (seeds 0-9, about the test's 5 % level), which raised
    #: D in 3 of them and lowered it in 2 (``python -m rpdhmm.experiments
    #: timing --seeds 10``): nothing to gain there, a little to lose.
    scene_timing: bool = False
    #: How much the end-point term weighs against the HMM log-likelihood:
    #: "state" (default), as much as the last state's share of the sequence
    #: does in the HMM, K T_l / N (T_l / N frames of K windows each, against
    #: the end's one position); or a number w > 0, w times one log-density
    #: (1.0: one frame's worth, the weight before "state").
    end_point_weight: float | str = "state"
    #: The HMM the learner fits and scores, and the frame transform it scores
    #: in (:class:`HmmBackend`); None: rpdhmm's own (:data:`RPDHMM_BACKEND`).
    backend: HmmBackend | None = None
    #: What a pose verb's orientation is learned relative to
    #: (docs/orientation.md): "frame" (the frame's axes), "start" (the turn
    #: since the trajector's start orientation, in the frame's axes) or "auto"
    #: (each type is searched both ways and keeps the more likely).
    orientation_relative_to: str = "auto"
    #: The fewest demonstrations a two-reference type (C5, C6) is searched with:
    #: with 2 or 3, a pair of objects can line up the demonstrations of a
    #: one-reference verb by chance, and the held-out test that guards against
    #: it (:func:`_choose`) has models of one or two demonstrations to go by.
    min_pair_demonstrations: int = 4
    #: The axes of the start frame, the per-state positions relative to the
    #: trajector's start that generation multiplies into every state
    #: (:func:`_start_frame`): "frame" (the verb's frame's axes), "camera" (the
    #: world's, a frame fixed to the camera) or "auto" (default: the one in
    #: which the states' Gaussians explain those relative positions better,
    #: ties to "frame"). A pose verb keeps "frame".
    start_frame_axes: str = "auto"

    def __post_init__(self) -> None:
        counts = tuple(self.state_counts)
        if not counts or any(
            isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1 for n in counts
        ):
            fail("LearnerConfig", "state_counts", "a non-empty list of integers >= 1",
                 repr(self.state_counts))
        object.__setattr__(self, "state_counts", tuple(int(n) for n in counts))
        bad = [t for t in self.types if t not in _ESTIMATES_REFERENCE]
        if bad or not self.types:
            fail("LearnerConfig", "types", f"a non-empty subset of {_TYPE_NAMES}",
                 repr(self.types))
        if self.covariance_type not in ("full", "diagonal"):
            fail("LearnerConfig", "covariance_type", "'full' or 'diagonal'",
                 repr(self.covariance_type))
        if not (self.covar_floor >= 0 and math.isfinite(self.covar_floor)):
            fail("LearnerConfig", "covar_floor", "a finite number >= 0", repr(self.covar_floor))
        k = self.cv_n_iter
        if k is not None and (isinstance(k, bool) or not isinstance(k, (int, np.integer))
                              or k < 1):
            fail("LearnerConfig", "cv_n_iter", "None or an integer >= 1", repr(self.cv_n_iter))
        for name in ("polish_loo", "cv_loo"):
            if getattr(self, name) not in ("fast", "exact"):
                fail("LearnerConfig", name, "'fast' or 'exact'", repr(getattr(self, name)))
        if (isinstance(self.loo_refine, bool) or not isinstance(self.loo_refine, (int, np.integer))
                or self.loo_refine < 0):
            fail("LearnerConfig", "loo_refine", "an integer >= 0", repr(self.loo_refine))
        if self.orientation_relative_to not in ("auto", *ORIENTATION_RELATIVE_TO):
            fail("LearnerConfig", "orientation_relative_to",
                 f"one of {['auto', *ORIENTATION_RELATIVE_TO]}",
                 repr(self.orientation_relative_to))
        k = self.min_pair_demonstrations
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 2:
            fail("LearnerConfig", "min_pair_demonstrations", "an integer >= 2", repr(k))
        if self.start_frame_axes not in ("auto", *START_FRAME_AXES):
            fail("LearnerConfig", "start_frame_axes", f"one of {['auto', *START_FRAME_AXES]}",
                 repr(self.start_frame_axes))
        if not isinstance(self.scene_timing, (bool, np.bool_)):
            fail("LearnerConfig", "scene_timing", "True or False", repr(self.scene_timing),
                 TypeError)
        w = self.end_point_weight
        if not ((isinstance(w, str) and w == "state")
                or (isinstance(w, (int, float, np.integer, np.floating))
                                 and not isinstance(w, bool) and math.isfinite(w) and w > 0)):
            fail("LearnerConfig", "end_point_weight", "'state' or a finite number > 0",
                 repr(w))
        as_windows(self.windows)
        if self.backend is not None and not isinstance(self.backend, HmmBackend):
            fail("LearnerConfig", "backend", "None or an rpdhmm.learner.HmmBackend",
                 type(self.backend).__name__, TypeError)


@dataclass
class TypeScore:
    """The outcome of the reference search for one frame type (Fig. 6)."""

    type: str
    #: Average log-likelihood per frame (raw), of an HMM with ``search_states``
    #: states fitted at ``references`` under the floor common to all types.
    loglik_per_frame: float
    #: The same after the description-length charge of the references.
    penalised_per_frame: float
    #: Chosen reference of every demonstration (object id, "x0" or "center";
    #: for C5 and C6 a pair of object ids, a tuple).
    references: list[Any]
    #: The simpler type this solution is equivalent to, or None.
    reduces_to: str | None = None
    #: Why the type could not be fitted, or None.
    error: str | None = None
    #: A pose verb's orientation coordinates at this solution ("frame" or
    #: "start", :attr:`LearnerConfig.orientation_relative_to`); None for a
    #: position verb.
    orientation_relative_to: str | None = None
    #: Log-likelihood per frame of every demonstration under the model of the
    #: others at these references (each re-picking its own, the end-point term
    #: included): how well the solution predicts a demonstration it has not
    #: seen. A type with more references than the best of fewer is chosen
    #: only where this is higher too (:func:`_choose`). -inf when not
    #: computed (one demonstration).
    held_out_per_frame: float = -math.inf


@dataclass
class VerbReport:
    """What the learner found for one verb."""

    verb: str
    n_demonstrations: int
    type_scores: dict[str, TypeScore]
    chosen_type: str
    references: list[str]
    demonstration_ids: list[str | None]
    #: state count -> mean held-out log-likelihood per frame.
    cv_scores: dict[int, float]
    n_states: int
    seconds: float = 0.0


# ----------------------------------------------------------------------------- job functions
# Top-level functions so that process pools and dask can ship them.


@dataclass
class _Prepared:
    """One demonstration reduced to what the kernels need."""

    id: str | None
    features: np.ndarray  # world features, F x K*m
    x0: np.ndarray
    center: np.ndarray
    names: list[str]  # candidate names: static objects..., "x0", "center"
    positions: np.ndarray  # C x m
    #: Squared deviations of the features from their mean over this
    #: demonstration, summed over its frames (K*m), and the same for its
    #: positions (m): the spreads the comparison floor is made of.
    feature_scatter: np.ndarray
    position_scatter: np.ndarray
    n_positions: int
    #: the orientations (T x 4) of a pose demonstration, else None, and the
    #: scatter (K*3) of their tangent features about their own Karcher mean
    orientation: np.ndarray | None = None
    orientation_scatter: np.ndarray | None = None
    #: the heading (C,) of every candidate whose scene gives an orientation
    #: (NaN for the others), or None when none does: C1 at such a candidate
    #: turns with the object (rpdhmm.frames.object_heading)
    headings: np.ndarray | None = None
    #: |O_R|, the reference candidates of eq. 7 (static objects, x0, center):
    #: each estimated reference is charged log |O_R| (SPEC §4, §11)
    n_candidates: int = 0
    #: True for the view a two-reference type (C5, C6) searches in: ``names`` are
    #: the unordered pairs of static objects (tuples) and ``positions`` their
    #: points (P, 2, m)
    pairs: bool = False

    @property
    def n_frames(self) -> int:
        return int(self.features.shape[0])


def _pair_view(p: _Prepared) -> _Prepared:
    """``p`` as a two-reference type sees it: every unordered pair of its
    static objects, in scene order, is a candidate (the C5 and C6 frames are the same
    for (a, b) and (b, a))."""
    n_static = len(p.names) - 2
    pairs = [(i, j) for i in range(n_static) for j in range(i + 1, n_static)]
    m = p.x0.shape[0]
    return replace(p, names=[(p.names[i], p.names[j]) for i, j in pairs],
                   positions=np.array([[p.positions[i], p.positions[j]] for i, j in pairs],
                                      dtype=float).reshape(len(pairs), 2, m),
                   headings=None, pairs=True)


def _views(kind: str, prepared: list[_Prepared]) -> list[_Prepared]:
    """The demonstrations as the type ``kind`` searches them (pairs for C5, C6)."""
    if FrameType(kind).reference_count == 2:
        return [_pair_view(p) for p in prepared]
    return prepared


def _prepare(demo: Demonstration, windows) -> _Prepared:
    cands = demo.reference_candidates()
    names = list(cands)
    positions = np.array([cands[n] for n in names], dtype=float)
    w = as_windows(windows)
    if demo.T < 2 * w.max_half_width + 1:
        fail("learn", "demonstrations",
             f"trajectories of at least {2 * w.max_half_width + 1} frames",
             f"{demo.T} frames in demonstration {demo.id!r}")
    feats = w.features(demo.trajectory)
    q = scatter = None
    if demo.orientation is not None:
        from .orientation import to_tangent

        q = np.array(demo.orientation, dtype=float)
        scatter = _scatter(w.features(to_tangent(q, _karcher(q))))
    return _Prepared(demo.id, feats, demo.x0.copy(), demo.center.copy(), names, positions,
                     _scatter(feats), _scatter(demo.trajectory), demo.T, q, scatter,
                     _candidate_headings(demo), len(names))


def _candidate_headings(demo: Demonstration) -> np.ndarray | None:
    """The heading of every reference candidate of ``demo`` (NaN where the
    scene gives no orientation), or None when it gives none at all."""
    orientations = demo.reference_orientations()
    if all(q is None for q in orientations.values()):
        return None
    from .frames import object_heading

    return np.array([math.nan if q is None else object_heading(q)
                     for q in orientations.values()])


def _heading_args(kind: str, p: _Prepared, index: int | None = None) -> dict[str, Any]:
    """``headings=`` of the frame functions for ``p``'s candidates (only the
    one at ``index`` when given): only C1 turns with an object's heading, and
    a demonstration whose scene gives no orientation passes none."""
    if kind != "C1" or p.headings is None:
        return {}
    return {"headings": p.headings if index is None else p.headings[[index]]}


def _scatter(x: np.ndarray) -> np.ndarray:
    return ((x - x.mean(axis=0)) ** 2).sum(axis=0)


@dataclass(frozen=True)
class _Tangent:
    """A pose verb's orientation coordinates: the tangent point μ and what the
    orientation is relative to ("frame" or "start")."""

    point: np.ndarray
    relative_to: str
    #: the tangent point of the orientations relative to the start, which the
    #: start frame of a verb learned relative to the frame holds (else None)
    start_point: np.ndarray | None = None


#: Orientations relative to a frame (:func:`_relative`), by what they are
#: made of: a verb's search asks for the same ones for every type, both
#: orientation coordinates, the state-count folds and the refit, and the
#: leave-one-out folds of one data set (run one after another in a process)
#: share most demonstrations and frames. The values are those computed
#: afresh, so nothing learned depends on what the cache holds.
class _Cache(dict):
    """A dict of values computed afresh from their keys, emptied before it
    would hold more than :data:`_CACHE_ENTRIES` entries or
    :data:`_CACHE_BYTES` bytes of keys and arrays (long demonstrations must
    not fill the memory; one fit's worth is all it needs to keep)."""

    def __init__(self) -> None:
        super().__init__()
        self.nbytes = 0

    def put(self, key: Any, value: Any) -> None:
        size = _nbytes(key) + _nbytes(value)
        if len(self) >= _CACHE_ENTRIES or self.nbytes + size > _CACHE_BYTES:
            self.clear()
            self.nbytes = 0
        self[key] = value
        self.nbytes += size


def _nbytes(x: Any) -> int:
    if isinstance(x, (tuple, list)):
        return sum(_nbytes(v) for v in x)
    if isinstance(x, np.ndarray):
        return int(x.nbytes)
    if isinstance(x, bytes):
        return len(x)
    return 64


_RELATIVE_CACHE = _Cache()
#: the rotation matrices of a demonstration's orientations (and of its first),
#: by the orientations' bytes
_MATRIX_CACHE = _Cache()
#: entries and bytes a cache holds at most before it is emptied
_CACHE_ENTRIES = 16384
_CACHE_BYTES = 256 * 2**20


#: Karcher means (:func:`_karcher`) by a digest of the orientations averaged.
_KARCHER_CACHE = _Cache()


def _karcher(q: np.ndarray) -> np.ndarray:
    """:func:`rpdhmm.orientation.karcher_mean` of the (N, 4) orientations
    ``q``, computed once for the same values (the same types, placements and
    folds average the same orientations again); a copy of the mean."""
    from .orientation import karcher_mean

    q = np.ascontiguousarray(q, dtype=np.float64)
    key = (q.shape, hashlib.blake2b(q.data, digest_size=20).digest())
    mu = _KARCHER_CACHE.get(key)
    if mu is None:
        mu = karcher_mean(q)
        _KARCHER_CACHE.put(key, mu)
    return mu.copy()


def _orientation_matrices(q_in: np.ndarray, key: bytes) -> tuple[np.ndarray, np.ndarray | None]:
    """``to_matrix`` of the orientations and of the first one, normalised as
    :func:`rpdhmm.frames.candidate_orientations` and
    :func:`rpdhmm.orientation.orientation_to_frame` normalise them."""
    hit = _MATRIX_CACHE.get(key)
    if hit is not None:
        return hit
    from .orientation import as_quaternions, to_matrix

    q = as_quaternions(q_in, "candidate_orientations", "orientation")
    Q = to_matrix(as_quaternions(q, "orientation_to_frame"))
    S = to_matrix(as_quaternions(q[0], "orientation_to_frame", "start")) if len(q) else None
    _MATRIX_CACHE.put(key, (Q, S))
    return Q, S


def _relative(kind: str, p: _Prepared, points: np.ndarray, tangent: _Tangent,
              turn: Mapping[str, Any] | None = None):
    """``p``'s orientations relative to the frames at ``points`` in the
    coordinates of ``tangent`` (``turn``: the candidates' headings,
    :func:`_heading_args`): :func:`rpdhmm.frames.candidate_orientations`'s
    list, the same values, each computed once (:data:`_RELATIVE_CACHE`;
    read-only arrays)."""
    from .frames import candidate_frames, candidate_orientations
    from .orientation import _frame_relative

    q_in = p.orientation
    start = tangent.relative_to == "start"
    frames = candidate_frames(kind, p.x0, points, p.center, **(turn or {}))
    if (q_in.ndim != 2 or q_in.shape[1] != 4 or not len(q_in)
            or (frames and frames[0].dim != 3)):
        # what the public function refuses, it refuses with its message
        return candidate_orientations(q_in, kind, p.x0, points, p.center,
                                      tangent.relative_to, **(turn or {}))[0]
    key = q_in.tobytes()
    out: list[np.ndarray | None] = []
    matrices = None
    for f in frames:
        if not f.valid:
            out.append(None)
            continue
        R = np.asarray(f.R, dtype=float)
        fkey = (key, R.tobytes(), start)
        rel = _RELATIVE_CACHE.get(fkey)
        if rel is None:
            if matrices is None:
                matrices = _orientation_matrices(q_in, key)
            Q, S = matrices
            rel = _frame_relative(Q, R, S if start else None)
            rel.flags.writeable = False
            _RELATIVE_CACHE.put(fkey, rel)
        out.append(rel)
    return out


def _candidate_points(kind: str, p: _Prepared) -> np.ndarray:
    """The reference points a type's frames stand at: every candidate (C1/C2),
    every pair (C5/C6, its view's (P, 2, m)), or the single one of C3/C4."""
    if not _ESTIMATES_REFERENCE[kind]:
        return (p.x0 if kind == "C3" else p.center)[None, :]
    return p.positions


def _candidate_features(kind: str, p: _Prepared, cfg: LearnerConfig, tangent: Any = None
                        ) -> tuple[list[np.ndarray], list[bool]]:
    """Intrinsic features of ``p`` in the frame of every candidate (C1/C2), or
    the single frame of C3/C4 (a list of one); a pose demonstration's with its
    orientation's tangent features about ``tangent`` beside them."""
    candidate_features, windows = _backend(cfg).candidate_features, cfg.windows
    points, turn = _candidate_points(kind, p), _heading_args(kind, p)
    cf = candidate_features(p.features, kind, p.x0, points, p.center, windows, **turn)
    feats = list(cf.features)
    if p.orientation is not None:
        from .frames import orientation_features, pose_features

        rel = _relative(kind, p, points, tangent, turn)
        feats = [pose_features(f, orientation_features(r, tangent.point, windows), windows)
                 if ok else np.zeros((len(f), 2 * f.shape[1]))
                 for f, r, ok in zip(feats, rel, cf.valid)]
    return feats, [bool(v) for v in cf.valid]


def _tangent_point(kind: str, prepared: Sequence[_Prepared], refs: Sequence[str] | None = None,
                   relative_to: str | None = "frame") -> _Tangent | None:
    """A pose verb's orientation coordinates for ``kind``: the tangent point is
    the Karcher mean of the orientations relative to the frames at ``refs``
    (one per demonstration), or, with ``refs`` None, in every valid candidate
    frame of every demonstration; relative to the frame alone or to the frame
    and the start (``relative_to``). None for a position verb."""

    if prepared[0].orientation is None:
        return None
    how = _Tangent(np.array([1.0, 0.0, 0.0, 0.0]), relative_to or "frame")
    rel = []
    for l, p in enumerate(prepared):
        points, turn = _candidate_points(kind, p), _heading_args(kind, p)
        if refs is not None and _ESTIMATES_REFERENCE[kind]:
            c = p.names.index(refs[l])
            points, turn = points[[c]], _heading_args(kind, p, c)
        rel.extend(q for q in _relative(kind, p, points, how, turn) if q is not None)
    if not rel:
        raise ValueError("a demonstration has no valid frame of this type")
    return _Tangent(_karcher(np.concatenate(rel)), how.relative_to)


def _fixed_reference_name(kind: str) -> str:
    return FrameType(kind).fixed_reference  # type: ignore[return-value]


@dataclass
class _EndPoint:
    """A Gaussian of the last position of the training sequences.

    The HMM spreads a trajectory's end over its last state, whose covariance
    also holds the motion within that state; how consistently demonstrations
    end relative to the reference is sharper in the last frame alone. With
    ``end_point`` the learner picks references by the HMM log-likelihood
    plus this density of the last position (a product of the two models);
    the scores it reports and compares types by stay the HMM's.
    """

    m: int
    mean: np.ndarray
    inv: np.ndarray
    log_norm: float

    @classmethod
    def fit(cls, sequences: Sequence[np.ndarray], m: int, floor: float) -> _EndPoint:
        ends = np.array([x[-1, :m] for x in sequences])
        mean = ends.mean(axis=0)
        cov = (ends - mean).T @ (ends - mean) / len(ends)
        # Floor relative to the positions' spread over all frames (as the HMM's).
        spread = np.concatenate([x[:, :m] for x in sequences]).var(axis=0)
        cov = cov + np.diag(np.maximum(floor, 1e-6) * np.maximum(spread, 1e-12))
        _, logdet = np.linalg.slogdet(cov)
        return cls(m, mean, np.linalg.inv(cov), -0.5 * (m * math.log(2 * math.pi) + logdet))

    @classmethod
    def fit_folds(cls, sequences: Sequence[np.ndarray], m: int, floor: float
                  ) -> list[_EndPoint]:
        """:meth:`fit` on every L - 1 of ``sequences`` (fold l leaves out
        sequence l), in time linear in the frames: the positions' spread of a
        fold comes from the sums over all sequences less sequence l's (about
        the mean of all, so nothing cancels), not from concatenating the
        others again (quadratic in L). Equal to :meth:`fit` on each fold up
        to rounding."""
        pos = [x[:, :m] for x in sequences]
        centre = np.concatenate(pos).mean(axis=0)
        n = np.array([len(p) for p in pos], dtype=float)
        s = np.array([(p - centre).sum(axis=0) for p in pos])
        q = np.array([((p - centre) ** 2).sum(axis=0) for p in pos])
        N, S, Q = n.sum(), s.sum(axis=0), q.sum(axis=0)
        ends = np.array([x[-1, :m] for x in sequences])
        out = []
        for l in range(len(sequences)):
            keep = np.arange(len(sequences)) != l
            e = ends[keep]
            mean = e.mean(axis=0)
            cov = (e - mean).T @ (e - mean) / len(e)
            k = N - n[l]
            mu = (S - s[l]) / k
            spread = np.maximum((Q - q[l]) / k - mu * mu, 0.0)
            cov = cov + np.diag(np.maximum(floor, 1e-6) * np.maximum(spread, 1e-12))
            _, logdet = np.linalg.slogdet(cov)
            out.append(cls(m, mean, np.linalg.inv(cov),
                           -0.5 * (m * math.log(2 * math.pi) + logdet)))
        return out

    def log_density(self, x: np.ndarray) -> float:
        d = x[-1, : self.m] - self.mean
        return float(self.log_norm - 0.5 * d @ self.inv @ d)


def _with_end(model, sequences: Sequence[np.ndarray], cfg: LearnerConfig):
    if cfg.end_point:
        m = sequences[0].shape[1] // len(cfg.windows)
        model.end_point_ = _EndPoint.fit(sequences, m, cfg.covar_floor)
    return model


def _end_term(model, x: np.ndarray, cfg: LearnerConfig) -> float:
    """The end-point term of sequence ``x`` (T_l frames) under ``model``,
    weighted by ``cfg.end_point_weight``."""
    end = getattr(model, "end_point_", None)
    if end is None:
        return 0.0
    w = cfg.end_point_weight
    if w == "state":
        w = len(cfg.windows) * len(x) / model.means_.shape[0]
    return float(w) * end.log_density(x)


def _end_terms(model, xs: Sequence[np.ndarray], cfg: LearnerConfig) -> np.ndarray:
    """``[_end_term(model, x, cfg) for x in xs]`` as an array (the same
    values, without a call per sequence)."""
    end = getattr(model, "end_point_", None)
    if end is None or type(end) is not _EndPoint:
        return np.array([_end_term(model, x, cfg) for x in xs])
    w, m, mean, inv, log_norm = cfg.end_point_weight, end.m, end.mean, end.inv, end.log_norm
    if w == "state":
        K, N = len(cfg.windows), model.means_.shape[0]
        out = []
        for x in xs:
            d = x[-1, :m] - mean
            out.append(float(K * len(x) / N) * float(log_norm - 0.5 * d @ inv @ d))
        return np.array(out)
    w = float(w)
    out = []
    for x in xs:
        d = x[-1, :m] - mean
        out.append(w * float(log_norm - 0.5 * d @ inv @ d))
    return np.array(out)


def _hmm_fit(sequences: Sequence[np.ndarray], n_states: int, cfg: LearnerConfig,
             init: Any = None, search: bool = False, durations: bool | None = None,
             n_iter: int | None = None):
    """EM on ``sequences``: from uniform segmentation, or from ``init`` (a
    fitted model of nearly the same data: the search's warm starts). Search
    fits use the looser settings and skip the durations unless asked. The
    default :attr:`HmmBackend.fit`."""
    from .hmm import LeftToRightHMM

    model = LeftToRightHMM(
        n_states, "full" if cfg.covariance_type == "full" else "diag",
        allow_skip=cfg.allow_skip,
        n_iter=n_iter if n_iter is not None else cfg.search_n_iter if search else cfg.n_iter,
        tol=cfg.search_tol if search else cfg.tol, covar_floor=cfg.covar_floor, n_threads=1,
    )
    model.fit(np.concatenate(sequences), [len(x) for x in sequences], init=init,
              durations=not search if durations is None else durations)
    return model


def _fit(sequences: Sequence[np.ndarray], n_states: int, cfg: LearnerConfig, **kwargs: Any):
    """The backend's fit with the end-point model the reference scores add
    (made once per :func:`shared_fits` block)."""
    shared = getattr(_shared, "fits", None)
    key = None if shared is None else _fit_key(sequences, n_states, cfg, kwargs)
    if key is not None and key in shared:
        return _copy_fit(shared[key])
    model = _with_end(_backend(cfg).fit(sequences, n_states, cfg, **kwargs), sequences, cfg)
    if key is not None:
        shared[key] = _copy_fit(model)
    return model


#: attribute values a copy of a model may share with the original (immutable)
_IMMUTABLE = (bool, int, float, str, type(None), np.bool_, np.integer, np.floating)


def _copy_fit(model):
    """``copy.deepcopy(model)``; for the learner's own models (a LeftToRightHMM
    holding arrays, its EM result and end point) made attribute by attribute,
    which gives the same copy in a fraction of the time."""
    from .hmm import EMResult, LeftToRightHMM

    if type(model) is not LeftToRightHMM:
        return copy.deepcopy(model)

    def array(a):
        if type(a) is not np.ndarray or a.dtype.hasobject:
            raise TypeError
        return a.copy(order="K")

    state = {}
    try:
        for k, v in model.__dict__.items():
            if type(v) in _IMMUTABLE:
                state[k] = v
            elif type(v) is np.ndarray:
                state[k] = array(v)
            elif type(v) is EMResult and type(v.n_iter) in _IMMUTABLE \
                    and type(v.converged) in _IMMUTABLE \
                    and type(v.log_space_esteps) in _IMMUTABLE:
                state[k] = EMResult(array(v.log_likelihoods), v.n_iter, v.converged,
                                    v.log_space_esteps)
            elif type(v) is _EndPoint and type(v.m) in _IMMUTABLE \
                    and type(v.log_norm) in _IMMUTABLE:
                state[k] = _EndPoint(v.m, array(v.mean), array(v.inv), v.log_norm)
            else:
                raise TypeError
    except TypeError:
        return copy.deepcopy(model)
    out = object.__new__(LeftToRightHMM)
    out.__dict__.update(state)
    return out


#: The fits of this thread's :func:`shared_fits` block (``fits``: key -> model).
_shared = threading.local()


@contextlib.contextmanager
def shared_fits() -> Iterator[None]:
    """Within the block, a fit (EM, step 1-4) that the block has made before,
    from the same sequences, state count, configuration and start, is not
    made again: a copy of that model is used. EM is deterministic, so
    nothing learned changes. For a caller that learns related data in turn in
    one thread (``executor="serial"``): the same demonstrations in scenes
    that differ only in their distractors repeat most fits. Blocks nest (the
    outermost one holds the fits); the fits are dropped at its end."""
    outer = getattr(_shared, "fits", None)
    _shared.fits = {} if outer is None else outer
    try:
        yield
    finally:
        _shared.fits = outer


def _fit_key(sequences: Sequence[np.ndarray], n_states: int, cfg: LearnerConfig,
             kwargs: Mapping[str, Any]) -> Any:
    """What a fit is made from, or None when it cannot be told (a start that
    is not a fitted HMM, a configuration that does not hash)."""
    init = kwargs.get("init")
    arrays = list(sequences)
    if init is not None:
        arrays += [getattr(init, a, None) for a in ("means_", "covars_", "transmat_")]
        if any(a is None for a in arrays):
            return None
    try:
        hash(cfg)
    except TypeError:
        return None
    digest = hashlib.blake2b(digest_size=20)
    for a in arrays:
        a = np.ascontiguousarray(a)
        digest.update(f"{a.dtype.str}{a.shape}".encode())
        digest.update(a.data)
    rest = tuple(sorted((k, v) for k, v in kwargs.items() if k != "init"))
    return digest.digest(), len(sequences), init is None, n_states, rest, cfg


#: The kernels' parameters of the learner's fitted models (:func:`_hmm_scores`),
#: with the arrays and settings they were made from.
_KERNEL_PARAMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _hmm_scores(model, sequences: Sequence[np.ndarray]) -> np.ndarray:
    """``model.score_sequences`` of the sequences. For a model of the
    learner's own (a LeftToRightHMM on one thread) the kernel is called
    directly, on the sequences as they are (not concatenated: long
    demonstrations in many candidate frames would make a copy of hundreds of
    megabytes per call), with the model's parameters converted once: the
    learner's sequences need none of the public method's checks, and it
    scores every model many times."""
    from .hmm import LeftToRightHMM

    lengths = [len(x) for x in sequences]
    if type(model) is not LeftToRightHMM or model.n_threads != 1 \
            or type(model.n_threads) is not int \
            or not all(type(x) is np.ndarray and x.dtype == np.float64 for x in sequences):
        return model.score_sequences(np.concatenate(sequences), lengths)
    from . import _core
    from .hmm import _params

    arrays = (model.means_, model.covars_, model.transmat_)
    settings = (model.covariance_type, model.allow_skip, model.end_in_last_state,
                model.n_states)
    hit = _KERNEL_PARAMS.get(model)
    # the same arrays with the same values (an array edited in place is new)
    if hit is None or hit[1] != settings or any(
            a is not b or not np.array_equal(c, b) for a, b, c in zip(hit[0], arrays, hit[4])):
        if not isinstance(model.covariance_type, str) or model.covariance_type not in \
                ("full", "diag") or any(x.ndim != 2 or x.shape[1] != model.means_.shape[1]
                                        for x in sequences):
            return model.score_sequences(np.concatenate(sequences), lengths)
        model._settings("LeftToRightHMM.score_sequences")
        hit = (arrays, settings, _params(*arrays, model.covariance_type,
                                         bool(model.allow_skip),
                                         bool(model.end_in_last_state)),
               model._min_length(), tuple(np.array(a, copy=True) for a in arrays))
        _KERNEL_PARAMS[model] = hit
    if min(lengths) < hit[3]:  # refused as the public method refuses it
        return model.score_sequences(np.concatenate(sequences), lengths)
    return _core.hmm_log_likelihoods_of(hit[2], sequences, 1, _core.ForwardAlgorithm.scaled)


def _loo_models(model, sequences: Sequence[np.ndarray], cfg: LearnerConfig) -> list:
    """The fast leave-one-out models of ``sequences`` from ``model`` (fitted on all)."""
    folds = model.leave_one_out(np.concatenate(sequences), [len(x) for x in sequences],
                                n_iter=cfg.loo_refine, tol=cfg.search_tol)
    if cfg.end_point:
        m = sequences[0].shape[1] // len(cfg.windows)
        for f, end in zip(folds, _EndPoint.fit_folds(sequences, m, cfg.covar_floor)):
            f.end_point_ = end
    return folds


def _comparison_floor(prepared: Sequence[_Prepared], cfg: LearnerConfig,
                      x0_share: float) -> np.ndarray:
    """The covariance floor under which every frame type is scored (step 2):
    per feature, the variance a state covariance may not go below.

    It is ``covar_floor`` times each feature block's spread within the
    demonstrations (the squared deviation from each demonstration's own mean,
    pooled over the demonstrations and averaged over the m axes). A rigid
    transform of a demonstration, which is what every frame is, leaves that
    spread unchanged, so the floor is the same for every type and reference:
    their models are constrained alike and their likelihoods stay comparable.
    (The fitting floor of :mod:`rpdhmm.hmm` is relative to each feature's
    variance *in the frame*; once demonstrations are consistent enough for
    it to bind, as noise-free ones are, a frame would win by where it puts
    its floor: rotated axes or a smaller spread give a smaller one.)

    A frame whose origin is the trajectory's own first sample x(0) (C3, and
    C1 at x(0)) measures every position against a sample of the same
    trajectory: block k of such a feature holds ``c_k x(0)`` (``c_k`` the sum
    of window k), so it also gets ``c_k²`` times the floor of one position.
    ``x0_share`` is the fraction of demonstrations whose origin is x(0). With
    noise this needs no floor: the first sample's noise is in every position
    of such a frame, which is what sets C3 apart from a landmark at a fixed
    offset from the start; noise-free demonstrations leave only the floor to
    say it.
    """
    K, m = len(cfg.windows), int(prepared[0].x0.shape[0])
    frames = sum(p.n_frames for p in prepared)
    spread = (sum(p.feature_scatter for p in prepared) / frames).reshape(K, m).mean(axis=1)
    position = float(np.mean(sum(p.position_scatter for p in prepared)
                             / sum(p.n_positions for p in prepared)))
    if spread.max() <= 0.0:
        raise ValueError("every demonstration stands still (no feature varies)")
    spread = np.maximum(spread, 1e-10 * spread.max())
    sums = np.array([float(np.sum(w)) for w in as_windows(cfg.windows).windows])
    floor = cfg.covar_floor * (spread + x0_share * sums**2 * position)
    if prepared[0].orientation_scatter is None:
        return np.repeat(floor, m)
    # A pose verb: the orientation's tangent features get the same rule in
    # their own unit (radians), from the world's spread, which the rotation of
    # a frame leaves unchanged up to the curvature of the tangent space; the
    # trajectory's first sample is no origin of theirs.
    turn = (sum(p.orientation_scatter for p in prepared) / frames).reshape(K, 3).mean(axis=1)
    turn = cfg.covar_floor * np.maximum(turn, 1e-10 * max(turn.max(), 1e-12))
    return np.concatenate([np.repeat(floor, m).reshape(K, m), np.repeat(turn, 3).reshape(K, 3)],
                          axis=1).ravel()


def _comparison_fit(sequences: Sequence[np.ndarray], n_states: int, cfg: LearnerConfig,
                    floor: np.ndarray, init: Any = None):
    """EM on ``sequences`` as the final fit (``n_iter``, ``tol``), with ``floor``
    (:func:`_comparison_floor`) applied after every M-step instead of the HMM's
    relative floor; from uniform segmentation or from ``init``."""
    from . import _core
    from .hmm import _COVARIANCE_ENUM, LeftToRightHMM, _params

    if cfg.covar_floor == 0:
        return _hmm_fit(sequences, n_states, cfg, init=init, durations=False)
    ctype = "full" if cfg.covariance_type == "full" else "diag"
    X = np.ascontiguousarray(np.concatenate(sequences))
    lengths = np.array([len(x) for x in sequences], dtype=np.int64)
    if init is None:
        params = _core.hmm_uniform_segmentation(X, lengths, n_states, _COVARIANCE_ENUM[ctype],
                                                cfg.allow_skip, True, _PD_GUARD)
    else:
        params = _params(init.means_, init.covars_, init.transmat_, ctype, cfg.allow_skip, True)
    params = _core.hmm_apply_covariance_floor(params, floor, 1.0)
    # One M-step at a time, the comparison floor after each. Each call scores
    # only its input (log_likelihoods[0]): the forward pass that would score
    # the unfloored M-step result is skipped (final_estep=False).
    one_step = _core.EmOptions(n_iter=1, tol=-math.inf, covar_floor=_PD_GUARD, n_threads=1,
                               final_estep=False)
    previous = -math.inf
    for _ in range(cfg.n_iter):
        out = _core.hmm_fit_em(params, X, lengths, one_step)
        current = float(out.log_likelihoods[0])  # of params
        if current - previous < cfg.tol * len(X):
            break
        previous = current
        params = _core.hmm_apply_covariance_floor(out.params, floor, 1.0)
    model = LeftToRightHMM(n_states, ctype, allow_skip=cfg.allow_skip, n_iter=cfg.n_iter,
                           tol=cfg.tol, covar_floor=cfg.covar_floor, n_threads=1)
    model._set_arrays(params)
    return model


#: Relative floor of the M-steps of :func:`_comparison_fit` before its own
#: floor is applied: it only keeps the covariances positive definite.
_PD_GUARD = 1e-12


def _frames_candidate_features(*args: Any, **kwargs: Any):
    """:func:`rpdhmm.frames.candidate_features` (imported when first used)."""
    from .frames import candidate_features

    return candidate_features(*args, **kwargs)


@dataclass(frozen=True)
class HmmBackend:
    """The HMM the learner fits and scores, and the frame transform it scores
    in: the seam for another HMM implementation (``LearnerConfig.backend``).

    Every decision of the learner (references, type, state count) stays its
    own; a backend only answers these calls, with the contracts of rpdhmm's
    defaults (:data:`RPDHMM_BACKEND`):

    ``fit(sequences, n_states, cfg, init=None, search=False, durations=None, n_iter=None)``
        EM on a list of (T_l, D) feature sequences with ``cfg``'s settings
        (the search's looser ones with ``search``), from uniform segmentation
        or from ``init``, a model this backend fitted. The model needs
        ``score_sequences(X, lengths)``, ``predict_proba(X, lengths)`` (for
        the start frame of a verb that has one) and, for
        ``polish_loo``/``cv_loo="fast"``, ``leave_one_out``; the verb's
        :class:`~rpdhmm.model.VerbModel` holds the model of the final fit.
    ``comparison_fit(sequences, n_states, cfg, floor, init=None)``
        The fit that scores a type, with the per-feature variance ``floor``.
    ``scores(model, sequences)``
        The (L,) log-likelihoods of the sequences.
    ``candidate_features(features, type, x_first, candidates, center, windows)``
        As :func:`rpdhmm.frames.candidate_features`; with ``headings=`` too
        for C1 in a scene that gives object orientations (only then), and
        (C, 2, m) pairs for C5 and C6.

    A type with two references is only chosen where it predicts held-out
    demonstrations best (:func:`_choose`), which needs the model's
    ``leave_one_out``: with a backend whose models have none, C5 and C6 are
    never chosen (leave them out of ``LearnerConfig.types``).
    """

    fit: Any = _hmm_fit
    comparison_fit: Any = _comparison_fit
    scores: Any = _hmm_scores
    candidate_features: Any = _frames_candidate_features


#: The learner's own backend: rpdhmm's LeftToRightHMM and frames.
RPDHMM_BACKEND = HmmBackend()


def _backend(cfg: LearnerConfig) -> HmmBackend:
    return RPDHMM_BACKEND if cfg.backend is None else cfg.backend


def _min_frames(n_states: int, cfg: LearnerConfig) -> int:
    """Shortest sequence an N-state left-to-right model can end in state N on."""
    return n_states if not cfg.allow_skip else 1 + n_states // 2


def max_states(n_frames: int, allow_skip: bool = False) -> int:
    """The most states a left-to-right HMM can have and still end in its last
    state on a sequence of ``n_frames`` feature frames: every state takes at
    least one frame (``n_frames``), or, when one state may be skipped, at least
    every other state does (``2 n_frames - 1``). A trajectory of T frames has
    T - 2 feature frames with the standard delta windows."""
    n = int(n_frames)
    return max(0, n if not allow_skip else 2 * n - 1)


def _state_plan(verb: str, prepared: Sequence[_Prepared], cfg: LearnerConfig
                ) -> tuple[int, list[int]]:
    """For one verb: the state count of the reference search and the
    candidate counts that its shortest demonstration allows. Counts that do
    not fit are left out with a :class:`LearningWarning`; none fitting is
    refused (a ValueError naming the counts asked for)."""
    shortest = min(prepared, key=lambda p: p.n_frames)
    frames = shortest.n_frames
    limit = max_states(frames, cfg.allow_skip)
    edge = 2 * as_windows(cfg.windows).max_half_width
    why = (f"its shortest demonstration, {shortest.id!r}, has {frames + edge} frames, "
           f"{frames} feature frames after the delta windows, and a left-to-right model "
           f"spends at least one feature frame in {'every other' if cfg.allow_skip else 'each'} "
           "state")
    usable = [n for n in cfg.state_counts if n <= limit]
    if not usable:
        fail("learn", "config.state_counts",
             f"at most {limit} states for verb {verb!r} ({why})",
             ", ".join(map(str, cfg.state_counts)))
    notes = []
    search = cfg.search_states
    if search > limit:
        search = limit
        notes.append(f"the reference search uses {limit} states instead of "
                     f"{cfg.search_states}")
    left_out = [n for n in cfg.state_counts if n > limit]
    if left_out:
        notes.append(f"state count{'s' if len(left_out) > 1 else ''} "
                     f"{', '.join(map(str, left_out))} not tried")
    if notes:
        warnings.warn(f"rpdhmm.learn: verb {verb!r}: {'; '.join(notes)}: at most {limit} "
                      f"states fit ({why})", LearningWarning, stacklevel=4)
    return search, usable


def _starts(prepared: Sequence[_Prepared]) -> list[list[int]]:
    """Deterministic starting references for C1/C2/C5/C6 (indices into each
    demonstration's candidates, for C5/C6 the pairs at their midpoints), one list
    per rule: the static object nearest
    the end point; nearest the path; nearest the start; the one the trajector
    approaches most (start distance minus end distance); the one it leaves most."""
    rules = 5
    picks: list[list[int]] = [[] for _ in range(rules)]
    for p in prepared:
        n_static = len(p.names) if p.pairs else len(p.names) - 2
        if n_static == 0:  # no objects: x0 then centre are the only candidates
            for lst in picks:
                lst.append(len(p.names) - 1)
            continue
        m = p.x0.shape[0]
        path = p.features[:, :m]
        # a pair of references is where its frame stands: their midpoint
        objs = p.positions.mean(axis=1) if p.pairs else p.positions[:n_static]
        d_end = np.linalg.norm(objs - path[-1], axis=1)
        d_path = np.min(np.linalg.norm(objs[:, None, :] - path[None, :, :], axis=2), axis=1)
        d_start = np.linalg.norm(objs - p.x0, axis=1)
        for lst, key in zip(picks, (d_end, d_path, d_start, d_end - d_start, d_start - d_end)):
            lst.append(int(np.argmin(key)))
    unique: list[list[int]] = []
    for s in picks:
        if s not in unique:
            unique.append(s)
    return unique


def _search_type(kind: str, prepared: list[_Prepared], cfg: LearnerConfig,
                 relative_to: str | None = None) -> TypeScore:
    """Step 1 for one type: the best references and their likelihood (a pose
    verb's orientation relative to ``relative_to``, "frame" or "start")."""
    n_frames = sum(p.n_frames for p in prepared)
    try:
        if prepared[0].pairs and len(prepared) < cfg.min_pair_demonstrations:
            raise ValueError(f"{len(prepared)} demonstrations: a pair of references needs at "
                             f"least {cfg.min_pair_demonstrations} "
                             "(LearnerConfig.min_pair_demonstrations)")
        few = [p.id for p in prepared if p.pairs and not p.names]
        if few:
            raise ValueError(f"demonstration {few[0]!r} has fewer than two static objects: "
                             "no pair of references")
        tangent = _tangent_point(kind, prepared, relative_to=relative_to)
        cand = [_candidate_features(kind, p, cfg, tangent) for p in prepared]
        if not _ESTIMATES_REFERENCE[kind]:
            seqs = [c[0][0] for c in cand]
            if not all(c[1][0] for c in cand):
                raise ValueError("a demonstration has no valid frame of this type")
            floor = _comparison_floor(prepared, cfg, 1.0 if kind == "C3" else 0.0)
            params = _backend(cfg).comparison_fit(seqs, cfg.search_states, cfg, floor)
            total = float(np.sum(_backend(cfg).scores(params, seqs)))
            refs = [_fixed_reference_name(kind)] * len(prepared)
            per = total / n_frames
            return TypeScore(kind, per, per, refs, orientation_relative_to=relative_to,
                             held_out_per_frame=_held_out_total(params, cand, cfg) / n_frames)
        ascended: list[tuple[float, list[int], Any]] = []
        # References an earlier ascent has fitted a model at: an ascent that
        # reaches one of them would retrace that ascent, so it stops there.
        visited: set[tuple[int, ...]] = set()
        for start in _starts(prepared):
            r = [s if cand[l][1][s] else _first_valid(cand[l][1]) for l, s in enumerate(start)]
            params, total = None, -math.inf
            seen_before = False
            path: list[tuple[int, ...]] = []
            for _ in range(cfg.max_ascent):
                if tuple(r) in visited:
                    seen_before = True
                    break
                path.append(tuple(r))
                params = _fit(_at(cand, r), cfg.search_states, cfg, init=params, search=True)
                new_r, total = _repick(params, cand, cfg)
                if new_r == r:
                    break
                r = new_r
            visited.update(path)
            if not seen_before and all(r != a for _, a, _ in ascended):
                ascended.append((total, r, params))
        # Polish the most likely ascents only; the rest rarely win.
        ascended.sort(key=lambda a: -a[0])
        best: tuple[float, list[int], Any] | None = None
        polished: list[list[int]] = []
        for _, r0, model0 in ascended[: cfg.polish_starts]:
            r, model_r = _polish(r0, cand, cfg, model0)
            if r in polished:
                continue
            polished.append(r)
            # The strict fit that scores the type (Fig. 6), under the floor
            # common to all types, continues from the polish's model at these
            # references when there is one.
            share = sum(prepared[l].names[c] == X0 for l, c in enumerate(r)) / len(r)
            params = _backend(cfg).comparison_fit(_at(cand, r), cfg.search_states, cfg,
                                     _comparison_floor(prepared, cfg, share), init=model_r)
            total = float(np.sum(_backend(cfg).scores(params, _at(cand, r))))
            if best is None or total > best[0]:
                best = (total, r, params)
        assert best is not None
        total, r, params = best
        refs = [prepared[l].names[r[l]] for l in range(len(prepared))]
        charge = FrameType(kind).reference_count
        penalty = (sum(charge * math.log(p.n_candidates) for p in prepared)
                   if cfg.description_length else 0.0)
        score = TypeScore(kind, total / n_frames, (total - penalty) / n_frames, refs,
                          orientation_relative_to=relative_to,
                          held_out_per_frame=_held_out_total(params, cand, cfg, r) / n_frames)
        if all(x == X0 for x in refs):
            score.reduces_to = "C3"
        elif all(x == CENTER for x in refs):
            score.reduces_to = "C4"
        return score
    except ValueError as err:
        return TypeScore(kind, -math.inf, -math.inf, [], error=str(err),
                         orientation_relative_to=relative_to)


def _held_out_total(params, cand, cfg: LearnerConfig, r: Sequence[int] | None = None
                    ) -> float:
    """Σ_l of demonstration l's best score (log-likelihood and end-point term)
    over its candidates under the fast leave-one-out model of the others at
    ``r`` (:func:`_loo_models`; the single candidate of C3/C4 with ``r``
    None): :attr:`TypeScore.held_out_per_frame` times the frames. -inf for
    one demonstration, or for a backend's model without leave-one-out."""
    L = len(cand)
    if L < 2 or not hasattr(params, "leave_one_out"):
        return -math.inf
    r = [0] * L if r is None else r
    folds = _loo_models(params, _at(cand, r), cfg)
    return float(sum(_repick(folds[l], [cand[l]], cfg)[1] for l in range(L)))


def _at(cand, r: Sequence[int]) -> list[np.ndarray]:
    """Each demonstration's intrinsic features at its chosen candidate."""
    return [cand[l][0][r[l]] for l in range(len(cand))]


def _polish(r: list[int], cand, cfg: LearnerConfig, model: Any = None
            ) -> tuple[list[int], Any]:
    """Leave-one-out re-picking: each demonstration's reference is re-chosen
    under a model fitted on the *other* demonstrations, until none changes.

    Plain coordinate ascent can settle with a wrong reference that the model,
    fitted with it, explains well enough; a model that has not seen the
    demonstration cannot be bent toward its wrong reference. The fits start
    from ``model`` (fitted on all demonstrations, when given), which EM then
    moves away from the left-out one. Returns the references and, with
    ``polish_loo="fast"``, the model of all demonstrations fitted at them
    (else None).
    """
    L = len(cand)
    if L < 2:
        return r, None
    r = list(r)
    if cfg.polish_loo == "fast":
        for _ in range(cfg.max_ascent):
            model = _fit(_at(cand, r), cfg.search_states, cfg, init=model, search=True)
            folds = _loo_models(model, _at(cand, r), cfg)
            new = [_repick(folds[l], [cand[l]], cfg)[0][0] for l in range(L)]
            if new == r:
                return r, model
            r = new
        return r, None
    for _ in range(cfg.max_ascent):
        changed = False
        for l in range(L):
            others = [cand[j][0][r[j]] for j in range(L) if j != l]
            params = _fit(others, cfg.search_states, cfg, init=model, search=True)
            new, _ = _repick(params, [cand[l]], cfg)
            if new[0] != r[l]:
                r[l] = new[0]
                changed = True
        if not changed:
            break
    return r, None


def _first_valid(valid: Sequence[bool]) -> int:
    for i, v in enumerate(valid):
        if v:
            return i
    raise ValueError("a demonstration has no valid reference candidate")


def _repick(params, cand, cfg: LearnerConfig) -> tuple[list[int], float]:
    """Every demonstration's best candidate under ``params`` and the total."""
    flat, owner = [], []
    for l, (feats, valid) in enumerate(cand):
        for c, (f, ok) in enumerate(zip(feats, valid)):
            if ok:
                flat.append(f)
                owner.append((l, c))
    scores = _backend(cfg).scores(params, flat) + _end_terms(params, flat, cfg)
    best = [(-math.inf, -1)] * len(cand)
    for (l, c), s in zip(owner, scores):
        if s > best[l][0]:
            best[l] = (float(s), c)
    return [c for _, c in best], float(sum(s for s, _ in best))


@dataclass
class _HeldOut:
    """A demonstration as the state-count folds score it: its intrinsic
    features in every valid candidate frame and those candidates' names."""

    features: list[np.ndarray]
    names: list[str]
    n_frames: int


def _held_out(kind: str, p: _Prepared, cfg: LearnerConfig, tangent: Any = None) -> _HeldOut:
    feats, valid = _candidate_features(kind, p, cfg, tangent)
    keep = [c for c, ok in enumerate(valid) if ok]
    names = [p.names[c] if _ESTIMATES_REFERENCE[kind] else _fixed_reference_name(kind)
             for c in keep]
    return _HeldOut([feats[c] for c in keep], names, p.n_frames)


def _held_out_score(h: _HeldOut, params, cfg: LearnerConfig) -> tuple[float, int, str]:
    """The held-out demonstration's log-likelihood at its best reference, its
    frames, and that reference."""
    scores = _backend(cfg).scores(params, h.features)
    best = int(np.argmax(scores + _end_terms(params, h.features, cfg)))
    return float(scores[best]), h.n_frames, h.names[best]


def _fold_score(train: list[np.ndarray], held: _HeldOut, held_out: int, n_states: int,
                cfg: LearnerConfig) -> tuple[float, int, str]:
    """Step 3, one fold: a model of every demonstration but ``held_out`` (the
    sequences ``train`` at their chosen references), from uniform
    segmentation, scored on the held-out one (:func:`_held_out_score`)."""
    params = _fit([x for l, x in enumerate(train) if l != held_out], n_states, cfg,
                      search=True, n_iter=cfg.cv_n_iter)
    return _held_out_score(held, params, cfg)


def _fold_scores_fast(train: list[np.ndarray], held: list[_HeldOut], n_states: int,
                      cfg: LearnerConfig) -> list[tuple[float, int, str]]:
    """Step 3 for one state count, every fold at once (``cv_loo="fast"``): a model
    of all demonstrations from uniform segmentation, its leave-one-out models,
    and each held-out demonstration scored as in :func:`_fold_score`."""
    folds = _loo_models(_fit(train, n_states, cfg, search=True), train, cfg)
    return [_held_out_score(h, folds[l], cfg) for l, h in enumerate(held)]


def _sequence_at(kind: str, p: _Prepared, ref: str, cfg: LearnerConfig,
                 tangent: Any = None) -> np.ndarray:
    c = p.names.index(ref)
    point, turn = p.positions[c], _heading_args(kind, p, c)
    cf = _backend(cfg).candidate_features(p.features, kind, p.x0, point[None, :], p.center,
                                          cfg.windows, **turn)
    if not cf.valid[0]:
        raise ValueError(f"reference {ref!r} defines no {kind} frame for demonstration {p.id!r}")
    if p.orientation is None:
        return cf.features[0]
    from .frames import orientation_features, pose_features

    rel = _relative(kind, p, point[None, :], tangent, turn)
    return pose_features(cf.features[0],
                         orientation_features(rel[0], tangent.point, cfg.windows), cfg.windows)


def _refit(kind: str, prepared: list[_Prepared], refs: list[str], n_states: int,
           cfg: LearnerConfig, relative_to: str | None = None):
    """Step 4: the HMM on all demonstrations, each state's positions relative
    to the start (:func:`_start_frame`) and, for a pose verb, its orientation
    coordinates at the final references (:class:`_Tangent`, else None)."""
    tangent = _tangent_point(kind, prepared, refs, relative_to)
    seqs = [_sequence_at(kind, p, refs[l], cfg, tangent) for l, p in enumerate(prepared)]
    hmm = _fit(seqs, n_states, cfg)
    hmm.__dict__.pop("end_point_", None)  # the search's, not part of the model
    start, start_point, axes = _start_frame(kind, prepared, refs, seqs, hmm, cfg, tangent)
    if start_point is not None:
        tangent = replace(tangent, start_point=start_point)
    return (hmm, start, axes, tangent, _start_step(kind, prepared, refs, cfg),
            _scene_timing(kind, prepared, refs, seqs, hmm, cfg))


#: The durations follow the scene's distance only where a slope (of the whole
#: duration, or of a state's share of it) is significant at this level,
#: two-sided, over the N + 1 lines at once (Bonferroni: each tested at
#: TIMING_LEVEL / (N + 1); :func:`_scene_timing`).
TIMING_LEVEL = 0.05


def _t_quantile(p: float, dof: int) -> float:
    """The p-quantile (p > 0.5) of Student's t with ``dof`` degrees of freedom,
    exact for 1 and 2 degrees of freedom (closed forms) and for 3 and 4
    (Newton steps on their closed-form distribution functions), else by the
    Cornish-Fisher expansion about the normal quantile: within 1 % of the
    exact quantile from 5 degrees of freedom on at the levels the timing test
    uses (p up to 1 - 0.05 / 38)."""
    from statistics import NormalDist

    if dof == 1:
        return math.tan(math.pi * (p - 0.5))
    if dof == 2:  # closed form
        return (2 * p - 1) / math.sqrt(2 * p * (1 - p))
    z = NormalDist().inv_cdf(p)
    n = float(dof)
    t = (z + (z**3 + z) / (4 * n) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * n**2)
         + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * n**3)
         + (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / (92160 * n**4))
    if dof in (3, 4):  # Newton steps on the closed-form distribution function
        c = math.exp(math.lgamma((n + 1) / 2) - math.lgamma(n / 2)) / math.sqrt(n * math.pi)
        for _ in range(8):
            u = t * t / n
            if dof == 3:
                cdf = 0.5 + (t / (math.sqrt(3) * (1 + u)) + math.atan(t / math.sqrt(3))) / math.pi
            else:
                r = t / math.sqrt(4 + t * t)
                cdf = 0.5 + 0.75 * r * (1 - r * r / 3)
            t -= (cdf - p) / (c * (1 + u) ** (-(n + 1) / 2))
    return t


def _origin(p: _Prepared, ref: Any) -> np.ndarray:
    """Where the frame at candidate ``ref`` stands: the point, or a pair's midpoint."""
    point = p.positions[p.names.index(ref)]
    return point.mean(axis=0) if p.pairs else point


def _scene_timing(kind: str, prepared: list[_Prepared], refs: list[str],
                  seqs: list[np.ndarray], hmm, cfg: LearnerConfig
                  ) -> tuple[np.ndarray, float] | None:
    """How the state durations follow the distance s from the trajector's
    start to the reference (the scene centre for C4, the pair's midpoint for
    C5, C6), from the demonstrations' Viterbi durations d_li under the final
    HMM, in two parts:

    - the whole duration T_l = Σ_i d_li: the least squares line
      T = T̄ + B (s - s̄);
    - each state's share f_li = d_li / T_l: the lines f_i = f̄_i + c_i (s - s̄).

    A slope is kept where its t statistic (the slope over its standard
    error, L - 2 degrees of freedom) is significant at :data:`TIMING_LEVEL`
    over the N + 1 lines, and stays significant with the same sign without
    any one of the demonstrations (0 elsewhere): a single far placement must
    not make it. The kept share slopes are moved to sum to 0, as the shares
    sum to 1 (``c_i - f̄_i Σ_k c_k``). The durations then move by the
    derivative of T f_i at s̄, ``b_i = B f̄_i + T̄ c_i``, which sum to B: a
    verb whose whole duration grows with the distance and whose shares do
    not is slowed down evenly, and a share moves
    only where the shares themselves follow the distance. (Each state's
    duration on its own line would move a state whose duration grows with
    the others' only where its own test happens to pass, and shift the
    motion within the trajectory.) A verb whose durations do not follow the
    distance keeps the average timing. Needs L >= 4 (a leave-one-out fit has
    one degree of freedom then). Returns ``(b (N,), s̄)``, or None without a
    kept slope, for C3 (its frame starts at the trajector: no distance),
    with fewer than 4 demonstrations, or with ``scene_timing`` off.
    Generation then takes ``d_i = d̄_i + b_i (s - s̄)`` for the scene's s
    (:meth:`rpdhmm.VerbModel.generate`, ``timing="scene"``)."""
    L = len(prepared)
    if not cfg.scene_timing or kind == "C3" or L < 4 or not hasattr(hmm, "decode"):
        return None  # (a backend's model without Viterbi decoding: no timing)
    s = np.array([float(np.linalg.norm(p.x0 - _origin(p, r))) for p, r in zip(prepared, refs)])
    n_states = int(hmm.means_.shape[0])
    _, path = hmm.decode(np.concatenate(seqs), [len(x) for x in seqs])
    if np.any(path < 0):
        return None
    bounds = np.cumsum([0] + [len(x) for x in seqs])
    d = np.array([np.bincount(path[a:b], minlength=n_states)
                  for a, b in zip(bounds[:-1], bounds[1:])], dtype=float)
    total = d.sum(axis=1, keepdims=True)
    shares = d / total
    B = _distance_slopes(s, total, n_states + 1)[0]
    c = _distance_slopes(s, shares, n_states + 1)
    if not (B or np.any(c)):
        return None
    # The shares sum to 1: the kept slopes must sum to 0, or the whole
    # duration would follow the distance through them (what a share gains,
    # the others give up in proportion to their mean shares).
    f_bar = shares.mean(axis=0)
    c = c - f_bar * float(np.sum(c))
    slope = B * f_bar + float(total.mean()) * c
    return slope, float(s.mean())


def _distance_slopes(s: np.ndarray, y: np.ndarray, n_lines: int) -> np.ndarray:
    """The least squares slopes of the columns of ``y`` (L, k) on ``s`` (L,),
    each kept where significant at :data:`TIMING_LEVEL` over ``n_lines``
    lines (Bonferroni) and without any one row (same sign), else 0
    (:func:`_scene_timing`)."""
    L, k = y.shape

    def fit(keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slopes and their |t| on the rows ``keep``."""
        ss, yy = s[keep], y[keep]
        sc = ss - ss.mean()
        sxx = float(sc @ sc)
        if not sxx > 1e-12 * max(1.0, float(ss.mean()) ** 2):
            return np.zeros(k), np.zeros(k)  # one distance for all
        b = sc @ (yy - yy.mean(axis=0)) / sxx
        resid = yy - yy.mean(axis=0) - np.outer(sc, b)
        se = np.sqrt(np.sum(resid**2, axis=0) / (len(ss) - 2) / sxx)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(se > 0, np.abs(b) / se, np.where(b != 0, np.inf, 0.0))
        return b, t

    level = 1 - TIMING_LEVEL / (2 * n_lines)
    slope, t = fit(np.ones(L, dtype=bool))
    keep = t > _t_quantile(level, L - 2)
    for l in range(L):
        b, tl = fit(np.arange(L) != l)
        keep &= (tl > _t_quantile(level, L - 3)) & (np.sign(b) == np.sign(slope))
    return np.where(keep, slope, 0.0)


def _start_step(kind: str, prepared: list[_Prepared], refs: list[str],
                cfg: LearnerConfig) -> np.ndarray:
    """The demonstrations' mean first step per frame in the verb's frame at
    their references: the exact start's second frame
    (:meth:`rpdhmm.VerbModel.generate`, docs/constraints.md). The first
    feature frame's static part is frame L' (1 for the paper's windows); the
    step is (x_L' - x_0) / L'."""
    from .delta import as_windows

    lp = as_windows(cfg.windows).max_half_width
    m = int(prepared[0].x0.shape[0])
    steps = []
    for p, frame in zip(prepared, _demo_frames(kind, prepared, refs)):
        R = np.asarray(frame.R) if frame.valid else np.eye(m)
        steps.append(R.T @ (p.features[0, :m] - p.x0) / lp)
    return np.mean(steps, axis=0)


def _demo_frames(kind: str, prepared: list[_Prepared], refs: list[str]) -> list:
    """Each demonstration's frame of type ``kind`` at its reference (turned
    with the reference's heading where its scene gives one)."""
    from .frames import make_frame

    frames = []
    for l, p in enumerate(prepared):
        c = p.names.index(refs[l])
        turn = _heading_args(kind, p, c)
        frames.append(make_frame(kind, p.x0,
                                 p.positions[c] if _ESTIMATES_REFERENCE[kind] else None,
                                 p.center, turn["headings"][0] if turn else None))
    return frames


#: the start frame's variance along any axis is at least this share of its largest
_START_FRAME_RELATIVE_FLOOR = 1e-6


def _start_frame(kind: str, prepared: list[_Prepared], refs: list[str],
                 seqs: list[np.ndarray], hmm, cfg: LearnerConfig, tangent: _Tangent | None = None):
    """Per state, the mean and covariance of the positions relative to the
    trajector's first position, weighted by the state posteriors of the
    fitted HMM; the covariance floored like the HMM's (``covar_floor`` times
    those relative positions' variance). None for C3, whose frame already
    starts there. Returns ``(start frame or None, tangent point or None,
    axes)``.

    The axes (:attr:`LearnerConfig.start_frame_axes`): the relative positions
    are taken in the verb's frame's axes ("frame") or in the camera's
    ("camera", the world's axes: each demonstration's relative positions
    turned back by its frame's R). With "auto" each gets its Gaussians and the
    one under which the relative positions are more likely (posterior-weighted
    log-density; the two differ by a rotation per demonstration, so no volume
    is gained either way) is kept, "frame" on a tie. Where a reference frame
    turns from scene to scene but the motion leaves its start the same way in
    the image (pbdlib's reach_target: the target turned, the start fixed),
    the camera's axes hold the early motion together; where it leaves along
    the frame (move-away), the frame's.

    A pose verb learned relative to the frame gets the orientation relative
    to the start beside the position (a 6-D start frame), in tangent
    coordinates about their own Karcher mean (the returned tangent point), in
    the frame's axes. Generation multiplies each state by it as by the
    position relative to the start, so the orientation follows the start's
    early on and the frame's where the demonstrations agree there
    (docs/orientation.md). A verb learned relative to the start has that
    already; the frame-relative orientation is not added to its start frame
    (tried: on the 3-D demonstrator, whose objects keep their world yaw, it
    moved D and the orientation error up)."""
    from .frames import orientation_features, to_intrinsic

    if kind == "C3":
        return None, None, "frame"
    m = int(prepared[0].x0.shape[0])  # the position's (a pose verb's v has none)
    frames = _demo_frames(kind, prepared, refs)
    rel = [seq[:, :m] - to_intrinsic(p.x0, frame)
           for seq, p, frame in zip(seqs, prepared, frames)]
    parts = [m]
    start_point = None
    if tangent is not None and tangent.relative_to == "frame":
        since = _Tangent(tangent.point, "start")
        turns = []
        for l, p in enumerate(prepared):
            c = p.names.index(refs[l])
            turns.append(_relative(kind, p, p.positions[[c]], since, _heading_args(kind, p, c))[0])
        start_point = _karcher(np.concatenate(turns))
        rel = [np.hstack([r, orientation_features(q, start_point, cfg.windows)[:, :3]])
               for r, q in zip(rel, turns)]
        parts.append(3)
    gamma = hmm.predict_proba(np.concatenate(seqs), [len(x) for x in seqs])
    in_frame = _state_gaussians(gamma, np.concatenate(rel), parts, cfg)
    if tangent is not None or cfg.start_frame_axes == "frame":
        return in_frame[:2], start_point, "frame"
    # each demonstration's relative positions in the camera's axes: R r (rows: r Rᵀ)
    camera = _state_gaussians(gamma, np.concatenate(
        [r @ (np.asarray(f.R) if f.valid else np.eye(m)).T for r, f in zip(rel, frames)]),
        parts, cfg)
    if cfg.start_frame_axes == "camera" or camera[2] > in_frame[2]:
        return camera[:2], start_point, "camera"
    return in_frame[:2], start_point, "frame"


def _state_gaussians(gamma: np.ndarray, R: np.ndarray, parts: Sequence[int], cfg: LearnerConfig
                     ) -> tuple[np.ndarray, np.ndarray, float]:
    """Per state, the posterior-weighted mean and floored covariance of the rows
    of ``R`` (one per frame, ``gamma`` the (F, N) state posteriors), and the
    posterior-weighted log-density of ``R`` under them."""
    occ = np.maximum(gamma.sum(axis=0), 1e-300)
    means = gamma.T @ R / occ[:, None]
    # an axis along which the relative positions never vary (a motion in a plane) is
    # floored relative to the largest spread, not to its own zero: the start frame's
    # product with a state must stay a well-conditioned Gaussian (the position and the
    # orientation each relative to their own, in their own units)
    var = R.var(axis=0)
    floors, at = [], 0
    for n in parts:
        v = var[at:at + n]
        floors.append(np.maximum(v, max(_START_FRAME_RELATIVE_FLOOR * v.max(), 1e-12)))
        at += n
    floor = np.diag(max(cfg.covar_floor, 1e-9) * np.concatenate(floors))
    m = R.shape[1]
    covars = np.empty((len(occ), m, m))
    loglik = 0.0
    for i in range(len(occ)):
        d = R - means[i]
        c = (gamma[:, i, None] * d).T @ d / occ[i]
        covars[i] = 0.5 * (c + c.T) + floor
        chol = np.linalg.cholesky(covars[i])
        z = np.linalg.solve(chol, d.T)
        logdet = 2.0 * np.sum(np.log(np.diag(chol)))
        loglik += float(gamma[:, i] @ (-0.5 * (np.sum(z * z, axis=0) + logdet
                                              + m * math.log(2.0 * math.pi))))
    return means, covars, loglik


# ----------------------------------------------------------------------------- orchestration


def _timed(fn, *args):
    """Run a job and report how long it took (its share of a verb's learning time)."""
    t = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t


def default_executor(max_workers: int | None = None) -> WorkerPool:
    """The learner's default: a :class:`WorkerPool` with ``max_workers``
    workers (default one per core, at most 8), each worker's numeric
    libraries limited to one thread."""
    if max_workers is None:
        max_workers = max(1, min(os.cpu_count() or 1, 8))
    return WorkerPool(max_workers)


#: prctl(2) option that sets the signal a process gets when its parent dies
_PR_SET_PDEATHSIG = 1
#: seconds between two looks of a worker's watchdog at its parent
_WATCHDOG_PERIOD = 0.5


class WorkerPool(ProcessPoolExecutor):
    """A process pool whose workers never outlive the process that made it.

    A worker ends when that process ends, however it ends: on Linux the kernel
    kills it (the parent-death signal, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``,
    set when the worker was forked by the main thread), and on every system a
    watchdog thread in the worker exits when its parent process is no longer
    the one that started it (it looks twice a second). Without this a parent
    killed by SIGTERM or SIGKILL leaves its workers waiting for work forever.

    Workers ignore SIGINT and SIGTERM: a Ctrl-C or a ``kill`` of the process
    group reaches the process that made the pool, which decides, and workers
    that died first would turn the interruption into a broken pool (and print
    their tracebacks). :meth:`kill_workers` stops a pool at once (an
    interrupted or failed run): the jobs not started are cancelled and the
    workers are killed; leaving a ``with`` block by an exception does the
    same. The workers' numeric libraries use one thread.
    """

    def __init__(self, max_workers: int | None = None) -> None:
        context = multiprocessing.get_context()
        super().__init__(max_workers=max_workers, mp_context=context,
                         initializer=_worker_start,
                         initargs=(os.getpid(), threading.main_thread().ident,
                                   context.get_start_method()))

    def submit(self, fn, /, *args, **kwargs):
        # submit() starts the workers: SIGINT and SIGTERM stay blocked until a
        # new worker's initializer ignores them, so that none reaches it between.
        with _interruptions_blocked():
            return super().submit(fn, *args, **kwargs)

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.kill_workers()
        return super().__exit__(exc_type, exc, tb)

    def kill_workers(self) -> None:
        """Cancel the jobs that have not started, kill the workers (the jobs
        they run are lost) and wait (a few seconds at most) until they are
        gone. The pool cannot be used afterwards."""
        processes = list((getattr(self, "_processes", None) or {}).values())
        manager = getattr(self, "_executor_manager_thread", None)
        self.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            try:
                proc.kill()
            except (OSError, ValueError):  # already gone, or closed
                pass
        for proc in processes:
            try:
                proc.join(timeout=5.0)
            except (OSError, ValueError, AssertionError):
                pass
        # The pool's manager thread notices the dead workers and closes its
        # pipes; wait for it, or the interpreter's exit hook of
        # concurrent.futures may write to a pipe it is closing (a traceback).
        if manager is not None and manager is not threading.current_thread():
            manager.join(timeout=10.0)


def kill_workers(executor: Any) -> None:
    """Stop ``executor`` at once if it can be (:meth:`WorkerPool.kill_workers`,
    or the same method of another executor); other executors are left alone."""
    stop = getattr(executor, "kill_workers", None)
    if callable(stop):
        stop()


_INTERRUPTIONS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _interruptions_blocked():
    """SIGINT and SIGTERM blocked in this thread within the block (POSIX);
    blocked signals wait, and the mask is inherited by a forked or spawned
    child."""
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None:
        yield
        return
    old = mask(signal.SIG_BLOCK, _INTERRUPTIONS)
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, old)


def _worker_start(parent: int, parent_main_thread: int | None, start_method: str) -> None:
    """Initializer of a :class:`WorkerPool` worker (runs in the worker)."""
    # Interruptions are the parent's to handle (see WorkerPool). Fork copies the
    # parent's handlers, so this also keeps a worker from turning the parent's
    # SIGTERM handler into an error of its job and living on.
    for sig in _INTERRUPTIONS:
        signal.signal(sig, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _INTERRUPTIONS)
    _limit_threads()
    # Under the forkserver the worker's parent is the server, which ends with
    # the process that made the pool; otherwise it is that process.
    expected = os.getppid() if start_method == "forkserver" else parent
    # The parent-death signal follows the *thread* that forked: set it only
    # when that was the main thread of the parent (its ident is kept by fork).
    if (sys.platform.startswith("linux") and start_method == "fork"
            and threading.get_ident() == parent_main_thread):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    # The parent may have died before the signal was set: then go now.
    if os.getppid() != expected:
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(expected,), name="rpdhmm-watchdog",
                     daemon=True).start()


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(_WATCHDOG_PERIOD)
        if os.getppid() != parent:
            os._exit(1)


def _limit_threads() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:
        pass


class SerialExecutor(Executor):
    """Runs every job at once in the calling thread. A job's error is kept in
    its future, as a pool keeps it; an interruption (``KeyboardInterrupt``,
    ``SystemExit`` or another exception that is not an ``Exception``) is
    raised by ``submit`` at once, so that the jobs after it do not run."""

    def submit(self, fn, /, *args, **kwargs):
        from concurrent.futures import Future

        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as err:
            fut.set_exception(err)
        return fut


def _orientation_modes(prepared: Sequence[_Prepared], cfg: LearnerConfig
                       ) -> tuple[str | None, ...]:
    """The orientation coordinates step 1 searches a verb in: none for a
    position verb, both for a pose verb under "auto", else the configured."""
    if prepared[0].orientation is None:
        return (None,)
    if cfg.orientation_relative_to == "auto":
        return ORIENTATION_RELATIVE_TO
    return (cfg.orientation_relative_to,)


def _best_mode(scores: Sequence[TypeScore], kind: str, prepared: Sequence[_Prepared]
               ) -> TypeScore:
    """A type's solution in the orientation coordinates its demonstrations
    *end* closest together in (:func:`_end_spread` at each solution's
    references; "frame" on a tie). Not the more likely one: the likelihood
    counts a tight start as much as a tight end, but generation is given the
    start, and what it must get right is where the orientation ends."""
    usable = [s for s in scores if s.error is None and s.references]
    if len(usable) < 2:
        return usable[0] if usable else scores[0]
    return min(usable, key=lambda s: _end_spread(kind, prepared, s.references,
                                                 s.orientation_relative_to or "frame"))


def _end_spread(kind: str, prepared: Sequence[_Prepared], refs: Sequence[str],
                relative_to: str) -> float:
    """The mean squared angle (rad²) of the demonstrations' last orientations
    from their Karcher mean, relative to the frames at ``refs`` in the
    coordinates ``relative_to``."""
    from .orientation import angle_between

    how = _Tangent(np.array([1.0, 0.0, 0.0, 0.0]), relative_to)
    ends = []
    for l, p in enumerate(prepared):
        c = p.names.index(refs[l])
        ends.append(_relative(kind, p, p.positions[[c]], how, _heading_args(kind, p, c))[0][-1])
    ends = np.array(ends)
    return float(np.mean(angle_between(ends, _karcher(ends)) ** 2))


def _choose(scores: Mapping[str, TypeScore]) -> str:
    """The type of the highest penalised likelihood (fewer references, then
    the simpler type, on a tie; SPEC §4, §11), except that a type with two
    references is passed over unless it also beats every type with fewer on
    the held-out likelihood (:attr:`TypeScore.held_out_per_frame`): a pair of
    objects can line up the few demonstrations of a one-reference verb by
    chance, and such a model does not predict the one it has not seen. The
    types are walked from the most likely down: the first with fewer than two
    references, or with two that passes that test, is chosen."""
    order = {k: i for i, k in enumerate(FRAME_TYPES)}
    usable = [s for s in scores.values() if s.reduces_to is None and s.error is None]
    if not usable:
        errors = "; ".join(f"{s.type}: {s.error or 'reduces to ' + str(s.reduces_to)}"
                           for s in scores.values())
        raise ValueError(f"rpdhmm.learn: no frame type could be fitted ({errors})")

    ranked = sorted(usable, key=lambda s: (-round(s.penalised_per_frame, 9), order[s.type]))
    fewer = [s.held_out_per_frame for s in usable if FrameType(s.type).reference_count < 2]
    for s in ranked:
        if FrameType(s.type).reference_count < 2 or not fewer:
            return s.type
        # a pair type predicts held-out demonstrations better than every type of fewer
        if s.held_out_per_frame > max(fewer):
            return s.type
    return ranked[0].type


def fit_verb(demos: Sequence[Demonstration], config: LearnerConfig | None = None,
             executor: Executor | str | None = "serial"):
    """Learn one verb from its demonstrations (all of the same verb).

    Deprecated (removed in the next release): use :func:`learn`, whose
    dicts hold the one verb."""
    warnings.warn("rpdhmm.learner.fit_verb is deprecated and will be removed: use "
                  "rpdhmm.learn(demos, config, executor) and take the verb's entry",
                  DeprecationWarning, stacklevel=2)
    models, reports = learn(demos, config=config, executor=executor)
    (verb,) = models
    return models[verb], reports[verb]


def learn(demos: Sequence[Demonstration], config: LearnerConfig | None = None,
          executor: Executor | str | None = None):
    """Learn every verb in ``demos`` (eq. 8-9); returns ``(models, reports)``,
    two dicts keyed by verb: :class:`rpdhmm.model.VerbModel` and
    :class:`VerbReport`.

    ``executor``: a :class:`concurrent.futures.Executor` (or a
    ``dask.distributed.Client``) to run the independent jobs on; ``None``
    makes a process pool for the call; ``"serial"`` runs them in this thread.
    """
    from .model import VerbModel

    cfg = config or LearnerConfig()
    demos = list(demos)
    if not demos:
        fail("learn", "demonstrations", "at least one Demonstration", "an empty list")
    for i, d in enumerate(demos):
        if not isinstance(d, Demonstration):
            fail("learn", "demonstrations", "Demonstration objects",
                 f"{type(d).__name__} at position {i}", TypeError)
    _check_magnitudes(demos)
    by_verb: dict[str, list[Demonstration]] = {}
    for d in demos:
        by_verb.setdefault(d.verb, []).append(d)
    for verb, ds in by_verb.items():
        if len({d.m for d in ds}) != 1:
            fail("learn", "demonstrations", "one dimension m per verb",
                 f"several for verb {verb!r}")
        with_q = [d.id for d in ds if d.orientation is not None]
        if with_q and len(with_q) != len(ds):
            without = [d.id for d in ds if d.orientation is None]
            fail("learn", "demonstrations", "every demonstration of a verb with an orientation "
                 "or none", f"verb {verb!r} with orientations in {len(with_q)} and without in "
                 f"{len(without)} (e.g. {without[0]!r})")

    with running(executor) as ex:
        return _learn(by_verb, cfg, ex, VerbModel)


def _check_magnitudes(demos: Sequence[Demonstration]) -> None:
    """Refuse, before any work, positions beyond rpdhmm.limits.MAX_COORDINATE:
    the model learned from them could never generate (see rpdhmm.limits)."""
    from . import limits

    for i, d in enumerate(demos):
        name = f"demonstration {d.id!r}" if d.id is not None else f"demonstration #{i}"
        parts = [("trajectory", d.trajectory),
                 *((f"object {k!r}", v) for k, v in d.scene.objects.items()),
                 ("center", d.center)]
        for part, values in parts:
            beyond = limits._beyond_coordinate_bound(values)
            if beyond is not None:
                fail("learn", "demonstrations", limits._coordinate_bound_text(),
                     f"{beyond} in the {part} of {name}")


@contextlib.contextmanager
def running(executor: Executor | str | None = None) -> Iterator[Executor]:
    """The executor a call runs its jobs on, as ``learn`` takes it: ``None``
    makes a :func:`default_executor` owned by the block (left by an exception
    or an interruption, its queued jobs are dropped and its workers killed;
    shut down at the end), ``"serial"`` a :class:`SerialExecutor`, anything
    else is the caller's and is used as it is."""
    own = executor is None
    ex: Executor = default_executor() if own else (
        SerialExecutor() if executor == "serial" else executor)  # type: ignore[assignment]
    try:
        yield ex
    except BaseException:
        if own:  # interrupted or failed: the jobs still queued are not needed
            kill_workers(ex)
        raise
    finally:
        if own:
            ex.shutdown()


#: seconds between two looks of the main thread at a job it waits for
_WAKE_SECONDS = 0.1


def result_of(future: Any) -> Any:
    """``future.result()``, waiting in steps of 0.1 s for a
    :class:`concurrent.futures.Future`: a SIGINT or SIGTERM that the kernel
    gives to another thread of the process (the pool's own threads do not all
    block them) is then handled by the main thread at once, not when the job
    ends. Any other future (dask's) is waited for as it waits."""
    if isinstance(future, concurrent.futures.Future):
        while not future.done():
            concurrent.futures.wait([future], timeout=_WAKE_SECONDS)
    return future.result()


def _learn(by_verb, cfg: LearnerConfig, ex, VerbModel):
    seconds = {v: 0.0 for v in by_verb}

    def collect(fut, v):
        out, dt = result_of(fut)
        seconds[v] += dt
        return out

    prepared = {v: [_prepare(d, cfg.windows) for d in ds] for v, ds in by_verb.items()}
    # Every verb's state counts are checked before the first job starts.
    plans = {}
    for v, ps in prepared.items():
        plans[v] = _state_plan(v, ps, cfg)
    counts = {v: plan[1] for v, plan in plans.items()}
    search_cfg = {v: cfg if plan[0] == cfg.search_states else replace(cfg, search_states=plan[0])
                  for v, plan in plans.items()}
    single = sorted(v for v, ps in prepared.items() if len(ps) < 2)
    if single:
        warnings.warn(
            f"rpdhmm.learn: {len(single)} verb{'s' if len(single) > 1 else ''} with a single "
            f"demonstration ({', '.join(map(repr, single))}): the state count cannot be "
            "cross-validated (the smallest candidate is used), and the type and reference are "
            "chosen from one example and may well be wrong; learn from 2 or more demonstrations "
            "per verb", LearningWarning, stacklevel=3)
    # Step 1-2: one job per (verb, type), and per orientation coordinates of a
    # pose verb.
    modes = {v: _orientation_modes(ps, cfg) for v, ps in prepared.items()}
    # each type searches the demonstrations as its references see them (pairs for C5, C6)
    views = {v: {k: _views(k, ps) for k in cfg.types} for v, ps in prepared.items()}
    type_jobs = {
        (v, k, o): ex.submit(_timed, _search_type, k, views[v][k], search_cfg[v], o)
        for v in by_verb for k in cfg.types for o in modes[v]
    }
    type_scores = {v: {k: _best_mode([collect(type_jobs[(v, k, o)], v) for o in modes[v]],
                                     k, views[v][k])
                       for k in cfg.types} for v in by_verb}
    chosen = {v: _choose(type_scores[v]) for v in by_verb}
    prepared = {v: views[v][chosen[v]] for v in by_verb}
    # Step 3: one job per (verb, state count, fold).
    cv_jobs = {}
    for v in by_verb:
        L = len(prepared[v])
        if L < 2:
            continue
        refs = type_scores[v][chosen[v]].references
        t0 = time.perf_counter()
        tangent = _tangent_point(chosen[v], prepared[v], refs,
                                 type_scores[v][chosen[v]].orientation_relative_to)
        train = [_sequence_at(chosen[v], p, refs[l], cfg, tangent)
                 for l, p in enumerate(prepared[v])]
        held = [_held_out(chosen[v], p, cfg, tangent) for p in prepared[v]]
        seconds[v] += time.perf_counter() - t0
        for n in counts[v]:
            if cfg.cv_loo == "fast":
                cv_jobs[(v, n, None)] = ex.submit(_timed, _fold_scores_fast, train, held, n, cfg)
                continue
            for l in range(L):
                cv_jobs[(v, n, l)] = ex.submit(_timed, _fold_score, train, held[l], l, n, cfg)
    cv_scores: dict[str, dict[int, float]] = {v: {} for v in by_verb}
    cv_refs: dict[tuple[str, int], list[str]] = {}
    for v in by_verb:
        for n in cfg.state_counts:
            keys = [key for key in cv_jobs if key[0] == v and key[1] == n]
            if not keys:
                continue
            parts = []
            for key in keys:
                out = collect(cv_jobs[key], v)
                parts.extend(out if key[2] is None else [out])
            cv_scores[v][n] = sum(s for s, _, _ in parts) / sum(f for _, f, _ in parts)
            cv_refs[(v, n)] = [r for _, _, r in parts]
    n_states = {
        v: (max(cv_scores[v], key=lambda n: (cv_scores[v][n], -n)) if cv_scores[v]
            else min(counts[v]))
        for v in by_verb
    }
    # The folds of the chosen count re-picked every held-out reference under a
    # model of the others: those are the final references (a last leave-one-out
    # polish at the chosen state count, at no extra cost).
    final_refs = {
        v: cv_refs.get((v, n_states[v]), type_scores[v][chosen[v]].references) for v in by_verb
    }
    # Step 4: refit on all.
    refit_jobs = {
        v: ex.submit(_timed, _refit, chosen[v], prepared[v], final_refs[v], n_states[v], cfg,
                     type_scores[v][chosen[v]].orientation_relative_to)
        for v in by_verb
    }
    models, reports = {}, {}
    for v in by_verb:
        hmm, start, axes, tangent, step, timing = collect(refit_jobs[v], v)
        refs = final_refs[v]
        reports[v] = VerbReport(
            verb=v, n_demonstrations=len(prepared[v]), type_scores=type_scores[v],
            chosen_type=chosen[v], references=list(refs),
            demonstration_ids=[p.id for p in prepared[v]], cv_scores=cv_scores[v],
            n_states=n_states[v], seconds=seconds[v],
        )
        models[v] = VerbModel(
            verb=v, type=chosen[v], hmm=hmm, windows=tuple(tuple(w) for w in cfg.windows),
            training=report_dict(reports[v]), start_frame=start, start_frame_axes=axes,
            tangent_point=None if tangent is None else tangent.point,
            orientation_relative_to="frame" if tangent is None else tangent.relative_to,
            start_tangent_point=None if tangent is None else tangent.start_point,
            object_heading=any(_heading_args(chosen[v], p) for p in prepared[v]),
            start_step=step, timing=timing,
        )
    return models, reports


def _plain_references(refs: Sequence[Any]) -> list[Any]:
    """References as JSON has them: names, and a pair (C5, C6) as a list of two."""
    return [list(r) if isinstance(r, tuple) else r for r in refs]


def report_dict(report: VerbReport) -> dict[str, Any]:
    """A :class:`VerbReport` as plain data (JSON-ready)."""
    return {
        "n_demonstrations": report.n_demonstrations,
        "chosen_type": report.chosen_type,
        "references": _plain_references(report.references),
        "demonstration_ids": list(report.demonstration_ids),
        "type_scores": {
            k: {
                "loglik_per_frame": s.loglik_per_frame,
                "penalised_per_frame": s.penalised_per_frame,
                "held_out_per_frame": s.held_out_per_frame,
                "references": _plain_references(s.references),
                "reduces_to": s.reduces_to,
                "error": s.error,
                **({} if s.orientation_relative_to is None
                   else {"orientation_relative_to": s.orientation_relative_to}),
            }
            for k, s in report.type_scores.items()
        },
        "cv_scores": {str(n): v for n, v in report.cv_scores.items()},
        "n_states": report.n_states,
    }


def with_config(config: LearnerConfig, **changes: Any) -> LearnerConfig:
    """A copy of ``config`` with some fields changed (validated again).

    Deprecated (removed in the next release): use ``dataclasses.replace``."""
    warnings.warn("rpdhmm.learner.with_config is deprecated and will be removed: use "
                  "dataclasses.replace(config, **changes)", DeprecationWarning, stacklevel=2)
    return replace(config, **changes)

